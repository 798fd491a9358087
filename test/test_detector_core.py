"""people_detector core: HOG detection on real TUD-Campus frames, settings, ROI, scoring, calibration."""
from dataclasses import asdict
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from people_detector import calibration, evaluation
from people_detector.backends import DETECTOR_PARAMS
from people_detector.detections import Box
from people_detector.detector import (OPENCV_SAMPLE_SHRINK, DefaultHogDetector, HogDetector, HogParams,
                                      non_maximum_suppression, parse_roi, refine_window)
from people_detector.params import ParameterError

FIXTURES = Path(__file__).parent / "fixtures" / "tud_campus"
CONFIG = Path(__file__).parents[1] / "src" / "people_detector" / "config"


def fixture_frames() -> dict[int, np.ndarray]:
    return {int(p.stem): cv2.imread(str(p)) for p in sorted(FIXTURES.glob("*.jpg"))}


@pytest.fixture(scope="module")
def frames() -> dict[int, np.ndarray]:
    return fixture_frames()


@pytest.fixture(scope="module")
def truth() -> dict[int, list[Box]]:
    return evaluation.read_mot(FIXTURES / "gt.txt")


def score(detector, frames, truth) -> evaluation.Score:
    return evaluation.score_sequence({k: detector.detect(f) for k, f in frames.items()}, truth)


def test_fixtures_are_present_with_truth_and_attribution(frames, truth):
    assert sorted(frames) == sorted(truth) == [1, 24, 71]
    assert all(f.shape == (480, 640, 3) for f in frames.values())
    assert "CC BY-NC-SA 3.0" in (FIXTURES / "ATTRIBUTION.md").read_text()


def test_tuned_detector_finds_most_people_on_real_frames(frames, truth):
    s = score(HogDetector(), frames, truth)
    assert s.true_positives >= 8  # of 16 annotated people, several of them heavily occluded
    assert s.precision >= 0.8


def test_tuned_detector_beats_opencv_defaults_on_real_frames(frames, truth):
    tuned = score(HogDetector(), frames, truth)
    default = score(DefaultHogDetector(), frames, truth)
    assert tuned.f1 > default.f1 + 0.2


def test_boxes_are_tight_person_boxes_inside_the_frame(frames):
    boxes = HogDetector().detect(frames[1])
    assert boxes and all(b.height > 1.8 * b.width for b in boxes)  # people are tall and narrow
    assert all(0 <= b.u <= 640 and 0 <= b.v <= 480 for b in boxes)
    assert [b.score for b in boxes] == sorted((b.score for b in boxes), reverse=True)


def test_roi_limits_the_search_and_keeps_frame_coordinates(frames, truth):
    person = max(truth[1], key=lambda b: b.height)
    x, y = person.corner
    roi = (int(x - 40), int(y - 40), int(person.width + 80), int(person.height + 80))
    boxes = HogDetector().detect(frames[1], roi)
    assert boxes and max(evaluation.iou(b, person) for b in boxes) >= 0.5
    assert all(roi[0] <= b.u <= roi[0] + roi[2] and roi[1] <= b.v <= roi[1] + roi[3] for b in boxes)


def test_small_frames_are_upscaled_to_find_small_people(frames, truth):
    small = cv2.resize(frames[1], (320, 240), interpolation=cv2.INTER_AREA)
    half = {1: [Box(b.u / 2, b.v / 2, b.width / 2, b.height / 2) for b in truth[1]]}
    at_default = evaluation.score_sequence({1: HogDetector().detect(small)}, half)
    upscaled = evaluation.score_sequence({1: HogDetector(HogParams(min_person_height_px=74)).detect(small)}, half)
    assert HogParams(min_person_height_px=74).resize_factor > 1
    assert upscaled.true_positives >= 3 > at_default.true_positives


def test_frame_smaller_than_the_window_gives_no_boxes():
    assert HogDetector().detect(np.zeros((60, 30, 3), np.uint8)) == []


@pytest.mark.parametrize("name, value", [("scale_step", 1.0), ("win_stride_px", 0), ("padding_px", -1),
                                         ("nms_iou_threshold", 0.0), ("min_person_height_px", 0.0),
                                         ("box_shrink_x", 0.5), ("box_height_fraction", 0.95)])
def test_bad_settings_name_the_parameter(name, value):
    with pytest.raises(ParameterError, match=f"'{name}'"):
        HogParams(**{name: value})


def test_roi_parameter_parsing():
    assert parse_roi([0, 0, 0, 0]) is None and parse_roi([]) is None
    assert parse_roi([10, 20, 30, 40]) == (10, 20, 30, 40)
    for bad in ([1, 2, 3], [-1, 0, 10, 10], [0, 0, 0, 10]):
        with pytest.raises(ParameterError, match="'roi_px'"):
            parse_roi(bad)


def test_nms_keeps_the_best_of_overlapping_boxes():
    rects = np.array([[0, 0, 64, 128], [4, 4, 64, 128], [200, 0, 64, 128]])
    assert sorted(non_maximum_suppression(rects, np.array([0.5, 0.9, -0.1]), 0.3)) == [1, 2]
    assert non_maximum_suppression(np.zeros((0, 4)), np.zeros(0), 0.3) == []


def test_refinement_matches_the_opencv_sample_shrink():
    assert refine_window((100, 50, 64, 128), OPENCV_SAMPLE_SHRINK) == pytest.approx((106.4, 58.96, 51.2, 102.4))


def test_config_yaml_carries_the_built_in_defaults():
    section = yaml.safe_load((CONFIG / "people_detector.yaml").read_text())["people_detector"]["ros__parameters"]
    assert {k: section[k] for k in asdict(HogParams())} == asdict(HogParams())
    assert {k: section[k] for k in DETECTOR_PARAMS} == {k: p.default for k, p in DETECTOR_PARAMS.items()}
    assert section["backend"] == "ssd"


def test_matching_is_one_to_one_at_iou_half():
    truth = [Box.from_corner(0, 0, 10, 20)]
    hits = [Box.from_corner(0, 0, 10, 20, 0.9), Box.from_corner(1, 1, 10, 20, 0.8), Box.from_corner(50, 0, 10, 20)]
    s = evaluation.match_frame(hits, truth)
    assert (s.true_positives, s.false_positives, s.false_negatives) == (1, 2, 0)
    assert s.precision == pytest.approx(1 / 3) and s.recall == 1.0 and s.f1 == pytest.approx(0.5)
    assert evaluation.iou(Box.from_corner(0, 0, 10, 10), Box.from_corner(5, 0, 10, 10)) == pytest.approx(1 / 3)


def test_mot_rows_round_trip(tmp_path):
    boxes = [Box.from_corner(10.5, 20, 30, 60, 0.25)]
    path = tmp_path / "boxes.txt"
    with path.open("w") as out:
        evaluation.write_mot_rows(out, 7, boxes)
    assert path.read_text() == "7,-1,10.5,20.0,30.0,60.0,0.2500,-1,-1,-1\n"
    assert evaluation.read_mot(path)[7][0].corner == (10.5, 20.0)


def test_mot_reader_names_the_bad_line(tmp_path):
    path = tmp_path / "gt.txt"
    path.write_text("1,1,0,0,10,10,1\nnot,a,row\n")
    with pytest.raises(ValueError, match="gt.txt:2"):
        evaluation.read_mot(path)


def test_sample_calibration_loads_as_camera_info_fields():
    cal = calibration.load_calibration(CONFIG / "camera_calibration.yaml")
    fields = cal.camera_info_fields()
    assert (fields["width"], fields["height"], fields["distortion_model"]) == (640, 480, "plumb_bob")
    assert fields["k"][0] == pytest.approx(554.26) and len(fields["p"]) == 12 and len(fields["d"]) == 5


@pytest.mark.parametrize("text, key", [("image_width: 640\n", "image_height"),
                                       ("[1, 2]\n", "mapping"),
                                       ((CONFIG / "camera_calibration.yaml").read_text().replace(
                                           "data: [554.26, 0.0, 320.0, 0.0, 554.26, 240.0, 0.0, 0.0, 1.0]",
                                           "data: [1, 2]"), "camera_matrix")])
def test_bad_calibration_names_the_problem(tmp_path, text, key):
    path = tmp_path / "cal.yaml"
    path.write_text(text)
    with pytest.raises(calibration.CalibrationError, match=key):
        calibration.load_calibration(path)
