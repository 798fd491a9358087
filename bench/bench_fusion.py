"""Fusion benchmarks: EKF update cost against FilterPy, and evaluate's real-time factor.

Prints one Markdown section. Every number is a ratio of timings taken in this run, best of
several repeats, so a busy machine slows both sides alike.
"""
from __future__ import annotations

import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from wsn_fusion_ros.filter import ekf
from wsn_fusion_ros.evaluation import camera_models, load_bag, run_fusion
from wsn_fusion_ros.params import build_config, load_params_file
from wsn_fusion_ros.filter.ranges import multilaterate, predicted_range, range_jacobian

ROOT = Path(__file__).resolve().parents[1]
TARGETS = {("hallway_away", "sequential"): ">= 800x (issue 29)"}
ANCHOR = (0.0, 2.0, 2.2)
X0, P0 = np.array([1.0, 0.2, 5.0, -0.1]), np.diag([0.3, 0.5, 0.2, 0.5])
MEASURED, VARIANCE, TAG_HEIGHT = 3.9, 0.2, 1.0
REPEATS, NUMBER = 5, 5000
FILTER_REPEATS = 15  # a whole bag is short: more repeats for a best that holds on a busy host


def ours() -> None:
    """One sequential range update: Jacobian (Eq. 13), innovation, scalar Joseph update."""
    h = range_jacobian(X0, ANCHOR, TAG_HEIGHT)
    ekf.update_scalar(X0, P0, MEASURED - predicted_range(X0, ANCHOR, TAG_HEIGHT), h, VARIANCE)


FILTER = ExtendedKalmanFilter(dim_x=4, dim_z=1)
FILTER.R = np.array([[VARIANCE]])
Z = np.array([[MEASURED]])


def _jacobian(x: np.ndarray) -> np.ndarray:
    return range_jacobian(x.ravel(), ANCHOR, TAG_HEIGHT)[None, :]


def _hx(x: np.ndarray) -> np.ndarray:
    return np.array([[predicted_range(x.ravel(), ANCHOR, TAG_HEIGHT)]])


def filterpy() -> None:
    """The same update with FilterPy's ExtendedKalmanFilter (same Jacobian and h functions)."""
    FILTER.x, FILTER.P = X0.reshape(4, 1), P0
    FILTER.update(Z, _jacobian, _hx)


def best_seconds(fn, number: int = NUMBER) -> float:
    return min(timeit.repeat(fn, number=number, repeat=REPEATS)) / number


def core_seconds(bag: Path, params: Path, mode: str) -> tuple[float, float, float, int]:
    """Best wall time of decoding the bag and of running both filters over it; bag duration."""
    config = build_config(load_params_file(params) | {"mode": mode})
    read_s = filters_s = float("inf")
    for _ in range(FILTER_REPEATS):
        start = time.perf_counter()
        data = load_bag(bag, config.tag_ids)
        ranges = data.ranges[config.tag_ids[0]]
        read_s = min(read_s, time.perf_counter() - start)
        multilaterate.cache_clear()  # each repeat starts both filters from scratch
        start = time.perf_counter()
        run_fusion(config, camera_models(config, data.camera_infos), data)
        filters_s = min(filters_s, time.perf_counter() - start)
    duration = max(m.stamp for m in ranges) - min(m.stamp for m in ranges)
    return read_s, filters_s, duration, len(ranges) + len(data.frames)


def cli_seconds(bag: Path, params: Path) -> float:
    """Wall time of the whole `evaluate` command (start-up, CSVs, JSON, two plots)."""
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "wsn_fusion_ros.evaluate", str(bag), "--params-file",
                        str(params), "--output-dir", out], check=True, capture_output=True)
        return time.perf_counter() - start


def main() -> None:
    ours_s, theirs_s = best_seconds(ours), best_seconds(filterpy)
    lines = [
        "## Fusion core (`python bench/bench_fusion.py`)",
        "",
        "Range update: one sequential range update (Jacobian, innovation, scalar Joseph update) "
        "against FilterPy's ExtendedKalmanFilter with the same Jacobian and h functions, best of "
        f"{REPEATS} × {NUMBER} calls. Real-time factor: the bag's duration over the best of "
        f"{FILTER_REPEATS} wall times of the fused and WSN-only filters (`run_fusion`) over the "
        "decoded bag (bags/ from `make bags`), per mode; decoding and the whole `evaluate` command "
        "are timed apart.",
        "",
        "| measure | value | target |",
        "|---|---|---|",
        f"| range update (Jacobian + scalar Joseph update), FilterPy time / ours | "
        f"**{theirs_s / ours_s:.1f}x** ({ours_s * 1e6:.1f} us vs {theirs_s * 1e6:.1f} us) | >= 5x |",
    ]
    for bag in ("hallway_away", "hallway_towards"):
        path, params = ROOT / "bags" / bag, ROOT / "bags" / f"{bag}.yaml"
        for mode in ("sequential", "paper"):
            read_s, filters_s, duration, count = core_seconds(path, params, mode)
            lines.append(f"| {bag}, {mode}: fused + WSN-only filters over the decoded bag, "
                         f"real-time factor | **{duration / filters_s:.0f}x** ({count} measurements "
                         f"in {filters_s * 1e3:.0f} ms for {duration:.1f} s of data) | "
                         f"{TARGETS.get((bag, mode), '>= 300x')} |")
        lines.append(f"| {bag}: decoding the bag with rosbags (shared by both modes), real-time "
                     f"factor | {duration / read_s:.0f}x ({read_s * 1e3:.0f} ms) | - |")
        full = cli_seconds(path, params)
        lines.append(f"| {bag}: whole `evaluate` command incl. start-up and plots, real-time "
                     f"factor | {duration / full:.0f}x ({full:.2f} s) | - |")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
