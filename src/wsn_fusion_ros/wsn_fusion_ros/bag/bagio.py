"""The one rosbag2 reader and writer of the project (rosbags, no ROS install needed).

Bags are written as MCAP, rosbag2 version 9 (what Jazzy's `ros2 bag play` reads), with the
offered QoS of each topic recorded; any rosbag2 bag (MCAP or sqlite3) can be read.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator

from rosbags.highlevel import AnyReader
from rosbags.interfaces import (Connection, Qos, QosDurability, QosHistory, QosLiveliness,
                                QosReliability, QosTime)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
NEVER = QosTime(sec=0, nsec=0)


class BagError(RuntimeError):
    """A bag that cannot be read or written; the message says why in one line."""


def qos(reliable: bool, transient_local: bool = False, depth: int = 10) -> Qos:
    """A rosbag2 offered-QoS record (sensor data = best effort, volatile)."""
    return Qos(
        history=QosHistory.KEEP_LAST, depth=depth,
        reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
        durability=QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
        deadline=NEVER, lifespan=NEVER, liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=NEVER, avoid_ros_namespace_conventions=False,
    )


SENSOR_DATA = qos(reliable=False, depth=5)
RELIABLE = qos(reliable=True)
TRANSIENT_LOCAL = qos(reliable=True, transient_local=True, depth=1)


@dataclass(frozen=True)
class BagMessage:
    """One decoded message: topic, type name, log time (ns) and the rosbags message object."""

    topic: str
    msgtype: str
    log_time_ns: int
    msg: Any


class BagWriter:
    """Context manager that writes messages to a new MCAP bag, registering topics on first use."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"{self.path}: already exists (choose a new output path)")
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._connections: dict[str, Connection] = {}

    def __enter__(self) -> "BagWriter":
        self._writer.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self._writer.close()

    def add_topic(self, topic: str, msgtype: str, offered_qos: Qos = RELIABLE) -> None:
        """Register a topic with its type and the QoS its publisher offers."""
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=TYPESTORE, offered_qos_profiles=[offered_qos])

    def write(self, topic: str, msg: Any, log_time_ns: int) -> None:
        """Serialise and write a rosbags message on a registered topic."""
        connection = self._connections[topic]
        self.write_raw(topic, bytes(TYPESTORE.serialize_cdr(msg, connection.msgtype)), log_time_ns)

    def write_raw(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """Write already-serialised CDR bytes on a registered topic."""
        self._writer.write(self._connections[topic], log_time_ns, data)


def open_reader(path: str | Path) -> AnyReader:
    """An opened AnyReader, or BagError with the reason in one line."""
    try:
        reader = AnyReader([Path(path)], default_typestore=TYPESTORE)
        reader.open()
    except Exception as error:  # rosbags raises several types for unreadable bags
        raise BagError(f"{path}: not a readable rosbag2 bag ({str(error).splitlines()[0]})") from None
    return reader


def topic_types(path: str | Path) -> dict[str, str]:
    """{topic: message type} of a bag."""
    reader = open_reader(path)
    try:
        return {c.topic: c.msgtype for c in reader.connections}
    finally:
        reader.close()


def read_messages(path: str | Path, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
    """Decoded messages of the given topics (all when None), in log-time order."""
    reader = open_reader(path)
    try:
        wanted = set(topics) if topics is not None else None
        connections = [c for c in reader.connections if wanted is None or c.topic in wanted]
        for connection, log_time, raw in reader.messages(connections=connections):
            msg = reader.deserialize(raw, connection.msgtype)
            yield BagMessage(connection.topic, connection.msgtype, log_time, msg)
    finally:
        reader.close()


def stamp_parts(seconds: float) -> tuple[int, int]:
    """(sec, nanosec) of a builtin_interfaces/Time at `seconds`; nanosec stays below 10^9."""
    sec = math.floor(seconds)
    nanosec = round((seconds - sec) * 1e9)  # subtract first: 1e18 ns would lose precision
    return (sec + 1, 0) if nanosec >= 1_000_000_000 else (sec, nanosec)


def stamp_seconds(header: Any) -> float:
    """A std_msgs/Header stamp in seconds (rclpy and rosbags messages alike)."""
    return header.stamp.sec + header.stamp.nanosec * 1e-9


@dataclass(frozen=True)
class RawMessage:
    """One undecoded message: topic, type name, log time (ns) and its CDR bytes."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes


@dataclass(frozen=True)
class TopicInfo:
    """A recorded topic: its type and the QoS profiles its publishers offered (maybe none)."""

    topic: str
    msgtype: str
    offered_qos: tuple[Qos, ...]


@dataclass(frozen=True)
class BagInfo:
    """What a player needs to know before reading: time span (ns) and the recorded topics."""

    start_ns: int
    end_ns: int
    topics: dict[str, TopicInfo]


def bag_info(path: str | Path) -> BagInfo:
    """Time span and topics (type, offered QoS) of a bag."""
    reader = open_reader(path)
    try:
        topics: dict[str, TopicInfo] = {}
        for c in reader.connections:
            offers = tuple(getattr(c.ext, "offered_qos_profiles", ()))
            known = topics.get(c.topic)
            topics[c.topic] = TopicInfo(c.topic, c.msgtype,
                                        (known.offered_qos if known else ()) + offers)
        return BagInfo(reader.start_time, reader.end_time, topics)
    finally:
        reader.close()


def read_raw(path: str | Path, topics: Iterable[str] | None = None,
             start_ns: int | None = None) -> Iterator[RawMessage]:
    """Undecoded messages of the given topics (all when None) from start_ns on, in log-time order."""
    reader = open_reader(path)
    try:
        wanted = set(topics) if topics is not None else None
        connections = [c for c in reader.connections if wanted is None or c.topic in wanted]
        if not connections:  # AnyReader reads every connection when given none
            return
        for connection, log_time, raw in reader.messages(connections=connections, start=start_ns):
            yield RawMessage(connection.topic, connection.msgtype, log_time, bytes(raw))
    finally:
        reader.close()
