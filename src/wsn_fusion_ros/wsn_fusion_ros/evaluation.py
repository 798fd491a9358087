"""Offline evaluation core: read a bag once, run the tracker fused and WSN-only, score it.

Measurements are applied in header-stamp order; `t` in the outputs is that stamp in seconds
(absolute ROS time, as recorded).
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from people_detector.detections import Box, DetectionsFormatError, decode

from . import bagio
from .camera import CameraModel
from .motion import position, position_covariance
from .params import FusionConfig
from .tracker import Estimate, RangeMeasurement, TagTracker

RANGE_TYPE = "sensor_msgs/msg/Range"
DETECTIONS_TOPIC = "camera/detections"
CAMERA_INFO_TOPIC = "camera/camera_info"
TRUTH_TOPIC = "ground_truth/pose"
CSV_HEADER = ("t", "x", "y", "vx", "vy", "var_x", "cov_xy", "var_y")


class EvaluationError(RuntimeError):
    """The bag and the parameters cannot be evaluated together (one-line reason)."""


@dataclass
class BagData:
    """What the evaluation needs from a bag, decoded."""

    ranges: dict[str, list[RangeMeasurement]] = field(default_factory=dict)
    frames: list[tuple[float, list[Box]]] = field(default_factory=list)
    camera_info: tuple[list[float], list[float]] | None = None
    truth: list[tuple[float, float, float]] = field(default_factory=list)
    malformed_detections: int = 0


def ranges_topic(tag_id: str) -> str:
    """Relative ranges topic of a tag (DESIGN.md §4)."""
    return f"tags/{tag_id}/ranges"


def _relative(topic: str) -> str:
    return topic.lstrip("/")


def load_bag(path: str | Path, tag_ids: Sequence[str]) -> BagData:
    """Ranges of the given tags, detections, first CameraInfo and ground truth of a bag."""
    data = BagData(ranges={tag: [] for tag in tag_ids})
    by_topic = {_relative(ranges_topic(tag)): tag for tag in tag_ids}
    for message in bagio.read_messages(path):
        topic = _relative(message.topic)
        tag = next((t for suffix, t in by_topic.items() if topic.endswith(suffix)), None)
        if tag is not None and message.msgtype == RANGE_TYPE:
            data.ranges[tag].append(range_from_msg(message.msg))
        elif topic.endswith(DETECTIONS_TOPIC):
            _add_frame(data, message.msg)
        elif topic.endswith(CAMERA_INFO_TOPIC) and data.camera_info is None:
            data.camera_info = (list(message.msg.k), list(message.msg.d))
        elif topic.endswith(TRUTH_TOPIC):
            p = message.msg.pose.position
            data.truth.append((bagio.stamp_seconds(message.msg.header), p.x, p.y))
    return data


def range_from_msg(msg: Any) -> RangeMeasurement:
    """A sensor_msgs/Range (rclpy or rosbags) as a RangeMeasurement; frame_id names the anchor."""
    return RangeMeasurement(bagio.stamp_seconds(msg.header), msg.header.frame_id,
                            float(msg.range), float(msg.variance))


def _add_frame(data: BagData, cloud: Any) -> None:
    try:
        data.frames.append((bagio.stamp_seconds(cloud.header), decode(cloud)))
    except DetectionsFormatError:
        data.malformed_detections += 1


def run_tracker(tracker: TagTracker, ranges: Sequence[RangeMeasurement],
                frames: Sequence[tuple[float, list[Box]]]) -> list[Estimate]:
    """Feed ranges and frames to a tracker in stamp order (ranges first on equal stamps)."""
    events = [(m.stamp, 0, m) for m in ranges] + [(s, 1, boxes) for s, boxes in frames]
    events.sort(key=lambda e: (e[0], e[1]))
    estimates = []
    for stamp, kind, payload in events:
        estimate = tracker.add_range(payload) if kind == 0 else tracker.add_detections(stamp, payload)
        if estimate is not None:
            estimates.append(estimate)
    return estimates


def camera_model(config: FusionConfig, camera_info: tuple[list[float], list[float]] | None
                 ) -> CameraModel | None:
    """The camera of the config, with intrinsics from the bag's CameraInfo when it has one."""
    if config.camera is None:
        return None
    cam = config.camera
    model = CameraModel.from_pose(cam.K, cam.distortion, cam.position, cam.orientation)
    return model.with_intrinsics(*camera_info) if camera_info else model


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
    """RMSE per axis and 2-D, mean a-posteriori sigma per axis, mean position NEES (2 dof)."""
    if not estimates:
        return {k: None for k in ("rmse_x", "rmse_y", "rmse_2d", "sigma_x_mean", "sigma_y_mean",
                                  "nees_mean")} | {"updates": 0}
    stamps = np.array([e.stamp for e in estimates])
    positions = np.array([position(e.x) for e in estimates])
    covariances = np.array([position_covariance(e.P) for e in estimates])
    result = {"updates": len(estimates),
              "sigma_x_mean": float(np.sqrt(covariances[:, 0, 0]).mean()),
              "sigma_y_mean": float(np.sqrt(covariances[:, 1, 1]).mean()),
              "rmse_x": None, "rmse_y": None, "rmse_2d": None, "nees_mean": None}
    reference = truth_at(truth, stamps)
    if reference is None:
        return result
    valid = ~np.isnan(reference[:, 0])
    error = positions[valid] - reference[valid]
    nees = np.einsum("ni,nij,nj->n", error, np.linalg.inv(covariances[valid]), error)
    result.update(rmse_x=_rms(error[:, 0]), rmse_y=_rms(error[:, 1]),
                  rmse_2d=_rms(np.linalg.norm(error, axis=1)), nees_mean=float(nees.mean()))
    return result


def _rms(values: np.ndarray) -> float:
    return float(math.sqrt(np.mean(np.square(values))))
