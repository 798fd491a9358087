fusion_node:
  ros__parameters:
    tag_ids: [tag_1]
    tag_height: 1.0
    mode: sequential
    range_sigma: 0.15
    anchors:
      anchor_1: [0.0, 0.0, 1.2]
      anchor_2: [2.0, 0.1, 1.6]
      anchor_3: [0.1, 1.8, 1.9]
      anchor_4: [1.9, 1.9, 1.1]
    camera:
      frame_id: camera_optical
      position: [1.0, 0.9, 2.2]
      orientation: [0.511953373, -0.51019106, 0.487832917, -0.489517999]
      intrinsics: [500.0, 500.0, 320.0, 240.0]
      distortion: [-0.05, 0.01, 0.0, 0.0, 0.0]
      sigma_obj: 0.2
      measurement: pixel
