fusion_node:
  ros__parameters:
    tag_ids: [tag_1]
    tag_height: 1.0
    mode: sequential
    range_sigma: 0.15
    anchors:
      anchor_1: [0.0, 0.0, 2.5]
      anchor_2: [9.0, 0.8, 2.5]
      anchor_3: [18.0, 0.0, 2.5]
    camera:
      frame_id: camera_optical
      position: [9.0, -2.0, 3.5]
      orientation: [0.815582744, 0.0, 0.0, -0.578640465]
      intrinsics: [500.0, 500.0, 320.0, 240.0]
      distortion: [-0.05, 0.01, 0.0, 0.0, 0.0]
      sigma_obj: 0.2
      measurement: pixel
