"""The detections PointCloud2 layout round-trips through rclpy and rosbags messages alike."""
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header

from people_detector import detections

BOXES = [detections.Box(320.5, 240.25, 60.0, 150.0, 0.75), detections.Box(10, 20, 5, 8, 0.125)]


def test_rclpy_round_trip_through_cdr():
    cloud = detections.encode(BOXES, Header(frame_id="camera_optical"), detections.rclpy_types())
    back = deserialize_message(serialize_message(cloud), PointCloud2)
    assert detections.decode(back) == BOXES
    assert [f.name for f in back.fields] == list(detections.FIELD_NAMES)


def test_rosbags_bytes_decode_as_rclpy_message():
    store = get_typestore(Stores.ROS2_JAZZY)
    types = store.types
    header = types["std_msgs/msg/Header"](
        stamp=types["builtin_interfaces/msg/Time"](sec=3, nanosec=4), frame_id="cam")
    cloud = detections.encode(BOXES, header, detections.rosbags_types(store))
    raw = bytes(store.serialize_cdr(cloud, "sensor_msgs/msg/PointCloud2"))
    as_rclpy = deserialize_message(raw, PointCloud2)
    assert detections.decode(as_rclpy) == BOXES
    assert as_rclpy.header.stamp.sec == 3


def test_empty_cloud_means_nobody_found():
    cloud = detections.encode([], Header(), detections.rclpy_types())
    assert cloud.width == 0
    assert detections.decode(cloud) == []


def test_foreign_cloud_is_rejected_with_reason():
    cloud = detections.encode(BOXES, Header(), detections.rclpy_types())
    cloud.fields = cloud.fields[:2]
    with pytest.raises(detections.DetectionsFormatError, match="width"):
        detections.decode(cloud)


@pytest.mark.parametrize("step, offset", [(8, 16), (20, 40), (20, -4), (2, 0)])
def test_a_field_outside_the_point_is_a_format_error_not_a_crash(step, offset):
    """numpy raised ValueError on such a cloud, which fusion_node did not catch."""
    cloud = detections.encode(BOXES, Header(), detections.rclpy_types())
    cloud.point_step = step
    cloud.fields[4].offset = offset
    with pytest.raises(detections.DetectionsFormatError, match="outside"):
        detections.decode(cloud)


def test_corner_conversion_inverts():
    box = detections.Box.from_corner(100, 50, 40, 120, 0.7)
    assert np.allclose(box.corner, (100, 50))
    assert (box.u, box.v) == (120, 110)
