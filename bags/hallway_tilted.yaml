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
      position: [0.2, -1.0, 2.6]
      orientation: [0.832224503, -0.118592718, 0.076407584, -0.536190287]
      intrinsics: [500.0, 500.0, 320.0, 240.0]
      distortion: [-0.05, 0.01, 0.0, 0.0, 0.0]
      sigma_obj: 0.2
      measurement: pixel
