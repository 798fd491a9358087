"""rosbag2 tools: reading and writing bags (rosbags) and playing/recording them through DDS."""
