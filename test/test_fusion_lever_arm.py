"""The tag's offset from the body the camera sees, learned while the person walks."""
from pathlib import Path

import numpy as np
import pytest
import yaml

from wsn_fusion_ros.evaluate import evaluate
from wsn_fusion_ros.evaluation import camera_models, load_bag, run_fusion
from wsn_fusion_ros.filter.camera import CameraModel, look_at_orientation
from wsn_fusion_ros.filter.camera_measurement import observe_frame, prepare_boxes
from wsn_fusion_ros.filter.lever_arm import walking_frames
from wsn_fusion_ros.filter.tracker import TagTracker
from wsn_fusion_ros.params import ParamError, build_config, load_params_file
from people_detector.detections import Box

ROOT = Path(__file__).resolve().parents[1]
WALKING_NORTH = np.array([[2.0, 0.0, 5.0, 1.2, 0.1, 0.15]])  # x, vx, y, vy, ahead, left
SURE = np.diag([0.1, 0.01, 0.1, 0.01, 0.01, 0.01])[None]


def test_the_walking_frame_points_ahead_and_left_and_is_left_out_standing_or_unsure():
    np.testing.assert_allclose(walking_frames(WALKING_NORTH, SURE)[0], [[0.0, -1.0], [1.0, 0.0]],
                               atol=1e-12)
    standing = WALKING_NORTH * [1, 0, 1, 0.2, 1, 1]  # 0.24 m/s
    unsure = SURE.copy()
    unsure[0, 1, 1] = 1.0  # sideways velocity sigma 1 m/s at 1.2 m/s: direction unknown
    for states, covariances in ((standing, SURE), (WALKING_NORTH, unsure)):
        assert not walking_frames(states, covariances).any()


def test_the_box_is_compared_with_the_body_the_offset_places_and_its_jacobian_matches():
    position = [2.0, -3.0, 3.0]
    camera = CameraModel.from_pose([500.0, 0, 320.0, 0, 500.0, 240.0, 0, 0, 1], [0] * 5,
                                   position, look_at_orientation(position, [2.0, 5.0, 0.0]))
    config = build_config(load_params_file(ROOT / "bags" / "crowd.yaml")).camera
    frame = prepare_boxes([Box(330.0, 250.0, 20.0, 50.0, 0.9)], camera, config)
    seen = observe_frame(frame, WALKING_NORTH, SURE, camera, config, 1.0, "", 4).seen(0)
    body, _ = camera.project([2.0 - 0.15, 5.0 + 0.1, config.box_centre_height])  # tag + W l
    np.testing.assert_allclose(seen.innovations[0], frame.pixels[0] - body, atol=1e-9)
    for column in (4, 5):
        step = np.zeros_like(WALKING_NORTH)
        step[0, column] = 1e-5
        moved = observe_frame(frame, WALKING_NORTH + step, SURE, camera, config, 1.0, "",
                              4).seen(0)
        numeric = (seen.innovations[0] - moved.innovations[0]) / 1e-5
        np.testing.assert_allclose(seen.H[:, column], numeric, rtol=1e-4)
    assert np.all(np.any(seen.H[:, 4:] != 0.0, axis=0))  # ahead moves v, left moves u
    sway = config.lever_arm_sway**2 * seen.H[:, [0, 2]] @ seen.H[:, [0, 2]].T
    np.testing.assert_allclose(seen.R, np.eye(2) * config.sigma_pixels**2 + sway)


def test_only_the_fused_filter_of_a_pixel_camera_keeps_the_offset():
    params = load_params_file(ROOT / "bags" / "crowd.yaml")
    config = build_config(params)
    cameras = camera_models(config, {})
    twin = TagTracker(build_config(params | {"camera.enabled": False}), None)
    fused = TagTracker(config, cameras, radio=twin)
    assert twin.errors.lever is None
    assert fused.errors.lever == fused.errors.dim + 4 - 2
    paper = TagTracker(build_config(params | {"camera.measurement": "paper"}), cameras)
    assert paper.errors.lever is None
    x, P = fused.errors.take(np.arange(4.0 + twin.errors.dim), np.eye(4 + twin.errors.dim),
                             twin.errors)
    assert len(x) == 4 + fused.errors.dim and np.all(x[-2:] == 0.0)  # the offset starts again
    np.testing.assert_allclose(np.diag(P)[-2:], config.camera.lever_arm_sigma**2)
    with pytest.raises(ParamError, match="camera.lever_arm_sigma"):
        build_config(params | {"camera.lever_arm_sigma": -0.1})


def test_a_tag_carried_beside_the_body_is_learned_and_the_crowd_track_improves(tmp_path):
    """The crowd's tagged person carries the tag in the right hand, 0.15 m beside the body: the
    body centre is 0.15 m to the tag's left. Learned, it makes the fused track better than with
    the offset taken as spread only (0.238 against 0.246 m measured)."""
    config = build_config(load_params_file(ROOT / "bags" / "crowd.yaml"))
    data = load_bag(ROOT / "bags" / "crowd", config.tag_ids)
    fusion_series, _ = run_fusion(config, camera_models(config, data.camera_infos), data)
    fused = fusion_series["tag_1"]["fused"][-1]
    column = len(fused.x) - 2  # the last two states
    assert 0.05 < fused.x[column + 1] < 0.25  # left of the tag
    assert abs(fused.x[column]) < 0.1  # neither ahead nor behind
    assert np.sqrt(fused.P[column + 1, column + 1]) < 0.6 * config.camera.lever_arm_sigma
    doc = yaml.safe_load((ROOT / "bags" / "crowd.yaml").read_text())
    settings = doc[next(iter(doc))]["ros__parameters"]
    learned = evaluate(ROOT / "bags" / "crowd", ROOT / "bags" / "crowd.yaml", tmp_path / "a")
    settings["camera"]["lever_arm_sigma"] = 0.0
    (tmp_path / "spread.yaml").write_text(yaml.safe_dump(doc))
    spread = evaluate(ROOT / "bags" / "crowd", tmp_path / "spread.yaml", tmp_path / "b")
    assert learned["fused"]["rmse_2d"] < 0.98 * spread["fused"]["rmse_2d"]
    assert learned["fused"]["nees_mean"] < spread["fused"]["nees_mean"]
