"""Packaging for wsn_ranging_driver (ament_python: colcon build + ros2 run, or pip install)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "wsn_ranging_driver"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml", "README.md"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    description="Serial ranging transceiver driver (Atmel RTB, DWM1001, Nooploop LinkTrack) publishing sensor_msgs/Range.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "ranging_driver = wsn_ranging_driver.driver_node:main",
            "transceiver_emulator = wsn_ranging_driver.emulator:main",
        ],
    },
)
