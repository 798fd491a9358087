"""rclpy side shared by bag_play and bag_record: QoS conversion and message classes."""
from __future__ import annotations

import importlib
from typing import Any

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos, QosDurability, QosReliability

from .bag_plan import DEFAULT_DEPTH
from .bagio import qos


def to_profile(recorded: Qos) -> QoSProfile:
    """An rclpy QoSProfile with a recorded profile's reliability, durability and depth."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=recorded.depth if recorded.depth > 0 else DEFAULT_DEPTH,
        reliability=(ReliabilityPolicy.RELIABLE if recorded.reliability == QosReliability.RELIABLE
                     else ReliabilityPolicy.BEST_EFFORT),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL
                    if recorded.durability == QosDurability.TRANSIENT_LOCAL
                    else DurabilityPolicy.VOLATILE))


def from_profile(offered: QoSProfile) -> Qos:
    """A rosbag2 QoS record of a discovered publisher's profile (unknown depth -> default)."""
    return qos(reliable=offered.reliability == ReliabilityPolicy.RELIABLE,
               transient_local=offered.durability == DurabilityPolicy.TRANSIENT_LOCAL,
               depth=offered.depth if offered.depth > 0 else DEFAULT_DEPTH)


def message_class(msgtype: str) -> Any:
    """The rclpy message class of a type name like `sensor_msgs/msg/Range`.

    Raises ValueError when no Python package of this environment provides it.
    """
    package, _, name = msgtype.rpartition("/")
    try:
        return getattr(importlib.import_module(package.replace("/", ".")), name)
    except (ImportError, AttributeError, ValueError):
        raise ValueError(f"{msgtype}: no message class installed for this type") from None
