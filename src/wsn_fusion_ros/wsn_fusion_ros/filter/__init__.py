"""The fusion core, no ROS: EKF steps, range and camera models, the tag tracker, the crowd guards, the stamp policy, the live loop shared by fusion_node and evaluate, passenger registration."""
