"""Packaging for people_detector (ament_python: colcon build + ros2 run, or pip install)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "people_detector"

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
    install_requires=["setuptools", "numpy", "opencv-python-headless>=4.10,<5", "PyYAML"],
    zip_safe=True,
    description="Person bounding boxes from camera frames (SSDLite MobileNetV2 pedestrian model via cv2.dnn, or HOG) published as PointCloud2 detections.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "people_detector = people_detector.detector_node:main",
            "video_source = people_detector.video_source_node:main",
            "detect_video = people_detector.detect_video:main",
        ],
    },
)
