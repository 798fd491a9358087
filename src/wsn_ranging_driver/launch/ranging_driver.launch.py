"""Launch the ranging driver with the package's default parameters (needs a full ROS 2 install).

ros2 launch wsn_ranging_driver ranging_driver.launch.py port:=/dev/ttyUSB0 dialect:=rtb
"""
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    params = Path(get_package_share_directory("wsn_ranging_driver")) / "config" / "ranging_driver.yaml"
    overrides = {name: LaunchConfiguration(name) for name in ("port", "dialect", "baud")}
    return LaunchDescription([
        DeclareLaunchArgument("port", default_value="/dev/ttyUSB0", description="device path or pyserial URL"),
        DeclareLaunchArgument("dialect", default_value="rtb", description="rtb | dwm1001 | nlink"),
        DeclareLaunchArgument("baud", default_value="115200", description="line speed in baud"),
        Node(package="wsn_ranging_driver", executable="ranging_driver", name="ranging_driver",
             parameters=[str(params), overrides], output="screen"),
    ])
