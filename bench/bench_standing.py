"""What the standing fit (filter/standing.py) adds per range to the live loop with registration.

python bench/bench_standing.py [BAG PARAMS] [--ranges N]: the ranges of a tram_stop bag (cameras
left out; without BAG, tram_stop seed 1 simulated into a temporary folder) through LiveFusion
with `registration.standing_alarm` at its default and at 0 (off), alternating, best of five runs
each; prints a Markdown section with microseconds per range and the ratio. Both sides run in this process on the same ranges, so a busy machine slows both alike.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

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
    parser.add_argument("bag", nargs="?", type=Path, help="a tram_stop bag (default: seed 1)")
    parser.add_argument("params", nargs="?", type=Path, help="its params (with BAG)")
    parser.add_argument("--ranges", type=int, default=40000, help="the first N ranges")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        bag, params = args.bag, args.params
        if bag is None:
            bag = Path(folder) / "tram_stop"
            subprocess.run([sys.executable, "-m", "wsn_fusion_ros.sim.simulate", "--scenario",
                            "tram_stop", "--seed", "1", "--output", str(bag)], check=True,
                           stdout=subprocess.DEVNULL)
            params = bag.with_suffix(".yaml")
        if params is None:
            raise SystemExit("error: give the bag's params file too")
        line = measure(bag, params, args.ranges)
    source = "tram_stop seed 1" if args.bag is None else str(args.bag)
    print(f"## The standing fit's cost per range\n\n`python bench/bench_standing.py` "
          f"({source}, cameras left out): {line}\n")


def measure(bag: Path, params: Path, count: int) -> str:
    """The per-range times with and without the standing fit, as one sentence."""
    config = build_config(load_params_file(params), require_camera=False)
    config = dataclasses.replace(config, camera=None, cameras=())
    if config.registration is None:
        raise SystemExit("error: the params have no registration zones")
    data = load_bag(bag, config.tag_ids)
    ranges = sorted(((tag, m) for tag, rs in data.ranges.items() for m in rs),
                    key=lambda e: e[1].stamp)[:count]
    off = dataclasses.replace(config, registration=dataclasses.replace(config.registration,
                                                                       standing_alarm=0.0))
    per_range(config, ranges[:2000])  # numba's kernels loaded
    on_times, off_times = [], []
    for _ in range(REPEATS):
        on_times.append(per_range(config, ranges))
        off_times.append(per_range(off, ranges))
    on, without = min(on_times), min(off_times)
    return (f"{len(ranges)} ranges of {len(config.tag_ids)} tags, best of {REPEATS}: "
            f"{without * 1e6:.1f} us per range without the standing fit, {on * 1e6:.1f} us with "
            f"it (x{on / without:.3f}, +{(on - without) * 1e6:.1f} us)")


if __name__ == "__main__":
    main()
