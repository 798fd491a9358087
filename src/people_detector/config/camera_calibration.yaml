# Sample camera calibration in the ROS camera_calibration format (a 640x480 webcam-like camera,
# 60 degree horizontal field of view, no distortion). Replace it with your camera's calibration.
image_width: 640
image_height: 480
camera_name: camera
camera_matrix:
  rows: 3
  cols: 3
  data: [554.26, 0.0, 320.0, 0.0, 554.26, 240.0, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.0, 0.0, 0.0, 0.0, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [554.26, 0.0, 320.0, 0.0, 0.0, 554.26, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0]
