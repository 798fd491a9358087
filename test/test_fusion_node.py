"""fusion_node spun in-process with real rclpy publishers and subscribers."""
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, PointCloud2, Range
from visualization_msgs.msg import MarkerArray

from wsn_fusion_ros.bag import bagio
from wsn_fusion_ros.evaluate import evaluate
from wsn_fusion_ros.fusion_node import FusionNode

ROOT = Path(__file__).resolve().parents[1]
BAG, PARAMS = ROOT / "bags" / "hallway_away", ROOT / "bags" / "hallway_away.yaml"
RELIABLE = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
TYPES = {"/tags/tag_1/ranges": (Range, qos_profile_sensor_data),
         "/camera/detections": (PointCloud2, RELIABLE),
         "/camera/camera_info": (CameraInfo, qos_profile_sensor_data)}


@pytest.fixture
def graph():
    """A private rclpy context with fusion_node configured from the bundled hallway params."""
    def start(*extra):
        context = rclpy.Context()
        rclpy.init(context=context, args=["--ros-args", "--params-file", str(PARAMS), *extra])
        executor = SingleThreadedExecutor(context=context)
        fusion = FusionNode(context=context)
        peer = rclpy.create_node("peer", context=context)
        executor.add_node(fusion)
        executor.add_node(peer)
        started.append((context, executor, fusion, peer))
        return executor, fusion, peer
    started = []
    yield start
    for context, executor, fusion, peer in started:
        executor.shutdown()
        fusion.destroy_node()
        peer.destroy_node()
        rclpy.shutdown(context=context)


def spin_for(executor, seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)


def collect(peer, topic, msg_type, qos=QoSProfile(depth=10000, reliability=QoSReliabilityPolicy.RELIABLE)):
    received = []
    peer.create_subscription(msg_type, topic, received.append, qos)
    return received


def test_replayed_bag_gives_the_offline_estimates(graph, tmp_path):
    executor, fusion, peer = graph("-p", "reorder_window:=0.0")
    poses = collect(peer, "fused_pose", PoseWithCovarianceStamped)
    odometry = collect(peer, "odometry", Odometry)
    wsn = collect(peer, "wsn_pose", PoseWithCovarianceStamped)
    markers = collect(peer, "anchors", MarkerArray, QoSProfile(
        depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
        durability=QoSDurabilityPolicy.TRANSIENT_LOCAL))
    publishers = {t: peer.create_publisher(cls, t, qos) for t, (cls, qos) in TYPES.items()}
    spin_for(executor, 0.5)
    for message in bagio.read_messages(BAG, topics=TYPES):
        raw = bytes(bagio.TYPESTORE.serialize_cdr(message.msg, message.msgtype))
        publishers[message.topic].publish(raw)
        for _ in range(6):
            executor.spin_once(timeout_sec=0.005)
    spin_for(executor, 0.5)
    offline = evaluate(BAG, PARAMS, tmp_path, "sequential")
    rows = np.loadtxt(tmp_path / "estimates_fused.csv", delimiter=",", skiprows=1)
    live = np.array([(p.header.stamp.sec + p.header.stamp.nanosec * 1e-9, p.pose.pose.position.x,
                      p.pose.pose.position.y) for p in poses])
    assert len(live) == len(rows)
    assert np.allclose(live[:, 1:], rows[:, 1:3], atol=1e-5)
    assert np.allclose(live[:, 0], rows[:, 0], atol=1e-6)
    assert len(odometry) == len(poses) and len(wsn) == offline["wsn"]["updates"]
    ellipses = [m for m in markers[-1].markers if m.ns == "tag_1/covariance"]
    assert len(ellipses) == 1 and 0 < ellipses[0].scale.y < ellipses[0].scale.x < 2.0
    cov = np.array(poses[-1].pose.covariance).reshape(6, 6)
    assert cov[0, 0] == pytest.approx(rows[-1][5], rel=1e-4)
    assert cov[5, 5] > 1e3  # orientation unknown
    assert odometry[-1].twist.twist.linear.y > 0.5  # walking away from the camera, along +y


def test_anchors_latched_and_diagnostics_published(graph):
    executor, fusion, peer = graph("-p", "diagnostics_period:=0.2")
    spin_for(executor, 0.3)
    latched = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                         durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
    anchors = collect(peer, "anchors", MarkerArray, latched)
    diagnostics = collect(peer, "diagnostics", DiagnosticArray, 10)
    spin_for(executor, 1.0)
    assert anchors and {m.text for m in anchors[0].markers if m.text} == {
        f"anchor_{i}" for i in range(1, 6)}
    assert not any(m.ns.endswith("/covariance") for m in anchors[-1].markers)  # no estimate yet
    status = diagnostics[-1].status[0]
    values = {kv.key: kv.value for kv in status.values}
    assert status.hardware_id == "tag_1" and values["initialised"] == "False"
    assert status.message == "no ranges: predict only"


def test_bad_ranges_are_rejected_with_reasons_and_tracking_continues(graph):
    executor, fusion, peer = graph("-p", "reorder_window:=0.0", "-p", "start_ranges:=5",
                                   "-p", "diagnostics_period:=0.2")
    publisher = peer.create_publisher(Range, "tags/tag_1/ranges", qos_profile_sensor_data)
    poses = collect(peer, "fused_pose", PoseWithCovarianceStamped)
    diagnostics = collect(peer, "diagnostics", DiagnosticArray, 10)
    spin_for(executor, 0.5)
    anchors = fusion.config.anchors
    tag = np.array([1.2, 6.0, 1.0])

    def send(stamp, frame, distance):
        msg = Range(range=float(distance), variance=0.04)
        msg.header.frame_id = frame
        msg.header.stamp.sec, msg.header.stamp.nanosec = int(stamp), int((stamp % 1) * 1e9)
        publisher.publish(msg)
        spin_for(executor, 0.02)

    for k in range(30):
        name = sorted(anchors)[k % 5]
        send(1000.0 + 0.05 * k, name, np.linalg.norm(tag - np.array(anchors[name])))
    send(1002.0, "anchor_9", 3.0)
    send(1002.1, "anchor_1", float("nan"))
    send(1001.5, "anchor_1", 3.0)
    counts = fusion.fusion.fused["tag_1"].counts
    assert counts["rejected_ranges.unknown_anchor"] == 1
    assert counts["rejected_ranges.invalid"] == 1
    assert fusion.fusion.counts["dropped_late"] == 1
    last = poses[-1].pose.pose.position
    assert abs(last.x - 1.2) < 0.3 and abs(last.y - 6.0) < 0.3
    spin_for(executor, 0.5)
    values = {kv.key: kv.value for kv in diagnostics[-1].status[0].values}
    learned = fusion.fusion.wsn["tag_1"].range_errors()["anchor_1"]  # what the radio learned
    assert float(values["range_bias_m.anchor_1"]) == pytest.approx(learned["bias_m"], abs=1e-3)
    assert float(values["range_noise_sigma_m.anchor_1"]) == pytest.approx(
        learned["noise_sigma_m"], abs=1e-3)


def test_runtime_parameter_changes_from_the_domain_are_refused(graph):
    executor, fusion, peer = graph("-p", "reorder_window:=0.0")
    client = peer.create_client(SetParameters, "/fusion_node/set_parameters")
    spin_for(executor, 0.2)
    assert client.service_is_ready()
    changes = [ParameterMsg(name="mode", value=ParameterValue(type=ParameterType.PARAMETER_STRING,
                                                               string_value="paper")),
               ParameterMsg(name="gate_range_chi2", value=ParameterValue(
                   type=ParameterType.PARAMETER_DOUBLE, double_value=-1.0))]
    future = client.call_async(SetParameters.Request(parameters=changes))
    end = time.monotonic() + 5.0
    while not future.done() and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)
    results = future.result().results
    assert [r.successful for r in results] == [False, False]
    assert results[0].reason.startswith("mode: fusion_node applies parameters at start-up only")
    assert fusion.get_parameter("mode").value == "sequential"
    assert fusion.config.mode == "sequential" and fusion.counts["rejected_parameter_changes"] == 2


def test_bad_parameter_stops_with_one_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(PARAMS.read_text().replace("tag_height: 1.0", "tag_height: .nan"))
    done = subprocess.run([sys.executable, "-m", "wsn_fusion_ros.fusion_node", "--ros-args",
                           "--params-file", str(bad)], capture_output=True, text=True, timeout=30)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "fusion_node: error: tag_height: must be a finite number (got nan)"]


def test_debug_image_shows_the_projected_tag(graph):
    from sensor_msgs.msg import Image

    executor, fusion, peer = graph("-p", "reorder_window:=0.0", "-p", "start_ranges:=5",
                                   "-p", "publish_debug_image:=true")
    ranges = peer.create_publisher(Range, "tags/tag_1/ranges", qos_profile_sensor_data)
    images = peer.create_publisher(Image, "camera/image_raw", qos_profile_sensor_data)
    debug = collect(peer, "camera/debug_image", Image, qos_profile_sensor_data)
    spin_for(executor, 0.5)
    tag = np.array([1.2, 8.0, 1.0])
    for k in range(20):
        name = sorted(fusion.config.anchors)[k % 5]
        msg = Range(range=float(np.linalg.norm(tag - np.array(fusion.config.anchors[name]))),
                    variance=0.01)
        msg.header.frame_id = name
        msg.header.stamp.sec, msg.header.stamp.nanosec = 500, k * 10_000_000
        ranges.publish(msg)
        spin_for(executor, 0.02)
    frame = Image(height=480, width=640, encoding="bgr8", step=640 * 3, data=bytes(640 * 480 * 3))
    frame.header.stamp.sec, frame.header.stamp.nanosec = 500, 300_000_000
    images.publish(frame)
    broken = Image(height=480, width=640, encoding="bgr8", step=640 * 3, data=bytes(10))
    images.publish(broken)
    spin_for(executor, 0.5)
    assert len(debug) == 1
    pixels = np.frombuffer(bytes(debug[0].data), np.uint8).reshape(480, 640, 3)
    camera = fusion.cameras["camera_optical"]
    u, v = camera.distort(camera.project(np.array([1.2, 8.0, 1.0]))[0])
    patch = pixels[int(v) - 3:int(v) + 4, int(u) - 3:int(u) + 4]
    assert patch[..., 2].max() == 255 and patch[..., 0].max() == 0  # red dot at the tag
    assert fusion.counts["rejected_images.size_mismatch"] == 1


def test_sim_time_follows_clock_and_several_tags_publish_under_their_ids(graph):
    from rosgraph_msgs.msg import Clock

    executor, fusion, peer = graph("-p", "use_sim_time:=true", "-p", "tag_ids:=[tag_1, tag_2]",
                                   "-p", "diagnostics_period:=0.2", "-p", "reorder_window:=0.0",
                                   "-p", "start_ranges:=5")
    clock = peer.create_publisher(Clock, "/clock", 10)
    diagnostics = collect(peer, "diagnostics", DiagnosticArray, 10)
    poses = {tag: collect(peer, f"tags/{tag}/fused_pose", PoseWithCovarianceStamped)
             for tag in ("tag_1", "tag_2")}
    ranges = {tag: peer.create_publisher(Range, f"tags/{tag}/ranges", qos_profile_sensor_data)
              for tag in ("tag_1", "tag_2")}
    spin_for(executor, 0.5)
    for k in range(20):
        clock.publish(Clock(clock=rclpy.time.Time(seconds=4000 + k * 0.05).to_msg()))
        for tag, position in (("tag_1", [1.0, 5.0, 1.0]), ("tag_2", [2.0, 12.0, 1.0])):
            name = sorted(fusion.config.anchors)[k % 5]
            msg = Range(range=float(np.linalg.norm(np.array(position)
                                                   - np.array(fusion.config.anchors[name]))),
                        variance=0.01)
            msg.header.frame_id = name
            msg.header.stamp = rclpy.time.Time(seconds=4000 + k * 0.05).to_msg()
            ranges[tag].publish(msg)
        spin_for(executor, 0.03)
    spin_for(executor, 0.5)
    assert 3999 < diagnostics[-1].header.stamp.sec <= 4001  # node clock = /clock, not wall time
    values = {kv.key: kv.value for kv in diagnostics[-1].status[0].values}
    assert "fused_updates_per_s" in values and int(values["published_fused"]) > 0
    assert {s.hardware_id for s in diagnostics[-1].status} == {"tag_1", "tag_2"}
    for status in diagnostics[-1].status:  # each tag's own clock offset, not every tag's
        offsets = [kv.key for kv in status.values if kv.key.startswith("stamp_offset_s.")]
        assert offsets == [f"stamp_offset_s.tags/{status.hardware_id}/ranges"]
    assert abs(poses["tag_1"][-1].pose.pose.position.y - 5.0) < 0.3
    assert abs(poses["tag_2"][-1].pose.pose.position.y - 12.0) < 0.3
