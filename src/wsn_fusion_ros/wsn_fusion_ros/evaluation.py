"""Offline evaluation core: read a bag once, run the tracker fused and WSN-only, score it.

Measurements are applied in header-stamp order; `t` in the outputs is that stamp in seconds
(absolute ROS time, as recorded).
"""
from __future__ import annotations

import csv
import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from people_detector.detections import Box, DetectionsFormatError, decode, decode_appearance

from .bag import bagio
from .filter.camera import CameraModel, camera_info_problem
from .filter.motion import position, position_covariance
from .params import FusionConfig
from .filter.live import LiveFusion
from .filter.tracker import Estimate, RangeMeasurement
from .sim.identity import people_in

RANGE_TYPE = "sensor_msgs/msg/Range"
DETECTIONS_TYPE = "sensor_msgs/msg/PointCloud2"
CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"
TRUTH_TOPIC = "ground_truth/pose"
CSV_HEADER = ("t", "x", "y", "vx", "vy", "var_x", "cov_xy", "var_y")


class EvaluationError(RuntimeError):
    """The bag and the parameters cannot be evaluated together (one-line reason)."""


@dataclass
class BagData:
    """What the evaluation needs from a bag, decoded."""

    ranges: dict[str, list[RangeMeasurement]] = field(default_factory=dict)
    # (stamp, boxes, camera frame id, their appearance descriptors or None)
    frames: list[tuple[float, list[Box], str, np.ndarray | None]] = field(default_factory=list)
    camera_infos: dict[str, tuple[list[float], list[float]]] = field(default_factory=dict)
    truth: dict[str, list[tuple[float, float, float]]] = field(default_factory=dict)
    malformed_detections: int = 0
    counts: Counter[str] = field(default_factory=Counter)  # what reading the bag set aside
    range_log_times: dict[str, list[float]] = field(default_factory=dict)  # s, per range
    frame_log_times: list[float] = field(default_factory=list)  # s, per frame
    detection_topics: dict[str, str] = field(default_factory=dict)  # camera frame id: topic


def ranges_topic(tag_id: str) -> str:
    """Relative ranges topic of a tag (DESIGN.md §4)."""
    return f"tags/{tag_id}/ranges"


def _relative(topic: str) -> str:
    return topic.lstrip("/")


def load_bag(path: str | Path, tag_ids: Sequence[str]) -> BagData:
    """Ranges and ground truth of the given tags, detections and first usable CameraInfo per
    camera.

    Detections are every `<camera>/detections` PointCloud2, known by their frame_id; ground truth
    is `ground_truth/pose` for a single tag, `tags/<tag_id>/ground_truth/pose` for each of several.
    """
    data = BagData(ranges={tag: [] for tag in tag_ids}, truth={tag: [] for tag in tag_ids},
                   range_log_times={tag: [] for tag in tag_ids})
    ranges_of = {_relative(ranges_topic(tag)): tag for tag in tag_ids}
    truth_of = {f"tags/{tag}/{TRUTH_TOPIC}": tag for tag in tag_ids}
    if len(tag_ids) == 1:
        truth_of[TRUTH_TOPIC] = tag_ids[0]
    for message in bagio.read_messages(path):
        topic = _relative(message.topic)
        if topic in ranges_of and message.msgtype == RANGE_TYPE:
            data.ranges[ranges_of[topic]].append(range_from_msg(message.msg))
            data.range_log_times[ranges_of[topic]].append(message.log_time_ns * 1e-9)
        elif topic.endswith("detections") and message.msgtype == DETECTIONS_TYPE:
            if _add_frame(data, message.msg):
                data.frame_log_times.append(message.log_time_ns * 1e-9)
                data.detection_topics.setdefault(message.msg.header.frame_id, topic)
        elif topic.endswith("camera_info") and message.msgtype == CAMERA_INFO_TYPE:
            info = message.msg  # the first usable one, as fusion_node takes them
            if not camera_info_problem(info.k, info.d, info.distortion_model):
                data.camera_infos.setdefault(info.header.frame_id, (list(info.k), list(info.d)))
        elif topic in truth_of:
            p = message.msg.pose.position
            data.truth[truth_of[topic]].append((bagio.stamp_seconds(message.msg.header), p.x, p.y))
    return data


def range_from_msg(msg: Any) -> RangeMeasurement:
    """A sensor_msgs/Range (rclpy or rosbags) as a RangeMeasurement; frame_id names the anchor,
    min_range / max_range are the radio's limits."""
    return RangeMeasurement(bagio.stamp_seconds(msg.header), msg.header.frame_id,
                            float(msg.range), float(msg.variance), float(msg.min_range),
                            float(msg.max_range))


def frame_appearance(cloud: Any, counts: Counter[str]) -> np.ndarray | None:
    """A detections cloud's appearance descriptors (None without them). A field that does not
    fit its points is counted (`rejected_detections.invalid_appearance`) and the boxes go on
    without looks, in fusion_node and offline alike."""
    try:
        return decode_appearance(cloud)
    except DetectionsFormatError:
        counts["rejected_detections.invalid_appearance"] += 1
        return None


def _add_frame(data: BagData, cloud: Any) -> bool:
    try:
        data.frames.append((bagio.stamp_seconds(cloud.header), decode(cloud),
                            cloud.header.frame_id, frame_appearance(cloud, data.counts)))
        return True
    except DetectionsFormatError:
        data.malformed_detections += 1
        return False


def run_fusion(config: FusionConfig, cameras: dict[str, CameraModel], data: BagData,
               transitions: list | None = None, range_errors: dict | None = None
               ) -> tuple[dict[str, dict[str, list[Estimate]]], dict[str, Counter]]:
    """The live loop (LiveFusion) over the bag in stamp order, the bag's log time as the clock
    that stamps are judged against. With registration zones in the config and a `transitions`
    list, the registration transitions (module `registration`) are appended to it; a
    `range_errors` dict receives what the filters learned about the ranges at the end.

    Returns {tag: {"fused": [...], "wsn": [...]}} and each tag's fused-filter counts, with the
    live loop's own (stamp and plausibility rejections, resets) under "live".
    """
    fusion = LiveFusion(config, cameras, reorder_window=0.0, time_jump=math.inf)
    events = [(m.stamp, 0, tag, m, _log_time(data.range_log_times.get(tag, []), i, m.stamp))
              for tag, ranges in data.ranges.items() for i, m in enumerate(ranges)]
    events += [(stamp, 1, frame_id, (boxes, look), _log_time(data.frame_log_times, i, stamp))
               for i, (stamp, boxes, frame_id, look) in enumerate(data.frames)]
    events.sort(key=lambda e: (e[0], e[1]))
    series = {tag: {"wsn": [], "fused": []} for tag in config.tag_ids}
    for stamp, kind, tag, payload, clock in events:
        outputs = (fusion.add_range(tag, payload, stamp, clock) if kind == 0
                   else fusion.add_detections(stamp, payload[0], stamp, tag, clock, payload[1]))
        for output in outputs:
            series[output.tag_id][output.filter].append(output.estimate)
    if transitions is not None and fusion.registration:
        transitions += fusion.registration.take()
    if range_errors is not None:
        range_errors.update(fusion.range_errors())
    return series, {**{tag: fusion.fused[tag].counts for tag in config.tag_ids},
                    "live": fusion.counts}


def _log_time(times: Sequence[float], index: int, stamp: float) -> float:
    """A message's log time (s), or its stamp where the data carries none (a simulated run)."""
    return times[index] if index < len(times) else stamp


def camera_models(config: FusionConfig, camera_infos: dict[str, tuple[list[float], list[float]]]
                  ) -> dict[str, CameraModel]:
    """{optical frame id: model} of the configured cameras, with the intrinsics of a CameraInfo
    of that frame id where there is one (else the params' fallback)."""
    models = {}
    for spec in config.cameras:
        model = CameraModel.from_pose(spec.K, spec.distortion, spec.position, spec.orientation)
        info = camera_infos.get(spec.frame_id)
        models[spec.frame_id] = model.with_intrinsics(*info) if info else model
    return models


def estimates_from_poses(poses: Sequence[Any]) -> list[Estimate]:
    """PoseWithCovarianceStamped messages (e.g. a recorded fused_pose) as position-only estimates."""
    estimates = []
    for msg in poses:
        cov = np.asarray(msg.pose.covariance, dtype=float).reshape(6, 6)
        P = np.eye(4)
        P[np.ix_([0, 2], [0, 2])] = cov[:2, :2]
        p = msg.pose.pose.position
        estimates.append(Estimate(bagio.stamp_seconds(msg.header), np.array([p.x, 0.0, p.y, 0.0]),
                                  P, False))
    return estimates


def check_ranges(bag: Path, config: FusionConfig, data: BagData) -> None:
    """EvaluationError when the bag has no ranges of the tags, or ranges to anchors the
    parameters do not know."""
    if not any(data.ranges.values()):
        raise EvaluationError(f"{bag}: no sensor_msgs/Range messages on "
                              f"{', '.join(f'tags/{t}/ranges' for t in config.tag_ids)}")
    check_anchors(config, data)


def check_anchors(config: FusionConfig, data: BagData) -> None:
    """EvaluationError when the bag ranges to anchors the parameters do not know."""
    seen = {m.anchor_id for ranges in data.ranges.values() for m in ranges}
    unknown = sorted(seen - set(config.anchors))
    if unknown:
        raise EvaluationError(f"anchors: bag has ranges to {', '.join(unknown)} that the params "
                              f"file does not define (it has {', '.join(sorted(config.anchors))})")


def write_estimates(path: Path, estimates: Sequence[Estimate]) -> None:
    """Estimates CSV with header t,x,y,vx,vy,var_x,cov_xy,var_y."""
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(CSV_HEADER)
        for e in estimates:
            writer.writerow([f"{e.stamp:.9f}", *(f"{v:.6f}" for v in (e.x[0], e.x[2], e.x[1], e.x[3],
                                                                      e.P[0, 0], e.P[0, 2], e.P[2, 2]))])


def truth_at(truth: Sequence[tuple[float, float, float]], stamps: np.ndarray) -> np.ndarray | None:
    """Ground truth (x, y) interpolated at `stamps`, NaN outside the truth's time span."""
    if not truth:
        return None
    t, x, y = (np.asarray(c) for c in zip(*sorted(truth)))
    inside = (stamps >= t[0]) & (stamps <= t[-1])
    result = np.column_stack([np.interp(stamps, t, x), np.interp(stamps, t, y)])
    result[~inside] = np.nan
    return result


def metrics(estimates: Sequence[Estimate], truth: Sequence[tuple[float, float, float]]) -> dict:
    """RMSE per axis and 2-D, mean a-posteriori sigma per axis, mean position NEES (2 dof).

    With ground truth every figure is taken over the estimates inside its time span (so a
    recording's predict-only tail after the data ends does not count); without, sigma over all.
    """
    if not estimates:
        return {k: None for k in ("rmse_x", "rmse_y", "rmse_2d", "sigma_x_mean", "sigma_y_mean",
                                  "nees_mean")} | {"updates": 0}
    stamps = np.array([e.stamp for e in estimates])
    positions = np.array([position(e.x) for e in estimates])
    covariances = np.array([position_covariance(e.P) for e in estimates])
    reference = truth_at(truth, stamps)
    valid = np.ones(len(estimates), bool) if reference is None else ~np.isnan(reference[:, 0])
    result = {"updates": len(estimates),
              "sigma_x_mean": float(np.sqrt(covariances[valid, 0, 0]).mean()),
              "sigma_y_mean": float(np.sqrt(covariances[valid, 1, 1]).mean()),
              "rmse_x": None, "rmse_y": None, "rmse_2d": None, "nees_mean": None}
    if reference is None:
        return result
    error = positions[valid] - reference[valid]
    nees = np.einsum("ni,nij,nj->n", error, np.linalg.inv(covariances[valid]), error)
    result.update(rmse_x=_rms(error[:, 0]), rmse_y=_rms(error[:, 1]),
                  rmse_2d=_rms(np.linalg.norm(error, axis=1)), nees_mean=float(nees.mean()))
    return result


def wrong_assignment_fraction(series: dict[str, dict[str, list[Estimate]]],
                              truth: dict[str, list[tuple[float, float, float]]],
                              cameras: dict[str, CameraModel], body_height: float) -> float | None:
    """Share of camera updates whose box is nearer (in pixels) another tag's true position than
    the updated tag's own, or farther than a box width from every tag (clutter, untagged people).
    """
    used = [(tag, e) for tag, s in series.items() for e in s["fused"] if e.box is not None]
    if not used or not all(truth.values()):
        return None
    wrong = 0
    for tag, estimate in used:
        camera, distances = cameras[estimate.camera_frame], {}
        for other, track in truth.items():
            xy = truth_at(track, np.array([estimate.stamp]))[0]
            if np.isnan(xy[0]):
                continue
            pixel, lam = camera.project(np.array([xy[0], xy[1], body_height]))
            if lam > 0:
                distances[other] = float(np.hypot(*(camera.distort(pixel) - (estimate.box.u,
                                                                             estimate.box.v))))
        nearest = min(distances, key=distances.get) if distances else None
        wrong += nearest != tag or distances[nearest] > estimate.box.width
    return wrong / len(used)


def box_owner_fractions(series: dict[str, dict[str, list[Estimate]]],
                        identity: dict[tuple[float, str, float, float], str]
                        ) -> dict[str, float | None]:
    """Shares of camera updates, by the simulator's identity of each box (module `identity`),
    that used the updated tag's own box (`right_box_fraction`) and a box merged over the tag and
    somebody else (`merged_box_fraction`: the tag is in it, its centre is not the tag's); a box
    unknown to the identity counts as neither."""
    used = [(tag, identity.get((e.stamp, e.camera_frame, e.box.u, e.box.v), ""))
            for tag, s in series.items() for e in s["fused"] if e.box is not None]
    if not used:
        return {"right_box_fraction": None, "merged_box_fraction": None}
    right = sum(person == tag for tag, person in used)
    merged = sum(person != tag and tag in people_in(person) for tag, person in used)
    return {"right_box_fraction": right / len(used), "merged_box_fraction": merged / len(used)}


def _rms(values: np.ndarray) -> float:
    return float(math.sqrt(np.mean(np.square(values))))
