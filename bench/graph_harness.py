"""What the live-graph benches share (bench_graph.py, bench_soak.py): the hallway site and its
fusion_node params, noise-free ranges of walking tags, the harness node that publishes a set of
tags' ranges and subscribes their fused_pose and fusion_node's diagnostics, and /proc readings.
"""
from __future__ import annotations

import math
import os
import time
from collections import Counter
from pathlib import Path
from typing import Callable, Sequence

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import Range

from wsn_fusion_ros.filter.stamps import FUTURE, STALE, UNSETTLED

# The same QoS as fusion_node: ranges in with sensor-data QoS, fused_pose out reliable depth 10.
RELIABLE = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
HARNESS_IN = QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE)
ANCHORS = {"anchor_1": (0.0, 2.0, 2.2), "anchor_2": (2.5, 6.0, 2.2), "anchor_3": (0.0, 10.0, 2.2),
           "anchor_4": (2.5, 14.0, 2.2), "anchor_5": (0.0, 18.0, 2.2)}
TAG_HEIGHT, RANGE_VARIANCE = 1.0, 0.01
CLK_TCK = os.sysconf("SC_CLK_TCK")

# Range rejections fusion_node counts once for the node (before any tag's filter), repeated in
# every tag's diagnostics status.
NODE_WIDE_REJECTIONS = {f"rejected_ranges.{reason}"
                        for reason in ("out_of_limits", "implausible", FUTURE, STALE, UNSETTLED)}

PoseCallback = Callable[[PoseWithCovarianceStamped], None]


def params_yaml(tags: list[str]) -> str:
    anchors = "\n".join(f"      {name}: [{x}, {y}, {z}]" for name, (x, y, z) in ANCHORS.items())
    return ("fusion_node:\n  ros__parameters:\n"
            f"    tag_ids: [{', '.join(tags)}]\n    tag_height: {TAG_HEIGHT}\n"
            "    mode: sequential\n    range_sigma: 0.1\n    start_ranges: 10\n"
            "    sensor_timeout: 30.0\n"
            f"    anchors:\n{anchors}\n    camera:\n      enabled: false\n")


def walk(t: float, index: int) -> tuple[float, float]:
    """Tag `index` walking smoothly up and down the hallway (no gating: noise-free ranges)."""
    x = 0.4 + (index % 9) * 0.2
    y = 9.0 + 6.0 * math.sin(2 * math.pi * t / 40.0 + index * 0.7)
    return x, y


def true_range(t: float, index: int, anchor: str) -> float:
    x, y = walk(t, index)
    ax, ay, az = ANCHORS[anchor]
    return math.sqrt((x - ax) ** 2 + (y - ay) ** 2 + (TAG_HEIGHT - az) ** 2)


def range_message(index: int, anchor: str, stamp_us: int, t: float) -> Range:
    """Tag `index`'s range to `anchor` at walk time `t`, stamped `stamp_us` (whole microseconds)."""
    msg = Range(radiation_type=Range.INFRARED, min_range=0.0, max_range=100.0)
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp_us // 1_000_000, \
        (stamp_us % 1_000_000) * 1000
    msg.header.frame_id = anchor
    msg.range = true_range(t, index, anchor)
    msg.variance = RANGE_VARIANCE
    return msg


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process from /proc/<pid>/stat."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def rss_kib(pid: int) -> int:
    """Resident set size of a process, KiB (VmRSS in /proc/<pid>/status)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise RuntimeError(f"no VmRSS for process {pid}")


def diagnostics_counts(msg: DiagnosticArray) -> dict:
    """Totals over tags: accepted ranges, rejected ranges (each tag's and the node's own, also by
    reason); node-wide dropped_late, published, time-jump resets."""
    totals = {"accepted": 0, "rejected": 0, "dropped_late": 0, "published_fused": 0,
              "time_jump_resets": 0, "rejected_by_reason": Counter()}
    for i, status in enumerate(msg.status):
        values = {kv.key: kv.value for kv in status.values}
        totals["accepted"] += int(values.get("ranges", 0))
        totals["rejected_by_reason"].update({
            k.removeprefix("rejected_ranges."): int(v) for k, v in values.items()
            if k.startswith("rejected_ranges.") and (i == 0 or k not in NODE_WIDE_REJECTIONS)})
        if i == 0:  # node-wide counters repeat in every tag's status
            for key in ("dropped_late", "published_fused", "time_jump_resets"):
                totals[key] = int(values.get(key, 0))
    totals["rejected"] = sum(totals["rejected_by_reason"].values())
    totals["tags"] = len(msg.status)
    return totals


class Harness:
    """Range publishers (unless `publish_ranges` is False) and fused_pose subscribers of some tags,
    in this process.

    `on_pose_of(tag)` gives the callback of that tag's subscription to its topic in `pose_topics`
    (none when `pose_topics` is empty).
    """

    def __init__(self, tags: list[str], pose_topics: list[str],
                 on_pose_of: Callable[[str], PoseCallback] | None = None,
                 publish_ranges: bool = True) -> None:
        self.node = rclpy.create_node(f"bench_harness_{os.getpid()}_{time.monotonic_ns()}")
        self.tags = tags
        self.pubs: list[Publisher] = [
            self.node.create_publisher(Range, f"tags/{tag}/ranges", qos_profile_sensor_data)
            for tag in tags] if publish_ranges else []
        self.subs = [self.node.create_subscription(PoseWithCovarianceStamped, topic,
                                                   on_pose_of(tag), HARNESS_IN)
                     for tag, topic in zip(tags, pose_topics)] if on_pose_of else []
        self.diagnostics: DiagnosticArray | None = None
        self.node.create_subscription(DiagnosticArray, "diagnostics", self._on_diagnostics, 10)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        self.diagnostics = msg

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)

    def wait_matched(self, timeout: float = 30.0, extra: Sequence[Publisher] = ()) -> None:
        """Wait until the node under test subscribes every range topic (and the `extra`
        publishers' topics) and publishes every fused_pose topic."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if all(p.get_subscription_count() for p in [*self.pubs, *extra]) and \
                    all(s.get_publisher_count() for s in self.subs):
                self.spin_for(1.0)  # the other side's endpoints match a moment later
                return
            self.spin_for(0.1)
        raise RuntimeError("the node under test was not discovered")

    def fresh_diagnostics(self, timeout: float = 5.0) -> DiagnosticArray | None:
        """The next diagnostics message fusion_node publishes (None if none within `timeout`)."""
        self.diagnostics = None
        end = time.monotonic() + timeout
        while self.diagnostics is None and time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)
        return self.diagnostics

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
