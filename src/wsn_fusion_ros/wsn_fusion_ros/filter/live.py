"""The live fusion loop without ROS: a reorder window in front of the trackers of every tag.

Measurements arrive from the network out of stamp order now and then. They wait in a short
window (seconds of arrival time) and are applied in stamp order, ranges before detections on equal
stamps, exactly as `evaluate` applies a bag (evaluate runs this class too). While ranges keep
coming, a camera frame also waits for a range stamped after it, and one more than `frame_wait`
ahead of them, which means the node is behind, is shed. With several tags in
sequential mode the boxes of a frame are shared out by association.assign_detections. One older
than what was already applied to its tag (a frame: to every tag) is dropped and counted; ranges
of other tags do not make it late. Before that, each stamp is judged against
the node's clock (module `stamps`; in `evaluate` the bag's log time is the clock) and each range
against the radio's limits (the Range's own min_range / max_range, or `range_limits`), never
against where the anchors are unless the opt-in extent rule is set; what fails is rejected with
a counted reason. Time goes back when the
node's clock does by more than `time_jump` seconds: every filter starts again, as
robot_localization's reset_on_time_jump. When one source's clock has stepped (a looped bag on
wall time, a device reset) that source's offset is learned anew and, for a tag's ranges, that
tag's filters start again.
With registration zones every applied estimate also feeds the tag's registrar (module
`registration`, fused and WSN-only alike); `registration.take()` hands out the transitions. In
sequential mode each range the WSN-only filter applied also feeds the tag's zero-velocity fit
(module `standing`); while it holds, both registrars take their P(inside) from it.
"""
from __future__ import annotations

import dataclasses
import heapq
import itertools
import math
from collections import Counter
from typing import NamedTuple, Sequence

import numpy as np

from people_detector.descriptor import fits
from people_detector.detections import Box

from .association import assign_detections
from .camera import CameraModel
from .camera_check import CameraPoseCheck
from .image_tracks import BoxTracker
from .motion import position, position_covariance
from ..params import FusionConfig
from .registration import Registration
from . import standing, tracker as tag_tracker
from .standing import StandingFit
from .stamps import FUTURE, JUMPED, STALE, UNSETTLED, StampPolicy
from .tracker import Estimate, RangeMeasurement, TagTracker

RANGE, DETECTIONS = 0, 1


class Output(NamedTuple):
    """An estimate to publish: which tag, which filter (`fused` or `wsn`), the estimate."""

    tag_id: str
    filter: str
    estimate: Estimate


class LiveFusion:
    """Fused and WSN-only trackers per tag, fed through one reorder window."""

    def __init__(self, config: FusionConfig, cameras: dict[str, CameraModel] | None,
                 reorder_window: float, time_jump: float, frame_wait: float = 0.0) -> None:
        self.config = config
        self.reorder_window = reorder_window
        self.frame_wait = frame_wait
        self.time_jump = time_jump
        wsn_config = dataclasses.replace(config, camera=None)
        self.wsn = {tag: TagTracker(wsn_config, None) for tag in config.tag_ids}
        self.fused = {tag: TagTracker(config, cameras, radio=self.wsn[tag])
                      for tag in config.tag_ids}
        self.camera_checks = _camera_checks(config)
        for tracker in self.fused.values():
            tracker.camera_checks = self.camera_checks
        binding = config.camera is not None and config.camera.track_confirm_frames > 0
        self.box_trackers = ({spec.frame_id: BoxTracker(config.camera.track_max_gap)
                              for spec in config.cameras} if binding else {})  # for binding only
        self.stamps = StampPolicy(config.max_future_s, config.max_age_s)
        self._range_sources = {tag: range_source(tag) for tag in config.tag_ids}
        self.max_range = config.max_range
        self.counts: Counter[str] = Counter()
        self._queue: list = []
        self._order = itertools.count()
        self.last_applied: dict[str, float] = {}  # per tag: the newest stamp that moved its filter
        self.last_frame: dict[str, float] = {}  # per camera: the stamp of its newest frame applied
        self.last_clock: float | None = None
        self.newest_range = -math.inf  # the newest stamp of a range queued, any tag
        self.range_clock = -math.inf  # the node's clock when a range was last queued
        # passenger registration of every tag, fused and WSN-only (None without zones)
        self.registration = (Registration(config.registration, config.tag_ids)
                             if config.registration else None)
        fits = {tag: self._standing_fit() for tag in config.tag_ids}
        self.standing = {tag: fit for tag, fit in fits.items() if fit is not None}

    def _standing_fit(self) -> StandingFit | None:
        """A tag's zero-velocity fit (None: off, or paper mode, which has no innovations)."""
        cfg, reg = self.config, self.config.registration
        if reg is None or reg.standing_alarm <= 0.0 or cfg.mode != "sequential":
            return None
        errors = cfg.range_errors
        return StandingFit(reg.standing_walk, reg.standing_alarm, reg.standing_min_s,
                           errors.excess_huber_k if errors else 0.0, cfg.gate_range_chi2,
                           reg.standing_link_sigma)

    def range_errors(self) -> dict[str, dict[str, dict[str, dict[str, float]]]]:
        """What each tag's filters learned about its ranges (TagTracker.range_errors):
        {tag: {"wsn": {anchor: {...}}, "fused": {...}}}."""
        return {tag: {"wsn": self.wsn[tag].range_errors(), "fused": self.fused[tag].range_errors()}
                for tag in self.config.tag_ids}

    def set_camera(self, frame_id: str, camera: CameraModel) -> None:
        """New model of a configured camera (e.g. intrinsics from a CameraInfo), for every tag."""
        for tracker in self.fused.values():
            if frame_id in tracker.cameras:
                tracker.cameras[frame_id] = camera

    def add_range(self, tag_id: str, m: RangeMeasurement, arrival: float,
                  clock: float | None = None) -> list[Output]:
        """Queue a range of a tag; returns what became ready to publish.

        `arrival` paces the reorder window (a monotonic clock, s); `clock` is the node's clock
        at arrival that stamps are judged against (ROS time, s; default: `arrival`).
        """
        if m.outside_limits(self.config.range_limits):
            self.counts["rejected_ranges.out_of_limits"] += 1
            return []
        if m.distance > self.max_range:  # the opt-in extent rule; NaN: the tracker counts it
            self.counts["rejected_ranges.implausible"] += 1
            return []
        return self._add(m.stamp, RANGE, (tag_id, m), arrival, clock, self._range_sources[tag_id])

    def add_detections(self, stamp: float, boxes: Sequence[Box], arrival: float,
                       frame_id: str, clock: float | None = None,
                       appearance: np.ndarray | None = None) -> list[Output]:
        """Queue one processed frame of camera `frame_id`, with its boxes' `appearance`
        descriptors if it has them ((boxes, length), module people_detector.appearance); returns
        what became ready to publish. A box that is no box (NaN, empty or negative: a faulty or
        hostile publisher) is counted and left out; the frame's other boxes are used, and
        descriptors that do not fit the boxes (another length, NaN) are dropped and counted."""
        keep = [box.valid for box in boxes]
        valid = [box for box, ok in zip(boxes, keep) if ok]
        if len(valid) < len(boxes):  # NaN would poison the image tracks and the gates
            self.counts["rejected_detections.invalid_box"] += len(boxes) - len(valid)
        if appearance is not None:
            if not fits(appearance, len(boxes)):
                self.counts["rejected_detections.invalid_appearance"] += 1
                appearance = None
            else:
                appearance = appearance[np.array(keep, dtype=bool)]
        return self._add(stamp, DETECTIONS, (frame_id, valid, appearance), arrival, clock,
                         detections_source(frame_id))

    def flush(self, now: float, clock: float | None = None) -> list[Output]:
        """Apply every queued measurement that has waited the reorder window (`now`: arrival
        clock; `clock`: the node's, default `now`)."""
        clock = now if clock is None else clock
        outputs = []
        while (self._queue and now - self._queue[0][3] >= self.reorder_window
               and not self._waits_for_ranges(self._queue[0], clock)):
            outputs += self._apply(*_pop(self._queue))
        return outputs

    def _ahead_of_ranges(self, stamp: float, clock: float) -> bool:
        """Whether a frame comes more than `frame_wait` s (stamp time) ahead of the ranges while
        they keep coming (by the node's clock, which runs at a replayed bag's rate): the node is
        working through a backlog (more load than it can take), and a frame, the costliest
        measurement, is shed so that it catches up with the radio."""
        return self._ranges_coming(clock) and stamp - self.newest_range > self.frame_wait

    def _waits_for_ranges(self, entry: tuple, clock: float) -> bool:
        """A frame waits, while ranges keep coming (the last one less than `frame_wait` s ago by
        the node's clock), until a range stamped at or after it has come: a node working through
        a backlog of ranges then takes a frame that DDS kept while it overwrote the older ones
        (the newest of a camera's queue) after the ranges stamped before it, not before them,
        which would make them late for every tag the frame moved."""
        stamp, kind = entry[0], entry[1]
        return kind == DETECTIONS and stamp > self.newest_range and self._ranges_coming(clock)

    def _ranges_coming(self, clock: float) -> bool:
        """Whether a range came less than `frame_wait` s ago by the node's clock."""
        return clock - self.range_clock < self.frame_wait

    def _add(self, stamp: float, kind: int, payload: object, arrival: float,
             clock: float | None, source: str) -> list[Output]:
        now = arrival if clock is None else clock
        if self.last_clock is not None and now < self.last_clock - self.time_jump:
            self._reset()  # the node's clock went back
        self.last_clock = now
        verdict = self.stamps.judge(source, stamp, now)
        if verdict in (FUTURE, STALE, UNSETTLED):
            self.counts[f"rejected_{'ranges' if kind == RANGE else 'detections'}.{verdict}"] += 1
            return []
        if verdict == JUMPED:  # the source's clock stepped; its tag starts again (a camera's
            if kind == RANGE:  # frames older than the filters' state are refused anyway)
                self._restart_tag(payload[0])
            self.stamps.restart(source, stamp, now)
        if self._late(stamp, kind, payload):
            self.counts["dropped_late"] += 1
            return []
        if kind == DETECTIONS and self._ahead_of_ranges(stamp, now):
            self.counts["rejected_detections.ahead_of_ranges"] += 1
            return []
        if kind == RANGE:
            self.newest_range, self.range_clock = max(self.newest_range, stamp), now
        if self.reorder_window <= 0.0 and not self._queue:  # nothing to wait for (evaluate)
            return self._apply(stamp, kind, payload)
        heapq.heappush(self._queue, (stamp, kind, next(self._order), arrival, payload))
        return self.flush(arrival, now)

    def _reset(self) -> None:
        self.counts["time_jump_resets"] += 1
        for tracker in [*self.fused.values(), *self.wsn.values()]:
            tracker.reset()
        for box_tracker in self.box_trackers.values():
            box_tracker.reset()
        for check in self.camera_checks.values():
            check.reset()
        self._queue.clear()
        self.stamps.reset()
        if self.registration:
            self.registration.reset()
        for fit in self.standing.values():
            fit.reset()
        self.last_applied, self.last_frame, self.last_clock = {}, {}, None
        self.newest_range, self.range_clock = -math.inf, -math.inf

    def _restart_tag(self, tag_id: str) -> None:
        """Forget one tag's filters and queued ranges (its range source jumped)."""
        self.counts["time_jump_resets"] += 1
        self.fused[tag_id].reset()
        self.wsn[tag_id].reset()
        self._queue = [e for e in self._queue if not (e[1] == RANGE and e[4][0] == tag_id)]
        heapq.heapify(self._queue)
        self.last_applied.pop(tag_id, None)
        if self.registration:
            self.registration.lost(tag_id)
        if tag_id in self.standing:
            self.standing[tag_id].reset()

    def _late(self, stamp: float, kind: int, payload: object) -> bool:
        """Older than what moved every filter it is for: a range only waits for its own tag's
        measurements, not for other tags', nor for camera frames that did not update its tag; a
        frame is late after a newer frame of its camera too (each tracker refuses what is older
        than its state)."""
        if kind == RANGE:
            return stamp < self.last_applied.get(payload[0], -math.inf)
        return stamp < self.last_frame.get(payload[0], -math.inf) or all(
            stamp < self.last_applied.get(tag, -math.inf) for tag in self.fused)

    def _apply(self, stamp: float, kind: int, payload: object) -> list[Output]:
        outputs = self._apply_measurement(stamp, kind, payload)
        if self.registration:
            for output in outputs:
                e = output.estimate
                mean, cov = position(e.x), position_covariance(e.P)
                fit = self.standing.get(output.tag_id)
                if fit is not None and output.filter == "wsn":  # the twin applied a range
                    fit.add_range(payload[1], self.wsn[output.tag_id])
                self.registration.observe(output.tag_id, output.filter, e.stamp, mean, cov,
                                          fit.estimate(e.stamp) if fit is not None else None)
        return outputs

    def _apply_measurement(self, stamp: float, kind: int, payload: object) -> list[Output]:
        outputs = []
        if kind == RANGE:
            tag_id, m = payload
            self._moved(tag_id, stamp)
            for name, trackers in (("wsn", self.wsn), ("fused", self.fused)):  # the twin first
                estimate = trackers[tag_id].add_range(m)
                if estimate is not None:
                    outputs.append(Output(tag_id, name, estimate))
            return outputs
        frame_id, boxes, appearance = payload
        self.last_frame[frame_id] = stamp
        box_tracker = self.box_trackers.get(frame_id)
        tracks = box_tracker.update(stamp, boxes, appearance) if box_tracker else None
        if len(self.fused) > 1 and self.config.mode == "sequential":
            updates = assign_detections(self.fused, stamp, boxes, frame_id, tracks)
        else:
            updates = [(tag_id, tracker.add_detections(stamp, boxes, frame_id, tracks))
                       for tag_id, tracker in self.fused.items()]
        outputs = [Output(tag_id, "fused", e) for tag_id, e in updates if e is not None]
        # a frame moves the filters it updated; in paper mode every one (its boxes wait for
        # each tag's next range cycle)
        for tag_id in (self.fused if self.config.mode == "paper" else
                       [o.tag_id for o in outputs]):
            self._moved(tag_id, stamp)
        return outputs

    def _moved(self, tag_id: str, stamp: float) -> None:
        """A measurement at `stamp` moved the tag's filters: older ones are late for it now."""
        self.last_applied[tag_id] = max(stamp, self.last_applied.get(tag_id, -math.inf))


def compile_kernels() -> None:
    """Have numba compile (or load from its cache) every kernel the live loop calls, with the
    types it calls it with: a first call otherwise stalls for seconds, e.g. while a live node's
    first measurements queue up."""
    tag_tracker.compile_kernels()
    standing.compile_kernels()


def range_source(tag_id: str) -> str:
    """The name a tag's ranges have as a stamp source (module stamps)."""
    return f"tags/{tag_id}/ranges"


def detections_source(frame_id: str) -> str:
    """The name a camera's detections have as a stamp source (module stamps)."""
    return f"{frame_id}/detections"


def _camera_checks(config: FusionConfig) -> dict[str, CameraPoseCheck]:
    """A pose check per camera (module camera_check), where the settings ask for it: the pixel
    measurement in sequential mode (the check's innovations are pixels)."""
    camera = config.camera
    if (camera is None or camera.pose_check_chi2 <= 0.0 or camera.measurement != "pixel"
            or config.mode != "sequential"):
        return {}
    return {spec.frame_id: CameraPoseCheck(camera.pose_check_window, camera.pose_check_chi2,
                                           camera.pose_check_stop_after)
            for spec in config.cameras}


def _pop(queue: list) -> tuple[float, int, object]:
    stamp, kind, _, _, payload = heapq.heappop(queue)
    return stamp, kind, payload
