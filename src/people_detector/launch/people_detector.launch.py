"""Camera (video_source) plus people_detector, with the package's default parameters.

    ros2 launch people_detector people_detector.launch.py source:=/dev/video0
    ros2 launch people_detector people_detector.launch.py source:=walk.mp4 loop:=true
    ros2 launch people_detector people_detector.launch.py source:=/dev/video0 backend:=hog
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    config = os.path.join(get_package_share_directory("people_detector"), "config")
    return LaunchDescription([
        DeclareLaunchArgument("source", default_value="0", description="video file, /dev/videoN or index"),
        DeclareLaunchArgument("loop", default_value="false", description="loop a video file"),
        DeclareLaunchArgument("camera_info_file", default_value=os.path.join(config, "camera_calibration.yaml")),
        DeclareLaunchArgument("publish_debug_image", default_value="true"),
        DeclareLaunchArgument("backend", default_value="ssd", description="people detector: ssd or hog"),
        Node(package="people_detector", executable="video_source", name="video_source",
             parameters=[os.path.join(config, "video_source.yaml"),
                         {"source": LaunchConfiguration("source"), "loop": LaunchConfiguration("loop"),
                          "camera_info_file": LaunchConfiguration("camera_info_file")}]),
        Node(package="people_detector", executable="people_detector", name="people_detector",
             parameters=[os.path.join(config, "people_detector.yaml"),
                         {"publish_debug_image": LaunchConfiguration("publish_debug_image"),
                          "backend": LaunchConfiguration("backend")}]),
    ])
