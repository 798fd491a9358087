"""The deployment matrix: the WSN-only filter on every site we have, at the node defaults and
with the range error model off (white noise as given), scored against the truth.

Sites: the bundled bags, the real-UWB deployments simulated (module sim.deployments: corridor,
platform, sparse; any seed), and the LIAS-CUHKSZ recordings (fast, mid; tags 0-2) where
../shared/data is present. Used by bench_deployments.py and the deployment tests.
"""
from __future__ import annotations

import dataclasses
import tempfile
from collections import Counter
from pathlib import Path
from typing import Iterator, Mapping

from wsn_fusion_ros.evaluation import BagData, load_bag, metrics, run_fusion
from wsn_fusion_ros.params import NODE_NAME, build_config, flatten, load_params_file
from wsn_fusion_ros.sim.scenarios import SCENARIOS
from wsn_fusion_ros.sim.simulate import scenario_params
from wsn_fusion_ros.sim.simulation import Scenario, SimulatedRun, simulate

ROOT = Path(__file__).resolve().parents[1]
BUNDLED = ("hallway_away", "hallway_towards", "hallway_tilted", "hallway_two_people",
           "hallway_two_cameras", "car", "crowd", "corridor", "platform", "sparse")
RANGE_ERRORS_OFF = {"range_errors.bias": "none", "range_errors.correlated_sigma": 0.0,
                    "range_errors.noise_window": 0, "range_errors.excess_huber_k": 0.0}
SETTINGS = {"default": {}, "off": RANGE_ERRORS_OFF}
LEARNED_SPREAD = 0.03  # m: sim.uwb's spread of the anchors' own delays


def wsn_only(flat: Mapping, data: BagData, overrides: Mapping | None = None) -> dict:
    """WSN-only metrics (averaged over tags), the ranges and the rejected ranges by reason."""
    config = build_config({**flat, **(overrides or {}), "camera.enabled": False},
                          require_camera=False)
    series, counts = run_fusion(config, {}, data)
    per_tag = [metrics(series[tag]["wsn"], data.truth[tag]) for tag in config.tag_ids]
    total = sum(counts.values(), Counter())
    mean = {key: sum(m[key] for m in per_tag) / len(per_tag) for key in ("rmse_2d", "nees_mean")}
    return {**mean, "ranges": sum(len(r) for r in data.ranges.values()),
            "rejected": {k.split(".", 1)[1]: v for k, v in sorted(total.items())
                         if k.startswith("rejected_ranges.")}}


def simulated(name: str | Scenario, seed: int = 1) -> tuple[dict, SimulatedRun]:
    """A scenario's flat params and its run, drawn in process (`name`: a scenario's name, then
    `seed`, or the Scenario itself)."""
    scenario = SCENARIOS[name](seed) if isinstance(name, str) else name
    flat = flatten(scenario_params(scenario)[NODE_NAME]["ros__parameters"])
    return flat, simulate(scenario)


def run_data(run: SimulatedRun, biases: Mapping[str, Mapping[str, float]] | None = None
             ) -> BagData:
    """A simulated run as evaluate reads it from a bag; with `biases` ({tag: {anchor: m}}) each
    range less its link's bias (a filter given the biases, with bias states off)."""
    ranges = {tag: [dataclasses.replace(m, distance=m.distance - (biases or {}).get(tag, {})
                                        .get(m.anchor_id, 0.0)) for m in ms]
              for tag, ms in run.ranges.items()}
    truth = {tag: [(t, x, y) for t, x, y, _ in rows] for tag, rows in run.truth.items()}
    return BagData(ranges=ranges, truth=truth)


def true_biases(run: SimulatedRun, mean: bool = False) -> dict[str, dict[str, float]]:
    """Each link's true bias, or with `mean` the mean of its tag's links (the part a common
    bias state can learn)."""
    return {tag: ({anchor: sum(links.values()) / len(links) for anchor in links} if mean
                  else dict(links)) for tag, links in run.range_biases.items()}


def learned_biases(flat: Mapping, data: BagData, spread: float = LEARNED_SPREAD
                   ) -> dict[str, dict[str, float]]:
    """Each link's bias as the run itself tells it: the WSN-only filter's last estimate with a
    bias state per anchor (prior: a common part and a `spread`, m). A bias is constant, so its
    last estimate has seen every range (it is also the smoothed one)."""
    config = build_config({**flat, "camera.enabled": False, "range_errors.bias": "per_anchor",
                           "range_errors.bias_spread": spread}, require_camera=False)
    learned: dict = {}
    run_fusion(config, {}, data, range_errors=learned)
    return {tag: {anchor: values["bias_m"] for anchor, values in filters["wsn"].items()}
            for tag, filters in learned.items()}


def sites(include_lias: bool = True) -> Iterator[tuple[str, dict, BagData]]:
    """(site, flat params, data) of every row: bundled bags, then LIAS where present."""
    for name in BUNDLED:
        flat = load_params_file(ROOT / "bags" / f"{name}.yaml")
        config = build_config(flat, require_camera=False)
        yield name, flat, load_bag(ROOT / "bags" / name, config.tag_ids)
    if include_lias:
        yield from lias_sites()


def lias_sites() -> Iterator[tuple[str, dict, BagData]]:
    """The LIAS-CUHKSZ runs fast and mid of each of its three tags (skipped without the data)."""
    from lias_to_bag import DATA, convert
    if not DATA.is_dir():
        return
    with tempfile.TemporaryDirectory() as tmp:
        for tag in range(3):
            for run in ("fast", "mid"):
                bag = Path(tmp) / f"lias_{run}_{tag}"
                flat = load_params_file(convert(run, tag, bag))
                yield f"LIAS {run} tag {tag}", flat, load_bag(bag, [f"tag_{tag}"])
