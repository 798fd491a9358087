"""rclpy's executors alone, at the registration bench's load: what receiving costs a node before
any work of its own (issue 29: the share of a core that is left for the fusion).

This process subscribes as fusion_node does for 150 tags and four cameras: 150 range topics
(`tags/<tag>/ranges`, fusion_node's QoS, no event handlers), eight idle camera topics and
fusion_node's four timers (25 ms, 100 ms twice, 1 s), with callbacks that only count. A publisher
process sends one Range per topic every 100 ms (1500 messages/s, each tick's in a burst, as
bench_registration's harness does). CPU is this process's, every thread, over SECONDS of sending;
per message = that CPU over the messages received; the least of REPEATS interleaved runs per
executor.

Prints one Markdown section.
"""
from __future__ import annotations

import multiprocessing
import os
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from sensor_msgs.msg import CameraInfo, PointCloud2, Range

from wsn_fusion_ros.fusion_node import QUIET_IN, RANGES_IN, RELIABLE
from wsn_fusion_ros.graph_demo import private_ros_env

TOPICS, RATE, SECONDS, REPEATS = 150, 10.0, 15.0, 2
SETTLE_S = 3.0  # s: discovery, before the sending starts
MARGIN_S = 2.0  # s: the publisher sends this much longer than the subscriber measures
TIMER_PERIODS = (0.025, 0.1, 0.1, 1.0)  # fusion_node's flush, output, markers, diagnostics
CAMERAS = ("camera", "door_1", "door_2", "door_3")
EXECUTORS = {"single_threaded": SingleThreadedExecutor, "events": EventsExecutor}


def publish(seconds: float) -> None:
    """The publisher process: SETTLE_S of discovery, then one Range per topic per tick for
    `seconds`."""
    rclpy.init()
    node = rclpy.create_node("bench_executor_publisher")
    publishers = [node.create_publisher(Range, f"tags/tag_{i}/ranges", RANGES_IN)
                  for i in range(TOPICS)]
    time.sleep(SETTLE_S)
    start, message = time.perf_counter(), Range()
    for k in range(int(seconds * RATE)):
        delay = start + k / RATE - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        for publisher in publishers:
            publisher.publish(message)
    node.destroy_node()
    rclpy.shutdown()


def measure(kind: str) -> tuple[float, int]:
    """(CPU seconds, messages received) of this process over SECONDS of sending."""
    rclpy.init()
    node = rclpy.create_node("bench_executor_subscriber")
    received = [0]

    def count(_msg: object) -> None:
        received[0] += 1

    for i in range(TOPICS):
        node.create_subscription(Range, f"tags/tag_{i}/ranges", count, RANGES_IN,
                                 event_callbacks=QUIET_IN)
    for camera in CAMERAS:
        node.create_subscription(PointCloud2, f"{camera}/detections", count, RELIABLE)
        node.create_subscription(CameraInfo, f"{camera}/camera_info", count, 10)
    for period in TIMER_PERIODS:
        node.create_timer(period, lambda: None)
    executor = EXECUTORS[kind]()
    executor.add_node(node)
    sender = multiprocessing.get_context("spawn").Process(target=publish,
                                                          args=(SECONDS + 2 * MARGIN_S,))
    sender.start()
    end = time.monotonic() + 120.0
    while not received[0] and time.monotonic() < end:  # the sending has begun
        executor.spin_once(timeout_sec=0.05)
    spin(executor, MARGIN_S)
    cpu0, before = time.process_time(), received[0]
    spin(executor, SECONDS)
    cpu, messages = time.process_time() - cpu0, received[0] - before
    sender.join()
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown()
    return cpu, messages


def spin(executor: object, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)


def main() -> None:
    os.environ.update(private_ros_env())
    best: dict[str, tuple[float, int]] = {}
    for _ in range(REPEATS):
        for kind in EXECUTORS:
            cpu, messages = measure(kind)
            if kind not in best or cpu < best[kind][0]:
                best[kind] = (cpu, messages)
    offered = int(SECONDS * RATE) * TOPICS
    lines = ["## rclpy's executors alone at 150 tags (`python bench/bench_executor.py`)", "",
             __doc__.split("\n\n")[1].replace("\n", " ").replace("SECONDS", f"{SECONDS:.0f} s")
             .replace("REPEATS", str(REPEATS)), "",
             "| executor | messages received (offered) | CPU, share of a core | CPU per message |",
             "|---|---|---|---|"]
    for kind, (cpu, messages) in best.items():
        lines.append(f"| {kind} | {messages} ({offered}) | {cpu / SECONDS:.0%} | "
                     f"{cpu / max(messages, 1) * 1e6:.0f} µs |")
    ratio = best["single_threaded"][0] / best["events"][0]
    lines += ["", f"rclpy's single-threaded executor spends {ratio:.1f}× the CPU of the "
              "EventsExecutor (fusion_node's default) on receiving alone."]
    print("\n".join(lines))


if __name__ == "__main__":
    main()
