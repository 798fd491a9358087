fusion_node:
  ros__parameters:
    tag_ids: [tag_1]
    tag_height: 1.0
    mode: sequential
    range_sigma: 0.15
    anchors:
      anchor_1: [0.1, 1.0, 2.1]
      anchor_2: [2.55, 3.0, 2.1]
      anchor_3: [0.1, 5.0, 2.1]
      anchor_4: [2.55, 7.0, 2.1]
      anchor_5: [0.1, 9.0, 2.1]
      anchor_6: [2.55, 11.0, 2.1]
    camera:
      frame_id: camera_optical
      position: [-0.3, -2.0, 3.0]
      orientation: [0.786867795, 0.03924552, -0.030678886, -0.615107851]
      intrinsics: [500.0, 500.0, 320.0, 240.0]
      distortion: [-0.05, 0.01, 0.0, 0.0, 0.0]
      sigma_obj: 0.2
      measurement: pixel
