"""Camera pose from a tagged walk: the core (calibration.camera_pose), the smoother it uses, and
the `calibrate_camera` command on the bundled bags."""
import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from filterpy.kalman import KalmanFilter, rts_smoother
from scipy.spatial.transform import Rotation

from wsn_fusion_ros.calibrate_camera import (CalibrationError, camera_settings, check_fit,
                                             fit_pose, pose_difference, run)
from wsn_fusion_ros.evaluate import evaluate
from wsn_fusion_ros.calibration.camera_pose import (BoxModel, PoseFit, Sighting, kabsch,
                                                    ransac_pose, refine_pose)
from wsn_fusion_ros.filter.camera import CameraModel, look_at_orientation
from wsn_fusion_ros.filter.motion import process_noise, transition_matrix
from wsn_fusion_ros.filter.smoother import rts_smooth
from wsn_fusion_ros.filter.tracker import Estimate
from wsn_fusion_ros.params import load_params_file

ROOT = Path(__file__).resolve().parents[1]
BAGS = ROOT / "bags"
K = np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]])


def test_kabsch_recovers_a_rigid_motion():
    rng = np.random.default_rng(1)
    rotation = Rotation.random(4, random_state=2).as_matrix()
    origin = rng.normal(size=(4, 3))
    camera_points = rng.normal(size=(4, 5, 3))
    world = np.einsum("bij,bnj->bni", rotation, camera_points) + origin[:, None]
    found_rotation, found_origin = kabsch(camera_points, world)
    assert np.allclose(found_rotation, rotation, atol=1e-9)
    assert np.allclose(found_origin, origin, atol=1e-9)


def test_rts_smooth_equals_filterpy_on_a_constant_velocity_track():
    rng = np.random.default_rng(3)
    dt, q, r = 0.1, 0.5, 0.3
    kf = KalmanFilter(dim_x=4, dim_z=2)
    kf.F, kf.Q = transition_matrix(dt), process_noise(dt, q)
    kf.H = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])
    kf.R, kf.P = r**2 * np.eye(2), np.eye(4)
    zs = np.column_stack([np.arange(50) * 0.12, np.sin(np.arange(50) * 0.1)]) + rng.normal(0, r, (50, 2))
    means, covariances, _, _ = kf.batch_filter(zs[:, :, None])
    expected, expected_P, _, _ = rts_smoother(means, covariances, [kf.F] * 50, [kf.Q] * 50)
    estimates = [Estimate(k * dt, m.ravel(), P, False) for k, (m, P) in
                 enumerate(zip(means, covariances))]
    smoothed = rts_smooth(estimates, q)
    assert np.allclose([e.x for e in smoothed], expected.reshape(50, 4), atol=1e-9)
    assert np.allclose([e.P for e in smoothed], expected_P, atol=1e-9)


def _walk_sightings(camera: CameraModel, rng: np.random.Generator, people: int = 3,
                    radio_sigma: float = 0.0) -> list[Sighting]:
    """A tag walking a figure of eight in front of the camera (as many left turns as right ones:
    a loop alone cannot tell the tag's side offset from the camera's distance), at 10 Hz,
    among other people's boxes (the tag's person one image track, each other box a track of
    its own)."""
    model = BoxModel(1.75, 4.0, 0.15)
    sightings = []
    for k in range(200):
        t = 0.1 * k
        tag = np.array([2.0 + 2.5 * np.sin(0.3 * t), 8.0 + 2.0 * np.sin(0.6 * t), 0.0])
        velocity = np.array([0.75 * np.cos(0.3 * t), 1.2 * np.cos(0.6 * t)])
        ahead = velocity / np.linalg.norm(velocity)
        walking = np.column_stack([ahead, [-ahead[1], ahead[0]]])
        others = [tag + np.array([*rng.uniform(-3, 3, 2), 0.0]) for _ in range(people - 1)]
        grounds = np.array([tag, *others])
        feet, _ = camera.project(grounds)
        head, _ = camera.project(grounds + [0.0, 0.0, model.person_height])
        pixels = 0.5 * (feet + head) + rng.normal(0.0, 1.0, (people, 2))
        heights = feet[:, 1] - head[:, 1]
        order = rng.permutation(people)
        radio = tag + np.array([*rng.normal(0.0, radio_sigma, 2), 0.0])
        covariance = np.diag([radio_sigma**2 + 1e-4, radio_sigma**2 + 1e-4, 0.0])
        image_tracks = np.array([1, *(1000 * (k + 1) + np.arange(people - 1))])
        sightings.append(Sighting(t, "tag_1", radio, covariance, walking, pixels[order],
                                  heights[order], image_tracks[order]))
    return sightings


def test_ransac_and_refinement_recover_the_pose_among_other_people():
    position = np.array([1.0, -2.0, 3.0])
    camera = CameraModel.from_pose(K, np.zeros(5), position,
                                   look_at_orientation(position, (2.0, 8.0, 0.0)))
    sightings = _walk_sightings(camera, np.random.default_rng(4))
    gates = np.full(len(sightings), 30.0)
    hypotheses = ransac_pose(K, sightings, 1.75, gates, np.random.default_rng(5))
    first = hypotheses[0]
    assert first.score > 150 and all(h.score <= first.score for h in hypotheses)
    fit = refine_pose(K, sightings, first.world_from_optical, first.origin,
                      BoxModel(1.75, 1.0, 0.07))
    assert fit.inliers >= 195
    orientation = look_at_orientation(position, (2.0, 8.0, 0.0))
    distance, angle = pose_difference(fit.position, fit.orientation, position, orientation)
    assert distance < 0.02 and angle < 0.1
    z = np.concatenate([fit.position - position, (Rotation.from_quat(fit.orientation)
                                                  * Rotation.from_quat(orientation).inv()).as_rotvec()])
    assert z @ np.linalg.solve(fit.covariance, z) < 30.0  # 6 dof: the covariance is honest


def test_seated_passengers_facing_one_way_widen_the_covariance_as_much_as_they_bias_the_pose():
    """Four passengers sit still, each 0.15 m along +y from their tag (the tag in a hand, all
    facing one way), beside one walker. The fit takes the carry offset as fresh noise in every
    sighting, so the pose moves; the offset each stand keeps throughout is in the covariance."""
    position = np.array([1.0, -2.0, 3.0])
    orientation = look_at_orientation(position, (2.0, 8.0, 0.0))
    camera = CameraModel.from_pose(K, np.zeros(5), position, orientation)
    rng = np.random.default_rng(11)
    walker = _walk_sightings(camera, rng, people=1, radio_sigma=0.05)
    seated = np.array([[0.5, 5.0, 0.0], [3.5, 6.0, 0.0], [1.0, 9.0, 0.0], [3.0, 11.0, 0.0]])
    carriers = seated + [0.0, 0.15, 0.0]
    feet, _ = camera.project(carriers)
    head, _ = camera.project(carriers + [0.0, 0.0, 1.75])
    spread = np.diag([0.05**2 + 0.15**2] * 2 + [0.0])  # as calibrate_camera has it standing
    sightings = []
    for walking in walker:  # every frame: the walker's box and the four seated ones
        pixels = np.vstack([walking.pixels, 0.5 * (feet + head) + rng.normal(0.0, 1.0, (4, 2))])
        boxes = dict(pixels=pixels, heights=np.concatenate([walking.heights, feet[:, 1] - head[:, 1]]),
                     image_tracks=np.arange(1, 6))
        sightings.append(walking._replace(**boxes))
        sightings += [Sighting(walking.stamp, f"seated_{n}", tag, spread, np.zeros((2, 2)),
                               **boxes) for n, tag in enumerate(seated)]

    def chi2(standing_offset: float) -> float:
        fit = refine_pose(K, sightings, camera.world_from_optical, position,
                          BoxModel(1.75, 1.0, 0.07, standing_offset))
        z = np.concatenate([fit.position - position, (Rotation.from_quat(fit.orientation) *
                                                      Rotation.from_quat(orientation).inv()).as_rotvec()])
        assert np.linalg.norm(z[:3]) > 0.03  # the seated passengers moved the pose
        return float(z @ np.linalg.solve(fit.covariance, z))
    assert chi2(0.15) < 16.8 < chi2(0.0)  # 6 dof, 99 %: honest only with the stands' offsets


def test_a_neighbour_seen_where_the_tag_is_hidden_is_not_taken_for_the_tag():
    """Every third frame the tag's person is hidden and only a neighbour 1 m to their side is
    seen: each of those boxes is within the radio's gate (0.3 m noise), but the neighbour's
    image track stays that far from the tag all along, so none is taken."""
    position = np.array([1.0, -2.0, 3.0])
    orientation = look_at_orientation(position, (2.0, 8.0, 0.0))
    camera = CameraModel.from_pose(K, np.zeros(5), position, orientation)
    sightings = _walk_sightings(camera, np.random.default_rng(7), people=1, radio_sigma=0.3)
    hidden = set(range(0, len(sightings), 3))
    neighbour = np.array([1.0, 0.0, 0.0])
    for k in hidden:
        s = sightings[k]
        feet, _ = camera.project((s.ground + neighbour)[None])
        head, _ = camera.project((s.ground + neighbour + [0.0, 0.0, 1.75])[None])
        sightings[k] = s._replace(pixels=0.5 * (feet + head), heights=feet[:, 1] - head[:, 1],
                                  image_tracks=np.array([2]))
    fit = refine_pose(K, sightings, camera.world_from_optical, position,
                              BoxModel(1.75, 1.0, 0.07))
    taken = [k for k, box in enumerate(fit.chosen) if box is not None]
    assert hidden.isdisjoint(taken) and len(taken) > 0.9 * (len(sightings) - len(hidden))
    distance, angle = pose_difference(fit.position, fit.orientation, position,
                                      orientation)
    assert distance < 3.0 * np.linalg.norm(fit.sigma_position)
    assert angle < 3.0 * np.linalg.norm(fit.sigma_angles_deg)


def test_a_walk_that_two_poses_explain_alike_is_refused_not_guessed():
    """Two tags, the second's walk the first's turned half round a point beside it, and each
    frame's boxes those the camera sees of the first: the camera turned the same way round that
    point would see the second's walk in the same boxes. Either pose fits every frame, so the
    walk cannot tell which the camera has."""
    position = np.array([1.0, -2.0, 3.0])
    orientation = look_at_orientation(position, (2.0, 8.0, 0.0))
    camera = CameraModel.from_pose(K, np.zeros(5), position, orientation)
    walk = _walk_sightings(camera, np.random.default_rng(4), people=1)
    turn, centre = np.diag([-1.0, -1.0, 1.0]), np.array([12.0, 8.0, 0.0])
    turned = [s._replace(track="tag_2", ground=centre + turn @ (s.ground - centre),
                         walking_frame=-s.walking_frame) for s in walk]
    settings = camera_settings(load_params_file(BAGS / "crowd.yaml") | {"camera.sigma_pixels": 1.0})
    lens = CameraModel.from_pose(K, np.zeros(5), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    fit, _ = fit_pose("camera_optical", lens, walk, settings)  # one tag: one pose
    assert pose_difference(fit.position, fit.orientation, position, orientation)[0] < 0.05
    with pytest.raises(CalibrationError, match="more than one pose"):
        fit_pose("camera_optical", lens, walk + turned, settings)


def test_a_given_start_is_refined_where_ransac_finds_nothing():
    """The walk's frames stamped within 0.8 s: RANSAC draws sightings 1-5 s apart and has
    none, but the refinement fits the boxes from a start 0.2 m and 1 degree off."""
    position = np.array([1.0, -2.0, 3.0])
    orientation = look_at_orientation(position, (2.0, 8.0, 0.0))
    camera = CameraModel.from_pose(K, np.zeros(5), position, orientation)
    walk = [s._replace(stamp=0.004 * k) for k, s in enumerate(
        _walk_sightings(camera, np.random.default_rng(4), people=1, radio_sigma=0.3))]
    settings = camera_settings(load_params_file(BAGS / "crowd.yaml") | {"camera.sigma_pixels": 1.0})
    lens = CameraModel.from_pose(K, np.zeros(5), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    with pytest.raises(CalibrationError, match="no pose agrees"):
        fit_pose("camera_optical", lens, walk, settings)
    start = (position + [0.1, -0.1, 0.1],
             (Rotation.from_euler("z", 1.0, degrees=True) * Rotation.from_quat(orientation)).as_quat())
    fit, _ = fit_pose("camera_optical", lens, walk, settings, start=start)
    distance, angle = pose_difference(fit.position, fit.orientation, position, orientation)
    assert fit.inliers > 150
    assert distance < 3.0 * np.linalg.norm(fit.sigma_position)
    assert angle < 3.0 * np.linalg.norm(fit.sigma_angles_deg)


def test_from_params_needs_a_pose_in_the_params(tmp_path):
    site = yaml.safe_load((BAGS / "crowd.yaml").read_text())
    camera = site["fusion_node"]["ros__parameters"]["camera"]
    del camera["position"], camera["orientation"]
    (tmp_path / "site.yaml").write_text(yaml.safe_dump(site))
    with pytest.raises(CalibrationError, match="--from-params, but the params give camera no"):
        run(BAGS / "crowd", tmp_path / "site.yaml", tmp_path / "pose.yaml", from_params=True)


def test_radio_noise_is_carried_into_the_pose_covariance():
    position = np.array([1.0, -2.0, 3.0])
    orientation = look_at_orientation(position, (2.0, 8.0, 0.0))
    camera = CameraModel.from_pose(K, np.zeros(5), position, orientation)
    sightings = _walk_sightings(camera, np.random.default_rng(6), people=1, radio_sigma=0.3)
    fit = refine_pose(K, sightings, camera.world_from_optical, position, BoxModel(1.75, 1.0, 0.07))
    distance, angle = pose_difference(fit.position, fit.orientation, position, orientation)
    assert fit.sigma_position.max() > 0.05  # 0.3 m radio noise cannot give a centimetre pose
    assert distance < 3.0 * np.linalg.norm(fit.sigma_position)
    assert angle < 3.0 * np.linalg.norm(fit.sigma_angles_deg)


def _calibrate(bag: str, output: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "wsn_fusion_ros.calibrate_camera",
                           str(BAGS / bag), "--params-file", str(BAGS / f"{bag}.yaml"),
                           "--output", str(output), *extra],
                          capture_output=True, text=True, timeout=300)


def test_calibrate_camera_finds_the_crowd_camera_among_twelve_people(tmp_path):
    done = _calibrate("crowd", tmp_path / "pose.yaml")
    assert done.returncode == 0, done.stderr
    report = json.loads((tmp_path / "pose.json").read_text())["cameras"]["camera_optical"]
    truth = load_params_file(BAGS / "crowd.yaml")
    fragment = load_params_file(tmp_path / "pose.yaml")  # a params file as it is
    assert fragment["camera.frame_id"] == "camera_optical"
    distance, angle = pose_difference(fragment["camera.position"], fragment["camera.orientation"],
                                      truth["camera.position"], truth["camera.orientation"])
    assert report["against_params"]["position_m"] == pytest.approx(distance, abs=1e-3)
    assert distance < 0.5 and angle < 2.0  # measured 0.31 m, 1.3 deg (docs/calibration.md)
    assert distance < 3.0 * np.linalg.norm(report["sigma_position_m"])
    assert angle < 3.0 * np.linalg.norm(report["sigma_angles_deg"])
    assert report["inliers"] >= 250 and report["reprojection_rmse_px"] < 8.0
    assert (tmp_path / "pose_camera.png").stat().st_size > 10_000
    site = yaml.safe_load((BAGS / "crowd.yaml").read_text())
    site["fusion_node"]["ros__parameters"]["camera"].update(
        yaml.safe_load((tmp_path / "pose.yaml").read_text())["fusion_node"]["ros__parameters"]["camera"])
    (tmp_path / "site.yaml").write_text(yaml.safe_dump(site))
    with_estimate = evaluate(BAGS / "crowd", tmp_path / "site.yaml", tmp_path / "estimated")
    with_truth = evaluate(BAGS / "crowd", BAGS / "crowd.yaml", tmp_path / "true")
    assert with_estimate["fused"]["rmse_2d"] <= 1.03 * with_truth["fused"]["rmse_2d"]


def test_a_walk_along_the_optical_axis_is_refused_not_guessed(tmp_path):
    done = _calibrate("hallway_away", tmp_path / "pose.yaml")
    assert done.returncode == 2
    assert "does not determine the pose" in done.stderr and len(done.stderr.splitlines()) == 1
    assert not (tmp_path / "pose.yaml").exists()


def test_an_unknown_camera_is_a_one_line_error(tmp_path):
    done = _calibrate("crowd", tmp_path / "pose.yaml", "--camera", "door_9")
    assert done.returncode == 2
    assert "--camera door_9: the bag has no detections of it" in done.stderr


def test_a_pose_whose_boxes_do_not_fit_is_refused_however_certain_it_looks():
    settings = camera_settings(load_params_file(BAGS / "crowd.yaml") | {"camera.sigma_pixels": 4.0})
    fit = PoseFit(np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), np.eye(6) * 1e-6, 4000, 24.5,
                  [], np.zeros((1, 2)))
    with pytest.raises(CalibrationError, match="fit no pose the radio allows"):
        check_fit("camera_optical", fit, settings)  # tram_stop: 45 tags, most out of view
    check_fit("camera_optical", dataclasses.replace(fit, reprojection_rmse=5.0), settings)


def test_a_bad_detector_setting_stops_with_one_line_before_the_bag_is_read(tmp_path):
    site = yaml.safe_load((BAGS / "crowd.yaml").read_text())
    site["fusion_node"]["ros__parameters"]["camera"]["sigma_pixels"] = -1.0
    (tmp_path / "site.yaml").write_text(yaml.safe_dump(site))
    done = subprocess.run([sys.executable, "-m", "wsn_fusion_ros.calibrate_camera",
                           str(tmp_path / "no_such_bag"), "--params-file", str(tmp_path / "site.yaml"),
                           "--output", str(tmp_path / "pose.yaml")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert "camera.sigma_pixels" in done.stderr and len(done.stderr.splitlines()) == 1
