"""Live graph benchmarks: range -> fused_pose latency of fusion_node against a bare rclpy relay,
and a load of 40 tags x 25 Hz ranges into one fusion_node with every message counted.

Prints one Markdown section. Every node is a separate process on a private, localhost-only DDS
domain; this script is the publisher/subscriber harness (one process, the same for every run) and,
with `--relay`, the baseline relay node. Latency is send -> receive wall time in the harness,
matched on header.stamp (fusion_node stamps fused_pose with the range's stamp). Ratios are against
the relay measured in the same run; absolute numbers are in parentheses.

usage: bench_graph.py [--quick] [--load-seconds S] [--latency-seconds S]
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import threading
import time
from contextlib import ExitStack
from pathlib import Path

import rclpy
from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.executors import ExternalShutdownException
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Range

from graph_harness import (ANCHORS, RELIABLE, Harness, cpu_seconds, diagnostics_counts,
                           params_yaml, range_message)
from wsn_fusion_ros.graph_demo import exe, private_ros_env, process

LATENCY_RATE, WARMUP_SECONDS = 200.0, 2.0
LOAD_TAGS, LOAD_RATE = 40, 25.0


def stamp_key(sec: int, nanosec: int) -> int:
    return round((sec + nanosec * 1e-9) * 1e6)  # microseconds; stamps are whole microseconds


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(math.ceil(q / 100 * len(ordered))) - 1)]


class LatencyHarness(Harness):
    """The harness with ranges stamped at the wall time of sending, each fused_pose matched to its
    range by stamp for the send -> receive latency."""

    def __init__(self, tags: list[str], pose_topics: list[str]) -> None:
        self.sent: dict[tuple[str, int], float] = {}
        self.latency: dict[tuple[str, int], float] = {}
        self.received = 0
        super().__init__(tags, pose_topics, self._on_pose_of)
        self.t0 = time.time()  # the walk's time origin, the same for every sender of this harness

    def _on_pose_of(self, tag: str):
        def on_pose(msg: PoseWithCovarianceStamped) -> None:
            now = time.perf_counter()
            self.received += 1
            key = (tag, stamp_key(msg.header.stamp.sec, msg.header.stamp.nanosec))
            sent = self.sent.get(key)
            if sent is not None:
                self.latency[key] = now - sent
        return on_pose

    def publish(self, tag_index: int, anchor: str) -> float:
        """One range of a tag at the current wall time (whole microseconds); returns the stamp."""
        stamp_us = time.time_ns() // 1000
        stamp = stamp_us * 1e-6
        msg = range_message(tag_index, anchor, stamp_us, stamp - self.t0)
        self.sent[(self.tags[tag_index], stamp_us)] = time.perf_counter()
        self.pubs[tag_index].publish(msg)
        return stamp

    def run_sender(self, rate: float, seconds: float, burst_all_tags: bool) -> threading.Thread:
        """A thread publishing ticks at `rate` for `seconds`: one range per tag per tick."""
        anchors = list(ANCHORS)
        self.published = 0

        def send() -> None:
            start = time.perf_counter()
            ticks = int(round(rate * seconds))
            for k in range(ticks):
                delay = start + k / rate - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                for i in range(len(self.tags) if burst_all_tags else 1):
                    self.publish(i, anchors[(k + i) % len(anchors)])
                    self.published += 1
        thread = threading.Thread(target=send, daemon=True)
        thread.start()
        return thread

    def run_until(self, thread: threading.Thread, drain: float) -> None:
        while thread.is_alive():
            self.executor.spin_once(timeout_sec=0.05)
        self.spin_for(drain)


def measure_latency(args: list[str], env: dict, log: Path, seconds: float) -> dict:
    """One node process on tags/tag_1/ranges -> fused_pose; latency stats over `seconds`."""
    with process(args, env, log) as proc:
        harness = LatencyHarness(["tag_1"], ["fused_pose"])
        try:
            harness.wait_matched()
            harness.run_until(harness.run_sender(LATENCY_RATE, WARMUP_SECONDS, False), 0.5)
            warm = set(harness.sent)
            cpu0, wall0 = cpu_seconds(proc.pid), time.monotonic()
            harness.run_until(harness.run_sender(LATENCY_RATE, seconds, False), 0.0)
            cpu = (cpu_seconds(proc.pid) - cpu0) / (time.monotonic() - wall0)
            harness.spin_for(1.0)
        finally:
            harness.close()
        if proc.poll() is not None:
            raise RuntimeError(f"{args[0]} exited early, see {log}")
    measured = [harness.latency[k] for k in harness.sent if k not in warm and k in harness.latency]
    sent = len(harness.sent) - len(warm)
    if not measured:
        raise RuntimeError(f"no fused_pose received from {args[0]}, see {log}")
    return {"p50": percentile(measured, 50), "p99": percentile(measured, 99), "sent": sent,
            "lost": sent - len(measured), "cpu": cpu}


def measure_load(params: Path, env: dict, log: Path, seconds: float) -> dict:
    tags = [f"tag_{i + 1}" for i in range(LOAD_TAGS)]
    with process([exe("fusion_node"), "--ros-args", "--params-file", str(params)], env, log) as proc:
        harness = LatencyHarness(tags, [f"tags/{tag}/fused_pose" for tag in tags])
        try:
            harness.wait_matched()
            cpu0, wall0 = cpu_seconds(proc.pid), time.monotonic()
            harness.run_until(harness.run_sender(LOAD_RATE, seconds, True), 0.0)
            cpu = (cpu_seconds(proc.pid) - cpu0) / (time.monotonic() - wall0)
            harness.spin_for(1.5)  # let the node drain and publish diagnostics after the last range
            diagnostics = harness.fresh_diagnostics()
        finally:
            harness.close()
        if proc.poll() is not None:
            raise RuntimeError(f"fusion_node exited early, see {log}")
    if diagnostics is None:
        raise RuntimeError(f"no diagnostics from fusion_node, see {log}")
    counts = diagnostics_counts(diagnostics)
    latencies = list(harness.latency.values())
    return {**counts, "published": harness.published, "received": harness.received, "cpu": cpu,
            "seconds": seconds, "p50": percentile(latencies, 50) if latencies else float("nan"),
            "p99": percentile(latencies, 99) if latencies else float("nan")}


def ms(seconds: float) -> str:
    return f"{seconds * 1e3:.2f} ms"


def report(relay: dict, fast: dict, default: dict, load: dict, latency_seconds: float,
           quick: bool) -> str:
    def row(name: str, r: dict) -> str:
        return (f"| {name} | {r['p50'] / relay['p50']:.2f}× ({ms(r['p50'])}) | "
                f"{r['p99'] / relay['p99']:.2f}× ({ms(r['p99'])}) | {r['sent'] - r['lost']}/"
                f"{r['sent']} | {r['cpu'] * 100:.0f} % |")
    ratio = fast["p99"] / relay["p99"]
    # a new tag's first ranges only teach the stamp policy its clock offset (by design, README
    # Reliability): not applied, but not dropped either
    settling = load["rejected_by_reason"].get("stamp_unsettled", 0)
    dropped = load["published"] - load["accepted"] - settling
    transport = load["published"] - load["accepted"] - load["rejected"] - load["dropped_late"]
    fused_lost = load["published_fused"] - load["received"]
    zero = dropped == 0 and fused_lost == 0
    lines = [
        "## Live graph: range → fused_pose latency and 40-tag load (bench/bench_graph.py)",
        "",
        "`python bench/bench_graph.py` (run by `make bench`; `--quick` shortens the load to 10 s). "
        "Every node is its own process on a private ROS_DOMAIN_ID with "
        "ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST; one harness process publishes "
        "`tags/tag_1/ranges` (sensor-data QoS) and subscribes `fused_pose` (reliable), and "
        "latency is its send → receive wall time matched on header.stamp. The baseline is a bare "
        "rclpy relay process (Range in with sensor-data QoS, PoseWithCovarianceStamped with the "
        "same header out, reliable depth 10) measured in the same run. fusion_node runs 5 anchors, "
        "camera disabled, sequential mode, and publishes fused_pose, odometry and wsn_pose per "
        f"range. Ranges: noise-free ranges of a walking tag (never gated), {LATENCY_RATE:.0f} Hz, "
        f"{WARMUP_SECONDS:.0f} s warm-up then {latency_seconds:.0f} s measured.",
        "",
        "| range → pose | p50 (ratio to relay) | p99 (ratio to relay) | received/sent | node CPU |",
        "|---|---|---|---|---|",
        row("bare rclpy relay (baseline)", relay),
        row("fusion_node, `reorder_window:=0.0`", fast),
        row("fusion_node, default `reorder_window` 0.05 s", default),
        "",
        f"Target fusion_node p99 ≤ 2× relay p99 (with `reorder_window:=0.0`, each range applied on "
        f"arrival): {ratio:.2f}× — {'met' if ratio <= 2.0 else 'NOT met'}. The default window "
        "holds every measurement 50 ms (flushed by a 25 ms timer) so that ranges arriving out of "
        "stamp order are applied in order; its latency is that wait by design.",
        "",
        f"Load: {LOAD_TAGS} tags × {LOAD_RATE:.0f} Hz ranges for {load['seconds']:.0f} s"
        f"{' (--quick; the full run is 60 s)' if quick else ''} into one fusion_node (default "
        "reorder window; ranges stamped with the wall time at send), counts from the node's "
        "`diagnostics` and the harness's own subscriptions to the 40 `tags/<tag_id>/fused_pose`:",
        "",
        "| ranges published | applied (accepted) | rejected | dropped late | lost in transport | "
        "fused poses published | received | node CPU |",
        "|---|---|---|---|---|---|---|---|",
        f"| {load['published']} | {load['accepted']} | {load['rejected']} | {load['dropped_late']} | "
        f"{transport} | {load['published_fused']} | {load['received']} | "
        f"{load['cpu'] * 100:.0f} % of a core |",
        "",
        f"Zero dropped messages: {'yes' if zero else 'NO'} ({dropped} ranges not applied besides "
        f"the {settling} that only taught the stamp policy each tag's clock offset, "
        f"{fused_lost} fused poses not received). Latency under this load: p50 {ms(load['p50'])}, "
        f"p99 {ms(load['p99'])} (includes the 50 ms window). CPU is the node's utime+stime from "
        "/proc over the sending time (2-core machine shared with the harness).",
    ]
    return "\n".join(lines)


def relay_main() -> int:
    """The baseline: a bare rclpy relay, Range -> PoseWithCovarianceStamped with the same header."""
    rclpy.init()
    node = rclpy.create_node("range_relay")
    pub = node.create_publisher(PoseWithCovarianceStamped, "fused_pose", RELIABLE)

    def on_range(msg: Range) -> None:
        out = PoseWithCovarianceStamped()
        out.header = msg.header
        out.pose.pose.position.x = float(msg.range)
        out.pose.pose.orientation.w = 1.0
        pub.publish(out)
    node.create_subscription(Range, "tags/tag_1/ranges", on_range, qos_profile_sensor_data)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="10 s load instead of 60 s")
    parser.add_argument("--load-seconds", type=float, help="load duration, s (default 60)")
    parser.add_argument("--latency-seconds", type=float, default=10.0,
                        help="measured latency duration per node, s (default 10)")
    parser.add_argument("--relay", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.relay:
        return relay_main()
    load_seconds = args.load_seconds or (10.0 if args.quick else 60.0)
    env = private_ros_env()
    os.environ.update(env)
    with tempfile.TemporaryDirectory(prefix="bench_graph_") as tmp, ExitStack():
        out = Path(tmp)
        one, many = out / "one_tag.yaml", out / "forty_tags.yaml"
        one.write_text(params_yaml(["tag_1"]))
        many.write_text(params_yaml([f"tag_{i + 1}" for i in range(LOAD_TAGS)]))
        fusion = [exe("fusion_node"), "--ros-args", "--params-file", str(one)]
        rclpy.init()
        try:
            relay = measure_latency([sys.executable, __file__, "--relay"], env, out / "relay.log",
                                    args.latency_seconds)
            fast = measure_latency([*fusion, "-p", "reorder_window:=0.0"], env,
                                   out / "fusion_fast.log", args.latency_seconds)
            default = measure_latency(fusion, env, out / "fusion_default.log",
                                      args.latency_seconds)
            load = measure_load(many, env, out / "fusion_load.log", load_seconds)
        except RuntimeError as error:
            for log in sorted(out.glob("*.log")):
                sys.stderr.write(f"--- {log.name}\n{log.read_text()[-2000:]}")
            print(f"bench_graph: error: {error}", file=sys.stderr)
            return 1
        finally:
            rclpy.try_shutdown()
    print(report(relay, fast, default, load, args.latency_seconds, load_seconds < 60.0))
    return 0


if __name__ == "__main__":
    sys.exit(main())
