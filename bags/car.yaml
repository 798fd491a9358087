fusion_node:
  ros__parameters:
    tag_ids: [tag_1, tag_2, tag_3, tag_4, tag_5, tag_6, tag_7, tag_8, tag_9, tag_10]
    tag_height: 1.0
    mode: sequential
    range_sigma: 0.45
    anchors:
      anchor_1: [0.0, 1.0, 2.0]
      anchor_2: [2.6, 3.0, 2.0]
      anchor_3: [0.0, 5.0, 2.0]
      anchor_4: [2.6, 7.0, 2.0]
      anchor_5: [0.0, 9.0, 2.0]
      anchor_6: [2.6, 11.0, 2.0]
    camera:
      frame_id: camera_optical
      position: [1.3, -0.2, 2.4]
      orientation: [0.824922452, 0.0, 0.0, -0.565245919]
      intrinsics: [400.0, 400.0, 320.0, 240.0]
      distortion: [-0.05, 0.01, 0.0, 0.0, 0.0]
      sigma_obj: 0.2
      measurement: pixel
