"""Range errors learned online (module range_errors): known biases and noise are found, unbiased
ranges keep their results, and the covariance stays honest."""
from pathlib import Path

import numpy as np
import pytest

from wsn_fusion_ros.evaluate import evaluate
from wsn_fusion_ros.filter import ekf, motion
from wsn_fusion_ros.filter.error_states import NO_COLUMNS, ErrorStates
from wsn_fusion_ros.filter.tracker import RangeMeasurement, TagTracker, _range_step
from wsn_fusion_ros.fusion_node import _range_error_values
from wsn_fusion_ros.params import ParamError, build_config

ROOT = Path(__file__).resolve().parents[1]
NONE = motion.NO_ERROR_STATES
ALL = np.ones(motion.STATE_DIM)  # every state takes its full gain
ANCHORS = {"a0": (0.0, 0.0, 2.0), "a1": (8.0, 0.0, 2.0), "a2": (8.0, 8.0, 2.0),
           "a3": (0.0, 8.0, 2.0), "a4": (4.0, 0.0, 2.5), "a5": (0.0, 4.0, 2.5)}
TAG_HEIGHT = 1.0


def config(**settings):
    return build_config({**{f"anchors.{k}": list(v) for k, v in ANCHORS.items()},
                         "camera.enabled": False, "tag_height": TAG_HEIGHT, **settings},
                        require_camera=False)


def walk(seconds: float, biases: dict[str, float], sigma: float, seed: int, rate_hz: float = 60.0,
         excess_fraction: float = 0.0):
    """Ranges of a tag walking a 2.5 m circle at 0.8 m/s, anchors in turn, with a constant bias
    per anchor, white noise and a fraction of ranges 0.3-1.5 m too long (multipath); yields
    (measurement, true position)."""
    rng = np.random.default_rng(seed)
    names = list(ANCHORS)
    for k in range(int(seconds * rate_hz)):
        t = k / rate_hz
        angle = 0.8 / 2.5 * t
        truth = np.array([4.0 + 2.5 * np.cos(angle), 4.0 + 2.5 * np.sin(angle)])
        anchor = names[k % len(names)]
        distance = np.linalg.norm(np.append(truth, TAG_HEIGHT) - ANCHORS[anchor])
        measured = distance + biases.get(anchor, 0.0) + rng.normal(0.0, sigma)
        if rng.random() < excess_fraction:
            measured += rng.uniform(0.3, 1.5)
        yield RangeMeasurement(t, anchor, float(measured), 0.0), truth


def run(tracker: TagTracker, ranges) -> float:
    """Feed the ranges; mean position NEES (2 dof) over the second half."""
    nees = []
    ranges = list(ranges)
    for i, (m, truth) in enumerate(ranges):
        estimate = tracker.add_range(m)
        if estimate is not None and i > len(ranges) // 2:
            error = estimate.x[[0, 2]] - truth
            nees.append(error @ np.linalg.solve(estimate.P[np.ix_([0, 2], [0, 2])], error))
    return float(np.mean(nees))


def test_predict_with_error_states_is_the_dense_f_p_ft_plus_q():
    errors = ErrorStates(config(**{"range_errors.bias_walk": 0.02}).range_errors, ANCHORS)
    n = motion.STATE_DIM + errors.dim
    rng = np.random.default_rng(4)
    a = rng.normal(size=(n, n))
    x, P, dt, q = rng.normal(size=n), a @ a.T + np.eye(n), 0.07, 0.5
    F, Q = np.eye(n), np.zeros((n, n))
    F[:4, :4], Q[:4, :4] = motion.transition_matrix(dt), motion.process_noise(dt, q)
    for k in range(errors.dim):
        rate, noise = errors.decay[k], errors.noise[k]
        phi = np.exp(-rate * dt)
        F[4 + k, 4 + k] = phi
        Q[4 + k, 4 + k] = noise * (1 - phi**2) if rate > 0 else noise * dt
    x_new, P_new = motion.predict(x, P, dt, q, errors.decay, errors.noise)
    assert np.allclose(x_new, F @ x) and np.allclose(P_new, F @ P @ F.T + Q)


def test_predicting_several_filters_at_once_is_predicting_each():
    """motion.predict_each (a camera frame predicts every tag in one call) row by row against
    motion.predict, each filter from its own stamp; one already past the frame stays."""
    errors = ErrorStates(config().range_errors, ANCHORS, lever_sigma=0.07)
    n = motion.STATE_DIM + errors.dim
    rng = np.random.default_rng(6)
    a = rng.normal(size=(3, n, n))
    states, covariances = rng.normal(size=(3, n)), a @ a.transpose(0, 2, 1) + np.eye(n)
    stamps = np.array([10.2, 9.95, 9.7])
    noises = errors.noise * np.array([1.0, 2.0, 3.0])[:, None]  # each filter its own
    reached, *together = motion.predict_each(stamps, states, covariances, 10.0, 0.5,
                                             errors.decay, noises)
    np.testing.assert_array_equal(reached, [10.2, 10.0, 10.0])
    for k, dt in enumerate((0.0, 10.0 - 9.95, 10.0 - 9.7)):
        x, P = motion.predict(states[k], covariances[k], dt, 0.5, errors.decay, noises[k])
        assert np.array_equal(together[0][k], x) and np.array_equal(together[1][k], P)
    np.testing.assert_array_equal(together[0][0], states[0])
    assert not np.allclose(together[1][1], together[1][2])


def test_scalar_joseph_update_is_the_dense_joseph_form():
    rng = np.random.default_rng(5)
    n = 13
    a = rng.normal(size=(n, n))
    x, P, h, r = rng.normal(size=n), a @ a.T + np.eye(n), rng.normal(size=n), 0.3
    K = P @ h / (h @ P @ h + r)
    I_KH = np.eye(n) - np.outer(K, h)
    x_new, P_new = ekf.update_scalar(x, P, 0.4, h, r)
    assert np.allclose(x_new, x + 0.4 * K)
    assert np.allclose(P_new, I_KH @ P @ I_KH.T + r * np.outer(K, K)) and np.array_equal(P_new, P_new.T)


def test_a_partial_update_moves_each_state_by_its_share_of_the_gain_with_an_exact_covariance():
    rng = np.random.default_rng(7)
    n = 9
    a = rng.normal(size=(n, n))
    x, P, h, r = rng.normal(size=n), a @ a.T + np.eye(n), rng.normal(size=n), 0.3
    share = np.ones(n)
    share[[4, 6]] = 0.2, 0.0  # a bias learning slowly, one not at all (a consider state)
    K = share * (P @ h) / (h @ P @ h + r)
    I_KH = np.eye(n) - np.outer(K, h)
    x_new, P_new, accepted = ekf.joseph_scalar_shared(x, P, 0.4, h, r, 0.0, share)
    assert accepted and np.allclose(x_new, x + 0.4 * K)
    assert np.allclose(P_new, I_KH @ P @ I_KH.T + r * np.outer(K, K))
    assert x_new[6] == x[6] and P_new[6, 6] == pytest.approx(P[6, 6])
    full = ekf.update_scalar(x, P, 0.4, h, r)
    assert np.trace(P_new) > np.trace(full[1])  # what was not learned stays uncertain


def test_only_the_bias_states_take_a_share_of_the_gain():
    errors = ErrorStates(config(**{"range_errors.bias": "per_anchor",
                                   "range_errors.bias_gain": 0.3}).range_errors, ANCHORS)
    bias_columns = [errors.columns[row][errors.kinds[row] == 0][0] for row in range(len(ANCHORS))]
    assert np.all(errors.gain_share[bias_columns] == 0.3)
    others = np.setdiff1d(np.arange(len(errors.gain_share)), bias_columns)
    assert len(others) == motion.STATE_DIM + errors.dim - len(ANCHORS)
    assert np.all(errors.gain_share[others] == 1.0)


@pytest.mark.parametrize("share", [0.0, 1.5])
def test_a_bias_gain_outside_0_1_is_a_one_line_error(share):
    with pytest.raises(ParamError, match=r"^range_errors.bias_gain: must be in \(0, 1\]"):
        config(**{"range_errors.bias_gain": share})


def test_a_common_bias_is_learned_and_keeps_the_covariance_honest():
    biased = {anchor: 0.2 for anchor in ANCHORS}
    learning = TagTracker(config(), None)
    nees = run(learning, walk(60.0, biased, 0.05, seed=1))
    bias, sigma = learning.bias("a0")
    assert bias == pytest.approx(0.2, abs=0.03) and sigma < 0.03
    white = TagTracker(config(**{"range_errors.bias": "none", "range_errors.correlated_sigma": 0.0,
                                 "range_errors.noise_window": 0, "range_sigma": 0.05}), None)
    assert nees < 3.0 < 10.0 < run(white, walk(60.0, biased, 0.05, seed=1))


def test_per_anchor_biases_are_learned_within_5_cm():
    biases = dict(zip(ANCHORS, (0.05, 0.3, 0.15, 0.25, 0.1, 0.2)))
    tracker = TagTracker(config(**{"range_errors.bias": "per_anchor",
                                   "range_errors.bias_sigma": 0.3}), None)
    run(tracker, walk(120.0, biases, 0.05, seed=2))
    learned = tracker.range_errors()
    for anchor, truth in biases.items():
        assert learned[anchor]["bias_m"] == pytest.approx(truth, abs=0.05), anchor


def test_per_anchor_biases_with_a_spread_share_a_common_part_in_their_prior():
    def prior(**settings):
        errors = ErrorStates(config(**settings).range_errors, ANCHORS)
        return errors, [column - motion.STATE_DIM for column in errors.bias_column.values()]
    errors, biases = prior(**{"range_errors.bias": "per_anchor", "range_errors.bias_sigma": 0.4,
                              "range_errors.bias_spread": 0.05})
    block = errors.prior_covariance[np.ix_(biases, biases)]
    assert np.allclose(block, 0.4**2 + 0.05**2 * np.eye(len(ANCHORS)))
    others = np.setdiff1d(np.arange(errors.dim), biases)
    assert np.count_nonzero(errors.prior_covariance[np.ix_(others, biases)]) == 0
    independent, biases = prior(**{"range_errors.bias": "per_anchor",
                                   "range_errors.bias_sigma": 0.4})
    assert np.allclose(independent.prior_covariance, np.diag(np.diag(independent.prior_covariance)))
    tracker = TagTracker(config(**{"range_errors.bias": "per_anchor",
                                   "range_errors.bias_spread": 0.05}), None)
    run(tracker, walk(2.0, {}, 0.05, seed=3))
    start = motion.STATE_DIM + np.array(biases)
    assert tracker.P[start[0], start[1]] > 0.0  # learned together from the first range on


def test_a_bias_spread_needs_per_anchor_biases():
    with pytest.raises(ParamError, match=r"^range_errors.bias_spread: needs range_errors.bias "
                                         r"per_anchor \(got 'common'\)"):
        config(**{"range_errors.bias_spread": 0.05})


def test_the_white_noise_is_learned_from_a_wrong_guess():
    tracker = TagTracker(config(**{"range_sigma": 0.6, "range_errors.bias": "none",
                                   "range_errors.correlated_sigma": 0.0}), None)
    run(tracker, walk(180.0, {}, 0.25, seed=3))  # 1800 ranges per anchor: 6 windows
    for anchor, values in tracker.range_errors().items():
        assert values["noise_sigma_m"] == pytest.approx(0.25, rel=0.2), anchor
    assert _range_error_values(tracker.range_errors())["range_noise_sigma_m.a0"] == \
        f"{tracker.range_errors()['a0']['noise_sigma_m']:.3f}"


def test_unbiased_ranges_keep_their_results_within_5_percent(tmp_path):
    bag, params = ROOT / "bags" / "hallway_away", ROOT / "bags" / "hallway_away.yaml"
    learned = evaluate(bag, params, tmp_path / "learned")
    off = tmp_path / "off.yaml"
    off.write_text(params.read_text().replace(
        "ros__parameters:\n", "ros__parameters:\n    range_errors: {bias: none, "
        "correlated_sigma: 0.0, noise_window: 0, excess_huber_k: 0.0}\n", 1))
    white = evaluate(bag, off, tmp_path / "white")
    for which in ("fused", "wsn"):
        assert learned[which]["rmse_2d"] <= 1.05 * white[which]["rmse_2d"], which
    assert learned["range_errors"]["tag_1"]["wsn"]["anchor_1"]["bias_m"] == pytest.approx(0, abs=0.1)


def test_a_range_too_long_for_its_innovation_gets_the_huber_weight():
    x, P = np.array([2.0, 0.5, 3.0, 0.0]), np.diag([0.04, 0.1, 0.04, 0.1])
    anchor, variance, k = np.array([0.0, 0.0, 2.0]), 0.09, 1.5
    for excess in (-0.5, 0.1, 0.5):  # a short one and one within k sigma: the plain update
        distance = float(np.linalg.norm([2.0, 3.0, -1.0])) + excess
        plain = _range_step(x, P, 0.0, 0.5, NONE, NONE, anchor[None, :], 0, NO_COLUMNS,
                            NO_COLUMNS, ALL, distance, variance, 1.0, 0.0, 0.0)
        robust = _range_step(x, P, 0.0, 0.5, NONE, NONE, anchor[None, :], 0, NO_COLUMNS,
                             NO_COLUMNS, ALL, distance, variance, 1.0, 0.0, k)
        e = plain[3] / np.sqrt(plain[4] + variance)
        if e <= k:
            assert np.array_equal(plain[0], robust[0]) and np.array_equal(plain[1], robust[1])
            continue
        expected = _range_step(x, P, 0.0, 0.5, NONE, NONE, anchor[None, :], 0, NO_COLUMNS,
                               NO_COLUMNS, ALL, distance, variance * e / k, 1.0, 0.0, 0.0)
        assert np.allclose(robust[0], expected[0]) and np.allclose(robust[1], expected[1])
    gated = _range_step(x, P, 0.0, 0.5, NONE, NONE, anchor[None, :], 0, NO_COLUMNS, NO_COLUMNS,
                        ALL, distance + 3.0, variance, 1.0, 10.83, k)
    assert not gated[2]  # the gate judges the unweighted innovation


def test_the_huber_weight_resists_ranges_lengthened_by_multipath():
    def rmse(k: float) -> float:
        tracker = TagTracker(config(**{"range_errors.excess_huber_k": k}), None)
        errors = [tracker.add_range(m) for m, _ in walk(60.0, {}, 0.1, 4, excess_fraction=0.15)]
        truth = [t for _, t in walk(60.0, {}, 0.1, 4, excess_fraction=0.15)]
        return float(np.sqrt(np.mean([np.sum((e.x[[0, 2]] - t) ** 2)
                                      for e, t in zip(errors, truth) if e is not None])))
    assert rmse(1.5) < 0.8 * rmse(0.0)


def test_a_bad_range_error_setting_names_itself():
    with pytest.raises(ParamError, match=r"^range_errors.bias: must be one of"):
        config(**{"range_errors.bias": "every"})
    with pytest.raises(ParamError, match=r"^range_errors.correlated_time: must be > 0"):
        config(**{"range_errors.correlated_time": 0.0})
