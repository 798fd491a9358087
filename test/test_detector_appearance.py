"""The appearance descriptor (issue 27): what it keeps, what it ignores, how it travels in the
detections cloud, and how well it tells TUD-Campus's people apart."""
from pathlib import Path

import cv2
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header

from people_detector import appearance, descriptor, detections
from people_detector.detections import Box
from people_detector.evaluation import appearance_pairs, read_mot_identities, roc_auc

FIXTURES = Path(__file__).parent / "fixtures" / "tud_campus"
BOX = Box(50, 100, 40, 160)


def person(shirt, trousers, background=(90, 90, 90)):
    """A 100 x 200 BGR frame with one person-shaped block at BOX: shirt over trousers."""
    frame = np.full((200, 100, 3), background, np.uint8)
    frame[20:100, 30:70] = shirt
    frame[100:180, 30:70] = trousers
    return frame


RED, BLUE, DARK = (40, 40, 200), (200, 60, 30), (40, 30, 30)


def test_each_part_is_a_unit_vector_whose_dot_is_the_bhattacharyya_coefficient():
    d = appearance.describe(person(RED, DARK), BOX)
    assert d.shape == (descriptor.LENGTH,) and d.dtype == np.float32
    parts = d.reshape(len(descriptor.PARTS), -1)
    assert np.allclose((parts ** 2).sum(axis=1), 1.0, atol=1e-5)
    assert descriptor.similarity(d, d) == pytest.approx(1.0, abs=1e-5)


def test_the_same_clothes_under_other_light_match_other_clothes_do_not():
    reference = appearance.describe(person(RED, BLUE), BOX)
    darker = (person(RED, BLUE).astype(float) * 0.7).astype(np.uint8)
    assert descriptor.similarity(reference, appearance.describe(darker, BOX)) > 0.9
    assert descriptor.similarity(reference, appearance.describe(person(BLUE, RED), BOX)) < 0.3
    assert descriptor.similarity(reference, appearance.describe(person(RED, DARK), BOX)) == \
        pytest.approx(0.5, abs=0.1)  # the shirt agrees, the trousers do not


def test_a_box_off_the_frame_matches_nothing():
    off = appearance.describe(person(RED, BLUE), Box(500, 500, 40, 160))
    assert not off.any()
    assert appearance.describe_all(person(RED, BLUE), []).shape == (0, descriptor.LENGTH)


def test_the_cloud_carries_descriptors_that_old_decoders_skip():
    boxes = [Box(320.5, 240.25, 60.0, 150.0, 0.75), Box(10, 20, 5, 8, 0.125)]
    descriptors = np.arange(2 * descriptor.LENGTH, dtype=np.float32).reshape(2, -1)
    cloud = detections.encode(boxes, Header(frame_id="cam"), detections.rclpy_types(), descriptors)
    back = deserialize_message(serialize_message(cloud), PointCloud2)
    assert detections.decode(back) == boxes
    assert np.array_equal(detections.decode_appearance(back), descriptors)
    store = get_typestore(Stores.ROS2_JAZZY)
    header = store.types["std_msgs/msg/Header"](
        stamp=store.types["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id="cam")
    as_rosbags = detections.encode(boxes, header, detections.rosbags_types(store), descriptors)
    raw = bytes(store.serialize_cdr(as_rosbags, "sensor_msgs/msg/PointCloud2"))
    assert np.array_equal(detections.decode_appearance(deserialize_message(raw, PointCloud2)),
                          descriptors)
    plain = detections.encode(boxes, Header(), detections.rclpy_types())
    assert detections.decode_appearance(plain) is None and detections.decode(plain) == boxes


def test_a_descriptor_field_that_does_not_fit_is_a_format_error():
    descriptors = np.zeros((1, descriptor.LENGTH), np.float32)
    cloud = detections.encode([Box(1, 2, 3, 4)], Header(), detections.rclpy_types(), descriptors)
    cloud.fields[-1].count = descriptor.LENGTH + 1
    with pytest.raises(detections.DetectionsFormatError, match="appearance"):
        detections.decode_appearance(cloud)


def test_roc_auc_is_the_probability_of_ranking_a_positive_first():
    assert roc_auc([3.0, 4.0], [1.0, 2.0]) == 1.0
    assert roc_auc([1.0], [2.0, 3.0]) == 0.0
    assert roc_auc([1.0, 2.0], [1.0, 2.0]) == 0.5


def test_tud_campus_people_are_told_apart_across_a_second():
    """The fixture's frames 1, 24 and 71 (0.9 and 2.8 s apart) with their true identities."""
    people = read_mot_identities(FIXTURES / "gt.txt")
    frames = {k: cv2.imread(str(FIXTURES / f"{k:06d}.jpg")) for k in (1, 24, 71)}
    descriptors = {k: {i: appearance.describe(frame, box) for i, box in people[k].items()}
                   for k, frame in frames.items()}
    same, other = appearance_pairs(descriptors, 23, 70, descriptor.similarity)
    assert len(same) >= 10 and len(other) >= 30
    assert roc_auc(same, other) > 0.7
