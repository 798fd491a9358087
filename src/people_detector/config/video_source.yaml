# Example parameters of the video_source node.
video_source:
  ros__parameters:
    source: "0"                   # video file path, /dev/videoN or device index
    rate_hz: 0.0                  # 0 = the source's own frame rate
    loop: false
    image_transport: raw          # raw or compressed
    encoding: bgr8
    compressed_format: jpeg
    jpeg_quality: 90
    camera_info_file: ""          # ROS camera calibration YAML, e.g. config/camera_calibration.yaml
    frame_id: camera_optical_frame
