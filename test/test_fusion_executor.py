"""fusion_node's `executor` parameter: rclpy.experimental's EventsExecutor (the default) and
rclpy's single-threaded executor run the node alike, across processes: ranges in, poses out,
timers on the sim clock (/clock), its parameter service refusing a change, a clean exit on Ctrl-C
and SIGTERM."""
import signal
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
import rclpy.time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Range

from wsn_fusion_ros.graph_demo import exe, private_ros_env, process, wait_for_output
from wsn_fusion_ros.params import build_config, load_params_file

PARAMS = Path(__file__).resolve().parents[1] / "bags" / "hallway_away.yaml"
START_S = 4000.0  # the sim clock's first reading, s
TAG = np.array([1.2, 8.0, 1.0])  # where the ranges put the tag, m


@pytest.mark.parametrize("executor, stop", [("events", signal.SIGINT), ("events", signal.SIGTERM),
                                            ("single_threaded", signal.SIGINT),
                                            ("single_threaded", signal.SIGTERM)])
def test_the_node_runs_on_either_executor_with_sim_time_and_stops_cleanly(executor, stop,
                                                                          tmp_path):
    anchors = build_config(load_params_file(PARAMS)).anchors
    env = private_ros_env()
    log = tmp_path / "fusion.log"
    args = [exe("fusion_node"), "--ros-args", "--params-file", str(PARAMS), "-p",
            "use_sim_time:=true", "-p", "diagnostics_period:=0.2", "-p", "reorder_window:=0.0",
            "-p", f"executor:={executor}"]
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(env["ROS_DOMAIN_ID"]))
    try:
        peer = rclpy.create_node("peer", context=context)
        spinner = SingleThreadedExecutor(context=context)
        spinner.add_node(peer)
        diagnostics, poses = [], []
        peer.create_subscription(DiagnosticArray, "diagnostics", diagnostics.append, 10)
        peer.create_subscription(PoseWithCovarianceStamped, "fused_pose", poses.append,
                                 QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE))
        clock = peer.create_publisher(Clock, "/clock", 10)
        ranges = peer.create_publisher(Range, "tags/tag_1/ranges", qos_profile_sensor_data)
        with process(args, env, log) as node:
            wait_for_output(node, log, "ready:")
            for k in range(60):  # 3 s of sim time in about as much wall time
                now = rclpy.time.Time(seconds=START_S + k * 0.05).to_msg()
                clock.publish(Clock(clock=now))
                name = sorted(anchors)[k % len(anchors)]
                msg = Range(range=float(np.linalg.norm(TAG - np.array(anchors[name]))),
                            variance=0.01)
                msg.header.frame_id, msg.header.stamp = name, now
                ranges.publish(msg)
                end = time.monotonic() + 0.05
                while time.monotonic() < end:
                    spinner.spin_once(timeout_sec=0.01)
            refused = _set_parameter(peer, spinner, "mode", "paper")
            node.send_signal(stop)
            assert node.wait(timeout=10) == 0
    finally:
        rclpy.try_shutdown(context=context)
    assert "Traceback" not in log.read_text()
    stamps = [d.header.stamp.sec + d.header.stamp.nanosec * 1e-9 for d in diagnostics]
    assert len(stamps) >= 5 and all(START_S <= s <= START_S + 3.0 for s in stamps)  # sim time
    assert poses and abs(poses[-1].pose.pose.position.y - TAG[1]) < 0.3
    assert not refused.successful and refused.reason.startswith("mode: fusion_node applies")


def _set_parameter(peer, spinner, name: str, value: str):
    """The node's answer to a parameter change through its service (as `ros2 param set`)."""
    client = peer.create_client(SetParameters, "/fusion_node/set_parameters")
    end = time.monotonic() + 10.0
    while not client.service_is_ready() and time.monotonic() < end:
        spinner.spin_once(timeout_sec=0.05)
    change = Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_STRING,
                                                       string_value=value))
    future = client.call_async(SetParameters.Request(parameters=[change]))
    while not future.done() and time.monotonic() < end:
        spinner.spin_once(timeout_sec=0.05)
    return future.result().results[0]
