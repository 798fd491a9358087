fusion_node:
  ros__parameters:
    tag_ids: [tag_1]
    tag_height: 1.0
    mode: sequential
    range_sigma: 0.45
    anchors:
      anchor_1: [0.0, 2.0, 2.2]
      anchor_2: [2.5, 6.0, 2.2]
      anchor_3: [0.0, 10.0, 2.2]
      anchor_4: [2.5, 14.0, 2.2]
      anchor_5: [0.0, 18.0, 2.2]
    camera:
      frame_id: camera_optical
      position: [1.25, -1.0, 1.4]
      orientation: [0.707106781, 0.0, 0.0, -0.707106781]
      intrinsics: [500.0, 500.0, 320.0, 240.0]
      distortion: [-0.05, 0.01, 0.0, 0.0, 0.0]
      sigma_obj: 0.2
      measurement: pixel
    cameras:
      far_camera:
        frame_id: far_camera_optical
        position: [1.25, 21.0, 1.4]
        orientation: [0.0, 0.707106781, -0.707106781, 0.0]
