"""wsn_fusion_ros."""
