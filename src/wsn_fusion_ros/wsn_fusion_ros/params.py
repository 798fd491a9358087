"""Fusion parameters: one schema shared by `evaluate`, `simulate` and `fusion_node`.

A parameters file is a ROS 2 params YAML (`<node name or /**>: ros__parameters: {...}`); nested
maps are flattened to dotted names as ROS does (`anchors.anchor_1`, `camera.position`). Every
value is checked against the schema; an error names the parameter in one line.
"""
from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
import yaml

from .filter.camera import DISTORTION_LENGTHS
from .filter.registration import RegistrationConfig, parse_polygon, polygons_overlap, shared_edges

NODE_NAME = "fusion_node"
NAME_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")  # tags/<tag_id>/ranges, <camera>/detections
ANCHOR_PREFIX = "anchors."
EXTRA_CAMERA_PREFIX = "cameras."
ZONE_PREFIX = "registration.zones."
MAIN_CAMERA = "camera"
CAMERA_POSE_KEYS = ("frame_id", "position", "orientation", "intrinsics", "distortion")
MODES = ("paper", "sequential")
CAMERA_MEASUREMENTS = ("paper", "image_plane", "pixel")
STARTS = ("multilateration", "fixed")
RANGE_BIASES = ("common", "per_anchor", "none")


class ParamError(ValueError):
    """A parameter that is missing, unknown or invalid; the message starts with its name."""


@dataclass(frozen=True)
class Valid:
    """A parameter check: `text` says which values are valid (docs/parameters.md prints it, the
    error message says "must be <text>"), `test` decides."""

    text: str
    test: Callable[[Any], bool]

    def __call__(self, value: Any) -> str | None:
        return None if self.test(value) else f"must be {self.text}"


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter: its type, default, description, optional check and unit."""

    name: str
    kind: type
    default: Any
    description: str
    check: Valid | None = None
    length: int | None = None
    unit: str = ""


_positive = Valid("> 0", lambda value: value > 0)
_non_negative = Valid(">= 0", lambda value: value >= 0)
_share = Valid("in (0, 1]", lambda value: 0 < value <= 1)
_focal_lengths = Valid("[fx, fy, cx, cy] with fx, fy > 0", lambda value: value[0] > 0 < value[1])
_distortion = Valid(f"{', '.join(map(str, DISTORTION_LENGTHS[:-1]))} or {DISTORTION_LENGTHS[-1]} "
                    "coefficients", lambda value: len(value) in DISTORTION_LENGTHS)
_range_limits = Valid("[0, 0] or [min, max] with 0 <= min < max",
                      lambda value: value[0] == value[1] == 0.0 or 0.0 <= value[0] < value[1])
_unit_quaternion = Valid("a unit quaternion (x, y, z, w)",
                         lambda value: abs(np.linalg.norm(value) - 1.0) < 1e-3)


def _one_of(options: tuple[str, ...]) -> Valid:
    return Valid(f"one of {', '.join(options)}", lambda value: value in options)


SCHEMA: tuple[ParamSpec, ...] = (
    ParamSpec("tag_ids", list, ["tag_1"], "tags to track; ranges come on tags/<tag_id>/ranges"),
    ParamSpec("world_frame", str, "map", "frame id of the anchor (WSN) coordinates and outputs"),
    ParamSpec("tag_height", float, 1.0, "height z of the tag above the floor, metres", unit="m"),
    ParamSpec("mode", str, "sequential", "paper: window of n latest ranges per cycle (Eq. 11, 22); "
              "sequential: each range once at its stamp", _one_of(MODES)),
    ParamSpec("window_size", int, 6, "paper mode: number n of latest ranges per cycle", _positive,
              unit="ranges"),
    ParamSpec("process_noise_q", float, 0.5, "white-acceleration intensity q of Eq. 10, m^2/s^3",
              _positive, unit="m²/s³"),
    ParamSpec("range_sigma", float, 0.3, "range standard deviation when a Range has no variance, m",
              _positive, unit="m"),
    ParamSpec("range_limits", list, [0.0, 0.0], "shortest and longest valid range (m), as the "
              "radio's datasheet gives them; a range outside is rejected (out_of_limits). [0, 0]: "
              "each Range's own min_range / max_range (a Range with max_range <= min_range gives "
              "none)", _range_limits, length=2, unit="m"),
    ParamSpec("max_range_margin", float, 0.0, "opt-in plausibility rule that assumes the tag "
              "stays near the anchors: a range longer than their extent (the diagonal of their "
              "bounding box) plus this margin (m) is rejected (implausible); 0: off",
              _non_negative, unit="m"),
    ParamSpec("max_future_s", float, 1.0, "a stamp more than this (s) ahead of what its source's "
              "clock offset predicts is rejected (stamp_future)", _positive, unit="s"),
    ParamSpec("max_age_s", float, 3.0, "a stamp more than this (s) behind what its source's clock "
              "offset predicts is rejected (stamp_stale); a source whose offset moves by more "
              "has jumped and the filters start again", _positive, unit="s"),
    ParamSpec("start", str, "multilateration", "start-up: multilateration over the first ranges, or "
              "fixed at initial_position", _one_of(STARTS)),
    ParamSpec("start_ranges", int, 10, "start=multilateration: ranges (from >= 3 anchors) used for "
              "the least-squares start", _positive, unit="ranges"),
    ParamSpec("initial_position", list, [0.0, 0.0], "start position (x, y) for start=fixed, metres",
              length=2, unit="m"),
    ParamSpec("initial_sigma_position", float, 1.0, "start standard deviation of position, m", _positive,
              unit="m"),
    ParamSpec("initial_sigma_velocity", float, 1.0, "start standard deviation of velocity, m/s",
              _positive, unit="m/s"),
    ParamSpec("gate_range_chi2", float, 10.83, "chi-square gate of a range (1 dof; 0 disables; "
              "sequential mode)", _non_negative),
    ParamSpec("gate_camera_chi2", float, 10.83, "chi-square gate of a camera measurement (for 1 "
              "dof; a pixel's 2 dof use the same probability; 0 disables; sequential mode)",
              _non_negative),
    ParamSpec("gate_camera_radio_chi2", float, 1.64, "one tag, or several with image-track "
              "binding (sequential mode): a box is used only inside this chi-square gate (for 1 "
              "dof, as gate_camera_chi2) around the radio-only twin's prediction, so that other "
              "people near the tag stay out; several tags without binding keep gate_camera_chi2 "
              "there, their global assignment gives each tagged person's box to its tag "
              "(0: gate_camera_chi2)", _non_negative),
    ParamSpec("integrity_chi2", float, 20.0, "the camera may only help: the fused position must "
              "stay within this chi-square (2 dof) of the radio-only twin's, else it takes the "
              "twin's state; boxes must pass a gate around the twin too "
              "(gate_camera_radio_chi2), and ranges are gated by the twin (0 disables these "
              "guards)", _non_negative),
    ParamSpec("integrity_holdoff", float, 2.0, "seconds the camera is ignored after the fused "
              "filter was reset to its radio-only twin", _non_negative, unit="s"),
    ParamSpec("integrity_radio_silence", float, 3.0, "seconds (stamp time) after a tag's last "
              "range from which its camera boxes are refused: with the radio-only twin silent "
              "nothing vouches for a box (0: never refused; the default is twice the longest gap "
              "of real UWB ranges we have seen, 1.5 s)", _non_negative, unit="s"),
    ParamSpec("reset_after_rejections", int, 30, "consecutive gated ranges that re-start the filter "
              "by multilateration (0 never)", _non_negative, unit="ranges"),
    # range errors (module filter.range_errors; sequential mode): learned online per anchor
    ParamSpec("range_errors.bias", str, "common", "range bias states: one common to all anchors "
              "(the tag's delay), one per_anchor, or none", _one_of(RANGE_BIASES)),
    ParamSpec("range_errors.bias_sigma", float, 0.5, "prior standard deviation of a range bias "
              "state, m (0: no bias states): antenna delays and excess paths that last (a wall, "
              "a car body) together", _non_negative, unit="m"),
    ParamSpec("range_errors.bias_gain", float, 0.2, "share of its Kalman gain a range update "
              "gives the bias states (a partial update: 1 the full one; the covariance is exact "
              "for the gain used, module filter.range_errors)", _share),
    ParamSpec("range_errors.bias_spread", float, 0.0, "with bias per_anchor: how far each "
              "anchor's bias lies from the part all share (the tag's delay, sigma bias_sigma), "
              "m: the biases' prior covariance is bias_sigma^2 for every pair plus "
              "bias_spread^2 on the diagonal: anchors whose own delays differ by about this much "
              "(0: independent biases of sigma bias_sigma)", _non_negative, unit="m"),
    ParamSpec("range_errors.bias_walk", float, 0.0, "random-walk drift of a range bias, "
              "m/sqrt(s) (0: a constant bias)", _non_negative, unit="m/√s"),
    ParamSpec("range_errors.correlated_sigma", float, 0.18, "stationary standard deviation of "
              "each anchor's correlated range error (multipath as the tag moves), m (0: none)",
              _non_negative, unit="m"),
    ParamSpec("range_errors.correlated_time", float, 1.0, "time constant of the correlated range "
              "error, s", _positive, unit="s"),
    ParamSpec("range_errors.excess_huber_k", float, 1.0, "a range longer than predicted by e "
              "> k innovation sigmas (multipath only lengthens ranges) gets the Huber weight "
              "k/e (0: off)", _non_negative, unit="σ"),
    ParamSpec("range_errors.noise_window", int, 300, "white range noise learned per anchor from "
              "the innovations, averaged over about this many ranges (0: use each Range's "
              "variance or range_sigma as given)", _non_negative, unit="ranges"),
    ParamSpec("range_errors.min_sigma", float, 0.1, "floor of the learned white range noise, m",
              _positive, unit="m"),
    ParamSpec("range_errors.whiteness_memory", float, 5.0, "s: time constant of the average of "
              "successive innovations' normalised product per anchor; while it is positive "
              "(errors last longer than the model allows: an excess path, a body in the way) the "
              "correlated errors' variance grows by exp(whiteness_gain x average), less the "
              "average's own scatter for white innovations (module range_errors), at most 10x "
              "(0: off)", _non_negative, unit="s"),
    ParamSpec("range_errors.whiteness_gain", float, 15.0, "see whiteness_memory: how strongly "
              "innovations that are not white raise the correlated errors' variance",
              _non_negative),
    ParamSpec("camera.enabled", bool, True, "fuse camera detections (false: ranges only)"),
    ParamSpec("camera.frame_id", str, "camera_optical", "camera optical frame id of detections"),
    ParamSpec("camera.position", list, [0.0, 0.0, 1.0], "optical frame origin in the world, m",
              length=3, unit="m"),
    ParamSpec("camera.orientation", list, [0.5, -0.5, 0.5, -0.5], "optical frame orientation in the "
              "world, quaternion (x, y, z, w)", _unit_quaternion, length=4),
    ParamSpec("camera.intrinsics", list, [500.0, 500.0, 320.0, 240.0], "fallback fx, fy, cx, cy "
              "(pixels) until a CameraInfo arrives", _focal_lengths, length=4, unit="px"),
    ParamSpec("camera.distortion", list, [0.0, 0.0, 0.0, 0.0, 0.0], "fallback distortion D "
              "(plumb_bob k1, k2, p1, p2, k3; or rational_polynomial's 8, 12 or 14)",
              _distortion),
    ParamSpec("camera.min_score", float, 0.3, "detections with a lower detector score are ignored",
              _non_negative),
    ParamSpec("camera.person_height", float, 1.75, "typical height of a person, for the box-size "
              "check, m", _positive, unit="m"),
    ParamSpec("camera.height_ratio_max", float, 2.0, "a box whose height is off the expected person "
              "height at the predicted depth by more than this factor is ignored (0 disables)",
              _non_negative),
    ParamSpec("camera.ambiguity_chi2", float, 0.0, "a frame whose best box has a rival within "
              "this squared Mahalanobis distance of it (likelihood ratio exp(x/2)) is not used "
              "(0 disables)", _non_negative),
    ParamSpec("camera.track_confirm_frames", int, 0, "association over time: a tag uses only the "
              "boxes of one image track, bound after it was the tag's best box in this many frames "
              "in a row (0: the best box of each frame, no tracks)", _non_negative, unit="frames"),
    ParamSpec("camera.track_evidence_chi2", float, 1.5, "a tag's image track is bound, and stays "
              "bound, only while its boxes' squared Mahalanobis distance from the radio-only "
              "estimate, per degree of freedom, averages at most this over the last "
              "track_confirm_frames boxes (0: any box inside the gates)", _non_negative),
    ParamSpec("camera.track_unbound_chi2", float, 0.0, "while no track is bound, a box whose "
              "track was the tag's best in track_unbound_frames frames in a row is used if its "
              "squared Mahalanobis distance from the radio-only estimate, per degree of freedom, "
              "is at most this (0: no camera update before a track is bound)", _non_negative),
    ParamSpec("camera.track_unbound_frames", int, 2, "with track_unbound_chi2: frames in a row a "
              "track must be the tag's best box before it is used unbound (fewer: more camera "
              "updates, more of them someone else's)", _positive, unit="frames"),
    ParamSpec("camera.track_release_misses", int, 3, "a tag's image track is released after its "
              "box failed the gates in this many frames in a row", _positive, unit="frames"),
    ParamSpec("camera.track_max_gap", float, 1.0, "an image track not seen for this long (s) ends",
              _positive, unit="s"),
    ParamSpec("camera.measurement", str, "pixel", "paper: back-projected x_obj with H = [1 0 0 0] "
              "(Eq. 18-21); image_plane: component along the image plane, sigma grows with depth; "
              "pixel: the box centre (u, v) with the projection's Jacobian",
              _one_of(CAMERA_MEASUREMENTS)),
    ParamSpec("camera.box_centre_height", float, 0.9, "pixel measurement: height of a person's box "
              "centre above the floor, m", _positive, unit="m"),
    ParamSpec("camera.sigma_obj", float, 0.2, "paper measurement: standard deviation of x_obj, m",
              _positive, unit="m"),
    ParamSpec("camera.sigma_pixels", float, 8.0, "image_plane and pixel measurements: box-centre "
              "standard deviation, pixels (its metric share grows with depth)", _positive, unit="px"),
    ParamSpec("camera.box_centre_bias", list, [0.0, 0.0], "the detector's mean box-centre offset "
              "(right, down) in units of the box height, taken off every box centre", length=2,
              unit="box heights"),
    ParamSpec("camera.sigma_tag_offset", float, 0.15, "image_plane and pixel measurements: spread "
              "of the tag around the body centre (hand vs body), m; with the offset learned "
              "(lever_arm_sigma), only while standing", _positive, unit="m"),
    ParamSpec("camera.lever_arm_sigma", float, 0.07, "pixel measurement, sequential mode: prior "
              "standard deviation (m) of the tag's offset from the body centre, ahead and to the "
              "left of the walking direction, learned per tag while it walks (0: not learned)",
              _non_negative, unit="m"),
    ParamSpec("camera.lever_arm_sway", float, 0.15, "with lever_arm_sigma: spread (m) of the "
              "tag around its learned offset while walking (a swinging hand)", _positive, unit="m"),
    ParamSpec("camera.pose_check_chi2", float, 9.2, "pixel measurement, sequential mode: a "
              "camera whose boxes' mean innovation against the radio-only estimate stays this far "
              "from zero (chi-square, 2 dof, over pose_check_window) is reported as "
              "camera_pose_suspect until it falls below half of this (0: no check)", _non_negative),
    ParamSpec("camera.pose_check_window", float, 5.0, "with pose_check_chi2: time constant of the "
              "mean innovation, s", _positive, unit="s"),
    ParamSpec("camera.pose_check_stop_after", float, 2.0, "with pose_check_chi2: a camera suspect "
              "this long is not used until its boxes agree with the radio again, s",
              _non_negative, unit="s"),
    ParamSpec("camera.pose_check_offset_share", float, 0.5, "with pose_check_chi2: share of the "
              "camera's mean offset from the radio (o, pixels, over pose_check_window) counted as "
              "an error of unknown sign in each box it gives: R + share o o^T (0: none)",
              _non_negative),
    # registration (module registration): zones are registration.zones.<name>: [x1, y1, ...]
    ParamSpec("registration.interior", list, ["interior"], "names of the registration.zones "
              "that make up the vehicle interior (registration is on once a zone is given)"),
    ParamSpec("registration.doors", list, ["*"], "names of the registration.zones whose "
              "shared edges with the interior are the doors (a registered state changes only "
              "after the track crossed into that side through one); '*': every zone that is not "
              "interior"),
    ParamSpec("registration.door_margin", float, 0.1, "m: a track crossing the interior's "
              "boundary this close to a door line counts as through the door", _non_negative, unit="m"),
    ParamSpec("registration.enter_probability", float, 0.73, "inside evidence accumulates while "
              "P(inside) is above this: d(evidence)/dt = logit(P) - logit(enter_probability)",
              Valid("in (0.5, 1)", lambda v: 0.5 < v < 1.0)),
    ParamSpec("registration.leave_probability", float, 0.27, "outside evidence accumulates while "
              "P(inside) is below this: d(evidence)/dt = logit(leave_probability) - logit(P)",
              Valid("in (0, 0.5)", lambda v: 0.0 < v < 0.5)),
    ParamSpec("registration.evidence", float, 1.8, "log-odds x seconds of evidence (|logit P| "
              "capped at registration.max_log_odds) that change the registered state after a "
              "door crossing", _positive, unit="log-odds·s"),
    ParamSpec("registration.first_evidence", float, 4.0, "log-odds x seconds of evidence for a "
              "state with no door crossing to go by: a tag's first, or after a gap", _positive,
              unit="log-odds·s"),
    ParamSpec("registration.max_log_odds", float, 4.0, "cap on |logit P(inside)| per second of "
              "evidence (one confident estimate cannot decide alone)", _positive, unit="log-odds"),
    ParamSpec("registration.min_dwell_s", float, 0.5, "seconds the evidence run must last "
              "before the state changes", _non_negative, unit="s"),
    ParamSpec("registration.approach_m", float, 1.0, "m: a door crossing by a track whose mean "
              "2-4 s before was closer than this to the crossing point (someone standing at "
              "the door) needs first_evidence, not evidence", _non_negative, unit="m"),
    ParamSpec("registration.gap_s", float, 1.0, "s: an update this long after the tag's previous "
              "one starts its path afresh (no door crossing is seen across the gap)", _positive,
              unit="s"),
    ParamSpec("registration.standing_alarm", float, 3.0, "nats: the test of a tag standing "
              "still (log-likelihood ratio of its ranges, moving filter against zero-velocity "
              "fit, CUSUM) says moving above this; while it stands, P(inside) is the fit's "
              "(sequential mode; 0: off)", _non_negative, unit="nats"),
    ParamSpec("registration.standing_walk", float, 0.005, "m^2/s: random walk of the position "
              "of a tag standing still (shifting from foot to foot)", _positive, unit="m²/s"),
    ParamSpec("registration.standing_min_s", float, 3.0, "s the zero-velocity fit must run "
              "without an alarm before its estimate is used", _non_negative, unit="s"),
    ParamSpec("registration.standing_link_sigma", float, 0.1, "m: an error of each link that "
              "lasts as long as the tag stands (a body or an obstacle in the way), which the "
              "zero-velocity fit cannot average away: a floor on its covariance (0: none)",
              _non_negative, unit="m"),
)
NODE_SCHEMA: tuple[ParamSpec, ...] = (
    ParamSpec("reorder_window", float, 0.05, "fusion_node: measurements wait this long (s) to be "
              "applied in stamp order; 0 applies each on arrival", _non_negative, unit="s"),
    ParamSpec("frame_wait", float, 0.2, "fusion_node: while ranges keep coming (the last one "
              "less than this long ago by the node's clock, s), a camera frame past the reorder "
              "window waits for a range stamped at or after it, so that a node working through a "
              "backlog of ranges does not apply a newer frame first and drop them as late; a "
              "frame more than this ahead of them is shed (0: off)", _non_negative, unit="s"),
    ParamSpec("time_jump", float, 1.0, "fusion_node: the node's clock going back by more than "
              "this (s) resets the filters (a looped bag's /clock, a clock reset)", _positive, unit="s"),
    ParamSpec("sensor_timeout", float, 1.0, "fusion_node: with no range for this long (s) the "
              "output is predict-only and flagged in diagnostics", _positive, unit="s"),
    ParamSpec("output_period", float, 0.1, "fusion_node: period (s) of the predict-only output "
              "while ranges are missing", _positive, unit="s"),
    ParamSpec("diagnostics_period", float, 1.0, "fusion_node: diagnostics period, s", _positive,
              unit="s"),
    ParamSpec("tag_height_sigma", float, 0.1, "fusion_node: standard deviation of the tag height "
              "in the published covariance, m", _positive, unit="m"),
    ParamSpec("publish_debug_image", bool, False, "fusion_node: overlay the projected predicted tag "
              "position on camera/image_raw as camera/debug_image (Fig. 4a)"),
    ParamSpec("executor", str, "events", "fusion_node: rclpy executor, events "
              "(rclpy.experimental's EventsExecutor, in C++: a third of the CPU per message, and "
              "messages taken in arrival order) or single_threaded (rclpy's)",
              _one_of(("events", "single_threaded"))),
)
# parameters whose names the user chooses (<...>); fusion_node takes them from the overrides
PATTERN_SCHEMA: tuple[ParamSpec, ...] = (
    ParamSpec(ANCHOR_PREFIX + "<frame_id>", list, None, "anchor position (x, y, z) in the world "
              "frame, one per anchor (at least 3); frame_id is the Range's header.frame_id",
              length=3, unit="m"),
    ParamSpec(EXTRA_CAMERA_PREFIX + "<name>.<key>", list, None, "a further camera (topics "
              "<name>/detections, <name>/camera_info): key is frame_id (default <name>_optical), "
              "position, orientation (both required), intrinsics or distortion, as camera.<key>"),
    ParamSpec(ZONE_PREFIX + "<name>", list, None, "zone polygon [x1, y1, x2, y2, ...] in the world "
              "frame (registration is on once a zone is given; registration.interior names the "
              "vehicle's)", unit="m"),
)
SPECS = {spec.name: spec for spec in SCHEMA + NODE_SCHEMA}


@dataclass(frozen=True)
class CameraConfig:
    """How detections are used, for every camera (each camera's pose is a CameraSpec)."""

    min_score: float
    person_height: float
    height_ratio_max: float
    measurement: str
    sigma_obj: float
    sigma_pixels: float
    sigma_tag_offset: float
    box_centre_height: float
    ambiguity_chi2: float = 0.0
    box_centre_bias: tuple[float, float] | list[float] = (0.0, 0.0)
    track_confirm_frames: int = 0
    track_release_misses: int = 3
    track_evidence_chi2: float = 1.5
    track_unbound_chi2: float = 0.0
    track_unbound_frames: int = 2
    track_max_gap: float = 1.0
    lever_arm_sigma: float = 0.07
    lever_arm_sway: float = 0.15
    pose_check_chi2: float = 9.2
    pose_check_window: float = 5.0
    pose_check_stop_after: float = 2.0
    pose_check_offset_share: float = 0.5

@dataclass(frozen=True)
class RangeErrorConfig:
    """Range error states and noise learning (module filter.range_errors), metres and seconds."""

    bias: str
    bias_sigma: float
    bias_walk: float
    correlated_sigma: float
    correlated_time: float
    excess_huber_k: float
    noise_window: int
    min_sigma: float
    whiteness_memory: float = 5.0
    whiteness_gain: float = 15.0
    bias_gain: float = 0.2
    bias_spread: float = 0.0


@dataclass(frozen=True)
class CameraSpec:
    """One camera: its name (topic namespace: `<name>/detections`), optical frame id and pose."""

    name: str
    frame_id: str
    position: tuple[float, ...]
    orientation: tuple[float, ...]
    intrinsics: tuple[float, ...]
    distortion: tuple[float, ...]

    @property
    def K(self) -> list[float]:
        """Row-major 3x3 intrinsic matrix A of Eq. 15 from the fallback intrinsics."""
        fx, fy, cx, cy = self.intrinsics
        return [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0]


@dataclass(frozen=True)
class FusionConfig:
    """Validated fusion settings."""

    anchors: dict[str, tuple[float, float, float]]
    tag_ids: tuple[str, ...]
    world_frame: str
    tag_height: float
    mode: str
    window_size: int
    process_noise_q: float
    range_sigma: float
    start: str
    start_ranges: int
    initial_position: tuple[float, float]
    initial_sigma_position: float
    initial_sigma_velocity: float
    gate_range_chi2: float
    gate_camera_chi2: float
    reset_after_rejections: int
    camera: CameraConfig | None
    integrity_chi2: float = 20.0
    integrity_holdoff: float = 2.0
    gate_camera_radio_chi2: float = 1.64
    integrity_radio_silence: float = 3.0
    cameras: tuple[CameraSpec, ...] = ()
    max_range_margin: float = 0.0
    range_limits: tuple[float, float] = (0.0, 0.0)
    max_future_s: float = 1.0
    max_age_s: float = 3.0
    registration: Any = None  # registration.RegistrationConfig, or None without zones
    range_errors: RangeErrorConfig | None = None  # None: white range noise as given

    @property
    def max_range(self) -> float:
        """Longest plausible range (m) of the opt-in extent rule: the anchors' bounding-box
        diagonal plus `max_range_margin`; inf while the rule is off (margin 0)."""
        if self.max_range_margin <= 0.0:
            return math.inf
        corners = np.array(list(self.anchors.values()), dtype=float)
        return float(np.linalg.norm(corners.max(axis=0) - corners.min(axis=0))
                     + self.max_range_margin)


def load_params_file(path: str | Path, node_name: str = NODE_NAME) -> dict[str, Any]:
    """Flat {dotted name: value} of the file's `/**` section merged with the node's section."""
    try:
        document = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as error:
        raise ParamError(f"params file {path}: {_first_line(error)}") from None
    if not isinstance(document, dict):
        raise ParamError(f"params file {path}: not a ROS 2 parameters YAML mapping")
    wanted = {"/**", node_name, "/" + node_name}
    sections = [key for key in document if str(key) in wanted or str(key).endswith("/" + node_name)]
    if not sections:
        raise ParamError(f"params file {path}: no section for '{node_name}' or '/**'")
    flat: dict[str, Any] = {}
    for key in sorted(sections, key=lambda k: k != "/**"):
        body = document[key]
        if not isinstance(body, dict) or not isinstance(body.get("ros__parameters"), dict):
            raise ParamError(f"{key}: section needs a 'ros__parameters' mapping")
        flat.update(flatten(body["ros__parameters"]))
    return flat


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested parameter maps to ROS dotted names."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(flatten(value, name + "."))
        else:
            flat[name] = value
    return flat


def build_config(flat: Mapping[str, Any], require_camera: bool = True) -> FusionConfig:
    """Validated FusionConfig from flat parameters; raises ParamError naming the bad parameter.

    With `require_camera` False (a ranges-only bag), missing camera settings disable the camera.
    """
    unknown = [k for k in flat if k not in SPECS and not k.startswith(ANCHOR_PREFIX)
               and not k.startswith(EXTRA_CAMERA_PREFIX) and not k.startswith(ZONE_PREFIX)]
    if unknown:
        raise ParamError(f"{unknown[0]}: unknown parameter")
    for spec in NODE_SCHEMA:
        if spec.name in flat:
            _checked(spec, flat[spec.name])
    values = {spec.name: _checked(spec, flat.get(spec.name, spec.default)) for spec in SCHEMA}
    anchors = _anchors(flat)
    camera_given = any(k.startswith("camera.") for k in flat)
    camera = None
    if values["camera.enabled"] and (camera_given or require_camera):
        if require_camera:
            for name in ("camera.position", "camera.orientation"):
                if name not in flat:
                    raise ParamError(f"{name}: missing (set camera.enabled: false for ranges only)")
        settings = {f.split(".", 1)[1]: values[f] for f in values if f.startswith("camera.")}
        camera = CameraConfig(**{k: v for k, v in settings.items()
                                 if k not in CAMERA_POSE_KEYS and k != "enabled"})
    tag_ids = values["tag_ids"]
    if not tag_ids or not all(isinstance(t, str) and NAME_TOKEN.fullmatch(t) for t in tag_ids):
        raise ParamError("tag_ids: must be a non-empty list of tag ids, each letters, digits and "
                         "underscores not starting with a digit (a topic name token: "
                         f"tags/<tag_id>/ranges), got {tag_ids}")
    if len(set(tag_ids)) < len(tag_ids):
        raise ParamError(f"tag_ids: each tag once, got {tag_ids}")
    plain = {k: _tuple(v) for k, v in values.items() if "." not in k}
    cameras = (_camera_specs(flat, values) if camera else ())
    range_errors = RangeErrorConfig(**{f.split(".", 1)[1]: values[f] for f in values
                                       if f.startswith("range_errors.")})
    if range_errors.bias_spread > 0.0 and range_errors.bias != "per_anchor":
        raise ParamError("range_errors.bias_spread: needs range_errors.bias per_anchor (got "
                         f"{range_errors.bias!r})")
    return FusionConfig(anchors=anchors, camera=camera, cameras=cameras, range_errors=range_errors,
                        registration=_registration(flat, values), **plain)


def _camera_specs(flat: Mapping[str, Any], values: Mapping[str, Any]) -> tuple[CameraSpec, ...]:
    """The main camera (`camera.*`) and any further ones (`cameras.<name>.*`, same settings keys
    for the pose; the measurement settings of `camera.*` apply to all)."""
    main = {key: values[f"camera.{key}"] for key in CAMERA_POSE_KEYS}
    specs = [CameraSpec(MAIN_CAMERA, **{k: _tuple(v) for k, v in main.items()})]
    names = sorted({k[len(EXTRA_CAMERA_PREFIX):].split(".")[0] for k in flat
                    if k.startswith(EXTRA_CAMERA_PREFIX)})
    for name in names:
        if not NAME_TOKEN.fullmatch(name):
            raise ParamError(f"{EXTRA_CAMERA_PREFIX}{name}: a camera name is a topic name token "
                             "(letters, digits, underscores, not starting with a digit): "
                             "<name>/detections")
        pose = {}
        for key in CAMERA_POSE_KEYS:
            full = f"{EXTRA_CAMERA_PREFIX}{name}.{key}"
            template = SPECS[f"camera.{key}"]
            if full not in flat and key in ("position", "orientation"):
                raise ParamError(f"{full}: missing")
            default = f"{name}_optical" if key == "frame_id" else main[key]
            pose[key] = _tuple(_checked(dataclasses.replace(template, name=full),
                                        flat.get(full, default)))
        specs.append(CameraSpec(name, **pose))
    unknown = [k for k in flat if k.startswith(EXTRA_CAMERA_PREFIX)
               and k.split(".")[-1] not in CAMERA_POSE_KEYS]
    if unknown:
        raise ParamError(f"{unknown[0]}: unknown parameter (a camera takes "
                         f"{', '.join(CAMERA_POSE_KEYS)})")
    frame_ids = [spec.frame_id for spec in specs]
    if len(set(frame_ids)) != len(frame_ids):
        raise ParamError("cameras: every camera needs its own frame_id")
    return tuple(specs)


def _registration(flat: Mapping[str, Any], values: Mapping[str, Any]
                        ) -> RegistrationConfig | None:
    """RegistrationConfig from flat params (zones) and the checked `registration.*` values;
    None when no zone is given. Raises ParamError naming the bad parameter in one line."""
    zones = {name[len(ZONE_PREFIX):]: _polygon(name, value)
             for name, value in flat.items() if name.startswith(ZONE_PREFIX)}
    if not zones:
        return None
    for name in zones:
        if not name or "." in name:
            raise ParamError(f"{ZONE_PREFIX}{name}: a zone is registration.zones.<name>: "
                             "[x1, y1, x2, y2, ...]")
    interior = tuple(values["registration.interior"])
    if not interior:
        raise ParamError("registration.interior: must name at least one zone")
    for name in interior:
        if name not in zones:
            raise ParamError(f"registration.interior: '{name}' is not a zone (zones: "
                             f"{', '.join(sorted(zones))})")
    for i, a in enumerate(interior):
        for b in interior[i + 1:]:
            if a == b or polygons_overlap(zones[a], zones[b]):
                raise ParamError(f"registration.interior: zones {a} and {b} overlap")
    enter, leave = values["registration.enter_probability"], values["registration.leave_probability"]
    if not leave < enter:
        raise ParamError(f"registration.leave_probability: must be below enter_probability "
                         f"(got {leave} >= {enter})")
    return RegistrationConfig(zones, interior, enter, leave, values["registration.min_dwell_s"],
                              values["registration.evidence"], values["registration.first_evidence"],
                              values["registration.max_log_odds"],
                              values["registration.gap_s"], values["registration.door_margin"],
                              _door_lines(zones, interior, values["registration.doors"]),
                              values["registration.approach_m"],
                              values["registration.standing_walk"],
                              values["registration.standing_alarm"],
                              values["registration.standing_min_s"],
                              values["registration.standing_link_sigma"])


def _door_lines(zones: dict[str, np.ndarray], interior: tuple[str, ...], doors: Sequence[Any]
                ) -> tuple[np.ndarray, ...]:
    """The segments of interior edges that door zones share (collinear overlap)."""
    named = list(doors) != ["*"]
    for name in doors if named else ():
        if not isinstance(name, str) or name not in zones:
            raise ParamError(f"registration.doors: '{name}' is not a zone (zones: "
                             f"{', '.join(sorted(zones))})")
        if name in interior:
            raise ParamError(f"registration.doors: '{name}' is an interior zone")
    lines = []
    for name in (doors if named else [z for z in zones if z not in interior]):
        found = [line for inner in interior for line in shared_edges(zones[inner], zones[name])]
        if named and not found:
            raise ParamError(f"registration.doors: zone {name} shares no edge with the interior "
                             f"({', '.join(interior)})")
        lines += found
    return tuple(lines)


def _polygon(name: str, value: Any) -> np.ndarray:
    try:
        return parse_polygon(value)
    except ValueError as error:
        raise ParamError(f"{name}: {error}") from None


def node_settings(flat: Mapping[str, Any]) -> dict[str, Any]:
    """Validated fusion_node-only settings {name: value} (defaults filled in)."""
    return {spec.name: _checked(spec, flat.get(spec.name, spec.default)) for spec in NODE_SCHEMA}


def _anchors(flat: Mapping[str, Any]) -> dict[str, tuple[float, float, float]]:
    anchors = {}
    for name, value in flat.items():
        if name.startswith(ANCHOR_PREFIX):
            spec = dataclasses.replace(PATTERN_SCHEMA[0], name=name)
            anchors[name[len(ANCHOR_PREFIX):]] = tuple(_checked(spec, value))
    if len(anchors) < 3:
        raise ParamError(f"anchors: need at least 3 anchors as anchors.<frame_id>: [x, y, z], got "
                         f"{len(anchors)}")
    return anchors


def _checked(spec: ParamSpec, value: Any) -> Any:
    value = _coerced(spec, value)
    problem = spec.check(value) if spec.check else None
    if problem:
        raise ParamError(f"{spec.name}: {problem} (got {value!r})")
    return value


def _coerced(spec: ParamSpec, value: Any) -> Any:
    if spec.kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ParamError(f"{spec.name}: must be a finite number (got {value!r})")
        return float(value)
    if spec.kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParamError(f"{spec.name}: must be an integer (got {value!r})")
        return value
    if spec.kind is bool or spec.kind is str:
        if not isinstance(value, spec.kind):
            raise ParamError(f"{spec.name}: must be a {spec.kind.__name__} (got {value!r})")
        return value
    return _coerced_list(spec, value)


def _coerced_list(spec: ParamSpec, value: Any) -> list:
    if not isinstance(value, (list, tuple)):
        raise ParamError(f"{spec.name}: must be a list (got {value!r})")
    if spec.length is not None and len(value) != spec.length:
        raise ParamError(f"{spec.name}: must have {spec.length} elements (got {len(value)})")
    element_kind = type(spec.default[0]) if spec.default else float
    element = ParamSpec(spec.name, element_kind, None, spec.description)
    return [_coerced(element, v) for v in value]


def _tuple(value: Any) -> Any:
    return tuple(value) if isinstance(value, list) else value


def _first_line(error: Exception) -> str:
    return str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
