"""The filter's building blocks against the paper's formulas, FilterPy and finite differences."""
import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter

from wsn_fusion_ros.filter import ekf, motion
from wsn_fusion_ros.filter.error_states import NO_COLUMNS
from wsn_fusion_ros.filter.ranges import multilaterate, predicted_range, range_jacobian

NONE = motion.NO_ERROR_STATES

ANCHOR = np.array([0.0, 2.0, 2.2])


def test_transition_matrix_is_eq9():
    dt = 0.37
    expected = np.array([[1, dt, 0, 0], [0, 1, 0, 0], [0, 0, 1, dt], [0, 0, 0, 1]])
    assert np.array_equal(motion.transition_matrix(dt), expected)


def test_process_noise_is_eq10():
    dt, q = 0.2, 0.7
    block = q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    expected = np.zeros((4, 4))
    expected[:2, :2] = expected[2:, 2:] = block
    assert np.allclose(motion.process_noise(dt, q), expected, rtol=0, atol=1e-15)


def test_predict_moves_position_by_velocity():
    x, P = motion.predict(np.array([1.0, 2.0, 3.0, -1.0]), np.eye(4), 0.5, 0.1, NONE, NONE)
    assert np.allclose(x, [2.0, 2.0, 2.5, -1.0])
    assert P[0, 0] > 1.0 and np.allclose(P, P.T)


def test_range_jacobian_matches_finite_differences():
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = rng.uniform(-5, 5, 4)
        analytic = range_jacobian(x, ANCHOR, 1.0)
        numeric = np.zeros(4)
        for i in range(4):
            step = np.zeros(4)
            step[i] = 1e-6
            numeric[i] = (predicted_range(x + step, ANCHOR, 1.0)
                          - predicted_range(x - step, ANCHOR, 1.0)) / 2e-6
        assert np.allclose(analytic, numeric, atol=1e-7)


def test_range_with_equal_heights_is_paper_2d_form():
    x = np.array([3.0, 0.0, 6.0, 0.0])
    assert predicted_range(x, (0.0, 2.0, 1.0), 1.0) == pytest.approx(5.0)
    assert np.allclose(range_jacobian(x, (0.0, 2.0, 1.0), 1.0), [0.6, 0, 0.8, 0])


def test_multilateration_recovers_position():
    anchors = [np.array(a) for a in ([0, 0, 2.2], [2.5, 4, 2.2], [0, 8, 2.2], [2.5, 12, 2.2])]
    truth = np.array([1.1, 5.3])
    distances = [np.linalg.norm(np.array([*truth, 1.0]) - a) for a in anchors]
    position, geometry = multilaterate(anchors, distances, 1.0)
    assert np.allclose(position, truth, atol=1e-6)
    assert geometry[0, 0] > geometry[1, 1]  # wall anchors: x is the weak axis


def _filterpy_update(x, P, z, h, H, R):
    f = ExtendedKalmanFilter(dim_x=4, dim_z=len(z))
    f.x, f.P, f.R = x.reshape(4, 1).copy(), P.copy(), R
    f.update(z.reshape(-1, 1), lambda s: H, lambda s: h.reshape(-1, 1))
    return f.x.ravel(), f.P


def _random_spd(rng, n=4):
    A = rng.normal(size=(n, n))
    return A @ A.T + n * np.eye(n)


def test_batch_update_equals_filterpy():
    rng = np.random.default_rng(7)
    for _ in range(50):
        x, P = rng.normal(size=4), _random_spd(rng)
        m = rng.integers(1, 7)
        H, R = rng.normal(size=(m, 4)), np.diag(rng.uniform(0.1, 2.0, m))
        z, h = rng.normal(size=m), rng.normal(size=m)
        ours = ekf.update(x, P, z - h, H, R)
        theirs = _filterpy_update(x, P, z, h, H, R)
        assert np.allclose(ours[0], theirs[0], rtol=0, atol=1e-9)
        assert np.allclose(ours[1], theirs[1], rtol=0, atol=1e-9)


def test_scalar_update_equals_filterpy():
    rng = np.random.default_rng(8)
    for _ in range(50):
        x, P = rng.normal(size=4), _random_spd(rng)
        h_row, r, z, hx = rng.normal(size=4), rng.uniform(0.1, 1.0), rng.normal(), rng.normal()
        ours = ekf.update_scalar(x, P, z - hx, h_row, r)
        theirs = _filterpy_update(x, P, np.array([z]), np.array([hx]), h_row[None, :],
                                  np.array([[r]]))
        assert np.allclose(ours[0], theirs[0], rtol=0, atol=1e-9)
        assert np.allclose(ours[1], theirs[1], rtol=0, atol=1e-9)


def test_covariance_stays_symmetric_positive_definite_over_1e5_updates():
    rng = np.random.default_rng(11)
    anchors = rng.uniform([0, 0, 2], [2.5, 20, 2.5], size=(5, 3))
    tag = np.array([1.2, 0.0, 5.0, 0.0])
    x, P = tag + np.array([0.5, 0, -0.5, 0]), np.eye(4)
    worst_asymmetry = 0.0
    for k in range(100_000):
        x, P = motion.predict(x, P, 0.033, 0.5, NONE, NONE)
        anchor = anchors[k % 5]
        sigma = rng.uniform(0.05, 0.7)
        measured = predicted_range(tag, anchor, 1.0) + rng.normal(0, sigma)
        residual = measured - predicted_range(x, anchor, 1.0)
        x, P = ekf.update_scalar(x, P, residual, range_jacobian(x, anchor, 1.0), sigma**2)
        if k % 1000 == 0:
            worst_asymmetry = max(worst_asymmetry, np.abs(P - P.T).max() / np.abs(P).max())
            assert np.linalg.eigvalsh(0.5 * (P + P.T)).min() > 0.0
    assert worst_asymmetry < 1e-12
    assert np.linalg.eigvalsh(P).min() > 0.0
    assert np.linalg.norm(x[[0, 2]] - tag[[0, 2]]) < 0.5


def test_gate_rejects_5m_outlier_and_keeps_1_sigma_range():
    P = np.diag([0.05, 0.1, 0.05, 0.1])
    h, r = np.array([0.6, 0, 0.8, 0]), 0.3**2
    sigma = np.sqrt(h @ P @ h + r)
    x = np.zeros(4)
    assert ekf.update_scalar(x, P, 5.0, h, r, gate=10.83) is None
    assert ekf.update_scalar(x, P, 1.0 * sigma, h, r, gate=10.83) is not None
    S = ekf.innovation_covariance(P, h[None, :], np.array([[r]]))
    inside, outside = ekf.mahalanobis_squared(np.array([[sigma], [5.0]]), S)
    assert ekf.passes_gate(inside, 10.83)
    assert not ekf.passes_gate(outside, 10.83)


def test_multilateration_start_does_not_take_the_mirror_image_behind_a_wall():
    from wsn_fusion_ros.sim.scenarios import SCENARIOS
    from wsn_fusion_ros.sim.simulation import simulate

    scenario = SCENARIOS["hallway_away"](3)  # this seed's first ranges fool a single start
    first = simulate(scenario).ranges["tag_1"][:10]
    position, _ = multilaterate([np.array(scenario.anchors[m.anchor_id]) for m in first],
                                [m.distance for m in first], 1.0, outlier_threshold=3 * 0.45)
    true_x, true_y = scenario.people[0].tag(0.15)
    assert abs(position[0] - true_x) < 0.6 and abs(position[1] - true_y) < 0.6


def test_window_update_is_the_batch_update_of_the_n_latest_ranges_weighted_by_age():
    from wsn_fusion_ros.filter.tracker import NO_CAMERA_ROWS, RangeWindow, _window_update

    rng = np.random.default_rng(5)
    anchors = rng.uniform([0, 0, 2], [2.5, 20, 2.5], size=(8, 3))
    distances, variances = rng.uniform(1, 10, 8), rng.uniform(0.05, 0.5, 8)
    window = RangeWindow(3)
    for anchor, distance, variance in zip(anchors, distances, variances):
        window.append(anchor, distance, variance)  # wraps around the ring twice
    assert len(window) == 3
    x, P = np.array([1.0, 0.3, 6.0, -0.2]), _random_spd(rng)
    latest = slice(5, 8)
    H = np.array([range_jacobian(x, a, 1.0) for a in anchors[latest]])
    y = distances[latest] - [predicted_range(x, a, 1.0) for a in anchors[latest]]
    R = np.diag(variances[latest] + [2.0, 1.0, 0.0])  # w_i = n - i, oldest first (Eq. 11)
    expected = ekf.update(x, P, y, H, R)
    ours = _window_update(x, P, 0.0, 0.5, NONE, NONE, *window.ring(), 1.0, *NO_CAMERA_ROWS)
    assert np.allclose(ours[0], expected[0], atol=1e-12) and np.allclose(ours[1], expected[1])

    camera_y, camera_H, camera_R = np.array([0.4]), np.array([[1.0, 0, 0, 0]]), np.array([[0.04]])
    expected = ekf.update(x, P, np.append(y, camera_y), np.vstack([H, camera_H]),
                          np.diag(np.append(np.diag(R), 0.04)))
    ours = _window_update(x, P, 0.0, 0.5, NONE, NONE, *window.ring(), 1.0, camera_y, camera_H,
                          camera_R)
    assert np.allclose(ours[0], expected[0], atol=1e-12) and np.allclose(ours[1], expected[1])


def test_multilateration_results_are_shared_but_not_aliased():
    anchors = [np.array(a) for a in ([0, 0, 2.2], [2.5, 4, 2.2], [0, 8, 2.2], [2.5, 12, 2.2])]
    distances = [np.linalg.norm(np.array([1.1, 5.3, 1.0]) - a) for a in anchors]
    multilaterate.cache_clear()
    first, _ = multilaterate(anchors, distances, 1.0)
    first[:] = 99.0
    second, _ = multilaterate(anchors, distances, 1.0)
    assert multilaterate.cache_info().hits == 1
    assert np.allclose(second, [1.1, 5.3], atol=1e-6)


def test_range_step_is_predict_then_gated_scalar_update():
    from wsn_fusion_ros.filter.tracker import _range_step

    rng = np.random.default_rng(9)
    for _ in range(20):
        x, P = rng.normal(size=4), _random_spd(rng)
        dt, distance, variance = rng.uniform(0, 0.2), rng.uniform(1, 8), rng.uniform(0.05, 0.5)
        xp, Pp = motion.predict(x, P, dt, 0.5, NONE, NONE)
        expected = ekf.update_scalar(xp, Pp, distance - predicted_range(xp, ANCHOR, 1.0),
                                     range_jacobian(xp, ANCHOR, 1.0), variance, 10.83)
        x_new, P_new, accepted, innovation, hph = _range_step(
            x, P, dt, 0.5, NONE, NONE, ANCHOR[None, :], 0, NO_COLUMNS, NO_COLUMNS,
            np.ones(4), distance, variance, 1.0, 10.83, 0.0)
        h = range_jacobian(xp, ANCHOR, 1.0)
        assert innovation == pytest.approx(distance - predicted_range(xp, ANCHOR, 1.0))
        assert hph == pytest.approx(h @ Pp @ h)
        assert accepted == (expected is not None)
        assert np.allclose(x_new, expected[0] if accepted else xp, atol=1e-12)
        assert np.allclose(P_new, expected[1] if accepted else Pp, atol=1e-12)


def test_compiled_linear_algebra_matches_numpy():
    from wsn_fusion_ros.filter.linalg import matmul, matvec, solve_spd

    rng = np.random.default_rng(4)
    for n in range(1, 9):
        S, B, v = _random_spd(rng, n), rng.normal(size=(n, 4)), rng.normal(size=4)
        assert np.allclose(solve_spd(S, B), np.linalg.solve(S, B), rtol=0, atol=1e-12)
        assert np.allclose(matmul(B, B.T), B @ B.T) and np.allclose(matvec(B, v), B @ v)
