"""Sites unlike the paper's hallway (issue 25): the radio half with range errors as real UWB has
them, no range judged by where the anchors are, and a range model that costs no accuracy."""
import dataclasses
import sys
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from wsn_fusion_ros.evaluation import load_bag
from wsn_fusion_ros.filter.error_states import BIAS, OWN, SHARED
from wsn_fusion_ros.filter.range_errors import CorrelationLearner, error_weights
from wsn_fusion_ros.sim import simulate as simulate_cli
from wsn_fusion_ros.sim.deployments import CORRIDOR_ANCHORS, platform_walls
from wsn_fusion_ros.sim.scenarios import SCENARIOS
from wsn_fusion_ros.sim.uwb import (RANGE_LIMIT, Standing, UwbErrors, body_blocks, draw_ranges,
                                    wall_excess)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
from deployment_matrix import (RANGE_ERRORS_OFF, learned_biases, run_data,  # noqa: E402
                               simulated, true_biases, wsn_only)


SITES = ("corridor", "platform", "sparse")


@lru_cache(maxsize=None)
def site(name: str):
    """Seed 1 of a site: params, run, WSN-only metrics at the defaults and with range_errors off."""
    flat, run = simulated(name, 1)
    data = run_data(run)
    return flat, run, wsn_only(flat, data), wsn_only(flat, data, RANGE_ERRORS_OFF)


@pytest.mark.parametrize("name", SITES)
def test_the_default_range_model_costs_no_accuracy_on_a_new_site(name):
    _, _, default, off = site(name)
    assert default["rmse_2d"] <= 1.02 * off["rmse_2d"]
    assert default["nees_mean"] <= 4.0 < off["nees_mean"] / 2.5  # honest, the white model is not


@pytest.mark.parametrize("name", SITES)
def test_no_range_is_rejected_by_where_the_anchors_are(name):
    _, _, default, _ = site(name)
    assert "implausible" not in default["rejected"] and "out_of_limits" not in default["rejected"]


def test_the_corridor_tag_50_m_from_a_2_m_cluster_is_tracked_honestly():
    flat, run, default, _ = site("corridor")
    far = max(np.hypot(x - 1.0, y - 0.9) for _, x, y, _ in run.truth["tag_1"])
    assert far > 50.0
    assert default["rmse_2d"] < 2.0 and default["nees_mean"] <= 4.0
    given = wsn_only(flat, run_data(run, true_biases(run)), {"range_errors.bias": "none"})
    assert default["rmse_2d"] <= 1.05 * given["rmse_2d"]


def test_per_anchor_biases_about_a_common_part_learn_what_the_anchors_differ_by():
    """The sparse site with anchors whose own delays differ by 0.15 m (sim.uwb bias_spread):
    biases per anchor about a common part learn the differences, which a common bias cannot."""
    scenario = SCENARIOS["sparse"](1)
    scenario = dataclasses.replace(scenario, uwb=dataclasses.replace(scenario.uwb,
                                                                     bias_spread=0.15))
    flat, run = simulated(scenario)
    data = run_data(run)
    truth, learned = true_biases(run)["tag_1"], learned_biases(flat, data, spread=0.15)["tag_1"]
    differences = np.array([truth[a] - learned[a] for a in truth])
    spread = np.array(list(truth.values()))
    assert np.std(differences) < 0.5 * np.std(spread)
    common = wsn_only(flat, data)
    per_anchor = wsn_only(flat, data, {"range_errors.bias": "per_anchor",
                                       "range_errors.bias_spread": 0.15})
    assert per_anchor["rmse_2d"] < 0.85 * common["rmse_2d"] and per_anchor["nees_mean"] <= 4.0


def test_anchors_in_a_far_cluster_share_their_correlated_error_anchors_around_do_not():
    kinds = np.array([BIAS, SHARED, OWN])
    cluster = np.array(list(CORRIDOR_ANCHORS.values()))
    far = error_weights(np.array([50.0, 1.0]), cluster, 0, kinds, 1.0)
    assert far[0] == 1.0 and far[1] > 0.99 and far[2] < 0.15
    around = np.array([[-5.0, 0.0, 1.0], [5.0, 0.0, 1.0], [0.0, -5.0, 1.0], [0.0, 5.0, 1.0]])
    centre = error_weights(np.array([0.0, 0.0]), around, 2, kinds, 1.0)
    assert centre[1] < 1e-9 and centre[2] == pytest.approx(1.0)
    weights = error_weights(np.array([3.0, 0.5]), around, 1, kinds, 1.0)
    assert weights[1] ** 2 + weights[2] ** 2 == pytest.approx(1.0)  # the error's size kept


def test_correlated_errors_grow_only_while_the_innovations_are_not_white():
    rng = np.random.default_rng(1)
    learner = CorrelationLearner(5.0, 15.0, 3)
    white, lasting, unseen = range(3)
    error = 0.0
    for k in range(3000):
        stamp = 0.03 * k
        error = 0.95 * error + np.sqrt(1 - 0.95**2) * rng.normal()
        learner.learn(white, stamp, float(rng.normal()), 1.0)
        learner.learn(lasting, stamp, error, 1.0)  # a wall on this anchor's path
    assert learner.scale(white) < 1.5 and learner.scale(lasting) == pytest.approx(10.0)
    assert learner.scale(unseen) == 1.0 and learner.shared_scale() > 1.5


def test_white_innovations_of_a_few_ranges_a_second_do_not_grow_the_correlated_errors():
    # eight anchors ranged round-robin at 30 Hz (the tram's 3.75 Hz per anchor): each anchor's
    # average has ~37 products in its 5 s memory and scatters by +-0.16; exp(15 x average) of
    # that scatter alone made the variance factor 3.3 on the mean, 10 on 16 % of the ranges
    rng = np.random.default_rng(3)
    learner = CorrelationLearner(5.0, 15.0, 8)
    scales = []
    for k in range(8 * 3000):
        anchor = k % 8
        learner.learn(anchor, k / 30.0, float(rng.normal()), 1.0)
        if k > 8 * 150:
            scales.append(learner.scale(anchor))
    assert np.mean(scales) < 1.5 and np.mean(np.array(scales) >= 10.0) < 0.03
    assert learner.spread[0] == pytest.approx(0.0267, rel=0.05)  # alpha / (2 - alpha)


def test_uwb_ranges_have_a_bias_per_link_gaps_and_the_radios_limits():
    rng = np.random.default_rng(2)
    ranges, biases = draw_ranges(UwbErrors(), CORRIDOR_ANCHORS, Standing((20.0, 1.0), 0.0), 1.0,
                                 120.0, 0.0, rng)
    assert all(0.07 <= b <= 0.33 for b in biases.values())
    assert all(m.max_range == RANGE_LIMIT and m.min_range == 0.0 for m in ranges)
    stamps = np.array(sorted(m.stamp for m in ranges))
    assert 0.5 < np.max(np.diff(stamps)) <= 1.5 + 0.2  # gaps in the ranging
    assert len(ranges) < 120 * 9 * 4  # dropouts and gaps
    for anchor, bias in biases.items():
        true = np.linalg.norm(np.array([20.0, 1.0, 1.0]) - CORRIDOR_ANCHORS[anchor])
        errors = [m.distance - true for m in ranges if m.anchor_id == anchor]
        assert np.median(errors) > bias - 0.05  # multipath only lengthens


def test_nlos_by_the_carriers_body_and_the_vehicles_walls():
    tag, anchor = np.array([0.0, 0.0]), np.array([10.0, 0.0, 2.0])
    assert body_blocks(tag, np.array([0.15, 0.0]), anchor)  # the body between
    assert not body_blocks(tag, np.array([-0.15, 0.0]), anchor)  # the body behind
    walls = platform_walls()
    assert wall_excess(walls, np.array([-2.0, -20.0]), np.array([1.0, 5.0, 2.0])) > 0.0
    assert wall_excess(walls, np.array([-0.5, 6.0]), np.array([1.0, 6.0, 2.0])) == 0.0  # door


def test_simulate_writes_any_scenario_with_real_uwb_errors(tmp_path):
    bag = tmp_path / "hallway_uwb"
    assert simulate_cli.main(["--scenario", "hallway_away", "--range-errors", "uwb",
                              "--output", str(bag)]) == 0
    data = load_bag(bag, ["tag_1"])
    white = load_bag(ROOT / "bags" / "hallway_away", ["tag_1"])
    assert data.ranges["tag_1"] and data.ranges["tag_1"][0].max_range == RANGE_LIMIT
    anchors = {m.anchor_id for m in data.ranges["tag_1"][:5]}
    assert len(anchors) == 5  # an epoch ranges every anchor, not one anchor in turn
    assert [m.distance for m in data.ranges["tag_1"][:20]] != [
        m.distance for m in white.ranges["tag_1"][:20]]


@pytest.mark.parametrize("limits", [[5.0, 1.0], [-1.0, 10.0], [2.0, 2.0]])
def test_bad_range_limits_are_a_one_line_error_naming_the_parameter(limits):
    from wsn_fusion_ros.params import ParamError, build_config
    with pytest.raises(ParamError, match=r"^range_limits: must be \[0, 0\] or \[min, max\]"):
        build_config({**{f"anchors.{k}": list(v) for k, v in CORRIDOR_ANCHORS.items()},
                      "camera.enabled": False, "range_limits": limits})
