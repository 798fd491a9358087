"""The camera may only help: the fused filter kept honest by its radio-only twin, in crowds."""
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from people_detector.detections import Box
from wsn_fusion_ros.filter import ekf, integrity
from wsn_fusion_ros.filter.association import assign_detections
from wsn_fusion_ros.evaluate import evaluate
from wsn_fusion_ros.evaluation import camera_models
from wsn_fusion_ros.filter.image_tracks import (BoxTracker, FrameTracks, TrackBinding,
                                                doubtful_links, shifts)
from wsn_fusion_ros.filter.camera_measurement import observe_box
from wsn_fusion_ros.params import ParamError, build_config
from wsn_fusion_ros.filter.live import LiveFusion
from wsn_fusion_ros.filter.camera_measurement import PROBLEMS, USABLE
from wsn_fusion_ros.filter.tracker import RangeMeasurement, TagTracker, _usable_boxes

ROOT = Path(__file__).resolve().parents[1]
ANCHORS = {"anchors.a": [0.0, 0.0, 2.0], "anchors.b": [4.0, 0.0, 2.0], "anchors.c": [0.0, 8.0, 2.0],
           "anchors.d": [4.0, 8.0, 2.0]}
CAMERA = {"camera.position": [2.0, -1.0, 1.0], "camera.orientation": [0.7071068, 0.0, 0.0, -0.7071068],
          "camera.measurement": "pixel", "camera.box_centre_height": 1.0}

# these tests set 4-element motion states by hand: white ranges, no range error states
MOTION_ONLY = {"range_errors.bias": "none", "range_errors.correlated_sigma": 0.0,  # states are
               "camera.lever_arm_sigma": 0.0}  # (x, vx, y, vy), some set by hand below


def twins(**settings):
    """A fused tracker and its radio-only twin, both started at (2, 5) with the same state."""
    config = build_config({**ANCHORS, **CAMERA, **MOTION_ONLY, "start": "fixed",
                           "initial_position": [2.0, 5.0], **settings})
    twin = TagTracker(dataclasses.replace(config, camera=None), None)
    fused = TagTracker(config, camera_models(config, {}), radio=twin)
    for tracker in (twin, fused):
        tracker.add_range(RangeMeasurement(10.0, "a", float(np.hypot(np.hypot(2, 5), 1)), 0.01))
    return config, twin, fused


def person_box(camera, x, y):
    pixel, lam = camera.project(np.array([x, y, 1.0]))
    return Box(*camera.distort(pixel), 0.4 * 500 * 1.75 / lam, 500 * 1.75 / lam, 0.9)


def test_a_box_is_usable_only_offered_without_a_problem_and_inside_the_gate_around_the_twin():
    """The kernel behind tracker.frame_candidates: every way a box is refused, counted, row by
    row (a filter with its twin's row, one without a twin), and the distances per degree of
    freedom that binding weighs (the twin's, or the filter's own without one)."""
    low, behind, size = (PROBLEMS.index(p) for p in ("low_score", "behind_camera",
                                                    "implausible_size"))
    problems = np.array([USABLE, low, USABLE, behind, USABLE, USABLE, size, USABLE])
    offered = np.array([True, True, False, True, True, True, True, True])
    twin_problems = np.array([USABLE, USABLE, USABLE, USABLE, size, USABLE, USABLE, USABLE])
    twin_d2 = np.array([1.0, 0.5, 0.5, 0.5, 0.5, 9.0, 0.5, 3.0])
    own_d2 = np.array([2.0, np.inf, 4.0, np.inf, 6.0, 8.0, np.inf, 10.0])  # the filter's own

    def usable(twin_row, gate):
        return _usable_boxes(np.stack([problems] * 2), np.stack([own_d2] * 2),
                             np.stack([offered] * 2), twin_problems[None], twin_d2[None],
                             np.array([twin_row, -1]), np.full(2, gate), 2)

    ok, radio, refused = usable(0, 4.0)
    assert np.flatnonzero(ok[0]).tolist() == [0, 7] and radio[0, [0, 7]].tolist() == [0.5, 1.5]
    assert refused[0, low] == refused[0, behind] == refused[0, size] == 1
    assert refused[0, USABLE] == 2  # box 4: the twin cannot use it; box 5: outside the gate
    assert np.flatnonzero(ok[1]).tolist() == [0, 4, 5, 7] and refused[1, USABLE] == 0
    np.testing.assert_array_equal(radio[1], own_d2 / 2)  # no twin: its own distances, per dof
    assert np.flatnonzero(usable(0, 0.0)[0][0]).tolist() == [0, 5, 7]


def test_twin_distance_is_the_position_mahalanobis_distance():
    rng = np.random.default_rng(3)
    for _ in range(20):
        a = rng.normal(size=(4, 4))
        P = a @ a.T + np.eye(4)
        fused, twin = rng.normal(size=4), rng.normal(size=4)
        d = (fused - twin)[[0, 2]]
        expected = d @ np.linalg.solve(P[np.ix_([0, 2], [0, 2])], d)
        assert integrity.twin_distance_squared(fused, twin, P) == pytest.approx(expected)


def test_ambiguous_only_when_a_rival_is_within_the_margin():
    assert integrity.ambiguous(1.0, [3.0], 6.0)
    assert not integrity.ambiguous(1.0, [7.5], 6.0)
    assert not integrity.ambiguous(1.0, [], 6.0)
    assert not integrity.ambiguous(1.0, [1.0], 0.0)  # disabled


def test_a_camera_confident_wrong_state_is_reset_to_the_twin_and_the_camera_held_off():
    config, twin, fused = twins()
    # the fused filter was talked into another person 1.5 m away, and is sure of it
    fused.x = np.array([3.5, 0.0, 5.0, 0.0])
    fused.P = np.diag([0.01, 0.1, 0.01, 0.1])
    twin.P = np.diag([0.09, 0.1, 0.09, 0.1])
    truth_range = float(np.linalg.norm([2.0 - 4.0, 5.0, 1.0 - 2.0]))
    twin.add_range(RangeMeasurement(10.1, "b", truth_range, 0.01))
    estimate = fused.add_range(RangeMeasurement(10.1, "b", truth_range, 0.01))
    assert fused.counts["integrity_resets"] == 1
    assert estimate is not None and np.allclose(fused.x, twin.x)
    camera = fused.cameras["camera_optical"]
    assert fused.add_detections(10.2, [person_box(camera, 2.0, 5.0)], "camera_optical") is None
    assert fused.counts["rejected_detections.integrity_holdoff"] == 1


def test_ranges_the_twin_accepts_are_not_gated_away_by_a_confident_fused_state():
    config, twin, fused = twins(integrity_chi2=1e9)  # only the range verdict acts here
    fused.x = np.array([3.2, 0.0, 5.0, 0.0])
    fused.P = np.diag([1e-4, 0.1, 1e-4, 0.1])
    twin.P = np.diag([0.25, 0.1, 0.25, 0.1])
    truth_range = float(np.linalg.norm([2.0, 5.0, 1.0 - 2.0]))  # to anchor a at the origin
    twin.add_range(RangeMeasurement(10.1, "a", truth_range, 0.01))
    alone = TagTracker(fused.config, fused.cameras)  # the same state gating for itself
    alone.x, alone.P, alone.stamp = fused.x, fused.P, fused.stamp
    assert alone.add_range(RangeMeasurement(10.1, "a", truth_range, 0.01)) is None
    assert fused.add_range(RangeMeasurement(10.1, "a", truth_range, 0.01)) is not None
    assert fused.x[0] < 3.2  # pulled back towards the truth at x = 2


def test_a_neighbours_box_the_radio_rules_out_is_not_used():
    config, twin, fused = twins()
    twin.P = np.diag([0.01, 0.1, 0.01, 0.1])  # the radio is sure the tag is at (2, 5)
    fused.P = np.diag([1.0, 0.1, 1.0, 0.1])
    camera = fused.cameras["camera_optical"]
    assert fused.add_detections(10.1, [person_box(camera, 3.2, 5.0)], "camera_optical") is None
    assert fused.counts["rejected_detections.radio_disagrees"] == 1


def test_box_tracker_keeps_a_walker_through_misses_and_apart_from_a_neighbour():
    tracker = BoxTracker(max_gap_s=1.0)
    walker = [Box(100.0 + 5.0 * k, 200.0, 20.0, 50.0) for k in range(12)]
    neighbour = [Box(160.0 + 5.0 * k, 200.0, 20.0, 50.0) for k in range(12)]  # walks beside it
    ids = []
    for k in range(12):
        boxes = [neighbour[k]] + ([] if k in (4, 5, 6) else [walker[k]])  # walker hidden 3 frames
        ids.append(tracker.update(0.1 * k, boxes).ids)
    walker_ids = {frame[-1] for k, frame in enumerate(ids) if k not in (4, 5, 6)}
    neighbour_ids = {frame[0] for frame in ids}
    assert len(walker_ids) == 1 and len(neighbour_ids) == 1 and walker_ids != neighbour_ids
    later = tracker.update(3.0, [walker[-1]])  # seen again after the gap: a new track
    assert later.ids[0] not in walker_ids | neighbour_ids


def test_track_shifts_are_centre_distances_in_box_heights_from_the_moved_on_track():
    tracker = BoxTracker(max_gap_s=1.0)
    tracker.update(0.0, [Box(100.0, 200.0, 20.0, 50.0), Box(300.0, 200.0, 20.0, 40.0)])
    tracker.update(0.5, [Box(105.0, 200.0, 20.0, 50.0), Box(300.0, 200.0, 20.0, 40.0)])
    walker, standing = tracker.tracks[1], tracker.tracks[2]
    assert walker.velocity == pytest.approx((3.0, 0.0))  # 10 px/s smoothed by VELOCITY_GAIN
    boxes = [Box(108.0, 240.0, 20.0, 50.0), Box(300.0, 210.0, 20.0, 70.0),
             Box(300.0, 220.0, 20.0, 30.0)]
    shift = shifts([walker, standing], 1.5, boxes)
    assert shift[0, 0] == pytest.approx(np.hypot(108.0 - 108.0, 40.0) / 50.0)  # moved on 3 px
    assert shift[1, 1] == np.inf  # 70 / 40 px: taller than MAX_HEIGHT_RATIO allows
    assert shift[1, 2] == pytest.approx(20.0 / 40.0)  # 30 / 40 px is within it
    assert shifts([], 1.5, boxes).shape == (0, 3)


def test_box_tracker_breaks_tracks_where_people_meet_instead_of_swapping_them():
    tracker = BoxTracker(max_gap_s=1.0)
    walker = [Box(100.0 + 5.0 * k, 200.0, 20.0, 50.0) for k in range(12)]
    neighbour = [Box(140.0 - 5.0 * k, 200.0, 20.0, 50.0) for k in range(12)]  # crossing it
    walker_ids, neighbour_ids = set(), set()
    for k in range(12):
        boxes = [neighbour[k]] + ([] if k in (3, 4, 5) else [walker[k]])  # walker hidden behind
        ids = tracker.update(0.1 * k, boxes).ids
        neighbour_ids.add(ids[0])
        walker_ids |= set(ids[1:])
    assert not walker_ids & neighbour_ids  # no track ever carried both people
    assert len(neighbour_ids) > 1  # the neighbour's track was broken where they met


def test_people_who_look_different_keep_their_tracks_where_they_meet():
    rng = np.random.default_rng(4)
    looks = {"a": _look(0, rng), "b": _look(9, rng)}
    kept = {}
    for with_looks in (False, True):
        tracker, ids = BoxTracker(max_gap_s=1.0), {"a": set(), "b": set()}
        for k in range(20):
            boxes = [Box(100.0 + 3.0 * k, 200.0, 20.0, 50.0), Box(157.0 - 3.0 * k, 200.0, 20.0, 50.0)]
            appearance = np.array([looks["a"], looks["b"]]) if with_looks else None
            a, b = tracker.update(0.1 * k, boxes, appearance).ids
            ids["a"].add(a)
            ids["b"].add(b)
        assert not ids["a"] & ids["b"]  # never swapped
        kept[with_looks] = len(ids["a"]) + len(ids["b"])
    assert kept[True] == 2 < kept[False]  # by look, one track each; by position alone, broken


def test_a_meeting_ends_every_track_it_involved_so_none_lingers_to_break_the_next_frames():
    """Two people pass: where one box could continue either track both end, and once apart each
    person's new track simply continues (the stale tracks kept breaking them, frame after frame,
    for as long as they were near)."""
    tracker = BoxTracker(max_gap_s=1.0)
    started = []
    for k in range(20):
        a, b = 100.0 + 3.0 * k, 157.0 - 3.0 * k  # meet at k = 9.5, 1.1 box heights apart at the end
        boxes = [Box(a, 200.0, 20.0, 50.0), Box(b, 200.0, 20.0, 50.0)]
        before = tracker._next_id
        tracker.update(0.1 * k, boxes)
        started.append(tracker._next_id - before)
    assert sum(started[15:]) == 0  # apart again: the same two tracks frame after frame
    assert sum(started) <= 8 and len(tracker.tracks) == 2


def test_a_link_is_doubtful_when_a_swap_a_coasting_track_or_a_spare_box_is_nearly_as_cheap():
    inf = np.inf
    cost = np.array([[0.05, inf], [inf, 0.05]])
    assert not doubtful_links(cost, np.array([0, 1]), np.array([0, 1])).any()
    swapped = np.array([[0.05, 0.15], [0.12, 0.05]])  # the swap costs 0.27 against 0.10
    assert doubtful_links(swapped, np.array([0, 1]), np.array([0, 1])).all()
    coasting = np.array([[0.05], [0.2]])  # track 1 unlinked, nearly as near the box
    assert doubtful_links(coasting, np.array([0]), np.array([0])).all()
    spare = np.array([[0.05, 0.2]])  # box 1 unlinked, within the margin of track 0
    assert doubtful_links(spare, np.array([0]), np.array([0])).all()
    far = np.array([[0.05, 0.35]])
    assert not doubtful_links(far, np.array([0]), np.array([0])).any()


def test_a_box_that_grew_into_two_people_starts_a_new_track():
    tracker = BoxTracker(max_gap_s=1.0)
    first = tracker.update(0.0, [Box(100.0, 200.0, 20.0, 50.0)]).ids
    assert tracker.update(0.1, [Box(101.0, 200.0, 22.0, 52.0)]).ids == first
    merged = tracker.update(0.2, [Box(106.0, 200.0, 32.0, 52.0)]).ids  # someone joined it
    assert merged != first


def test_tracks_that_met_are_reported_with_the_box_that_could_be_either():
    tracker = BoxTracker(max_gap_s=1.0)
    ids = tracker.update(0.0, [Box(100.0, 200.0, 20.0, 50.0), Box(112.0, 200.0, 20.0, 50.0)]).ids
    met = tracker.update(0.1, [Box(106.0, 200.0, 20.0, 50.0)])  # one box where both were
    assert met.met == {met.ids[0]: frozenset(ids)}
    assert not set(ids) & met.live  # both ended: no stale copy near the new track


def test_a_track_off_the_radio_estimate_is_not_bound_and_a_bound_one_that_leaves_it_is_released():
    binding = TrackBinding(confirm_frames=3, release_misses=3, evidence_limit=1.5)
    one = FrameTracks([7], frozenset({7}))
    for _ in range(5):  # the box of someone 4 sigma per degree of freedom off the radio's estimate
        assert not binding.observe(one, 7, 4.0)
    assert binding.track is None
    binding = TrackBinding(confirm_frames=3, release_misses=3, evidence_limit=1.5)
    assert [binding.observe(one, 7, 0.5) for _ in range(3)] == [False, False, True]
    assert binding.observe(one, 7, 2.5)  # one poor box: the mean of the last three is 1.17
    assert not binding.observe(one, 7, 3.0) and binding.track is None  # mean 2.0: released
    assert binding.counts["camera_tracks.released_by_radio"] == 1


def test_a_track_that_passed_two_frames_in_a_row_near_the_radio_estimate_is_used_unbound():
    binding = TrackBinding(confirm_frames=5, release_misses=3, evidence_limit=1.5,
                           unbound_limit=0.5)
    one = FrameTracks([7], frozenset({7}))
    assert [binding.observe(one, 7, 0.2) for _ in range(3)] == [False, True, True]
    assert binding.track is None  # still not bound
    assert not binding.observe(one, 7, 0.8)  # too far from the radio's estimate to use unbound
    strict = TrackBinding(confirm_frames=5, release_misses=3, evidence_limit=1.5)
    assert not any(strict.observe(one, 7, 0.2) for _ in range(3))  # 0: wait for the binding
    eager = TrackBinding(confirm_frames=5, release_misses=3, evidence_limit=1.5,
                         unbound_limit=0.5, unbound_frames=1)
    assert eager.observe(one, 7, 0.2)  # used on its first frame as the tag's best box
    patient = TrackBinding(confirm_frames=5, release_misses=3, evidence_limit=1.5,
                           unbound_limit=0.5, unbound_frames=3)
    assert [patient.observe(one, 7, 0.2) for _ in range(3)] == [False, False, True]


def _offered(binding: TrackBinding, tracks: FrameTracks) -> list[bool]:
    """TrackBinding.allowed as a list of every box (None: all of them)."""
    allowed = binding.allowed(tracks)
    return [True] * len(tracks.ids) if allowed is None else allowed.tolist()


def test_the_one_box_left_where_the_tags_track_met_another_is_not_taken_while_alone():
    """The tag walks behind another person: their tracks meet in one box, which may be the other
    person with the tag hidden behind; that track is not used while it is the only one of the
    meeting in view (a person stepping out beside it is someone else, or the tag: the radio
    chooses), and its boxes are free again once it splits."""
    binding = TrackBinding(confirm_frames=2, release_misses=3, unbound_limit=0.5)
    both = FrameTracks([1, 2], frozenset({1, 2}))
    assert _offered(binding, both) == [True, True]
    binding.observe(both, 1, 0.1)
    binding.allowed(both)
    assert binding.observe(both, 1, 0.1) and binding.track == 1
    met = FrameTracks([3], frozenset({3}), {3: frozenset({1, 2})})
    assert _offered(binding, met) == [False]
    binding.observe(met, None)
    alone = FrameTracks([3], frozenset({3}))
    assert _offered(binding, alone) == [False]
    beside = FrameTracks([3, 4], frozenset({3, 4}))
    assert _offered(binding, beside) == [False, True]
    split = FrameTracks([5, 6], frozenset({5, 6}))  # track 3 ended where it parted in two
    assert _offered(binding, split) == [True, True]
    assert binding.counts["rejected_detections.maybe_hiding_tag"] == 3
    assert binding.counts["camera_tracks.bound"] == 1


def test_a_binding_is_idle_only_while_a_frame_without_its_box_can_change_nothing():
    """assign_detections skips the idle bindings of a frame's tags without a box (most tags,
    out of a camera's view): idle must mean that allowed offers every box and observing no box
    changes nothing."""
    binding = TrackBinding(confirm_frames=3, release_misses=3, evidence_limit=1.5)
    seen = FrameTracks([7], frozenset({7}))
    assert binding.idle and binding.allowed(seen) is None  # never saw the tag
    binding.observe(seen, 7, 0.5)
    assert not binding.idle  # a streak to confirm
    other = FrameTracks([8], frozenset({8}))  # track 7 ended, unmet
    binding.allowed(other)
    binding.observe(other, None)
    assert binding.idle  # the streak is over and its track gone: nothing left to watch
    for _ in range(3):
        binding.observe(seen, 7, 0.5)
    assert binding.track == 7 and not binding.idle  # bound: a frame without its box counts
    met = FrameTracks([9], frozenset({9}), {9: frozenset({7, 8})})
    binding.allowed(met)
    binding.observe(met, None)
    assert binding.track is None and not binding.idle  # released where it met another
    assert _offered(binding, FrameTracks([9], frozenset({9}))) == [False]  # maybe hiding the tag


def test_a_rival_box_where_the_best_one_is_does_not_make_the_frame_ambiguous():
    """Two people lined up along the camera's axis give two boxes at one place: either gives the
    same measurement, so the frame is used; a neighbour 0.6 m aside still makes it ambiguous."""
    config, twin, fused = twins(**{"camera.ambiguity_chi2": 6.0})
    fused.P = twin.P = np.diag([0.3, 0.1, 0.3, 0.1])
    camera = fused.cameras["camera_optical"]
    tagged = person_box(camera, 2.0, 5.0)
    behind = dataclasses.replace(tagged, u=tagged.u + 1.0, height=tagged.height * 0.95)
    assert fused.add_detections(10.1, [tagged, behind], "camera_optical") is not None
    assert fused.counts["rejected_detections.ambiguous"] == 0
    beside = person_box(camera, 2.6, 5.0)
    assert fused.add_detections(10.2, [tagged, beside], "camera_optical") is None
    assert fused.counts["rejected_detections.ambiguous"] == 1


def test_a_binding_goes_on_through_a_meeting_that_left_everyone_in_view():
    """Two people side by side: their boxes are so close that every frame both tracks end and
    two new ones start. Nobody is hidden, so the bound tag follows the box the radio picks,
    without binding anew (which took `confirm_frames` frames each time, i.e. never); where one
    box came out of the meeting the binding ends and that box's track is not taken alone."""
    binding = TrackBinding(confirm_frames=2, release_misses=3)
    pair = FrameTracks([1, 2], frozenset({1, 2}))
    binding.observe(pair, 1)
    assert binding.observe(pair, 1) and binding.track == 1
    for new in range(3, 9, 2):
        swapped = FrameTracks([new, new + 1], frozenset({new, new + 1}),
                              {new: frozenset({new - 2, new - 1}),
                               new + 1: frozenset({new - 2, new - 1})})
        assert swapped.successors(new - 2) == {new, new + 1}
        assert _offered(binding, swapped) == [True, True]
        assert binding.observe(swapped, new + 1) and binding.track == new + 1
        binding.observe(FrameTracks([new, new + 1], frozenset({new, new + 1})), new + 1)
    assert binding.counts["camera_tracks.followed"] == 3
    merged = FrameTracks([20], frozenset({20}), {20: frozenset({7, 8})})
    assert merged.successors(8) == frozenset()
    assert _offered(binding, merged) == [False]
    assert not binding.observe(merged, None) and binding.track is None


def test_binding_waits_out_a_missed_person_instead_of_taking_the_neighbour():
    binding = TrackBinding(confirm_frames=2, release_misses=2)
    both = FrameTracks([1, 2], frozenset({1, 2}))
    assert not binding.observe(both, 1)  # first frame of the streak
    assert binding.observe(both, 1)  # bound to track 1
    hidden = FrameTracks([2], frozenset({1, 2}))  # track 1's person missed, track 2 in view
    assert _offered(binding, hidden) == [False]
    assert not binding.observe(hidden, None) and binding.track == 1  # waits, keeps the binding
    assert not binding.observe(both, None) and not binding.observe(both, None)  # fails the gates
    assert binding.track is None  # released after two failures in a row


def test_tracks_stop_the_neighbour_being_used_while_the_tagged_person_is_hidden():
    config, twin, fused = twins(**{"camera.track_confirm_frames": 2})
    fused.P = twin.P = np.diag([0.3, 0.1, 0.3, 0.1])
    camera = fused.cameras["camera_optical"]
    tagged, neighbour = person_box(camera, 2.0, 5.0), person_box(camera, 2.6, 5.0)
    frames = [FrameTracks([1, 2], frozenset({1, 2}))] * 3 + [FrameTracks([2], frozenset({1, 2}))]
    used = []
    for k, tracks in enumerate(frames):
        boxes = [tagged, neighbour] if len(tracks.ids) == 2 else [neighbour]
        estimate = fused.add_detections(10.1 + 0.1 * k, boxes, "camera_optical", tracks)
        used.append(None if estimate is None else estimate.box)
    assert used[1:3] == [tagged, tagged]
    assert used[3] is None  # the neighbour's box alone in view is not taken for the tag
    untracked = twins()[2]
    untracked.P = np.diag([0.3, 0.1, 0.3, 0.1])
    assert untracked.add_detections(10.1, [neighbour], "camera_optical").box == neighbour


def test_the_detectors_mean_centre_offset_is_taken_off_the_box():
    plain, _, fused = twins()
    biased = build_config({**ANCHORS, **CAMERA, "camera.box_centre_bias": [-0.04, 0.06]})
    camera = fused.cameras["camera_optical"]
    box = person_box(camera, 2.3, 5.0)
    shifted = dataclasses.replace(box, u=box.u - 0.04 * box.height, v=box.v + 0.06 * box.height)
    expected = observe_box(box, fused.x, camera, plain.camera, 1.0)
    seen = observe_box(shifted, fused.x, camera, biased.camera, 1.0)
    np.testing.assert_allclose(seen.innovation, expected.innovation, atol=1e-9)
    assert not np.allclose(observe_box(shifted, fused.x, camera, plain.camera, 1.0).innovation,
                           expected.innovation, atol=1.0)
    with pytest.raises(ParamError, match="camera.box_centre_bias"):
        build_config({**ANCHORS, **CAMERA, "camera.box_centre_bias": [0.1]})


def test_crowd_bag_fused_no_worse_than_radio_and_scored_by_identity(tmp_path):
    result = evaluate(ROOT / "bags" / "crowd", ROOT / "bags" / "crowd.yaml", tmp_path)
    assert result["fused_to_wsn_rmse_2d"] <= 0.88  # 0.82 measured; 0.95 before the evidence
    assert result["right_box_fraction"] >= 0.95
    assert 0.0 < result["merged_box_fraction"] <= 1.0 - result["right_box_fraction"]
    assert result["counts"]["camera_tracks"]["bound"] > 0
    assert result["counts"]["by_reason"].get("rejected_ranges.gated", 0) == 0  # the twin gates
    assert "integrity_resets" in result["counts"]


def _box_off_the_radio(fused, stamp, low, high):
    """A person box beside the tag whose squared distance (2 dof) from the radio twin's
    prediction at `stamp` lies between `low` and `high`, and that distance."""
    camera, twin = fused.cameras["camera_optical"], fused.radio.predicted(stamp)
    for dx in np.arange(0.05, 3.0, 0.05):
        box = person_box(camera, 2.0 + dx, 5.0)
        seen = observe_box(box, twin.x, camera, fused.config.camera, fused.config.tag_height)
        S = seen.H @ twin.P @ seen.H.T + seen.R
        d2 = float(seen.innovation @ np.linalg.solve(S, seen.innovation))
        if low < d2 < high:
            return box, d2
    raise AssertionError("no such box")


def test_one_tag_uses_only_boxes_close_to_the_radio_and_several_tags_keep_the_camera_gate():
    """Among untagged people a box inside the wide camera gate around the radio is often
    somebody else's (crowd, default settings: 5 of 10 seeds worse than radio alone with it);
    gate_camera_radio_chi2 (1.64 for 1 dof: 3.22 for a pixel's 2) keeps those out. Several
    tags share boxes by their global assignment, which keeps gate_camera_chi2 (car bag)."""
    config, _, fused = twins()
    box, d2 = _box_off_the_radio(fused, 10.1, ekf.gate_for_dof(1.64, 2),
                                 ekf.gate_for_dof(config.gate_camera_chi2, 2))
    assert fused.add_detections(10.1, [box], "camera_optical") is None
    assert fused.counts["rejected_detections.radio_disagrees"] == 1
    _, _, wide = twins(gate_camera_radio_chi2=0.0)
    assert wide.add_detections(10.1, [box], "camera_optical").box == box
    _, _, tag_1 = twins()
    _, _, tag_2 = twins()
    tag_2.x = tag_2.x + np.array([0.0, 0.0, 3.0, 0.0])  # another tag 3 m further on
    updates = assign_detections({"tag_1": tag_1, "tag_2": tag_2}, 10.1, [box], "camera_optical")
    assert [(tag, update.box) for tag, update in updates] == [("tag_1", box)]


def test_several_tags_with_image_track_binding_take_only_boxes_close_to_the_radio():
    """With binding the track, not the assignment, says whose a box is, frame after frame: a
    tag bound to a neighbour's track was dragged along by it (tram_stop seed 10, the track of the
    passenger ahead). Such tags keep the tight gate around the radio that one tag has."""
    binding = {"camera.track_confirm_frames": 1, "camera.track_evidence_chi2": 0.0}
    tracks = FrameTracks([1], frozenset({1}))

    def update(**settings):
        config, _, tag_1 = twins(**binding, **settings)
        _, _, tag_2 = twins(**binding, **settings)
        tag_2.x = tag_2.x + np.array([0.0, 0.0, 3.0, 0.0])  # another tag 3 m further on
        box, _ = _box_off_the_radio(tag_1, 10.1, ekf.gate_for_dof(1.64, 2),
                                    ekf.gate_for_dof(config.gate_camera_chi2, 2))
        updates = assign_detections({"tag_1": tag_1, "tag_2": tag_2}, 10.1, [box],
                                    "camera_optical", tracks)
        return [(tag, e.box == box) for tag, e in updates], tag_1.counts

    updates, counts = update()
    assert updates == [] and counts["rejected_detections.radio_disagrees"] == 1
    assert update(gate_camera_radio_chi2=0.0)[0] == [("tag_1", True)]  # the camera gate only


def test_crowd_bag_at_default_association_settings_is_no_worse_than_radio(tmp_path):
    """The crowd bag with only its camera and detector described (no association settings):
    1.24x WSN-only with the wide camera gate around the radio, 0.92x with the default's."""
    doc = yaml.safe_load((ROOT / "bags" / "crowd.yaml").read_text())
    camera = doc["fusion_node"]["ros__parameters"]["camera"]
    for key in ("track_confirm_frames", "ambiguity_chi2", "track_unbound_chi2"):
        del camera[key]
    params = tmp_path / "defaults.yaml"
    params.write_text(yaml.safe_dump(doc))
    result = evaluate(ROOT / "bags" / "crowd", params, tmp_path / "out")
    assert result["fused_to_wsn_rmse_2d"] <= 0.96
    assert result["counts"]["camera_tracks"] == {}


def test_no_box_is_taken_once_the_tags_ranges_have_stopped():
    """A person who has left the radio's reach: the twin's covariance grows without ranges, so
    its gate would let far boxes pass; after integrity_radio_silence s (default 3) none is used,
    while a gap of 2 s (real UWB ranges have gaps up to 1.5 s) keeps the camera."""
    config, twin, fused = twins()
    assert config.integrity_radio_silence == 3.0
    camera = fused.cameras["camera_optical"]
    assert fused.add_detections(12.0, [person_box(camera, 2.0, 5.0)], "camera_optical")
    assert fused.add_detections(13.5, [person_box(camera, 2.0, 5.0)], "camera_optical") is None
    assert fused.counts["rejected_detections.radio_silent"] == 1
    _, _, shorter = twins(integrity_radio_silence=1.0)
    assert shorter.add_detections(11.5, [person_box(camera, 2.0, 5.0)], "camera_optical") is None
    _, _, unguarded = twins(integrity_radio_silence=0.0)  # never refused
    assert unguarded.add_detections(13.5, [person_box(camera, 2.0, 5.0)], "camera_optical")


def test_image_tracks_are_kept_only_for_binding():
    """Linking boxes into image tracks was a quarter of the fusion's time on the hallway bags,
    where nothing used the tracks (binding off by default)."""
    for settings, kept in (({}, False), ({"camera.track_confirm_frames": 3}, True)):
        config = build_config({**ANCHORS, **CAMERA, "tag_ids": ["tag"], **settings})
        live = LiveFusion(config, camera_models(config, {}), reorder_window=0.0,
                          time_jump=math.inf)
        assert bool(live.box_trackers) == kept


def _swap_walk(settings: dict, seed: int) -> tuple[float, float, float]:
    """Two people walk side by side away from the camera and swap sides, the tagged one passing
    behind the other (hidden from 3 to 5 s); returns the fused track's mean distance, from 6 s
    on, to the tagged and to the other person, and the WSN-only twin's to the tagged, m."""
    config = build_config({**ANCHORS, **CAMERA, "tag_ids": ["tag"], "range_sigma": 0.3,
                           **settings})
    cameras = camera_models(config, {})
    camera = cameras["camera_optical"]
    live = LiveFusion(config, cameras, reorder_window=0.0, time_jump=math.inf)
    anchors = {name.split(".")[1]: np.array(p) for name, p in ANCHORS.items()}
    rng = np.random.default_rng(seed)
    distances = []
    for k in range(100):
        t = 0.1 * k
        s = float(np.clip((t - 3.0) / 2.0, 0.0, 1.0))  # 0 -> 1 while they swap
        y = 3.0 + 0.4 * t
        tagged = np.array([2.0 - 0.45 * np.cos(np.pi * s), y + 0.5 * np.sin(np.pi * s), 1.0])
        other = np.array([2.0 + 0.45 * np.cos(np.pi * s), y, 1.0])
        for j, (name, anchor) in enumerate(anchors.items()):
            stamp = 100.0 + t + 0.025 * j
            distance = float(np.linalg.norm(tagged - anchor) + rng.normal(0.0, 0.3))
            live.add_range("tag", RangeMeasurement(stamp, name, distance, 0.09), stamp)
        seen = [other] if 3.0 <= t <= 5.0 else [other, tagged]
        boxes = [person_box(camera, person[0], person[1]) for person in seen]
        boxes = [dataclasses.replace(b, u=b.u + rng.normal(0, 3), v=b.v + rng.normal(0, 3))
                 for b in boxes]  # pixel noise
        live.add_detections(100.0 + t + 0.09, boxes, 100.0 + t + 0.09, "camera_optical")
        fused, twin = live.fused["tag"].x, live.wsn["tag"].x
        if t >= 6.0:
            distances.append([np.hypot(*(fused[[0, 2]] - tagged[:2])),
                              np.hypot(*(fused[[0, 2]] - other[:2])),
                              np.hypot(*(twin[[0, 2]] - tagged[:2]))])
    return tuple(np.mean(distances, axis=0))


def test_two_people_swapping_sides_the_track_does_not_follow_the_untagged_one():
    """The default (per-frame nearest box, only boxes close to the radio's estimate) and
    association over time (image tracks, camera.track_confirm_frames) keep the fused track on
    the tagged person through a swap; the per-frame nearest box inside the wide camera gate
    around the radio (gate_camera_radio_chi2 0, the default before) is led onto the other
    person on some seeds, which is what makes this test able to fail."""
    nearest = [_swap_walk({"gate_camera_radio_chi2": 0.0}, seed) for seed in range(1, 6)]
    assert any(to_other < to_tagged for to_tagged, to_other, _ in nearest)
    for settings in ({}, {"camera.track_confirm_frames": 5}):
        for seed in range(1, 6):
            to_tagged, to_other, wsn = _swap_walk(settings, seed)
            assert to_tagged < to_other and to_tagged <= 1.2 * wsn + 0.05


def _look(bin_index: int, rng: np.random.Generator) -> np.ndarray:
    """A descriptor mostly of one colour bin per body part, with a little noise."""
    from people_detector.descriptor import LENGTH, PART_LENGTH, PARTS
    histogram = rng.uniform(0.0, 0.02, size=(len(PARTS), PART_LENGTH))
    histogram[:, bin_index] += 1.0
    return np.sqrt(histogram / histogram.sum(axis=1, keepdims=True)).reshape(LENGTH)


def _crossing(with_looks: bool) -> tuple[TrackBinding, list[tuple[float, int | None, str]]]:
    """The tagged person walks right, another (who looks different) walks left in front of
    them; the tagged one is hidden for 2 s (t 3-5 s) as the other passes. The radio picks, among
    the boxes the binding allows, the one nearest where the tag is (within 50 px). Returns the
    binding and, per frame, (time, bound track, whose box that track has now)."""
    rng = np.random.default_rng(3)
    tracker, binding = BoxTracker(max_gap_s=1.0), TrackBinding(confirm_frames=3,
                                                               release_misses=3)
    bound = []
    for k in range(80):
        t = 0.1 * k
        people = {"tagged": Box(100.0 + 40.0 * t, 200.0, 40.0, 100.0),
                  "other": Box(420.0 - 40.0 * t, 205.0, 40.0, 100.0)}
        if 3.0 <= t < 5.0:
            del people["tagged"]
        names, boxes = list(people), list(people.values())
        looks = np.array([_look(0 if n == "tagged" else 5, rng) for n in names])
        tracks = tracker.update(10.0 + t, boxes, looks if with_looks else None)
        allowed = _offered(binding, tracks)
        tag_u = 100.0 + 40.0 * t
        near = [(abs(b.u - tag_u), i) for i, b in enumerate(boxes) if allowed[i]
                and abs(b.u - tag_u) < 50.0]
        chosen = tracks.ids[min(near)[1]] if near else None
        binding.observe(tracks, chosen, 0.5)
        owner = dict(zip(tracks.ids, names))
        bound.append((t, binding.track, owner.get(binding.track)))
    return binding, bound


def test_a_tagged_person_hidden_behind_another_is_bound_again_by_how_they_look():
    binding, bound = _crossing(with_looks=True)
    assert all(who in (None, "tagged") for _, _, who in bound)  # the other is never bound
    assert all(who == "tagged" for t, _, who in bound if t >= 5.25)  # back within 3 frames
    assert binding.counts["rejected_detections.unlike_lost_track"] > 0
    _, blind = _crossing(with_looks=False)  # boxes alone: the other person's track is bound
    assert any(who == "other" for _, _, who in blind)
