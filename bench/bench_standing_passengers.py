"""Passengers standing still near the tram car's walls among real-UWB range errors: registration.

python bench/bench_standing_passengers.py [--passengers N] [--seconds S]: N passengers (default
100), each standing S s (default 40) at a random spot 0.2-0.6 m inside either wall of the
tram_stop car, facing a random way, the tag in the hand beside the body; ranges drawn as
`simulate --range-errors uwb` draws them (module sim.uwb: biases, correlated errors, the body
and obstacles in the way). WSN-only, through LiveFusion with the tram's registration zones, at
the default `registration.standing_link_sigma` and with it 0 (no floor on the standing fit's
covariance). Prints a Markdown section: passengers registered on the wrong side at any time,
passengers with no determination, the median time to the first one, and the standing fit's
normalised squared error across the car (x-NEES, 1 dof; about 1 when honest).
"""
from __future__ import annotations

import argparse
import math

import numpy as np

from wsn_fusion_ros.filter.live import LiveFusion
from wsn_fusion_ros.filter.registration import INSIDE
from wsn_fusion_ros.params import build_config
from wsn_fusion_ros.sim.tram import DOORS, INTERIOR, TRAM_ANCHORS, ZONES
from wsn_fusion_ros.sim.uwb import Standing, UwbErrors, draw_ranges

TAG = "tag_1"


def config(link_sigma: float | None = None):
    """The tram_stop car's anchors and zones, one tag, the given floor (None: the default)."""
    floor = {} if link_sigma is None else {"registration.standing_link_sigma": link_sigma}
    return build_config({
        "tag_ids": [TAG], "range_sigma": 0.15,
        **{f"anchors.{k}": list(v) for k, v in TRAM_ANCHORS.items()},
        **{f"registration.zones.{k}": v for k, v in ZONES.items()},
        "registration.interior": list(INTERIOR), "registration.doors": list(DOORS), **floor},
        require_camera=False)


def passenger(settings, seed: int, seconds: float) -> tuple[bool, float, list[float]]:
    """(registered on the wrong side, first determination s or nan, the fit's x-NEES samples)."""
    rng = np.random.default_rng(1000 + seed)
    x = rng.uniform(0.2, 0.6) if rng.random() < 0.5 else rng.uniform(2.05, 2.45)
    spot = np.array([x, rng.uniform(2.0, 28.0)])
    carrier = Standing(spot, rng.uniform(-math.pi, math.pi))
    ranges, _ = draw_ranges(UwbErrors(epoch_rate=30.0 / 8), settings.anchors, carrier,
                            settings.tag_height, seconds, 0.0, rng)
    fusion = LiveFusion(settings, None, reorder_window=0.0, time_jump=math.inf)
    fit, wrong, first, nees = fusion.standing[TAG], False, math.nan, []
    for m in ranges:
        fusion.add_range(TAG, m, m.stamp)
        if (estimate := fit.estimate(m.stamp)) is not None:
            nees.append((estimate[0][0] - spot[0])**2 / estimate[1][0, 0])
        for transition in fusion.registration.take():
            if transition.filter == "wsn":
                first = transition.stamp if math.isnan(first) else first
                wrong |= transition.state != INSIDE
    return wrong, first, nees


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--passengers", type=int, default=100)
    parser.add_argument("--seconds", type=float, default=40.0)
    args = parser.parse_args()
    default = config().registration.standing_link_sigma
    print("## Standing passengers near the walls (registration, real-UWB errors)\n")
    print(f"`python bench/bench_standing_passengers.py`: {args.passengers} passengers standing "
          f"{args.seconds:g} s 0.2-0.6 m inside a wall of the tram car, `sim.uwb` range errors, "
          "WSN-only.\n")
    print("| standing_link_sigma | wrong side | no determination | first determination, median "
          "| fit x-NEES (1 dof) |")
    print("|---|---|---|---|---|")
    for link_sigma in (default, 0.0):
        results = [passenger(config(link_sigma), k, args.seconds) for k in range(args.passengers)]
        wrong = sum(r[0] for r in results)
        firsts = np.array([r[1] for r in results])
        nees = np.mean([np.mean(r[2]) for r in results if r[2]])
        label = f"{link_sigma:g} m" + (" (default)" if link_sigma == default else "")
        print(f"| {label} | {wrong} of {args.passengers} | {int(np.isnan(firsts).sum())} | "
              f"{np.nanmedian(firsts):.1f} s | {nees:.2f} |")


if __name__ == "__main__":
    main()
