"""Packaging for wsn_fusion_ros (ament_python: colcon build + ros2 run, or pip install)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "wsn_fusion_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    description="EKF fusion of radio anchor ranges with camera person detections (Gosda et al. 2013), simulator, offline evaluation and bag tools.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "fusion_node = wsn_fusion_ros.fusion_node:main",
            "simulate = wsn_fusion_ros.sim.simulate:main",
            "evaluate = wsn_fusion_ros.evaluate:main",
            "calibrate_camera = wsn_fusion_ros.calibrate_camera:main",
            "bag_play = wsn_fusion_ros.bag.bag_play:main",
            "bag_record = wsn_fusion_ros.bag.bag_record:main",
        ],
    },
)
