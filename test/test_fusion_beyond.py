"""Beyond the paper: a tilted camera, a second person with clutter, a car with ten tags."""
from pathlib import Path

import numpy as np
import yaml

from people_detector.detections import Box
from wsn_fusion_ros.filter.association import assign_detections
from wsn_fusion_ros.evaluate import evaluate
from wsn_fusion_ros.evaluation import camera_models
from wsn_fusion_ros.params import build_config
from wsn_fusion_ros.filter.tracker import RangeMeasurement, TagTracker

ROOT = Path(__file__).resolve().parents[1]


def run(tmp_path, bag, mode="sequential", measurement=None):
    params = yaml.safe_load((ROOT / "bags" / f"{bag}.yaml").read_text())
    if measurement:
        params["fusion_node"]["ros__parameters"]["camera"]["measurement"] = measurement
    path = tmp_path / f"{bag}-{mode}-{measurement}.yaml"
    path.write_text(yaml.safe_dump(params))
    return evaluate(ROOT / "bags" / bag, path, tmp_path / path.stem, mode)


def test_tilted_camera_general_measurement_beats_paper_measurement(tmp_path):
    paper_mode = run(tmp_path, "hallway_tilted", "paper", "paper")["fused"]["rmse_2d"]
    paper_measurement = run(tmp_path, "hallway_tilted", "sequential", "paper")["fused"]["rmse_2d"]
    for general in ("image_plane", "pixel"):
        rmse = run(tmp_path, "hallway_tilted", "sequential", general)["fused"]["rmse_2d"]
        assert rmse < paper_measurement < paper_mode


def test_second_person_and_clutter_do_not_pull_the_track(tmp_path):
    result = run(tmp_path, "hallway_two_people")
    assert result["fused"]["rmse_2d"] < 0.6 * result["wsn"]["rmse_2d"]
    assert result["fused"]["rmse_x"] < 0.5 * result["wsn"]["rmse_x"]
    assert result["wrong_assignment_fraction"] < 0.05
    refused = result["counts"]["by_reason"]  # the other person's boxes, by size or by gate
    assert refused.get("rejected_detections.implausible_size", 0) + refused.get(
        "rejected_detections.gated", 0) > 50


def test_car_with_ten_tags(tmp_path):
    result = run(tmp_path, "car")
    assert len(result["tags"]) == 10
    assert result["fused"]["rmse_2d"] < result["wsn"]["rmse_2d"]
    assert 0.0 <= result["wrong_assignment_fraction"] < 0.35
    better = sum(m["fused"]["rmse_2d"] < m["wsn"]["rmse_2d"] for m in result["tags"].values())
    assert better >= 7
    for tag in result["tags"]:
        assert (tmp_path / "car-sequential-None" / tag / "estimates_fused.csv").exists()
        assert (tmp_path / "car-sequential-None" / tag / "trajectory.png").exists()


def _two_tags():
    config = build_config({"anchors.a": [0, 0, 2], "anchors.b": [4, 0, 2], "anchors.c": [0, 8, 2],
                           "tag_ids": ["tag_1", "tag_2"], "start": "fixed",
                           "camera.position": [2.0, -1.0, 1.0],
                           "camera.orientation": [0.7071068, 0.0, 0.0, -0.7071068],
                           "camera.measurement": "pixel", "camera.box_centre_height": 1.0,
                           # 4-element motion states are set below: no range error states,
                           "range_errors.bias": "none", "range_errors.correlated_sigma": 0.0,
                           "camera.lever_arm_sigma": 0.0})  # nor lever-arm states
    cameras = camera_models(config, {})
    camera = cameras["camera_optical"]
    trackers = {}
    for tag, x in (("tag_1", 1.0), ("tag_2", 3.0)):
        tracker = TagTracker(config, cameras)
        tracker.add_range(RangeMeasurement(10.0, "a", 5.0, 0.01))
        tracker.x = np.array([x, 0.0, 5.0, 0.0])
        tracker.P = np.diag([0.05, 0.1, 0.05, 0.1])
        trackers[tag] = tracker
    return camera, trackers


def _box(camera, x, y):
    pixel, lam = camera.project(np.array([x, y, 1.0]))
    return Box(*camera.distort(pixel), 0.4 * 500 * 1.75 / lam, 500 * 1.75 / lam, 0.9)


def test_assignment_uses_each_box_once_and_prefers_the_global_best():
    camera, trackers = _two_tags()
    # one box between the tags but nearer tag_1, one box right at tag_2: greedy nearest-first
    # would give both tags the middle box; the assignment gives each its own
    boxes = [_box(camera, 1.8, 5.0), _box(camera, 3.0, 5.0)]
    updates = dict(assign_detections(trackers, 10.1, boxes, "camera_optical"))
    assert set(updates) == {"tag_1", "tag_2"}
    assert updates["tag_1"].box == boxes[0] and updates["tag_2"].box == boxes[1]


def test_assignment_leaves_a_far_box_unused():
    camera, trackers = _two_tags()
    updates = assign_detections(trackers, 10.1, [_box(camera, 1.0, 5.0), _box(camera, 6.0, 12.0)],
                                "camera_optical")
    assert [tag for tag, _ in updates] == ["tag_1"]
    assert trackers["tag_2"].counts["rejected_detections.unassigned"] == 1


def test_second_camera_is_used_by_frame_id_and_helps(tmp_path):
    both = run(tmp_path, "hallway_two_cameras")
    params = yaml.safe_load((ROOT / "bags" / "hallway_two_cameras.yaml").read_text())
    del params["fusion_node"]["ros__parameters"]["cameras"]
    (tmp_path / "one.yaml").write_text(yaml.safe_dump(params))
    one = evaluate(ROOT / "bags" / "hallway_two_cameras", tmp_path / "one.yaml", tmp_path / "one")
    assert both["counts"]["camera_updates"] > 1.8 * one["counts"]["camera_updates"]
    assert one["counts"]["by_reason"]["rejected_detections.unknown_camera"] > 150
    # one camera about halves the radio's error (a little less since the range bias prior of
    # issue 25 made the radio-only filter better: 0.421 -> 0.412 m), two do better still
    assert both["fused"]["rmse_2d"] < one["fused"]["rmse_2d"] < 0.55 * one["wsn"]["rmse_2d"]
