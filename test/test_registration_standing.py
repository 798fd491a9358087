"""Registration of a tag standing still (module standing): the zero-velocity fit beside the
moving filter, in the tram car's geometry (anchors alternating walls, weak across the car)."""
import math

import numpy as np
import pytest

from wsn_fusion_ros.filter.live import LiveFusion
from wsn_fusion_ros.filter.motion import position, position_covariance
from wsn_fusion_ros.filter.registration import INSIDE, inside_probability
from wsn_fusion_ros.filter.standing import StandingFit
from wsn_fusion_ros.filter.tracker import RangeMeasurement, TagTracker
from wsn_fusion_ros.params import ParamError, build_config
from wsn_fusion_ros.sim.tram import DOORS, INTERIOR, TRAM_ANCHORS, ZONES
from wsn_fusion_ros.sim.uwb import Standing, UwbErrors, draw_ranges

SIGMA = 0.45  # the tram scene's ranges: 30 Hz over the eight anchors in turn, 5 % multipath
SETTLED_S = 6.5  # s: the fit starts min_s (3 s) after the moving filter and holds min_s later


def _flat(**registration):
    flat = {"tag_ids": ["tag_1"], "range_sigma": SIGMA,
            **{f"anchors.{k}": list(v) for k, v in TRAM_ANCHORS.items()},
            **{f"registration.zones.{k}": v for k, v in ZONES.items()},
            "registration.interior": list(INTERIOR), "registration.doors": list(DOORS)}
    flat.update({f"registration.{k}": v for k, v in registration.items()})
    return flat


def _ranges(path, duration, seed, rate=30.0):
    """Ranges of a tag at path(t) (x, y), like the tram scene draws them."""
    rng = np.random.default_rng(seed)
    names = sorted(TRAM_ANCHORS)
    for k, t in enumerate(np.arange(0.0, duration, 1.0 / rate)):
        anchor = names[k % len(names)]
        x, y = path(t)
        distance = math.dist((x, y, 1.0), TRAM_ANCHORS[anchor]) + rng.normal(0.0, SIGMA)
        if rng.random() < 0.05:
            distance += rng.uniform(0.5, 3.0)
        yield RangeMeasurement(float(t), anchor, abs(distance), SIGMA**2)


def _run(path, duration, seed, **registration):
    """Feed the ranges through the live loop; (transitions, per range from SETTLED_S on: whether the
    fit holds, P(inside) of the moving filter and of the fit, the fit)."""
    config = build_config(_flat(**registration), require_camera=False)
    fusion = LiveFusion(config, None, reorder_window=0.0, time_jump=math.inf)
    fit = fusion.standing.get("tag_1")
    polygons = config.registration.interior_polygons
    standing, moving_p, fit_p = [], [], []
    for m in _ranges(path, duration, seed):
        fusion.add_range("tag_1", m, m.stamp)
        if m.stamp < SETTLED_S:
            continue
        tracker = fusion.wsn["tag_1"]
        moving_p.append(inside_probability(position(tracker.x), position_covariance(tracker.P),
                                           polygons))
        estimate = fit.estimate(m.stamp) if fit is not None else None
        standing.append(estimate is not None)
        fit_p.append(inside_probability(*estimate, polygons) if estimate else math.nan)
    return fusion.registration.take(), standing, moving_p, fit_p, fit


def _first_inside(transitions, filter_name="wsn"):
    return next((t.stamp for t in transitions if t.filter == filter_name and t.state == INSIDE),
                None)


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_a_passenger_standing_in_the_corner_is_registered_inside_within_seconds(seed):
    """0.6 m inside the car's wall beside anchor_1, where the car's width is weakly observed:
    the moving filter's P(inside) hovers about 0.7 (its sigma_x stays 0.5-0.7 m), the fit's
    averages the ranges and is surer (0.84-0.99: its floor for lasting link errors, which these
    white ranges do not have, keeps it below 1; without the floor 0.91-1.0 and inside by 10 s,
    with it by 6.1-12.7 s)."""
    spot = (0.6, 1.04)
    transitions, standing, moving_p, fit_p, fit = _run(lambda t: spot, 20.0, seed)
    assert all(standing)  # from SETTLED_S on the test holds
    assert np.median(fit_p) > 0.8 and np.median(fit_p) > np.median(moving_p) + 0.1
    assert fit.estimate(20.0)[0] == pytest.approx(spot, abs=0.3)
    assert _first_inside(transitions) < 13.0
    assert [t.state for t in transitions] == [INSIDE, INSIDE]  # wsn, fused: no toggle
    _, _, _, _, off = _run(lambda t: spot, 6.0, seed, standing_alarm=0.0)
    assert off is None  # 0: off


def test_the_fit_covariance_is_the_batch_least_squares_information():
    """Noise-free ranges, no random walk, no range error states: after many ranges the fit's
    covariance is (P0^-1 + sum h h^T / r)^-1 at the true position, and its mean the truth less
    what the prior still pulls."""
    off = {"range_errors.bias": "none", "range_errors.correlated_sigma": 0.0,
           "range_errors.noise_window": 0}
    moving = TagTracker(build_config({**_flat(), **off}, require_camera=False), None)
    fit = StandingFit(walk=1e-12, alarm=1e9, min_s=0.0)
    truth = np.array([0.8, 6.0])
    p0 = np.diag([0.5, 0.3])
    moving.x, moving.stamp = np.array([1.1, 0.4, 5.8, -0.2]), 0.0  # just started: the fit
    moving.P = np.diag([0.5, 0.2, 0.3, 0.2])  # starts from it, velocity zeroed
    fit.add_range(RangeMeasurement(0.0, "anchor_1", 1.0, 0.2), moving)
    information = np.linalg.inv(p0)
    names = sorted(TRAM_ANCHORS)
    for k in range(1, 400):
        a = np.asarray(TRAM_ANCHORS[names[k % 8]])
        r = math.dist((*truth, 1.0), a)
        m = RangeMeasurement(k / 30, names[k % 8], r, 0.2)
        moving.add_range(m)
        fit.add_range(m, moving)
        h = (truth - a[:2]) / r
        information += np.outer(h, h) / 0.2
    mean, cov = fit.estimate(400 / 30)
    assert cov == pytest.approx(np.linalg.inv(information), rel=0.02, abs=0.02 * cov[0, 0])
    pulled = truth + np.linalg.inv(information) @ np.linalg.inv(p0) @ [0.3, -0.2]  # by the prior
    assert mean == pytest.approx(pulled, abs=1e-3)


@pytest.mark.parametrize("seed", [1, 2])
def test_the_fit_holds_for_a_passenger_standing_among_real_uwb_range_errors(seed):
    """Ranges as real UWB has them (module sim.uwb: biases, errors correlated over seconds, the
    body in the way): the fit carries the moving filter's range error states, so the test weighs
    the motion models only and a standing passenger stays standing (a fit that counted the
    correlated errors as white noise held 0-3 % of the time here; now 74-100 %), closer to the
    truth than the moving filter."""
    rng = np.random.default_rng(seed)
    config = build_config(_flat(), require_camera=False)
    spot = np.array([2.3, 22.4])
    ranges, _ = draw_ranges(UwbErrors(epoch_rate=30.0 / 8), config.anchors, Standing(spot, 1.0),
                            config.tag_height, 30.0, 0.0, rng)
    fusion = LiveFusion(config, None, reorder_window=0.0, time_jump=math.inf)
    fit = fusion.standing["tag_1"]
    held, fit_errors, moving_errors = [], [], []
    for m in ranges:
        fusion.add_range("tag_1", m, m.stamp)
        if m.stamp < SETTLED_S:
            continue
        estimate = fit.estimate(m.stamp)
        held.append(estimate is not None)
        if estimate is not None:
            fit_errors.append(np.linalg.norm(estimate[0] - spot))
            moving_errors.append(np.linalg.norm(position(fusion.wsn["tag_1"].x) - spot))
    assert np.mean(held) > 0.7
    assert np.sqrt(np.mean(np.square(fit_errors))) < np.sqrt(np.mean(np.square(moving_errors)))


def _fit_x_nees(link_sigma, passengers=8):
    """Mean over the stand of the fit's normalised squared error across the car (1 dof), for
    passengers standing 0.2-0.6 m inside either wall among real-UWB errors, the body in the way."""
    config = build_config(_flat(standing_link_sigma=link_sigma), require_camera=False)
    means = []
    for seed in range(passengers):
        rng = np.random.default_rng(seed)
        x = rng.uniform(0.2, 0.6) if seed % 2 else rng.uniform(2.05, 2.45)
        spot = np.array([x, rng.uniform(2.0, 28.0)])
        ranges, _ = draw_ranges(UwbErrors(epoch_rate=30.0 / 8), config.anchors,
                                Standing(spot, rng.uniform(-3.0, 3.0)), config.tag_height, 20.0,
                                0.0, rng)
        fusion = LiveFusion(config, None, reorder_window=0.0, time_jump=math.inf)
        fit, nees = fusion.standing["tag_1"], []
        for m in ranges:
            fusion.add_range("tag_1", m, m.stamp)
            if (estimate := fit.estimate(m.stamp)) is not None:
                nees.append((estimate[0][0] - spot[0])**2 / estimate[1][0, 0])
        means.append(np.mean(nees))
    return float(np.mean(means))


def test_the_fit_keeps_a_floor_for_link_errors_that_last_the_whole_stand():
    """The body's shadow and obstacles lengthen some links for as long as the passenger stands:
    averaging cannot remove them and they move the fit across the car. Without the floor the
    fit believed itself 3x too much (x-NEES 3.4 here, one passenger 17.7); with it the
    covariance is honest (1.2)."""
    honest, without = _fit_x_nees(0.1), _fit_x_nees(0.0)
    assert honest < 1.5 and honest < 0.5 * without


def test_a_walking_tag_is_not_treated_as_standing():
    """Walking along the car (y 2 -> 26 m at 1.1 m/s, 0.8 m inside the wall): the test raises
    its alarm again and again and the fit never runs min_s without one."""
    transitions, standing, _, _, _ = _run(lambda t: (0.8, 2.0 + 1.1 * min(t, 21.8)), 21.8, 4)
    assert not any(standing)
    assert [t.state for t in transitions if t.filter == "wsn"] == [INSIDE]


def test_a_passenger_who_stood_then_alights_is_registered_outside_in_time():
    """Standing 8 s at (1.2, 3.75) in front of door 1, then out through it at 1.1 m/s: the
    alarm hands the decision back to the moving filter before the door line, as without the
    fit (no more than 0.3 s later)."""
    def path(t):
        return (1.2 - 1.1 * max(t - 8.0, 0.0), 3.75) if t < 10.0 else (1.2 - 2.2, 3.75 - (t - 10))

    latencies = {}
    crossing = 8.0 + 1.2 / 1.1
    for fit, settings in (("default", {}), ("off", {"standing_alarm": 0.0})):
        transitions, _, _, _, _ = _run(path, 14.0, 5, **settings)
        out = [t.stamp for t in transitions if t.filter == "wsn" and t.event == "alighted"]
        assert len(out) == 1
        latencies[fit] = out[0] - crossing
    assert latencies["default"] < 2.5 and latencies["default"] <= latencies["off"] + 0.3


@pytest.mark.parametrize("name, value, message", [
    ("standing_alarm", -1.0, "registration.standing_alarm: must be >= 0"),
    ("standing_walk", 0.0, "registration.standing_walk: must be > 0"),
    ("standing_min_s", -0.5, "registration.standing_min_s: must be >= 0"),
    ("standing_link_sigma", -0.1, "registration.standing_link_sigma: must be >= 0"),
])
def test_bad_standing_parameters_are_one_line_errors(name, value, message):
    with pytest.raises(ParamError) as error:
        build_config(_flat(**{name: value}), require_camera=False)
    assert str(error.value).startswith(message) and "\n" not in str(error.value)


def test_paper_mode_has_no_standing_fit():
    config = build_config({**_flat(), "mode": "paper"}, require_camera=False)
    assert LiveFusion(config, None, 0.0, math.inf).standing == {}
