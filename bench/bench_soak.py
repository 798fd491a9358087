"""Soak: an hour of data for 10 tags x 25 Hz ranges through one fusion_node, played accelerated on
sim time; fusion_node's memory over the run (RSS slope), every fused_pose covariance symmetric
positive definite, every message counted.

Prints one Markdown section. fusion_node is its own process (`use_sim_time:=true`) on a private,
localhost-only DDS domain; a publisher process (this script with `--publisher`) publishes /clock
with the data time and, at each 40 ms data tick, one range of every tag (sensor-data QoS, stamped
with the data time), `--speedup` times faster than real time; this process subscribes every tag's
fused_pose and /clock. Each covariance is checked: the 6x6
symmetric, its x/y block and the whole 6x6 positive definite (Cholesky). fusion_node's VmRSS is
read every few seconds and fitted with a least-squares line after a warm-up.

usage: bench_soak.py [--quick] [--data-minutes M] [--speedup S]
"""
from __future__ import annotations

import argparse
import math
import os
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.executors import ExternalShutdownException
from rclpy.publisher import Publisher
from rosgraph_msgs.msg import Clock

from graph_harness import ANCHORS, Harness, cpu_seconds, diagnostics_counts, params_yaml, \
    range_message, rss_kib
from wsn_fusion_ros.bag.bag_play import CLOCK_QOS
from wsn_fusion_ros.graph_demo import exe, private_ros_env, process

SOAK_TAGS, SOAK_RATE = 10, 25.0
DEFAULT_DATA_MINUTES, QUICK_DATA_MINUTES, DEFAULT_SPEEDUP = 60.0, 5.0, 6.0
DATA_START_US = 1_000_000 * 1_000_000  # data time origin: sim time 0 means "no clock yet" to ROS
DATA_SENT = "data sent:"  # the publisher's line after the last range: count, wall s, max behind s
PREROLL_S = 1.0  # wall seconds of /clock before the first range, so the node's clock is set
RSS_PERIOD_S = 2.0  # wall seconds between RSS samples
WARMUP_FRACTION = 0.1  # of the data time, left out of the RSS fit
SYMMETRY_TOLERANCE = 1e-12  # |C - C^T| relative to the x/y block's largest variance


@dataclass
class CovarianceTally:
    """What the fused_pose covariances of a run looked like."""
    checked: int = 0
    not_symmetric: int = 0
    xy_not_pd: int = 0
    full_not_pd: int = 0
    max_asymmetry: float = 0.0
    min_xy_eigenvalue: float = math.inf
    max_xy_eigenvalue: float = 0.0

    def add(self, covariance: Sequence[float]) -> None:
        asymmetry, low, high, full_pd = covariance_verdict(covariance)
        self.checked += 1
        self.not_symmetric += asymmetry > SYMMETRY_TOLERANCE
        self.xy_not_pd += not low > 0.0
        self.full_not_pd += not full_pd
        self.max_asymmetry = max(self.max_asymmetry, asymmetry)
        self.min_xy_eigenvalue = min(self.min_xy_eigenvalue, low)
        self.max_xy_eigenvalue = max(self.max_xy_eigenvalue, high)

    @property
    def all_spd(self) -> bool:
        return self.checked > 0 and self.not_symmetric == self.xy_not_pd == self.full_not_pd == 0


def covariance_verdict(covariance: Sequence[float]) -> tuple[float, float, float, bool]:
    """Of a row-major 6x6 pose covariance: the largest |C - C^T| relative to the x/y block's
    largest variance, the x/y block's two eigenvalues (NaN when not finite) and whether the whole
    6x6 is positive definite."""
    cov = np.asarray(covariance, dtype=float).reshape(6, 6)
    if not np.isfinite(cov).all():
        return math.inf, math.nan, math.nan, False
    a, b, c, d = cov[0, 0], cov[0, 1], cov[1, 0], cov[1, 1]
    scale = max(abs(a), abs(d), sys.float_info.min)
    asymmetry = float(np.abs(cov - cov.T).max()) / scale
    centre, radius = (a + d) / 2, math.hypot((a - d) / 2, (b + c) / 2)
    try:
        np.linalg.cholesky(cov)
        full_pd = True
    except np.linalg.LinAlgError:
        full_pd = False
    return asymmetry, float(centre - radius), float(centre + radius), full_pd


def rss_fit(samples: list[tuple[float, float, int]], warmup_data_s: float) -> dict:
    """Least-squares RSS slopes over (data s, wall s, KiB) samples after `warmup_data_s`:
    KiB per hour of data and per wall minute, with the first and last RSS fitted."""
    kept = [s for s in samples if s[0] >= warmup_data_s]
    if len(kept) < 3:
        raise RuntimeError(f"only {len(kept)} RSS samples after the warm-up: run longer")
    data_h = [s[0] / 3600 for s in kept]
    wall_min = [s[1] / 60 for s in kept]
    kib = [s[2] for s in kept]
    return {"per_data_hour": statistics.linear_regression(data_h, kib).slope,
            "per_wall_minute": statistics.linear_regression(wall_min, kib).slope,
            "first": kib[0], "last": kib[-1], "max": max(s[2] for s in samples),
            "start": samples[0][2], "samples": len(kept)}


def tag_names() -> list[str]:
    return [f"tag_{i + 1}" for i in range(SOAK_TAGS)]


def stamp_us(sec: int, nanosec: int) -> int:
    return sec * 1_000_000 + nanosec // 1000


def clock_message(us: int) -> Clock:
    return Clock(clock=Time(sec=us // 1_000_000, nanosec=(us % 1_000_000) * 1000))


def send(harness: Harness, clock: Publisher, speedup: float, data_seconds: float) -> None:
    """The publisher process's loop: /clock from PREROLL_S wall seconds before the data, then
    `data_seconds` of ranges (one per tag per tick, anchors in turn) with /clock at every tick, a
    DATA_SENT line on stdout, then /clock alone until interrupted."""
    tick_us, period = round(1e6 / SOAK_RATE), 1.0 / (SOAK_RATE * speedup)
    anchors, ticks = list(ANCHORS), int(round(data_seconds * SOAK_RATE))
    k, published, max_behind = -int(round(PREROLL_S / period)), 0, 0.0
    t0 = time.perf_counter()
    start = t0 - k * period  # when tick 0 (the first range) is due
    while True:
        behind = time.perf_counter() - (start + k * period)
        if behind < 0:
            time.sleep(-behind)
        now_us = DATA_START_US + k * tick_us
        clock.publish(clock_message(now_us))
        if 0 <= k < ticks:
            max_behind = max(max_behind, behind)
            for i, pub in enumerate(harness.pubs):
                pub.publish(range_message(i, anchors[(k + i) % len(anchors)], now_us,
                                          k * tick_us * 1e-6))
                published += 1
        elif k == ticks:
            print(f"{DATA_SENT} {published} {time.perf_counter() - t0:.3f} {max_behind:.6f}",
                  flush=True)
        k += 1


def publisher_main(speedup: float, data_seconds: float) -> int:
    """`--publisher`: the ranges and /clock, as their own process."""
    rclpy.init()
    harness = Harness(tag_names(), [])
    clock = harness.node.create_publisher(Clock, "/clock", CLOCK_QOS)
    try:
        harness.wait_matched(extra=[clock])
        send(harness, clock, speedup, data_seconds)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        harness.close()
        rclpy.try_shutdown()
    return 0


class Checker(Harness):
    """Every tag's fused_pose: counted, its covariance checked and its lag behind the data clock
    (/clock) kept."""

    def __init__(self) -> None:
        self.tally = CovarianceTally()
        self.received = dict.fromkeys(tag_names(), 0)
        self.now_us = DATA_START_US
        self.max_lag_us = 0
        super().__init__(tag_names(), [f"tags/{tag}/fused_pose" for tag in tag_names()],
                         self._on_pose_of, publish_ranges=False)
        self.node.create_subscription(Clock, "/clock", self._on_clock, CLOCK_QOS)

    def _on_clock(self, msg: Clock) -> None:
        self.now_us = stamp_us(msg.clock.sec, msg.clock.nanosec)

    def _on_pose_of(self, tag: str):
        def on_pose(msg: PoseWithCovarianceStamped) -> None:
            self.received[tag] += 1
            self.tally.add(msg.pose.covariance)
            self.max_lag_us = max(self.max_lag_us, self.now_us - stamp_us(
                msg.header.stamp.sec, msg.header.stamp.nanosec))
        return on_pose


def sample_until_sent(checker: Checker, pid: int, publisher: subprocess.Popen,
                      log: Path) -> tuple[list, list[str]]:
    """Spin the checker until the publisher's log has its DATA_SENT line; fusion_node's RSS every
    RSS_PERIOD_S as (data s, wall s, KiB) and that line's fields."""
    samples, wall0, next_sample = [], time.monotonic(), 0.0
    while True:
        checker.executor.spin_once(timeout_sec=0.05)
        wall = time.monotonic() - wall0
        if wall < next_sample:
            continue
        next_sample = wall + RSS_PERIOD_S
        if checker.now_us >= DATA_START_US:
            samples.append(((checker.now_us - DATA_START_US) * 1e-6, wall, rss_kib(pid)))
        sent = [line[len(DATA_SENT):].split() for line in log.read_text().splitlines()
                if line.startswith(DATA_SENT)]
        if sent:
            return samples, sent[0]
        if publisher.poll() is not None:
            raise RuntimeError(f"the publisher exited early, see {log.name}")


def measure_soak(params: Path, env: dict, out: Path, data_seconds: float, speedup: float) -> dict:
    node = [exe("fusion_node"), "--ros-args", "--params-file", str(params),
            "-p", "use_sim_time:=true"]
    publisher = [sys.executable, __file__, "--publisher", "--speedup", str(speedup),
                 "--data-minutes", str(data_seconds / 60)]
    with process(node, env, out / "fusion_soak.log") as proc:
        checker = Checker()
        try:
            checker.wait_matched()
            with process(publisher, env, out / "publisher.log") as pub:
                cpu0, own0 = cpu_seconds(proc.pid), cpu_seconds(os.getpid())
                samples, (published, wall, behind) = sample_until_sent(
                    checker, proc.pid, pub, out / "publisher.log")
                cpu = [(cpu_seconds(pid) - c0) / float(wall)
                       for pid, c0 in ((proc.pid, cpu0), (pub.pid, 0.0), (os.getpid(), own0))]
                checker.spin_for(1.5)  # the clock goes on: the node drains and reports
                diagnostics = checker.fresh_diagnostics()
        finally:
            checker.close()
        if proc.poll() is not None:
            raise RuntimeError("fusion_node exited early, see fusion_soak.log")
    if diagnostics is None:
        raise RuntimeError("no diagnostics from fusion_node")
    return {**diagnostics_counts(diagnostics), "published": int(published),
            "received": sum(checker.received.values()), "per_tag": checker.received,
            "tally": checker.tally, "rss": rss_fit(samples, WARMUP_FRACTION * data_seconds),
            "wall": float(wall) - PREROLL_S, "cpu": cpu, "max_lag_s": checker.max_lag_us * 1e-6,
            "max_behind_s": float(behind), "data_seconds": data_seconds, "speedup": speedup}


def duration(seconds: float) -> str:
    """`1 h`, `5 min`, `90 s`."""
    if seconds % 3600 == 0:
        return f"{seconds / 3600:g} h"
    return f"{seconds / 60:g} min" if seconds % 60 == 0 else f"{seconds:g} s"


def report(r: dict, command: str) -> str:
    t, rss = r["tally"], r["rss"]
    expected = SOAK_TAGS * round(r["data_seconds"] * SOAK_RATE)
    transport = r["published"] - r["accepted"] - r["rejected"] - r["dropped_late"]
    fused_lost = r["published_fused"] - r["received"]
    zero = r["published"] == expected and transport == r["dropped_late"] == fused_lost == 0
    reasons = ", ".join(f"{n} {reason}" for reason, n in sorted(r["rejected_by_reason"].items()))
    per_tag = sorted(r["per_tag"].values())
    return "\n".join([
        f"## Soak: {SOAK_TAGS} tags × {SOAK_RATE:g} Hz, {duration(r['data_seconds'])} of data "
        f"played {r['speedup']:g}× faster than real time (bench/bench_soak.py)",
        "",
        f"`{command}` (`make bench` runs it with `--quick`: {QUICK_DATA_MINUTES:.0f} min of data; "
        "the full run: `python bench/run.py --full-soak`). fusion_node is its own process on a "
        "private ROS_DOMAIN_ID (localhost discovery) with the 5-anchor hallway, camera disabled, "
        "sequential mode and `use_sim_time:=true`; a publisher process publishes /clock with the "
        f"data time and, every 40 ms of data, one noise-free range of each of {SOAK_TAGS} walking "
        "tags (sensor-data QoS, stamped with the data time, anchors in turn), "
        f"{r['speedup']:g}× faster than real time; a checker process subscribes the {SOAK_TAGS} "
        "`tags/<tag_id>/fused_pose` and /clock. Counts from the node's `diagnostics` and the "
        f"checker's subscriptions; RSS is the node's VmRSS from /proc every {RSS_PERIOD_S:.0f} s "
        f"of wall time, fitted by least squares after the first {WARMUP_FRACTION:.0%} of the "
        "data.",
        "",
        "| data | speed-up | wall time | ranges published | applied | rejected | dropped late | "
        "lost in transport | fused poses published | received | time-jump resets | node CPU |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
        f"| {duration(r['data_seconds'])} | {r['speedup']:g}× | {r['wall'] / 60:.1f} min | "
        f"{r['published']} | {r['accepted']} | {r['rejected']} | {r['dropped_late']} | "
        f"{transport} | {r['published_fused']} | {r['received']} | {r['time_jump_resets']} | "
        f"{r['cpu'][0] * 100:.0f} % of a core |",
        "",
        f"Zero drops: {'yes' if zero else 'NO'} ({expected} ranges in the data, {transport} lost "
        f"in transport, {r['dropped_late']} dropped late, {fused_lost} fused poses not received; "
        f"per tag {per_tag[0]}–{per_tag[-1]} received; rejected by reason: {reasons or 'none'}). "
        f"Keeping up: the newest fused pose was at most {r['max_lag_s'] * 1e3:.0f} ms "
        f"of data ({r['max_lag_s'] / r['speedup'] * 1e3:.0f} ms wall) behind the data clock "
        "(the 50 ms wall reorder window included); the sender fell at most "
        f"{r['max_behind_s'] * 1e3:.0f} ms behind its schedule. CPU from /proc over the "
        f"playback: fusion_node {r['cpu'][0] * 100:.0f} %, the publisher process "
        f"{r['cpu'][1] * 100:.0f} % (with its start-up), the checker {r['cpu'][2] * 100:.0f} % "
        "of a core (2-core machine shared with other jobs).",
        "",
        f"Covariances: {t.checked} fused_pose covariances checked, "
        f"{'all' if t.all_spd else 'NOT all'} symmetric positive definite ({t.not_symmetric} "
        f"asymmetric beyond {SYMMETRY_TOLERANCE:g} of the largest x/y variance, largest asymmetry "
        f"{t.max_asymmetry:.1e}; {t.xy_not_pd} x/y blocks and {t.full_not_pd} full 6×6 not "
        f"positive definite by Cholesky); x/y eigenvalues {t.min_xy_eigenvalue:.2e} – "
        f"{t.max_xy_eigenvalue:.2e} m².",
        "",
        f"Memory: RSS {rss['start'] / 1024:.1f} MiB at the first range, {rss['first'] / 1024:.1f} "
        f"MiB after the warm-up, {rss['last'] / 1024:.1f} MiB at the end (max "
        f"{rss['max'] / 1024:.1f} MiB); slope after the warm-up **{rss['per_data_hour']:+.0f} KiB "
        f"per hour of data** ({rss['per_wall_minute']:+.1f} KiB per wall minute, "
        f"{rss['samples']} samples).",
    ])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true",
                        help=f"{QUICK_DATA_MINUTES:g} min of data instead of an hour")
    parser.add_argument("--data-minutes", type=float,
                        help=f"data duration, min (default {DEFAULT_DATA_MINUTES:g})")
    parser.add_argument("--speedup", type=float, default=DEFAULT_SPEEDUP,
                        help=f"times faster than real time (default {DEFAULT_SPEEDUP:g})")
    parser.add_argument("--publisher", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    minutes = args.data_minutes or (QUICK_DATA_MINUTES if args.quick else DEFAULT_DATA_MINUTES)
    if args.publisher:
        return publisher_main(args.speedup, minutes * 60)
    command = shlex.join(["python", "bench/bench_soak.py", *sys.argv[1:]])
    env = private_ros_env()
    os.environ.update(env)
    with tempfile.TemporaryDirectory(prefix="bench_soak_") as tmp:
        out = Path(tmp)
        params = out / "ten_tags.yaml"
        params.write_text(params_yaml(tag_names()))
        rclpy.init()
        try:
            result = measure_soak(params, env, out, minutes * 60, args.speedup)
        except RuntimeError as error:
            for log in sorted(out.glob("*.log")):
                sys.stderr.write(f"--- {log.name}\n{log.read_text()[-2000:]}")
            print(f"bench_soak: error: {error}", file=sys.stderr)
            return 1
        finally:
            rclpy.try_shutdown()
    print(report(result, command))
    return 0


if __name__ == "__main__":
    sys.exit(main())
