"""The tag tracker: the loop of Fig. 3 over time-ordered ranges and detections, for one tag.

Two modes share one predict (motion.predict) and one update (ekf.update, scalar: ekf.joseph_scalar):
- `paper`: every incoming range starts a cycle that uses the n latest ranges with
  R = diag(sigma_i^2 + w_i), w_i = n - i (Eq. 11, 22), plus the newest detection if one arrived.
- `sequential`: each range and each detection is used once, at its own stamp, as a scalar update
  with chi-square gating; the state carries each anchor's range errors and the white range noise
  is learned per anchor (module range_errors).
The node, the simulator checks and `evaluate` all drive this class, so their results agree.
"""
from __future__ import annotations

import dataclasses
import math
from collections import Counter, deque
from dataclasses import dataclass
from typing import NamedTuple, Sequence

import numpy as np
from numba import njit
from scipy.linalg import block_diag

from people_detector.detections import Box

from . import camera_measurement, ekf, image_tracks, integrity, motion, registration
from .camera import CameraModel
from .camera_check import POSE_CHECK_GATE, POSE_CHECK_NEAR, POSE_CHECK_SIZE, CameraPoseCheck
from .camera_measurement import (PROBLEMS, USABLE, BoxObservations, CameraObservation, FrameBoxes,
                                 FrameObservations, observe_frame, prepare_boxes)
from .image_tracks import FrameTracks, TrackBinding
from ..params import FusionConfig
from .error_states import NO_COLUMNS, ErrorStates
from .range_errors import (CorrelationLearner, NoiseLearner, error_weights, learn_noise,
                           learn_whiteness, noise_variance)
from .ranges import link_floor, multilaterate, predicted_range, range_jacobian


@dataclass(frozen=True)
class RangeMeasurement:
    """One range from the tag to an anchor: stamp (s), anchor frame id, metres, variance (m^2),
    and the radio's own limits (m; sensor_msgs/Range min_range, max_range) a valid one lies in."""

    stamp: float
    anchor_id: str
    distance: float
    variance: float
    min_range: float = 0.0
    max_range: float = math.inf

    def outside_limits(self, limits: tuple[float, float] = (0.0, 0.0)) -> bool:
        """Whether the distance lies outside `limits` (m), or with (0, 0) outside the range's
        own; own limits with max_range <= min_range (or not finite) are none. NaN is not
        outside: the tracker counts it invalid."""
        low, high = limits
        if low == high == 0.0:
            low, high = self.min_range, self.max_range
            if not (math.isfinite(low) and high > low):
                return False
        return self.distance < low or self.distance > high


class Estimate(NamedTuple):
    """A-posteriori state after one filter update (a tuple: one is made per measurement)."""

    stamp: float
    x: np.ndarray
    P: np.ndarray
    camera_used: bool
    box: Box | None = None
    camera_frame: str | None = None


class CameraView(NamedTuple):
    """A camera frame as a filter sees it: its observations of the boxes from its prediction to
    the frame's stamp, and that prediction (not taken on by the filter: a frame that gives it no
    update leaves it where it was, free to take ranges stamped before the frame)."""

    seen: BoxObservations
    prior: Estimate


class RangeWindow:
    """The n latest ranges of paper mode (Eq. 11) in a ring of arrays for the compiled window
    update: anchor positions (m), distances (m), variances (m^2); `start` is the oldest slot."""

    def __init__(self, size: int) -> None:
        self.anchors, self.distances = np.zeros((size, 3)), np.zeros(size)
        self.variances = np.zeros(size)
        self.start = self.size = 0

    def __len__(self) -> int:
        return self.size

    def append(self, anchor: np.ndarray, distance: float, variance: float) -> None:
        """Add the newest range in place of the oldest one of a full window."""
        capacity = len(self.distances)
        if self.size < capacity:
            slot = (self.start + self.size) % capacity
            self.size += 1
        else:
            slot, self.start = self.start, (self.start + 1) % capacity
        self.anchors[slot], self.distances[slot], self.variances[slot] = anchor, distance, variance

    def clear(self) -> None:
        """Forget every range."""
        self.start = self.size = 0

    def ring(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, int]:
        """The arrays, the oldest slot and the number of ranges, as `_window_update` takes them."""
        return self.anchors, self.distances, self.variances, self.start, self.size


class TagTracker:
    """EKF of one tag; `cameras` ({optical frame id: model}) empty makes it the WSN-only twin.

    A fused tracker given its `radio` twin (fed the same ranges first) is kept consistent with
    it, as module `integrity` describes.
    """

    def __init__(self, config: FusionConfig, cameras: dict[str, CameraModel] | None,
                 radio: TagTracker | None = None) -> None:
        self.config = config
        self.cameras = dict(cameras or {}) if config.camera is not None else {}
        guarded = self.cameras and config.integrity_chi2 > 0.0 and config.mode == "sequential"
        self.radio = radio if guarded else None
        self.anchors = {k: np.asarray(v, dtype=float) for k, v in config.anchors.items()}
        self.anchor_rows = np.array(list(self.anchors.values())).reshape(-1, 3)
        self.anchor_index = {anchor: k for k, anchor in enumerate(self.anchors)}
        sequential = config.mode == "sequential" and config.range_errors is not None
        errors = config.range_errors if sequential else None
        if errors is not None and self.radio is not None:  # the twin learns the biases: a
            errors = dataclasses.replace(errors, bias="none")  # camera cannot bend them
        lever = (config.camera.lever_arm_sigma if self.cameras and sequential
                 and config.camera.measurement == "pixel" else 0.0)
        self.errors = ErrorStates(errors, self.anchors, lever)
        self.noise = NoiseLearner(config.range_errors.noise_window if sequential else 0,
                                  config.range_errors.min_sigma if sequential else 0.0,
                                  len(self.anchors))
        self.huber_k = config.range_errors.excess_huber_k if sequential else 0.0
        self.correlation = CorrelationLearner(
            config.range_errors.whiteness_memory if sequential else 0.0,
            config.range_errors.whiteness_gain, len(self.anchors))
        self.correlated_noise = self.errors.noise.copy()  # at scale 1 (CorrelationLearner)
        self.state_dim = motion.STATE_DIM + self.errors.dim
        self.counts: Counter[str] = Counter()
        self.range_window = RangeWindow(config.window_size)
        self.recent_ranges: deque[RangeMeasurement] = deque(maxlen=config.start_ranges)
        self.camera_checks: dict[str, CameraPoseCheck] = {}  # per camera, shared by the tags: a
        self.reset()  # restart keeps them (LiveFusion resets the checks themselves)

    def reset(self) -> None:
        """Forget the state; the next ranges start the filter again."""
        self.x: np.ndarray | None = None
        self.P: np.ndarray | None = None
        self.stamp: float | None = None
        self.startup_ranges: list[RangeMeasurement] = []
        self.range_window.clear()
        self.recent_ranges.clear()
        self.pending_boxes: tuple[str, list[Box]] | None = None
        self.consecutive_rejections = 0
        self.range_verdict = "none"  # of the last range: rejected, buffered, accepted or gated
        # of the last range applied in sequential mode: innovation (m), h P h^T (m^2) before the
        # update and the range's variance (m^2); None after a (re)start
        self.last_innovation: tuple[float, float, float] | None = None
        self.camera_held_until = -math.inf
        self.stops_seen: dict[str, float] = {}  # per camera, the check's stop this filter undid
        self.bindings: dict[str, TrackBinding] = {}

    @property
    def initialised(self) -> bool:
        """True once the filter has a state."""
        return self.x is not None

    def predicted(self, stamp: float) -> Estimate | None:
        """The state predicted to `stamp` without changing the filter (None before the start)."""
        if not self.initialised:
            return None
        if stamp <= self.stamp:  # no time to predict over: the state itself (predict is exact at 0)
            return Estimate(self.stamp, self.x, self.P, False)
        x, P = motion.predict(self.x, self.P, stamp - self.stamp,
                              self.config.process_noise_q, self.errors.decay, self.errors.noise)
        return Estimate(stamp, x, P, False)

    def add_range(self, m: RangeMeasurement) -> Estimate | None:
        """Feed one range; returns the new estimate, or None when it was rejected or buffered."""
        reason = self._range_problem(m)
        if reason:
            self.counts[f"rejected_ranges.{reason}"] += 1
            self.range_verdict = "rejected"
            return None
        self.counts["ranges"] += 1
        self.recent_ranges.append(m)
        self.range_verdict = "accepted"
        if not self.initialised:
            self.startup_ranges.append(m)
            started = self._try_start(m.stamp)
            self.range_verdict = "buffered" if started is None else "accepted"
            return started
        if self.config.mode == "paper":
            self._add_to_window(m)
            return self._keep_integrity(self._paper_cycle(m.stamp))
        return self._keep_integrity(self._sequential_range(m))

    def add_detections(self, stamp: float, boxes: Sequence[Box], frame_id: str,
                       tracks: FrameTracks | None = None) -> Estimate | None:
        """Feed one processed camera frame (possibly empty); returns an estimate if it was used.

        With one tag the box used is the usable one nearest the predicted tag (Mahalanobis),
        unambiguous and, given the frame's image `tracks` (sequential mode), of the tag's bound
        track (module image_tracks); association.assign_detections shares boxes out among
        several tags instead.
        """
        if not self.accepts_frame(stamp, boxes, frame_id):
            return None
        if self.config.mode == "paper":
            self.pending_boxes = (frame_id, list(boxes))
            return None
        binding = self.binding(frame_id, tracks)
        frame = prepare_boxes(boxes, self.cameras[frame_id], self.config.camera)
        views = observe_frame_of([self], frame, frame_id, stamp)
        feed_pose_check([self], views, frame_id)
        if self.camera_stopped(frame_id, views, 0):
            return None
        view, twin = views.view(0)
        offered = np.full((1, len(boxes)), True)
        if binding is not None and (allowed := binding.allowed(tracks)) is not None:
            offered[0] = allowed
        candidates = frame_candidates([self], views, offered,
                                      [self.config.gate_camera_radio_chi2]).of(0)
        chosen = self._unambiguous_best(view.seen, candidates)
        if binding is not None and not binding.observe(
                tracks, None if chosen is None else tracks.ids[chosen[1]],
                0.0 if chosen is None else candidates.radio_distance(chosen[1])):
            return None
        return None if chosen is None else self.apply_camera(view, chosen[1], chosen[0], twin)

    def binding(self, frame_id: str, tracks: FrameTracks | None) -> TrackBinding | None:
        """The tag's image-track binding for a camera (None without tracks or when disabled)."""
        camera = self.config.camera
        if tracks is None or not camera.track_confirm_frames:
            return None
        if frame_id not in self.bindings:
            self.bindings[frame_id] = TrackBinding(camera.track_confirm_frames,
                                                   camera.track_release_misses,
                                                   camera.track_evidence_chi2,
                                                   camera.track_unbound_chi2, self.counts,
                                                   camera.track_unbound_frames)
        return self.bindings[frame_id]

    def _unambiguous_best(self, seen: BoxObservations, candidates: Candidates
                          ) -> tuple[float, int] | None:
        """(squared distance, box index) of the candidate nearest the prediction, unless a rival
        inside the gate is nearly as near."""
        distances, indices = candidates.distances, candidates.indices
        if len(indices) < 2:  # no rival
            return (float(distances[0]), int(indices[0])) if len(indices) else None
        order = np.argsort(distances, kind="stable")
        best, rivals = order[0], order[1:]
        rivals = rivals[ekf.passes_gate(distances[rivals], self.camera_gate(seen.dof))]
        if integrity.ambiguous_rivals(seen, indices[best], distances[best], indices[rivals],
                                      distances[rivals], self.config.camera.ambiguity_chi2):
            self.counts["rejected_detections.ambiguous"] += 1
            return None
        return float(distances[best]), int(indices[best])

    def accepts_frame(self, stamp: float, boxes: Sequence[Box], frame_id: str) -> bool:
        """Count the frame; True when it can update this filter (camera, boxes, state, order)."""
        self.counts["detections"] += 1
        if not self.cameras or not boxes:
            return False
        if frame_id not in self.cameras:
            self.counts["rejected_detections.unknown_camera"] += 1
            return False
        if self.x is None:  # not started (the property costs more, for every tag and frame)
            self.counts["rejected_detections.before_start"] += 1
            return False
        if stamp < self.stamp:
            self.counts["rejected_detections.out_of_order"] += 1
            return False
        if stamp < self.camera_held_until:
            self.counts["rejected_detections.integrity_holdoff"] += 1
            return False
        silence = self.config.integrity_radio_silence
        if (silence > 0.0 and self.radio is not None and self.radio.x is not None
                and stamp - self.radio.stamp > silence):
            self.counts["rejected_detections.radio_silent"] += 1  # the tag has left, or its
            return False  # radio failed: the twin's grown covariance would let any box pass
        return True

    def camera_gate(self, dof: int) -> float:
        """Chi-square gate for a camera measurement's degrees of freedom (same tail probability)."""
        return ekf.gate_for_dof(self.config.gate_camera_chi2, dof)

    def camera_stopped(self, frame_id: str, views: FrameViews, row: int) -> bool:
        """Whether the camera's pose check (module camera_check, fed by feed_pose_check) has
        stopped the camera for this filter, row `row` of the frame's `views` (observe_frame_of);
        the first time a stop finds the filter, it takes its twin's state: what the camera did
        to it is undone, not slowly forgotten."""
        check = self.camera_checks.get(frame_id)
        if check is None or check.in_use or views.twin_rows[row] < 0:
            return False
        _, twin = views.view(row)
        self.counts["rejected_detections.camera_pose_suspect"] += 1
        if self.stops_seen.get(frame_id) != check.stopped_at:
            self.stops_seen[frame_id] = check.stopped_at
            self.counts["camera_pose_resets"] += 1
            self.x, self.P = self.errors.take(twin.prior.x, twin.prior.P, self.radio.errors)
            self.stamp = twin.prior.stamp
        return True

    def apply_camera(self, view: CameraView, index: int, distance_squared: float,
                     twin: CameraView | None = None) -> Estimate | None:
        """Gate and fuse box `index` of a camera frame seen in `view` (sequential mode): the
        filter takes on the view's prediction and updates it (checked against the radio twin's
        prediction in its `twin` view, or made again without one)."""
        observation = view.seen.observation(index)
        gate = self.camera_gate(observation.dof)
        if gate > 0.0 and not distance_squared <= gate:  # ekf.passes_gate, on one distance
            self.counts["rejected_detections.gated"] += 1
            return None
        self.x, self.P, self.stamp = view.prior.x, view.prior.P, view.prior.stamp
        share = self.config.camera.pose_check_offset_share
        check = self.camera_checks.get(observation.camera_frame) if share > 0.0 else None
        if check is not None:  # a camera off the radio by o: trust it less
            observation = observation._replace(R=observation.R + share * check.offset_covariance)
        if observation.dof == 1:
            self.x, self.P = ekf.update_scalar(self.x, self.P, float(observation.innovation[0]),
                                               observation.H[0], float(observation.R[0, 0]))
        else:
            self.x, self.P = ekf.update(self.x, self.P, observation.innovation, observation.H,
                                        observation.R)
        self.counts["camera_updates"] += 1
        return self._keep_integrity(self._estimate(observation),
                                    None if twin is None else twin.prior)

    def _keep_integrity(self, estimate: Estimate | None, twin: Estimate | None = None
                        ) -> Estimate | None:
        """After an update: a fused position inconsistent with the radio twin's (its prediction
        to this filter's stamp: `twin`, or made here) is replaced by the twin's state, and the
        camera is ignored for `integrity_holdoff` seconds."""
        if estimate is None or self.radio is None or not self.radio.initialised:
            return estimate
        twin = twin or self.radio.predicted(self.stamp)
        if integrity.twin_distance_squared(self.x, twin.x, twin.P) <= self.config.integrity_chi2:
            return estimate
        self.counts["integrity_resets"] += 1
        self.x, self.P = self.errors.take(twin.x, twin.P, self.radio.errors)
        self.stamp = twin.stamp
        self.camera_held_until = self.stamp + self.config.integrity_holdoff
        for binding in self.bindings.values():  # the camera led the filter astray
            binding.reset()
        return self._estimate()

    def _range_problem(self, m: RangeMeasurement) -> str | None:
        if m.anchor_id not in self.anchors:
            return "unknown_anchor"
        if not (math.isfinite(m.distance) and m.distance > 0.0 and math.isfinite(m.variance)):
            return "invalid"
        if self.stamp is not None and m.stamp < self.stamp:
            return "out_of_order"
        return None

    def _given_variance(self, m: RangeMeasurement) -> float:
        return m.variance if m.variance > 0.0 else self.config.range_sigma**2

    def _variance(self, m: RangeMeasurement) -> float:
        return noise_variance(self.noise.learned, self.anchor_index[m.anchor_id],
                              self._given_variance(m), self.noise.window)

    def bias(self, anchor_id: str) -> tuple[float, float]:
        """The range bias estimate of an anchor and its sigma, m ((0, 0) without bias states
        or before the start)."""
        return self.errors.bias_of(anchor_id, self.x, self.P) if self.initialised else (0.0, 0.0)

    def range_errors(self) -> dict[str, dict[str, float]]:
        """Per anchor what was learned: `bias_m` and `bias_sigma_m` (with bias states) and
        `noise_sigma_m` (the white range noise, once learned); empty before the start."""
        learned: dict[str, dict[str, float]] = {a: {} for a in self.anchors}
        if self.initialised:
            for anchor, (bias, sigma) in self.errors.biases(self.x, self.P).items():
                learned[anchor].update(bias_m=bias, bias_sigma_m=sigma)
        names = list(self.anchors)
        for row, sigma in self.noise.sigmas().items():
            learned[names[row]]["noise_sigma_m"] = sigma
        return {anchor: values for anchor, values in learned.items() if values}

    def lever_arm(self) -> dict[str, float]:
        """The learned offset of the body centre from the tag (module lever_arm), m: `ahead_m`,
        `left_m` and their `..._sigma_m`; empty without lever-arm states or before the start."""
        column = self.errors.lever
        if column is None or not self.initialised:
            return {}
        sigmas = np.sqrt(np.diag(self.P)[column:column + 2])
        return {"ahead_m": float(self.x[column]), "left_m": float(self.x[column + 1]),
                "ahead_sigma_m": float(sigmas[0]), "left_sigma_m": float(sigmas[1])}

    def _try_start(self, stamp: float) -> Estimate | None:
        """Start-up: fixed position, or least-squares multilateration over the first ranges.

        Multilateration waits for `start_ranges` ranges from >= 3 anchors, drops ranges more than
        3 sigma off the fit (multipath), and starts with its geometric covariance (J^T J)^-1 sigma^2 plus the configured initial position variance, so
        a start where the anchors constrain one axis poorly is not over-confident.
        """
        cfg = self.config
        first = self.startup_ranges
        if cfg.start == "fixed":
            position = np.asarray(cfg.initial_position)
            position_cov = np.eye(2) * cfg.initial_sigma_position**2
        elif len(first) >= cfg.start_ranges and len({m.anchor_id for m in first}) >= 3:
            variance = max(self._given_variance(m) for m in first)
            position, geometry = multilaterate([self.anchors[m.anchor_id] for m in first],
                                               [m.distance for m in first], cfg.tag_height,
                                               outlier_threshold=3.0 * math.sqrt(variance))
            position_cov = geometry * variance + np.eye(2) * cfg.initial_sigma_position**2
        else:
            return None
        self.x = np.concatenate([[position[0], 0.0, position[1], 0.0], np.zeros(self.errors.dim)])
        self.P = block_diag(np.diag([0.0, cfg.initial_sigma_velocity**2] * 2),
                            self.errors.prior_covariance)
        self.P[np.ix_([0, 2], [0, 2])] = position_cov
        self.stamp = stamp
        for m in first[-cfg.window_size:]:
            self._add_to_window(m)
        self.startup_ranges = []
        self.counts["starts"] += 1
        return self._estimate()

    def _sequential_range(self, m: RangeMeasurement) -> Estimate | None:
        """One range at its stamp, gated; a fused filter with a radio twin takes the twin's
        verdict instead, so a camera-confident state cannot refuse the ranges that contradict it."""
        cfg = self.config
        gate = cfg.gate_range_chi2
        if self.radio is not None and self.radio.range_verdict in ("accepted", "gated"):
            if self.radio.range_verdict == "gated":
                self.counts["rejected_ranges.gated_by_radio"] += 1
                self.range_verdict = "gated"
                return None
            gate = 0.0
        if self.x.shape[0] != self.state_dim:  # the kernel does not check
            raise ValueError(f"state of {len(self.x)} elements, the layout has "
                             f"{self.state_dim}")
        distance, bias_variance = m.distance, 0.0
        if self.radio is not None:  # the range less the twin's bias, and its uncertainty
            bias, bias_sigma = self.radio.bias(m.anchor_id)
            distance, bias_variance = distance - bias, bias_sigma**2
        errors, noise, whiteness = self.errors, self.noise, self.correlation
        self.x, self.P, accepted, innovation, hph, variance = _sequential_step(
            self.x, self.P, m.stamp - self.stamp, cfg.process_noise_q, errors.decay, errors.noise,
            self.correlated_noise, self.anchor_rows, self.anchor_index[m.anchor_id],
            errors.columns, errors.kinds, errors.own, errors.shared, errors.gain_share,
            distance, self._given_variance(m), bias_variance, m.stamp, cfg.tag_height, gate,
            self.huber_k, noise.learned, noise.window, noise.min_variance, whiteness.state,
            whiteness.memory, whiteness.max_gap, whiteness.gain, whiteness.limit)
        self.stamp = m.stamp
        if not accepted:
            self.counts["rejected_ranges.gated"] += 1
            self.range_verdict = "gated"
            return self._after_rejection()
        self.last_innovation = (innovation, hph, variance)
        self.consecutive_rejections = 0
        return self._estimate()

    def _after_rejection(self) -> Estimate | None:
        """Too many gated ranges in a row mean the track is lost: start again from the ranges."""
        self.consecutive_rejections += 1
        limit = self.config.reset_after_rejections
        if limit and self.consecutive_rejections >= limit:
            self.counts["restarts"] += 1
            recent = list(self.recent_ranges)
            self.reset()
            self.startup_ranges = recent
            return self._try_start(recent[-1].stamp)
        return None

    def _add_to_window(self, m: RangeMeasurement) -> None:
        self.range_window.append(self.anchors[m.anchor_id], m.distance, self._variance(m))

    def _paper_cycle(self, stamp: float) -> Estimate:
        """One cycle of Fig. 3 at the newest range's stamp: predict, n latest ranges (Eq. 11, 22)
        and, if found, the object (Eq. 20-21), whose measurement needs the prediction first."""
        observation = None
        if self.pending_boxes:
            frame_id, boxes = self.pending_boxes
            frame = prepare_boxes(boxes, self.cameras[frame_id], self.config.camera)
            views = observe_frame_of([self], frame, frame_id, stamp)
            offered = np.full((1, len(boxes)), True)
            chosen = self._unambiguous_best(views.view(0)[0].seen,
                                            frame_candidates([self], views, offered, [0.0]).of(0))
            observation = None if chosen is None else views.fused.seen(0).observation(chosen[1])
            self.pending_boxes = None
        if observation is None:
            camera = NO_CAMERA_ROWS
        else:
            camera = (observation.innovation, observation.H, observation.R)
            self.counts["camera_updates"] += 1
        self.x, self.P = _window_update(self.x, self.P, stamp - self.stamp,
                                        self.config.process_noise_q, self.errors.decay,
                                        self.errors.noise, *self.range_window.ring(),
                                        self.config.tag_height, *camera)
        self.stamp = stamp
        return self._estimate(observation)

    def _estimate(self, observation: CameraObservation | None = None) -> Estimate:
        """The current state (updates replace x and P, never mutate them: no copies needed)."""
        if observation is None:
            return Estimate(self.stamp, self.x, self.P, False)
        return Estimate(self.stamp, self.x, self.P, True, observation.box, observation.camera_frame)


class Candidates(NamedTuple):
    """The boxes of a frame a tag may use (`indices`), with their squared Mahalanobis distances
    from its prediction, and per degree of freedom from its radio twin's (the filter's own
    without a twin)."""

    distances: np.ndarray
    indices: np.ndarray
    radio: np.ndarray

    def radio_distance(self, index: int) -> float:
        """Box `index`'s squared distance per degree of freedom from the radio twin's prediction
        (the evidence image-track binding asks for)."""
        return float(self.radio[np.flatnonzero(self.indices == index)[0]])


class Priors(NamedTuple):
    """Several filters' predictions to one frame, stacked: stamps, states and covariances."""

    stamps: np.ndarray
    states: np.ndarray
    covariances: np.ndarray

    def estimate(self, k: int) -> Estimate:
        """Filter k's prediction."""
        return Estimate(float(self.stamps[k]), self.states[k], self.covariances[k], False)


class FrameViews(NamedTuple):
    """A camera frame as several started fused trackers see it from their predictions
    (`fused`, `priors`), and as their started radio twins do (`twins`, `twin_priors`, None
    when no tracker has one; `twin_rows[k]`: the row of tracker k's twin there, -1 without)."""

    fused: FrameObservations
    priors: Priors
    twins: FrameObservations | None
    twin_priors: Priors | None
    twin_rows: np.ndarray

    def view(self, k: int) -> tuple[CameraView, CameraView | None]:
        """Tracker k's CameraView of the frame and its twin's (None without one)."""
        own = CameraView(self.fused.seen(k), self.priors.estimate(k))
        row = self.twin_rows[k]
        if row < 0:
            return own, None
        return own, CameraView(self.twins.seen(row), self.twin_priors.estimate(row))


class FrameCandidates(NamedTuple):
    """The boxes of a frame each tracker may use (`usable`, trackers x boxes), with their
    squared Mahalanobis distances from its prediction (`distances`) and per degree of freedom
    from its radio twin's (`radio`; the tracker's own without a twin)."""

    usable: np.ndarray
    distances: np.ndarray
    radio: np.ndarray

    def of(self, k: int) -> Candidates:
        """Tracker k's Candidates."""
        indices = self.usable[k].nonzero()[0]
        return Candidates(self.distances[k, indices], indices, self.radio[k, indices])


def frame_candidates(trackers: Sequence[TagTracker], views: FrameViews, offered: np.ndarray,
                     radio_gates_1dof: Sequence[float]) -> FrameCandidates:
    """The usable boxes of a camera frame for each tracker (rows of `views`, observe_frame_of):
    of the boxes `offered` to it (trackers x boxes), those without a problem and, where the
    tracker has a radio twin, inside its gate `radio_gates_1dof[k]` (0: the camera gate) around
    the twin's prediction too; the boxes refused are counted in each tracker's counts by
    reason."""
    fused, dof = views.fused, views.fused.dof
    config = trackers[0].config
    gates = np.array([ekf.gate_for_dof(g or config.gate_camera_chi2, dof) for g in radio_gates_1dof])
    twins = views.twins
    twin_seen = (NO_TWIN_ROWS if twins is None else (twins.problems, twins.distances))
    usable, radio, refused = _usable_boxes(fused.problems, fused.distances, offered, *twin_seen,
                                           views.twin_rows, gates, dof)
    if np.count_nonzero(refused):  # (ndarray.any costs several times as much on a small array)
        rows, problems = np.nonzero(refused)
        for row, problem, count in zip(rows.tolist(), problems.tolist(),
                                       refused[rows, problems].tolist()):
            trackers[row].counts[REFUSED_KEYS[problem]] += count
    return FrameCandidates(usable, fused.distances, radio)


def observe_frame_of(trackers: Sequence[TagTracker], frame: FrameBoxes, frame_id: str,
                     stamp: float) -> FrameViews:
    """A camera frame (at `stamp`) as each started fused tracker sees it from its prediction,
    and as its radio twin sees it, all at once; the trackers of one fusion share its camera
    models and settings."""
    first = trackers[0]
    camera, settings, height = first.cameras[frame_id], first.config.camera, first.config.tag_height

    def observed(filters: list[TagTracker], lever_column: int | None
                 ) -> tuple[FrameObservations, Priors]:
        priors = _predicted_together(filters, stamp)
        return observe_frame(frame, priors.states, priors.covariances, camera, settings, height,
                             frame_id, lever_column), priors

    fused, priors = observed(list(trackers), first.errors.lever)
    guarded = [k for k, t in enumerate(trackers) if t.radio is not None and t.radio.x is not None]
    twin_rows = np.full(len(trackers), -1, dtype=np.int64)
    twin_rows[guarded] = np.arange(len(guarded))
    twins, twin_priors = (observed([trackers[k].radio for k in guarded], None) if guarded
                          else (None, None))
    return FrameViews(fused, priors, twins, twin_priors, twin_rows)


def feed_pose_check(trackers: Sequence[TagTracker], views: FrameViews, frame_id: str) -> None:
    """Feed the camera's pose check (module camera_check) each tag's unmistakable box of a frame,
    seen from its radio twin (`views`, observe_frame_of), whether or not the fused filter takes
    it, so that a camera whose boxes the gates refuse is seen too; all tags at once.

    A tag's box is the one usable box near its twin's prediction (POSE_CHECK_GATE) whose height
    fits a person at the twin's depth (within a factor exp(POSE_CHECK_SIZE)); none when there is
    none or more than one (a tag out of view, behind a wall, or among others must not lend the
    check somebody else's box). None either when the radio and the tag's offset from the body
    (sigma_tag_offset) place the body no better than POSE_CHECK_NEAR of its distance from the
    camera (so near, the projection is too far from linear for S to describe the innovation),
    or when that offset spans more pixels than a box centre's error (sigma_pixels): people
    walking one way, through a door, share a carry offset that would read as a turned camera."""
    check = trackers[0].camera_checks.get(frame_id) if trackers else None
    twins, priors = views.twins, views.twin_priors
    if check is None or twins is None or twins.dof != 2:
        return
    camera, settings = trackers[0].cameras[frame_id], trackers[0].config.camera
    states, P = priors.states, priors.covariances
    body = np.column_stack([states[:, 0], states[:, 2],
                            np.full(len(states), settings.box_centre_height)])
    _, depth = camera.project(body)
    a, b, d = P[:, 0, 0], P[:, 0, 2], P[:, 2, 2]
    widest = 0.5 * (a + d) + np.sqrt(0.25 * (a - d) ** 2 + b**2)  # the position's largest variance
    f, offset = camera.focal_length, settings.sigma_tag_offset
    usable = ((depth > 0.0) & (np.sqrt(widest + offset**2) <= POSE_CHECK_NEAR * depth)
              & (f * offset <= settings.sigma_pixels * depth))
    if not usable.any():
        return
    expected = f * settings.person_height / np.where(usable, depth, 1.0)
    fits = ((twins.problems == USABLE) & (twins.distances <= POSE_CHECK_GATE)
            & (np.abs(np.log(twins.frame.heights[None, :] / expected[:, None])) <= POSE_CHECK_SIZE)
            & usable[:, None])
    rows = np.flatnonzero(fits.sum(axis=1) == 1)
    if not len(rows):
        return
    boxes = np.argmax(fits[rows], axis=1)
    innovations = twins.innovations[rows, boxes]
    H = twins.H[rows]
    S = H @ P[rows] @ np.swapaxes(H, 1, 2) + twins.R[rows]
    white = np.linalg.solve(np.linalg.cholesky(S), innovations[:, :, None])[:, :, 0]
    for r, innovation, whitened in zip(rows, innovations, white):
        check.observe(float(priors.stamps[r]), innovation, whitened)


def _predicted_together(filters: Sequence[TagTracker], stamp: float) -> Priors:
    """`TagTracker.predicted` of started filters of one layout, all at once, stacked."""
    first = filters[0]
    if len(filters) == 1:  # a tag alone: its arrays as stacks of one (views where contiguous)
        states = np.ascontiguousarray(first.x[None])
        covariances = np.ascontiguousarray(first.P[None])
        noises = np.ascontiguousarray(first.errors.noise[None])
    else:  # concatenated and reshaped: np.array of a list of arrays costs more
        count, size = len(filters), first.x.shape[0]
        states = np.concatenate([f.x for f in filters]).reshape(count, size)
        covariances = np.concatenate([f.P for f in filters]).reshape(count, size, size)
        noises = np.concatenate([f.errors.noise for f in filters]).reshape(
            count, first.errors.noise.shape[0])
    return Priors(*motion.predict_each(np.array([f.stamp for f in filters]), states, covariances,
                                       stamp, first.config.process_noise_q, first.errors.decay,
                                       noises))


NO_CAMERA_ROWS = (np.zeros(0), np.zeros((0, motion.STATE_DIM)), np.zeros((0, 0)))
NO_TWIN_ROWS = (np.zeros((0, 0), dtype=np.int64), np.zeros((0, 0)))  # _usable_boxes, no twins
PROBLEM_COUNT = len(PROBLEMS)
REFUSED_KEYS = [f"rejected_detections.{'radio_disagrees' if k == USABLE else problem}"
                for k, problem in enumerate(PROBLEMS)]  # the count of each _usable_boxes refusal


@njit(cache=True)
def _usable_boxes(problems, distances, offered, twin_problems, twin_distances, twin_rows, gates,
                  dof):  # pragma: no cover
    """The boxes of a frame each filter (row) may use, as one kernel: of the `offered` ones,
    those without a problem (camera_measurement.PROBLEMS) and, where the filter has a radio
    twin (`twin_rows[k]` >= 0: the row of its problems and squared distances), inside the
    chi-square gate `gates[k]` around the twin's prediction (<= 0: no gate; a box the twin
    cannot use is outside). Returns which are usable (rows x boxes), their twin distances per
    degree of freedom `dof` (infinite elsewhere; the filter's own `distances` without a twin),
    and the boxes refused per row and problem, the twin's refusals in the USABLE slot."""
    rows, n = problems.shape
    usable = np.zeros((rows, n), dtype=np.bool_)
    radio = np.full((rows, n), np.inf)
    for k in range(rows):
        if twin_rows[k] < 0:
            radio[k] = distances[k] / dof
    refused = np.zeros((rows, PROBLEM_COUNT), dtype=np.int64)
    for k in range(rows):
        twin, gate = twin_rows[k], gates[k]
        for j in range(n):
            if not offered[k, j]:
                continue
            if problems[k, j] != USABLE:
                refused[k, problems[k, j]] += 1
                continue
            if twin >= 0:
                d = twin_distances[twin, j] if twin_problems[twin, j] == USABLE else np.inf
                if not (np.isfinite(d) and (gate <= 0.0 or d <= gate)):
                    refused[k, USABLE] += 1
                    continue
                radio[k, j] = d / dof
            usable[k, j] = True
    return usable, radio, refused


@njit(cache=True)
def _range_step(x, P, dt, q, error_decay, error_noise, anchors, anchor_index, error_columns,
                error_kinds, gain_share, distance, variance, tag_height, gate,
                huber_k):  # pragma: no cover
    """Sequential mode for one range to anchor `anchor_index` (a row of `anchors`), compiled as
    one kernel: predict to its stamp (Eq. 7), linearise the range model there (Eq. 12-13, plus
    the anchor's error states at `error_columns`, of `error_kinds`, weighted as
    range_errors.error_weights), gated scalar update, each state taking `gain_share` of its gain
    (ErrorStates.gain_share); (x, P, accepted, innovation, h P h^T before it).

    A range longer than predicted by e > `huber_k` innovation sigmas (an excess path: multipath
    only ever lengthens a range) gets the Huber weight k / e: its variance is scaled by e / k,
    so it pulls like one at k sigma would (0: off). The gate judges the unweighted innovation."""
    x, P = motion.predict(x, P, dt, q, error_decay, error_noise)
    return range_update(x, P, anchors, anchor_index, error_columns, error_kinds, gain_share,
                        distance, variance, tag_height, gate, huber_k)


@njit(cache=True)
def _sequential_step(x, P, dt, q, error_decay, error_noise, correlated_noise, anchors, row,
                     error_columns, error_kinds, own_error, shared_error, gain_share, distance,
                     given_variance, bias_variance, stamp, tag_height, gate, huber_k, learned,
                     noise_window, min_variance, whiteness, memory, max_gap, whiteness_gain,
                     limit):  # pragma: no cover
    """`_range_step` for a range to anchor `row` with what the filter learns from it, as one
    kernel: its variance is the anchor's learned white noise (range_errors.noise_variance, from
    `given_variance`, the Range's own) plus `bias_variance` (the radio twin's bias's); once
    applied, the white noise learns (range_errors.learn_noise) and, with a shared correlated
    error (`shared_error` >= 0) and a whiteness `memory`, the whiteness test resizes the
    anchor's own and the shared correlated error (CorrelationLearner: `error_noise` from
    `correlated_noise`, the same at scale 1). Returns (x, P, accepted, innovation, h P h^T
    before it, the variance used)."""
    variance = noise_variance(learned, row, given_variance, noise_window) + bias_variance
    x, P, accepted, innovation, hph = _range_step(
        x, P, dt, q, error_decay, error_noise, anchors, row, error_columns[row], error_kinds[row],
        gain_share, distance, variance, tag_height, gate, huber_k)
    if accepted:
        learn_noise(learned, row, given_variance, innovation, hph + bias_variance, noise_window,
                    min_variance)
        if shared_error >= 0 and memory:
            learn_whiteness(whiteness, row, stamp, innovation, hph + variance, memory, max_gap,
                            whiteness_gain, limit, error_noise, correlated_noise, own_error[row],
                            shared_error, True)
    return x, P, accepted, innovation, hph, variance


@njit(cache=True)
def range_update(x, P, anchors, anchor_index, error_columns, error_kinds, gain_share, distance,
                 variance, tag_height, gate, huber_k):  # pragma: no cover
    """The update half of `_range_step` at an already predicted state (x, P): (x, P, accepted,
    innovation, h P h^T); a gated range leaves x and P as they came."""
    anchor = anchors[anchor_index]
    h = range_jacobian(x, anchor, tag_height)
    residual = distance - predicted_range(x, anchor, tag_height)
    weights = error_weights(x[np.array([0, 2])], anchors, anchor_index, error_kinds, tag_height)
    for k in range(error_columns.shape[0]):
        h[error_columns[k]] = weights[k]
        residual -= weights[k] * x[error_columns[k]]
    hph = 0.0
    for i in range(x.shape[0]):
        for j in range(x.shape[0]):
            hph += h[i] * P[i, j] * h[j]
    s = hph + variance
    if gate > 0.0 and residual * residual > gate * s:
        return x, P, False, residual, hph
    if huber_k > 0.0 and residual > huber_k * np.sqrt(s):
        variance *= residual / (huber_k * np.sqrt(s))
    x, P, accepted = ekf.joseph_scalar_shared(x, P, residual, h, variance, 0.0, gain_share)
    return x, P, accepted, residual, hph


@njit(cache=True)
def _window_update(x, P, dt, q, error_decay, error_noise, anchors, distances, variances, start,
                   n, tag_height, camera_innovation, camera_H, camera_R):  # pragma: no cover
    """Paper mode's cycle as one kernel: predict by dt (Eq. 7), then the batch update of the rows
    of the window's n ranges, oldest first from ring slot `start` (Eq. 12-13), with
    R = diag(sigma_i^2 + w_i), w_i = n - i (Eq. 11, 22), stacked over the camera rows and their
    block of R (Eq. 20-21)."""
    x, P = motion.predict(x, P, dt, q, error_decay, error_noise)
    k = camera_innovation.shape[0]
    innovation, H, R = np.empty(n + k), np.zeros((n + k, x.shape[0])), np.zeros((n + k, n + k))
    for i in range(n):
        slot = (start + i) % distances.shape[0]
        innovation[i] = distances[slot] - predicted_range(x, anchors[slot], tag_height)
        H[i] = range_jacobian(x, anchors[slot], tag_height)
        R[i, i] = variances[slot] + (n - 1 - i)
    innovation[n:] = camera_innovation
    H[n:] = camera_H
    R[n:, n:] = camera_R
    return ekf.update(x, P, innovation, H, R)


def compile_kernels() -> None:
    """Have numba compile (or load from its cache) every kernel the filters call, with the types
    they call it with: a first call otherwise stalls for seconds, e.g. while a live node's first
    measurements queue up."""
    x, P, anchor = np.zeros(motion.STATE_DIM), np.eye(motion.STATE_DIM), np.ones(3)
    none = motion.NO_ERROR_STATES
    motion.predict(x, P, 0.1, 0.1, none, none)
    motion.predict_each(np.zeros(1), x[None, :], P[None, :, :], 0.1, 0.1, none, none[None, :])
    for twin, row in ((NO_TWIN_ROWS, -1), ((np.zeros((1, 1), dtype=np.int64), np.ones((1, 1))), 0)):
        _usable_boxes(np.zeros((1, 1), dtype=np.int64), np.ones((1, 1)),
                      np.ones((1, 1), dtype=bool), *twin, np.full(1, row), np.ones(1), 2)
    ekf.update_scalar(x, P, 0.0, np.ones(motion.STATE_DIM), 1.0)
    columns = NO_COLUMNS[None, :]
    noise_variance(np.full(1, np.nan), 0, 1.0, 0)  # TagTracker._variance's
    _sequential_step(x, P, 0.1, 0.1, none, none, none, anchor[None, :], 0, columns, columns,
                     np.full(1, -1), -1, np.ones(motion.STATE_DIM), 1.0, 1.0, 0.0, 0.0, 1.0, 0.0,
                     0.0, np.full(1, np.nan), 0, 0.0, np.zeros((1, 5)), 0.0, 1.0, 1.0, 10.0)
    link_floor(x, anchor[None, :], np.zeros(1, dtype=np.int64), 1.0, 0.1)  # the standing fit's
    _window_update(x, P, 0.1, 0.1, none, none, np.ones((2, 3)), np.ones(2), np.ones(2), 1, 2,
                   1.0, *NO_CAMERA_ROWS)
    camera_measurement.compile_kernels(x, P)
    image_tracks.doubtful_links(np.zeros((1, 1)), np.zeros(1, dtype=np.int64),
                                np.zeros(1, dtype=np.int64))
    image_tracks.shifts([], 0.0, [])
    registration.compile_kernels()
    camera_rows = (np.zeros(2), np.ones((2, motion.STATE_DIM)), np.eye(2))  # a pixel measurement
    ekf.update(x, P, *camera_rows)
    ekf.mahalanobis_squared(camera_rows[0][None, :], ekf.innovation_covariance(P, *camera_rows[1:]))
    ekf.mahalanobis_squared_each(camera_rows[0][None, None, :], camera_rows[1][None], P[None],
                                 camera_rows[2][None], np.ones((1, 1), dtype=bool))
