"""The whole live pipeline: ranging driver, people detector and EKF fusion (needs a full ROS 2 install).

    ros2 launch wsn_fusion_ros fusion.launch.py
    ros2 launch wsn_fusion_ros fusion.launch.py ranging_params_file:=my_driver.yaml use_sim_time:=true

Each node reads its package's default parameters (share/<pkg>/config/); override a whole file with
the *_params_file arguments. The detector needs images on camera/image_raw, from a camera driver or
`ros2 run people_detector video_source --ros-args -p source:=/dev/video0`. With use_sim_time:=true
the nodes follow /clock, e.g. from `ros2 run wsn_fusion_ros bag_play`.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    ranging = os.path.join(get_package_share_directory("wsn_ranging_driver"), "config", "ranging_driver.yaml")
    detector = os.path.join(get_package_share_directory("people_detector"), "config", "people_detector.yaml")
    fusion = os.path.join(get_package_share_directory("wsn_fusion_ros"), "config", "fusion_node.yaml")
    use_sim_time = {"use_sim_time": LaunchConfiguration("use_sim_time")}
    return LaunchDescription([
        DeclareLaunchArgument("ranging_params_file", default_value=ranging,
                              description="ranging_driver parameters (port, dialect, ...)"),
        DeclareLaunchArgument("detector_params_file", default_value=detector,
                              description="people_detector parameters"),
        DeclareLaunchArgument("fusion_params_file", default_value=fusion,
                              description="fusion_node parameters (anchors, camera)"),
        DeclareLaunchArgument("use_sim_time", default_value="false", description="follow /clock"),
        # The fusion node publishes `anchors` with covariance ellipses; keep the driver's apart.
        Node(package="wsn_ranging_driver", executable="ranging_driver", name="ranging_driver",
             parameters=[LaunchConfiguration("ranging_params_file"), use_sim_time],
             remappings=[("anchors", "ranging_driver/anchors")], output="screen"),
        Node(package="people_detector", executable="people_detector", name="people_detector",
             parameters=[LaunchConfiguration("detector_params_file"), use_sim_time], output="screen"),
        Node(package="wsn_fusion_ros", executable="fusion_node", name="fusion_node",
             parameters=[LaunchConfiguration("fusion_params_file"), use_sim_time], output="screen"),
    ])
