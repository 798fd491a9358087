"""bag_play and bag_record as real processes on the test's private DDS domain, observed by an
in-process rclpy node: bytes, order, pacing, /clock, QoS, filters, loop, recording, round trip."""
from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from functools import partial
from pathlib import Path
from typing import Callable

import pytest
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys.stores.ros2_jazzy import builtin_interfaces__msg__Time as BagTime
from rosbags.typesys.stores.ros2_jazzy import geometry_msgs__msg__Point as BagPoint
from rosbags.typesys.stores.ros2_jazzy import geometry_msgs__msg__Pose as BagPoseBody
from rosbags.typesys.stores.ros2_jazzy import geometry_msgs__msg__PoseStamped as BagPose
from rosbags.typesys.stores.ros2_jazzy import geometry_msgs__msg__Quaternion as BagQuaternion
from rosbags.typesys.stores.ros2_jazzy import sensor_msgs__msg__Range as BagRange
from rosbags.typesys.stores.ros2_jazzy import std_msgs__msg__Header as BagHeader
from rosbags.typesys.stores.ros2_jazzy import std_msgs__msg__String as BagString
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, PointCloud2, Range
from std_msgs.msg import Header, String

from wsn_fusion_ros.bag import bagio

S = 1_000_000_000
START = 1_700_000_000 * S
BIN = Path(sys.executable).parent
HALLWAY = Path(__file__).resolve().parents[1] / "bags" / "hallway_away"
RANGES, POSE, STATUS = "/tags/tag_1/ranges", "/ground_truth/pose", "/status"
TYPES = {RANGES: Range, POSE: PoseStamped, STATUS: String, "/camera/detections": PointCloud2,
         "/camera/camera_info": CameraInfo}
RECORDED_QOS = {RANGES: bagio.SENSOR_DATA, POSE: bagio.RELIABLE, STATUS: bagio.TRANSIENT_LOCAL}


@pytest.fixture(scope="module")
def context():
    """An rclpy context whose nodes are spun in a background thread."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    yield ctx, executor
    executor.shutdown()
    rclpy.shutdown(context=ctx)
    thread.join(timeout=5)


class Probe:
    """An in-process node that keeps every raw message of its topics with the arrival time."""

    def __init__(self, context, topics: dict[str, QoSProfile]) -> None:
        ctx, self._executor = context
        self.node = Node("bagtools_probe", context=ctx)
        self.received: list[tuple[str, bytes, float]] = []
        for topic, profile in topics.items():
            msg_class = Clock if topic == "/clock" else TYPES[topic]
            self.node.create_subscription(msg_class, topic, partial(self._keep, topic), profile,
                                          raw=True)
        self._executor.add_node(self.node)

    def _keep(self, topic: str, data: bytes) -> None:
        self.received.append((topic, data, time.monotonic()))

    def on(self, topic: str) -> list[bytes]:
        return [data for t, data, _ in list(self.received) if t == topic]

    def close(self) -> None:
        self._executor.remove_node(self.node)
        self.node.destroy_node()


def listen(reliable: bool, depth: int = 10000) -> QoSProfile:
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE if reliable
                      else ReliabilityPolicy.BEST_EFFORT)


def header(t_ns: int) -> BagHeader:
    sec, nanosec = divmod(t_ns, S)
    return BagHeader(stamp=BagTime(sec=sec, nanosec=nanosec), frame_id="anchor_1")


def pose(t_ns: int, x: float) -> BagPose:
    return BagPose(header=header(t_ns), pose=BagPoseBody(
        position=BagPoint(x=x, y=1.0, z=0.0), orientation=BagQuaternion(x=0.0, y=0.0, z=0.0, w=1.0)))


def small_bag_messages() -> list[tuple[str, object, int]]:
    """2 s: ranges at 10 Hz (best effort), poses at 5 Hz (reliable), one latched status."""
    messages: list[tuple[str, object, int]] = [(STATUS, BagString(data="ready"), START)]
    for i in range(21):
        t = START + i * S // 10
        messages.append((RANGES, BagRange(header=header(t), radiation_type=2, field_of_view=0.0,
                                          min_range=0.1, max_range=30.0, range=1.0 + i,
                                          variance=0.04), t))
        if i % 2 == 0:
            messages.append((POSE, pose(t, 0.5 * i), t))
    return messages


MSGTYPES = {RANGES: "sensor_msgs/msg/Range", POSE: "geometry_msgs/msg/PoseStamped",
            STATUS: "std_msgs/msg/String"}


def write_mcap(path: Path) -> Path:
    """The small bag as MCAP, through the project's writer."""
    with bagio.BagWriter(path) as writer:
        for topic, recorded_qos in RECORDED_QOS.items():
            writer.add_topic(topic, MSGTYPES[topic], recorded_qos)
        for topic, msg, t in small_bag_messages():
            writer.write(topic, msg, t)
    return path


def write_sqlite3(path: Path) -> Path:
    """The small bag as sqlite3 (rosbag2 version 8, as Humble/Iron record)."""
    writer = Writer(path, version=8, storage_plugin=StoragePlugin.SQLITE3)
    with writer:
        connections = {topic: writer.add_connection(topic, MSGTYPES[topic],
                                                    typestore=bagio.TYPESTORE,
                                                    offered_qos_profiles=[recorded_qos])
                       for topic, recorded_qos in RECORDED_QOS.items()}
        for topic, msg, t in small_bag_messages():
            writer.write(connections[topic], t,
                         bytes(bagio.TYPESTORE.serialize_cdr(msg, MSGTYPES[topic])))
    return path


def recorded(bag: Path, topic: str, start_ns: int | None = None) -> list[bytes]:
    """A topic's raw messages as they travel: DDS pads each CDR payload with zeros to 4 bytes."""
    return [m.data + b"\0" * (-len(m.data) % 4) for m in bagio.read_raw(bag, [topic], start_ns)]


def start(executable: str, *args: object) -> subprocess.Popen:
    if executable == "bag_play":  # discovery on a loaded machine can take seconds
        own = args.index("--ros-args") if "--ros-args" in args else len(args)
        args = (*args[:own], "--wait-for-subscribers", "--delay", "0.3", *args[own:])
    return subprocess.Popen([str(BIN / executable), *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def finish(proc: subprocess.Popen, timeout: float = 20.0) -> tuple[int, str]:
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
        pytest.fail(f"{proc.args[0]} did not finish in {timeout} s: {err}")
    return proc.returncode, err


def interrupt(proc: subprocess.Popen) -> tuple[int, str]:
    proc.send_signal(signal.SIGINT)
    return finish(proc, 10.0)


def wait_for(condition: Callable[[], bool], timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.02)
    return condition()


def clock_times(probe: Probe) -> list[int]:
    stamps = [deserialize_message(d, Clock).clock for d in probe.on("/clock")]
    return [s.sec * S + s.nanosec for s in stamps]


LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def test_play_publishes_every_message_raw_in_order_paced_with_clock_and_qos(context, tmp_path):
    bag = write_mcap(tmp_path / "bag")
    probe = Probe(context, {RANGES: listen(False), POSE: listen(True), STATUS: LATCHED,
                            "/clock": listen(False)})
    try:
        player = start("bag_play", bag, "--rate", "10")
        offered: dict[str, QoSProfile] = {}

        def publishers_seen() -> bool:
            for topic in (*RECORDED_QOS, "/clock"):
                offered.update({topic: i.qos_profile
                                for i in probe.node.get_publishers_info_by_topic(topic)})
            return len(offered) == 4
        assert wait_for(publishers_seen)
        rc, err = finish(player)
        assert rc == 0, err
        wait_for(lambda: len(probe.received) >= len(small_bag_messages()), 2.0)
        for topic in RECORDED_QOS:
            assert probe.on(topic) == recorded(bag, topic), topic
        arrivals = [t for topic, _, t in probe.received if topic == RANGES]
        assert 0.15 < arrivals[-1] - arrivals[0] < 0.6  # a 2 s bag at rate 10
        clock = clock_times(probe)
        assert len(clock) >= 3 and clock == sorted(clock)
        assert START <= clock[0] and clock[-1] <= START + 2 * S
    finally:
        probe.close()
    assert offered[RANGES].reliability == ReliabilityPolicy.BEST_EFFORT
    assert offered[RANGES].durability == DurabilityPolicy.VOLATILE
    assert offered[POSE].reliability == ReliabilityPolicy.RELIABLE
    assert offered[STATUS].durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert offered["/clock"].reliability == ReliabilityPolicy.BEST_EFFORT


def test_play_sqlite3_bag_with_topics_and_start_offset(context, tmp_path):
    bag = write_sqlite3(tmp_path / "bag")
    probe = Probe(context, {RANGES: listen(False), POSE: listen(True)})
    try:
        rc, err = finish(start("bag_play", bag, "--topics", "tags/tag_1/ranges",
                               "--start-offset", "1.0", "--rate", "20",
                               "--ros-args", "-r", "__node:=offset_player"))
        assert rc == 0, err
        expected = recorded(bag, RANGES, START + S)
        assert len(expected) == 11
        wait_for(lambda: len(probe.on(RANGES)) == 11, 2.0)
        stamps = [deserialize_message(d, Range).header.stamp.sec for d in probe.on(RANGES)]
        assert probe.on(RANGES) == expected, (stamps, err)
        assert probe.on(POSE) == []
    finally:
        probe.close()


def test_play_loop_repeats_the_bag_until_ctrl_c(context, tmp_path):
    bag = write_mcap(tmp_path / "bag")
    probe = Probe(context, {RANGES: listen(False), "/clock": listen(False)})
    try:
        player = start("bag_play", bag, "--loop", "--rate", "20", "--topics", RANGES)
        assert wait_for(lambda: len(probe.on(RANGES)) >= 2 * 21 + 3, 15.0)
        rc, err = interrupt(player)
        assert rc == 0 and "Traceback" not in err, err
        assert probe.on(RANGES)[:42] == recorded(bag, RANGES) * 2
        clock = clock_times(probe)
        assert any(later < earlier for earlier, later in zip(clock, clock[1:]))  # jumps back
    finally:
        probe.close()


def test_record_all_topics_with_types_qos_and_late_topics_then_ctrl_c(context, tmp_path):
    out = tmp_path / "recorded"
    ctx, executor = context
    node = Node("bagtools_talker", context=ctx)
    ranges_pub = node.create_publisher(Range, RANGES, listen(False, depth=5))
    status_pub = node.create_publisher(String, STATUS, LATCHED)
    try:
        recorder = start("bag_record", "-o", out, "--all")
        assert wait_for(lambda: ranges_pub.get_subscription_count()
                        and status_pub.get_subscription_count())
        status_pub.publish(String(data="ready"))
        for i in range(20):
            ranges_pub.publish(Range(range=float(i)))
            time.sleep(0.005)
        late_pub = node.create_publisher(PoseStamped, "/late", listen(True))
        assert wait_for(late_pub.get_subscription_count)
        for i in range(3):
            late_pub.publish(PoseStamped(header=Header(frame_id=str(i))))
        time.sleep(0.5)
        rc, err = interrupt(recorder)
    finally:
        node.destroy_node()
    assert rc == 0 and "Traceback" not in err, err
    assert "wrote 24 messages on 3 topics" in err
    assert bagio.topic_types(out) == {RANGES: "sensor_msgs/msg/Range",
                                      STATUS: "std_msgs/msg/String",
                                      "/late": "geometry_msgs/msg/PoseStamped"}
    messages = list(bagio.read_messages(out))
    assert [m.msg.range for m in messages if m.topic == RANGES] == [float(i) for i in range(20)]
    assert [m.msg.data for m in messages if m.topic == STATUS] == ["ready"]
    assert [m.msg.header.frame_id for m in messages if m.topic == "/late"] == ["0", "1", "2"]
    topics = bagio.bag_info(out).topics
    assert topics[RANGES].offered_qos[0].reliability == QosReliability.BEST_EFFORT
    assert topics[STATUS].offered_qos[0].durability == QosDurability.TRANSIENT_LOCAL
    assert topics[STATUS].offered_qos[0].reliability == QosReliability.RELIABLE


def test_play_then_record_round_trip_is_byte_for_byte(tmp_path):
    out = tmp_path / "round_trip"
    original = bagio.bag_info(HALLWAY)
    recorder = start("bag_record", "-o", out, *original.topics)
    rc, err = finish(start("bag_play", HALLWAY, "--rate", "5"))
    assert rc == 0, err
    time.sleep(0.5)
    rc, err = interrupt(recorder)
    assert rc == 0, err
    copy = bagio.bag_info(out)
    for topic, info in original.topics.items():
        assert recorded(out, topic) == recorded(HALLWAY, topic), topic
        assert copy.topics[topic].msgtype == info.msgtype
        assert copy.topics[topic].offered_qos[0].reliability == info.offered_qos[0].reliability
    span_s = (copy.end_ns - copy.start_ns) / S
    assert abs(span_s - (original.end_ns - original.start_ns) / S / 5) < 0.5


def test_processes_end_bad_runs_with_one_line_and_exit_2(tmp_path):
    for executable, args in (("bag_play", [tmp_path / "missing"]),
                             ("bag_record", ["--all", "--ros-args", "-r", "__node:=r"])):
        rc, err = finish(start(executable, *args))
        assert rc == 2 and len(err.splitlines()) == 1, err
        assert err.startswith(f"{executable}: error: ")
