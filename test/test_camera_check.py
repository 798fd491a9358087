"""A camera that has moved: the pose check (filter.camera_check) alone, over a bag whose camera
turns 3 degrees half-way, and as fusion_node's diagnostic."""
import dataclasses
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from scipy.spatial.transform import Rotation

from people_detector.detections import Box
from wsn_fusion_ros.evaluation import camera_models, load_bag, metrics, run_fusion
from wsn_fusion_ros.filter.camera_check import OK, STOPPED, SUSPECT, CameraPoseCheck
from wsn_fusion_ros.fusion_node import camera_check_status
from wsn_fusion_ros.params import build_config, load_params_file

ROOT = Path(__file__).resolve().parents[1]
BAG, PARAMS = ROOT / "bags" / "hallway_tilted", ROOT / "bags" / "hallway_tilted.yaml"


def test_zero_mean_innovations_never_raise_the_check():
    check, rng = CameraPoseCheck(5.0, 9.2, 2.0), np.random.default_rng(1)
    S = np.diag([100.0, 64.0])
    states = set()
    for k in range(15 * 120):  # two minutes at 15 Hz
        innovation = rng.multivariate_normal(np.zeros(2), S)
        check.observe(k / 15.0, innovation, innovation / np.sqrt(np.diag(S)))
        states.add(check.state)
    assert states == {OK}


def test_a_steady_offset_is_suspect_then_stopped_and_forgiven_when_it_goes():
    check, rng = CameraPoseCheck(5.0, 9.2, 2.0), np.random.default_rng(2)
    seen = {}
    for k in range(15 * 40):
        t = k / 15.0
        offset = np.array([20.0, 0.0]) if 5.0 <= t < 20.0 else np.zeros(2)
        innovation = offset + rng.normal(0.0, 10.0, 2)  # pixels, S = 100 I
        check.observe(t, innovation, innovation / 10.0)
        seen.setdefault(check.state, t)
    assert 5.0 < seen[SUSPECT] < 15.0
    assert seen[STOPPED] == pytest.approx(seen[SUSPECT] + 2.0, abs=0.1)
    assert check.state == OK and check.in_use  # agrees again, in use again
    assert check.offset_px[0] == pytest.approx(0.0, abs=6.0)


def turned(frames, camera_frame: str, camera, rotation: np.ndarray, after: float):
    """The frames of `camera_frame` from `after` on as the camera would see them turned by
    `rotation` (optical frame): a pure rotation moves every pixel by K R^T K^-1, whatever its
    depth."""
    homography = camera.K @ rotation.T @ np.linalg.inv(camera.K)

    def move(box: Box) -> Box:
        ideal = homography @ np.array([*camera.undistort(np.array([box.u, box.v])), 1.0])
        u, v = camera.distort(ideal[:2] / ideal[2])
        return dataclasses.replace(box, u=float(u), v=float(v))
    return [(s, [move(b) for b in boxes] if s >= after and f == camera_frame else boxes, f, a)
            for s, boxes, f, a in frames]


def run_turned(axis: str | None, **camera_settings):
    """Fused and WSN-only over hallway_tilted with its camera turned 3 deg about an optical axis
    half-way (None: not turned); the stamp of the turn and the fused filter's counts."""
    config = build_config(load_params_file(PARAMS))
    config = dataclasses.replace(config, camera=dataclasses.replace(config.camera,
                                                                    **camera_settings))
    data = load_bag(BAG, config.tag_ids)
    cameras = camera_models(config, data.camera_infos)
    stamps = [s for s, *_ in data.frames]
    middle = 0.5 * (min(stamps) + max(stamps))
    if axis:
        rotation = Rotation.from_euler(axis, 3.0, degrees=True).as_matrix()
        data.frames = turned(data.frames, "camera_optical", cameras["camera_optical"], rotation,
                             middle)
    series, counts = run_fusion(config, cameras, data)
    return series["tag_1"], data.truth["tag_1"], middle, counts["tag_1"]


def rmse_after(estimates, truth, start):
    return metrics([e for e in estimates if e.stamp >= start], truth)["rmse_2d"]


@pytest.fixture(scope="module")
def clean():
    return (run_turned(None, pose_check_offset_share=0.0),
            run_turned(None, pose_check_chi2=0.0))


def test_the_check_is_silent_and_changes_nothing_on_a_camera_where_the_params_say(clean):
    """Its verdict alone (no share of the offset in R, the next test's)."""
    (checked, truth, _, counts), (unchecked, *_) = clean
    assert counts["rejected_detections.camera_pose_suspect"] == 0
    assert [e.x.tolist() for e in checked["fused"]] == [e.x.tolist() for e in unchecked["fused"]]


def test_the_offset_counted_in_r_costs_nearly_nothing_on_a_camera_where_the_params_say():
    """camera.pose_check_offset_share 0.5 (the default): the offset counted in R (a few pixels
    here) moves the track little against none counted."""
    shared, truth, *_ = run_turned(None)
    unshared, *_ = run_turned(None, pose_check_offset_share=0.0)
    with_share, without = (metrics(s["fused"], truth)["rmse_2d"] for s in (shared, unshared))
    assert with_share != without and abs(with_share / without - 1.0) < 0.01


@pytest.mark.parametrize("axis", ["x", "y"])  # tilted down; panned sideways
def test_a_camera_turned_3_degrees_mid_bag_is_flagged_within_10_s(axis, monkeypatch):
    flagged = []
    judge = CameraPoseCheck._judge

    def watch(check, stamp):
        judge(check, stamp)
        if check.state != OK and not flagged:
            flagged.append(stamp)
    monkeypatch.setattr(CameraPoseCheck, "_judge", watch)
    series, truth, middle, counts = run_turned(axis)
    assert flagged and 0.0 < flagged[0] - middle < 10.0
    assert counts["rejected_detections.camera_pose_suspect"] > 0  # stopped
    assert counts["camera_pose_resets"] == 1  # and the filter undid what the camera had done
    assert rmse_after(series["fused"], truth, middle) <= 1.05 * rmse_after(
        series["wsn"], truth, middle)


def test_the_offset_counted_in_r_keeps_a_panned_camera_from_leading_the_track():
    """Without the offset counted (camera.pose_check_offset_share 0), until the check stops a
    panned camera (4.9 s after the turn) the fused track follows it: 1.37x WSN-only. At the
    default 0.5 each box's R holds 0.5 o o^T of the camera's mean offset o from the radio, and
    the track stays within 1.05x."""
    for share, bound in ((0.0, lambda fused, wsn: fused > 1.2 * wsn),
                         (0.5, lambda fused, wsn: fused <= 1.05 * wsn)):
        series, truth, middle, _ = run_turned("y", pose_check_offset_share=share)
        assert bound(rmse_after(series["fused"], truth, middle),
                     rmse_after(series["wsn"], truth, middle))
    check = CameraPoseCheck(5.0, 9.2, 2.0)
    for k in range(10):
        check.observe(0.1 * k, np.array([20.0, -5.0]), np.array([2.0, -0.5]))
    np.testing.assert_allclose(check.offset_covariance, [[400.0, -100.0], [-100.0, 25.0]])


def test_the_node_reports_a_stopped_camera_as_a_warning():
    check = CameraPoseCheck(5.0, 9.2, 0.0)
    for k in range(60):
        check.observe(k / 15.0, np.array([40.0, 0.0]), np.array([4.0, 0.0]))
    status = camera_check_status("fusion_node", "camera_optical", check)
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == DiagnosticStatus.WARN and status.hardware_id == "camera_optical"
    assert status.message == "camera_pose_suspect: not used" and values["state"] == STOPPED
    assert float(values["statistic_chi2"]) > 9.2 and values["mean_offset_px"] == "40.0, 0.0"


def test_a_restarted_filter_still_feeds_and_obeys_the_shared_checks():
    """A tag's filters start again after a time jump or lost track; its camera's pose check is
    the fusion's, shared by every tag, and stays so (a restart once left the tag without it, and
    the first tag's loss switched the check off for the whole frame)."""
    from wsn_fusion_ros.filter.live import LiveFusion
    config = build_config(load_params_file(PARAMS))
    fusion = LiveFusion(config, camera_models(config, {}), reorder_window=0.0, time_jump=1.0)
    assert fusion.camera_checks
    for tracker in fusion.fused.values():
        tracker.reset()
        assert tracker.camera_checks is fusion.camera_checks
