"""What the standing fit (filter/standing.py) adds per range to the live loop with registration.

python bench/bench_standing.py BAG PARAMS [--ranges N]: the ranges of a tram_stop bag (cameras
left out) through LiveFusion with `registration.standing_alarm` at its default and at 0 (off),
alternating, best of five runs each; prints microseconds per range and the ratio. Both sides run
in this process on the same ranges, so a busy machine slows both alike.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import time

from wsn_fusion_ros.evaluation import load_bag
from wsn_fusion_ros.filter.live import LiveFusion
from wsn_fusion_ros.params import build_config, load_params_file

REPEATS = 5


def per_range(config, ranges) -> float:
    """Seconds per range through a fresh LiveFusion."""
    fusion = LiveFusion(config, None, reorder_window=0.0, time_jump=math.inf)
    start = time.perf_counter()
    for tag, m in ranges:
        fusion.add_range(tag, m, m.stamp)
    return (time.perf_counter() - start) / len(ranges)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bag")
    parser.add_argument("params")
    parser.add_argument("--ranges", type=int, default=40000, help="the first N ranges")
    args = parser.parse_args()
    config = build_config(load_params_file(args.params), require_camera=False)
    config = dataclasses.replace(config, camera=None, cameras=())
    if config.registration is None:
        raise SystemExit("error: the params have no registration zones")
    data = load_bag(args.bag, config.tag_ids)
    ranges = sorted(((tag, m) for tag, rs in data.ranges.items() for m in rs),
                    key=lambda e: e[1].stamp)[:args.ranges]
    off = dataclasses.replace(config, registration=dataclasses.replace(config.registration,
                                                                       standing_alarm=0.0))
    per_range(config, ranges[:2000])  # numba's kernels loaded
    on_times, off_times = [], []
    for _ in range(REPEATS):
        on_times.append(per_range(config, ranges))
        off_times.append(per_range(off, ranges))
    on, without = min(on_times), min(off_times)
    print(f"{len(ranges)} ranges of {len(config.tag_ids)} tags, best of {REPEATS}: "
          f"{without * 1e6:.1f} us per range without the standing fit, {on * 1e6:.1f} us with it "
          f"(x{on / without:.3f}, +{(on - without) * 1e6:.1f} us)")


if __name__ == "__main__":
    main()
