"""The live loop without ROS: reorder window, late drops, time-jump reset, same result as a bag."""
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from people_detector.descriptor import LENGTH
from people_detector.detections import Box
from wsn_fusion_ros.evaluation import camera_models, load_bag, run_fusion
from wsn_fusion_ros.filter.live import LiveFusion
from wsn_fusion_ros.params import build_config, load_params_file
from wsn_fusion_ros.filter.stamps import SETTLE_MESSAGES, SourceClock
from wsn_fusion_ros.filter.tracker import RangeMeasurement, TagTracker

ROOT = Path(__file__).resolve().parents[1]
BAG, PARAMS = ROOT / "bags" / "hallway_away", ROOT / "bags" / "hallway_away.yaml"


@pytest.fixture(scope="module")
def setup():
    config = build_config(load_params_file(PARAMS))
    data = load_bag(BAG, config.tag_ids)
    return config, data


def _feed(live, events, jitter, rng):
    """Feed events with arrival = stamp + random network delay (< jitter), in arrival order."""
    arrivals = [(e[0] + rng.uniform(0, jitter), e) for e in events]
    outputs = []
    for arrival, (stamp, kind, payload) in sorted(arrivals, key=lambda a: a[0]):
        if kind == "range":
            outputs += live.add_range("tag_1", payload, arrival)
        else:
            outputs += live.add_detections(stamp, payload[0], arrival, payload[1])
    return outputs + live.flush(float("inf"))


def _events(data):
    return sorted([(m.stamp, "range", m) for m in data.ranges["tag_1"]]
                  + [(s, "frame", (b, f)) for s, b, f, _ in data.frames], key=lambda e: (e[0], e[1] != "range"))


def test_reorder_window_restores_stamp_order_and_matches_offline(setup):
    config, data = setup
    offline = run_fusion(config, camera_models(config, data.camera_infos), data)[0]["tag_1"]["fused"]
    live = LiveFusion(config, camera_models(config, data.camera_infos), reorder_window=0.05,
                      time_jump=1.0)
    outputs = _feed(live, _events(data), jitter=0.03, rng=np.random.default_rng(2))
    fused = [o.estimate for o in outputs if o.filter == "fused"]
    assert live.counts["dropped_late"] == 0
    assert len(fused) == len(offline)
    assert all(np.array_equal(a.x, b.x) for a, b in zip(fused, offline))
    wsn = [o for o in outputs if o.filter == "wsn"]
    assert len(wsn) > 0.9 * len(data.ranges["tag_1"])


def test_without_window_late_measurements_are_dropped_and_counted(setup):
    config, data = setup
    live = LiveFusion(config, None, reorder_window=0.0, time_jump=1.0)
    _feed(live, _events(data), jitter=0.1, rng=np.random.default_rng(2))
    assert live.counts["dropped_late"] > 0


def _started_live():
    config = build_config({"anchors.a": [0, 0, 2], "anchors.b": [3, 0, 2], "anchors.c": [0, 4, 2],
                           "camera.enabled": False, "start_ranges": 3})
    live = LiveFusion(config, None, reorder_window=0.0, time_jump=1.0)
    for t in np.arange(100.0, 101.0, 0.1):
        for anchor in "abc":
            live.add_range("tag_1", RangeMeasurement(t, anchor, 2.0, 0.01), t)
    assert live.fused["tag_1"].initialised
    return live


def test_one_mis_stamped_range_is_rejected_not_a_time_jump():
    live = _started_live()
    for stamp, arrival in ((50.0, 101.05), (3700.0, 101.1), (0.0, 101.15)):  # back, ahead, at 0
        live.add_range("tag_1", RangeMeasurement(stamp, "a", 2.0, 0.01), arrival)
    assert live.counts["rejected_ranges.stamp_stale"] == 2
    assert live.counts["rejected_ranges.stamp_future"] == 1
    assert live.counts["time_jump_resets"] == 0 and live.fused["tag_1"].initialised
    assert live.add_range("tag_1", RangeMeasurement(101.2, "b", 2.0, 0.01), 101.2)


def test_a_steady_clock_offset_is_learned_and_reported_not_rejected():
    config = build_config({"anchors.a": [0, 0, 2], "anchors.b": [3, 0, 2], "anchors.c": [0, 4, 2],
                           "camera.enabled": False, "start_ranges": 3})
    live = LiveFusion(config, None, reorder_window=0.0, time_jump=1.0)
    for k in range(30):  # a device clock 30 s behind the node's, from the start
        t = 100.0 + 0.1 * k
        live.add_range("tag_1", RangeMeasurement(t, "abc"[k % 3], 2.0, 0.01), t, clock=t + 30.0)
    assert live.stamps.offsets()["tags/tag_1/ranges"] == pytest.approx(30.0)
    assert live.counts["rejected_ranges.stamp_unsettled"] == SETTLE_MESSAGES - 1  # teach only
    assert live.fused["tag_1"].counts["ranges"] == 30 - (SETTLE_MESSAGES - 1)
    assert set(k for k in live.counts if k.startswith("rejected")) == {
        "rejected_ranges.stamp_unsettled"}
    assert live.counts["time_jump_resets"] == 0


def test_a_source_offset_is_the_median_of_its_latest_messages():
    clock = SourceClock(window=4)
    for offset in (5.0, 1.0, 3.0):
        clock.offsets.append(offset)
    assert clock.offset == 3.0  # odd count: the middle one
    clock.offsets.append(2.0)
    assert clock.offset == 2.5  # even count: the mean of the middle two
    clock.offsets.append(100.0)  # the window drops the oldest (5.0); one outlier cannot move it
    assert clock.offset == 2.5


def test_a_new_sources_first_message_cannot_set_its_clock():
    config = build_config({"anchors.a": [0, 0, 2], "anchors.b": [3, 0, 2], "anchors.c": [0, 4, 2],
                           "camera.enabled": False, "start_ranges": 3})
    live = LiveFusion(config, None, reorder_window=0.0, time_jump=1.0)
    live.add_range("tag_1", RangeMeasurement(3700.0, "a", 2.0, 0.01), 100.0)  # an hour ahead
    for k in range(20):
        t = 100.0 + 0.1 * k
        live.add_range("tag_1", RangeMeasurement(t, "abc"[k % 3], 2.0, 0.01), t + 0.05)
    assert live.fused["tag_1"].stamp < 200.0  # never taken an hour ahead
    assert live.stamps.offsets()["tags/tag_1/ranges"] == pytest.approx(0.05)
    assert live.counts["time_jump_resets"] == 0


def test_a_source_clock_that_steps_back_restarts_the_filters():
    live = _started_live()
    for k in range(12):  # a looped bag on wall time: every stamp now 50 s earlier
        live.add_range("tag_1", RangeMeasurement(51.0 + 0.1 * k, "abc"[k % 3], 2.0, 0.01),
                       101.0 + 0.1 * k)
    assert live.counts["time_jump_resets"] == 1
    assert 0 < live.counts["rejected_ranges.stamp_stale"] < 12
    assert live.fused["tag_1"].initialised  # started again on the new stamps


def test_the_node_clock_going_back_restarts_the_filters():
    live = _started_live()
    live.add_range("tag_1", RangeMeasurement(101.0, "a", 2.0, 0.01), 101.0, clock=10.0)
    assert live.counts["time_jump_resets"] == 1
    assert not live.fused["tag_1"].initialised


def test_a_range_outside_its_own_radio_limits_is_counted_and_ignored():
    live = _started_live()
    before = live.fused["tag_1"].x.copy()
    for distance in (0.05, 40.0, math.inf):
        m = RangeMeasurement(101.1, "a", distance, 0.01, min_range=0.1, max_range=30.0)
        assert live.add_range("tag_1", m, 101.1) == []
    assert live.counts["rejected_ranges.out_of_limits"] == 3
    assert np.array_equal(live.fused["tag_1"].x, before)
    inside = RangeMeasurement(101.2, "a", 2.0, 0.01, min_range=0.1, max_range=30.0)
    assert live.add_range("tag_1", inside, 101.2)  # applied
    unset = RangeMeasurement(101.3, "a", 40.0, 0.01, min_range=0.0, max_range=0.0)
    live.add_range("tag_1", unset, 101.3)  # no limits given: the filter's gate judges it
    assert live.counts["rejected_ranges.out_of_limits"] == 3


def test_range_limits_from_the_datasheet_override_each_ranges_own():
    config = dataclasses.replace(_started_live().config, range_limits=(0.5, 3.0))
    live = LiveFusion(config, None, reorder_window=0.0, time_jump=1.0)
    live.add_range("tag_1", RangeMeasurement(100.0, "a", 4.0, 0.01, max_range=100.0), 100.0)
    live.add_range("tag_1", RangeMeasurement(100.1, "a", 2.0, 0.01, max_range=1.0), 100.1)
    assert live.counts["rejected_ranges.out_of_limits"] == 1


def test_no_default_assumes_where_the_tag_is_the_extent_rule_is_opt_in():
    live = _started_live()
    assert live.max_range == math.inf  # default: off
    live.add_range("tag_1", RangeMeasurement(101.1, "a", 16.0, 0.01), 101.1)
    assert live.counts["rejected_ranges.implausible"] == 0
    config = dataclasses.replace(live.config, max_range_margin=10.0)
    opted = LiveFusion(config, None, reorder_window=0.0, time_jump=1.0)
    assert opted.max_range == pytest.approx(5.0 + 10.0)
    assert opted.add_range("tag_1", RangeMeasurement(101.1, "a", 16.0, 0.01), 101.1) == []
    assert opted.counts["rejected_ranges.implausible"] == 1


def test_a_tag_60_m_from_a_2_m_cluster_of_anchors_is_tracked():
    """Anchors on a vehicle, the tag walking 60 m away: the extent rule rejected every range."""
    anchors = {"a": (0.0, 0.0, 1.5), "b": (2.0, 0.0, 1.2), "c": (0.0, 2.0, 1.8),
               "d": (2.0, 2.0, 1.4)}
    config = build_config({**{f"anchors.{k}": list(v) for k, v in anchors.items()},
                           "camera.enabled": False, "range_sigma": 0.1})
    live = LiveFusion(config, None, reorder_window=0.0, time_jump=1.0)
    rng = np.random.default_rng(3)
    outputs, truth = [], []
    for k, t in enumerate(np.arange(0.0, 60.0, 0.03)):
        tag = np.array([60.0 + 0.5 * t / 60.0, 1.0 + 10.0 * np.sin(t / 20.0), 1.0])
        name = "abcd"[k % 4]
        distance = np.linalg.norm(tag - anchors[name]) + rng.normal(0.0, 0.1)
        m = RangeMeasurement(1000.0 + t, name, float(distance), 0.01, 0.0, 100.0)
        step = live.add_range("tag_1", m, 1000.0 + t)
        outputs += step
        truth += [tag[:2]] * len(step)
    assert live.counts["rejected_ranges.out_of_limits"] + live.counts[
        "rejected_ranges.implausible"] == 0
    assert live.fused["tag_1"].counts["rejected_ranges.gated"] < 0.01 * len(truth)
    late = [(o.estimate.x[[0, 2]], p) for o, p in zip(outputs, truth)
            if o.filter == "wsn" and o.estimate.stamp > 1020.0]
    error = np.array([np.linalg.norm(x - p) for x, p in late])
    radial = np.array([abs(np.linalg.norm(x - 1.0) - np.linalg.norm(p - 1.0)) for x, p in late])
    assert len(late) > 1000 and np.median(radial) < 0.3 and np.sqrt(np.mean(error**2)) < 3.0


def test_boxes_that_are_no_boxes_are_counted_and_the_other_boxes_still_used():
    """A NaN, empty or negative box from a faulty or hostile publisher made the image tracks'
    assignment raise (the crowd's params have binding on: fusion_node died on input). Such boxes
    are counted and left out, and the fusion is the same as without them."""
    config = build_config(load_params_file(ROOT / "bags" / "crowd.yaml"))
    data = load_bag(ROOT / "bags" / "crowd", config.tag_ids)
    cameras = camera_models(config, data.camera_infos)
    clean, _ = run_fusion(config, cameras, data)
    bad = [Box(math.nan, 100.0, 20.0, 50.0), Box(100.0, 100.0, 0.0, 0.0),
           Box(100.0, 100.0, -5.0, -10.0), Box(math.inf, 100.0, 20.0, 50.0),
           Box(100.0, 100.0, 20.0, math.nan), Box(100.0, 100.0, 20.0, 50.0, math.nan)]
    assert not any(box.valid for box in bad) and Box(100.0, 100.0, 20.0, 50.0).valid
    data.frames = [(stamp, [*boxes, bad[k % len(bad)]], frame, look)
                   for k, (stamp, boxes, frame, look) in enumerate(data.frames)]
    series, counts = run_fusion(config, cameras, data)
    assert counts["live"]["rejected_detections.invalid_box"] == len(data.frames)
    fused = [[e.x.tolist() for e in run[config.tag_ids[0]]["fused"]] for run in (series, clean)]
    assert fused[0] == fused[1]


def test_predicted_output_moves_with_velocity_and_leaves_filter_alone():
    config = build_config({"anchors.a": [0, 0, 2], "anchors.b": [3, 0, 2], "anchors.c": [0, 4, 2],
                           "camera.enabled": False, "start": "fixed"})
    tracker = TagTracker(dataclasses.replace(config), None)
    tracker.add_range(RangeMeasurement(10.0, "a", 2.0, 0.01))
    tracker.x = np.concatenate([[1.0, 0.5, 1.0, 0.0], tracker.x[4:]])
    ahead = tracker.predicted(12.0)
    assert ahead.x[0] == pytest.approx(2.0)
    assert ahead.P[0, 0] > tracker.P[0, 0]
    assert tracker.stamp == 10.0


def test_a_late_range_waits_only_for_its_own_tag():
    config = build_config({"anchors.a": [0, 0, 2], "anchors.b": [3, 0, 2], "anchors.c": [0, 4, 2],
                           "camera.enabled": False, "start_ranges": 3,
                           "tag_ids": ["tag_1", "tag_2"]})
    live = LiveFusion(config, None, reorder_window=0.0, time_jump=1.0)
    for k in range(30):
        t = 100.0 + 0.1 * k
        for tag in ("tag_1", "tag_2"):
            live.add_range(tag, RangeMeasurement(t, "abc"[k % 3], 2.0, 0.01), t)
    live.add_range("tag_1", RangeMeasurement(103.5, "a", 2.0, 0.01), 103.5)
    assert live.add_range("tag_2", RangeMeasurement(103.2, "b", 2.0, 0.01), 103.55)  # applied
    assert live.add_range("tag_1", RangeMeasurement(103.3, "b", 2.0, 0.01), 103.6) == []
    assert live.counts["dropped_late"] == 1  # only the one older than its own tag's newest


FOUR_ANCHORS = {"anchors.a": [0.0, 0.0, 2.0], "anchors.b": [4.0, 0.0, 2.0],
                "anchors.c": [0.0, 8.0, 2.0], "anchors.d": [4.0, 8.0, 2.0]}
SIDE_CAMERA = {"camera.position": [2.0, -1.0, 1.0], "camera.measurement": "pixel",
               "camera.orientation": [0.7071068, 0.0, 0.0, -0.7071068],
               "camera.box_centre_height": 1.0}


def _anchor_points() -> dict:
    return {name.split(".")[1]: np.array(p) for name, p in FOUR_ANCHORS.items()}


def _person_box(model, tag: np.ndarray) -> Box:
    """The box of a person 1.75 m tall carrying the tag, as the camera `model` sees it."""
    pixel, lam = model.project(tag)
    return Box(*model.distort(pixel), 0.4 * 500 * 1.75 / lam, 500 * 1.75 / lam, 0.9)


def test_a_camera_frame_holds_back_only_the_tags_it_updated():
    """A range stamped before a camera frame is still applied when that frame did not update its
    tag (a detector's boxes need not cost the other tags their ranges); a frame older than its
    camera's last one is late."""
    config = build_config({**FOUR_ANCHORS, **SIDE_CAMERA, "tag_ids": ["tag_1", "tag_2"],
                           "start_ranges": 4})
    cameras = camera_models(config, {})
    live = LiveFusion(config, cameras, reorder_window=0.0, time_jump=1.0)
    where = {"tag_1": np.array([2.0, 5.0, 1.0]), "tag_2": np.array([0.5, 1.5, 1.0])}
    points = _anchor_points()

    def range_of(tag, stamp, anchor):
        distance = float(np.linalg.norm(where[tag] - points[anchor]))
        return live.add_range(tag, RangeMeasurement(stamp, anchor, distance, 0.01), stamp)

    box = _person_box(cameras["camera_optical"], where["tag_1"])
    for k in range(3 * SETTLE_MESSAGES):
        t = 100.0 + 0.1 * k
        for tag in where:
            range_of(tag, t, "abcd"[k % 4])
        live.add_detections(t + 0.05, [], t + 0.05, "camera_optical")
    assert live.fused["tag_1"].initialised and live.fused["tag_2"].initialised
    t = 100.0 + 0.1 * 3 * SETTLE_MESSAGES  # just after the last ranges and frames
    frame = live.add_detections(t, [box], t, "camera_optical")
    assert [o.tag_id for o in frame] == ["tag_1"]  # the box is tag_1's only
    assert range_of("tag_2", t - 0.02, "a")  # before the frame, but the frame left tag_2 alone
    assert range_of("tag_1", t - 0.02, "a") == []  # the frame moved tag_1 past it
    assert live.add_detections(t - 0.01, [box], t, "camera_optical") == []  # after a newer frame
    assert live.counts["dropped_late"] == 2
    used = [live.add_detections(t + 0.1 * k, [box], t + 0.1 * k, "camera_optical", appearance=bad)
            for k, bad in enumerate((np.zeros((2, LENGTH)), np.full((1, LENGTH), np.nan),
                                     np.zeros((1, 3))), start=1)]
    assert live.counts["rejected_detections.invalid_appearance"] == 3
    assert all([o.tag_id for o in outputs] == ["tag_1"] for outputs in used)  # boxes still used


def _camera_live(frame_wait: float):
    """One tag seen by one camera, started on ranges stamped as they arrive (reorder window
    0.05 s); returns the fusion, a function adding a range of the tag's true position, the
    tag's box, and the stamp after the last range."""
    config = build_config({**FOUR_ANCHORS, **SIDE_CAMERA, "start_ranges": 4})
    cameras = camera_models(config, {})
    live = LiveFusion(config, cameras, reorder_window=0.05, time_jump=1.0, frame_wait=frame_wait)
    tag, points = np.array([2.0, 5.0, 1.0]), _anchor_points()

    def range_at(stamp, arrival, k):
        anchor = "abcd"[k % 4]
        distance = float(np.linalg.norm(tag - points[anchor]))
        return live.add_range("tag_1", RangeMeasurement(stamp, anchor, distance, 0.01), arrival)

    box = _person_box(cameras["camera_optical"], tag)
    for k in range(4 * SETTLE_MESSAGES):
        range_at(100.0 + 0.05 * k, 100.0 + 0.05 * k, k)
        live.add_detections(100.0 + 0.05 * k, [], 100.0 + 0.05 * k, "camera_optical")  # settles
    live.flush(100.005 + 0.05 * 4 * SETTLE_MESSAGES)
    assert live.fused["tag_1"].initialised
    return live, range_at, box, 100.0 + 0.05 * 4 * SETTLE_MESSAGES


@pytest.mark.parametrize("frame_wait", [0.0, 0.2])
def test_a_frame_waits_for_the_ranges_stamped_before_it(frame_wait):
    """A node working through a backlog takes a frame that DDS kept (its camera's newest) before
    older ranges: with frame_wait the frame waits for a range stamped after it, so the ranges
    stamped before it are applied in order; without, the frame moves the tag and they are late."""
    live, range_at, box, t = _camera_live(frame_wait)
    frame_stamp, arrival = t + 0.12, t + 0.01
    assert live.add_detections(frame_stamp, [box], arrival, "camera_optical") == []
    outputs = live.flush(arrival + 0.06)  # the frame has waited the reorder window
    for k, stamp in enumerate((t, t + 0.05, t + 0.1, t + 0.15)):  # the backlog comes in
        outputs += range_at(stamp, arrival + 0.07 + 0.02 * k, k)
    outputs += live.flush(math.inf)
    fused = [o.estimate.stamp for o in outputs if o.filter == "fused"]
    if frame_wait:
        assert live.counts["dropped_late"] == 0 and fused == sorted(fused)
        assert frame_stamp in fused and live.fused["tag_1"].counts["camera_updates"] == 1
    else:
        assert live.counts["dropped_late"] == 3  # the ranges stamped before the frame


def test_a_frame_far_ahead_of_coming_ranges_is_shed_but_not_while_the_radio_is_silent():
    """A frame more than frame_wait ahead of the ranges while they keep coming means the node is
    behind: it is shed (counted) so that the node catches up with the radio. With the radio
    silent, frames are used as before, without waiting."""
    live, range_at, box, t = _camera_live(0.2)
    assert live.add_detections(t + 0.3, [box], t + 0.01, "camera_optical") == []
    assert live.counts["rejected_detections.ahead_of_ranges"] == 1
    assert live.flush(t + 0.1) == [] and not live._queue
    outputs = live.add_detections(t + 0.5, [box], t + 0.5, "camera_optical")
    outputs += live.flush(t + 0.56)  # the window, and no range has come for 0.2 s: no wait
    assert [o.estimate.stamp for o in outputs] == [t + 0.5]
    assert live.counts["rejected_detections.ahead_of_ranges"] == 1


def test_a_waiting_frame_is_used_once_the_ranges_stop():
    """A frame waits for a range stamped after it only while ranges keep coming: when none has
    come for frame_wait, it is applied."""
    live, _, box, t = _camera_live(0.2)
    assert live.add_detections(t + 0.05, [box], t + 0.06, "camera_optical") == []
    assert live.flush(t + 0.14) == []  # waited the window; the last range came 0.19 s ago
    assert [o.estimate.stamp for o in live.flush(t + 0.16) if o.filter == "fused"] == [t + 0.05]


def test_a_bag_replayed_fast_keeps_its_frames_through_a_radio_gap():
    """Whether ranges keep coming is judged by the node's clock (a replayed bag's /clock), so a
    bag played 6x faster than real time keeps the frames of a radio gap: 0.5 s of data without
    ranges is 0.08 s of wall time."""
    live, _, box, t = _camera_live(0.2)
    wall = t + 0.5 / 6.0
    assert live.add_detections(t + 0.5, [box], wall, "camera_optical", clock=t + 0.5) == []
    assert live.counts["rejected_detections.ahead_of_ranges"] == 0
    outputs = live.flush(wall + 0.06, clock=t + 0.5 + 6.0 * 0.06)
    assert [o.estimate.stamp for o in outputs if o.filter == "fused"] == [t + 0.5]
