fusion_node:
  ros__parameters:
    tag_ids: [tag_1]
    tag_height: 1.0
    mode: sequential
    range_sigma: 0.45
    anchors:
      anchor_1: [0.0, 0.0, 2.5]
      anchor_2: [7.5, 0.0, 2.5]
      anchor_3: [15.0, 0.0, 2.5]
      anchor_4: [15.0, 4.0, 2.5]
      anchor_5: [15.0, 8.0, 2.5]
      anchor_6: [7.5, 8.0, 2.5]
      anchor_7: [0.0, 8.0, 2.5]
      anchor_8: [0.0, 4.0, 2.5]
    camera:
      frame_id: camera_optical
      position: [7.5, -7.5, 7.0]
      orientation: [0.819152044, 0.0, 0.0, -0.573576436]
      intrinsics: [420.0, 420.0, 240.0, 180.0]
      distortion: [-0.05, 0.01, 0.0, 0.0, 0.0]
      sigma_obj: 0.2
      measurement: pixel
      track_confirm_frames: 3
      ambiguity_chi2: 6.0
      track_unbound_chi2: 0.5
      box_centre_height: 0.875
      box_centre_bias: [-0.04, 0.06]
      sigma_pixels: 5.6
