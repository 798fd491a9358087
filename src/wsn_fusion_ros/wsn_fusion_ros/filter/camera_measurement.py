"""The camera measurement of the fusion (Fig. 3, lines 6-9): a person box as an observation.

`paper`: project the predicted tag position to get lambda (Eq. 14), back-project the box centre
with that lambda (Eq. 18-19) and observe the back-projected point's world x with H = [1 0 0 0]
and the fixed sigma_obj of Eq. 22 (a camera looking along world y, as in the paper).
`image_plane`: the same back-projected point's component along the image's horizontal axis (any
camera pose); its variance grows with depth, (sigma_px * lambda / f)^2 plus the tag's offset from
the body.
`pixel`: the undistorted box centre (u, v) itself, against the projection of the predicted body
centre, with the projection's Jacobian: for a tilted camera v carries depth, which tells apart
people lined up along the camera's axis.
"""
from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np

from people_detector.detections import Box

from . import ekf
from .camera import CameraModel
from ..params import CameraConfig
from .ranges import tag_point

POSITION_COLUMNS = [0, 2]


class CameraObservation(NamedTuple):
    """Innovation y (at the predicted state), Jacobian H (m x n) and noise R (m x m) of one box."""

    innovation: np.ndarray
    H: np.ndarray
    R: np.ndarray
    box: Box
    camera_frame: str

    @property
    def dof(self) -> int:
        """Number of measured components (1, or 2 for a pixel)."""
        return len(self.innovation)


class FrameBoxes(NamedTuple):
    """One camera frame's boxes with what every tag's observation of them shares, computed once
    per frame: scores, heights (pixels) and the undistorted centres less the detector's mean
    offset (`box_centre_bias`, in box heights)."""

    boxes: Sequence[Box]
    scores: np.ndarray
    heights: np.ndarray
    pixels: np.ndarray  # (n, 2)


def prepare_boxes(boxes: Sequence[Box], camera: CameraModel, config: CameraConfig) -> FrameBoxes:
    """FrameBoxes of a frame of `camera`."""
    n = len(boxes)
    scores = np.array([b.score for b in boxes], dtype=float)
    heights = np.array([b.height for b in boxes], dtype=float)
    centres = np.array([(b.u, b.v) for b in boxes], dtype=float).reshape(n, 2)
    debiased = centres - heights[:, None] * np.asarray(config.box_centre_bias, dtype=float)
    return FrameBoxes(boxes, scores, heights, camera.undistort(debiased))


class BoxObservations(NamedTuple):
    """Every box of a frame as an observation from one predicted state: innovation rows (n x m)
    and the H and R they share; problems[i] is why box i cannot be one (None: it can)."""

    innovations: np.ndarray
    H: np.ndarray
    R: np.ndarray
    problems: list[str | None]
    frame: FrameBoxes
    camera_frame: str

    def observation(self, index: int) -> CameraObservation:
        """Box `index` as a CameraObservation."""
        return CameraObservation(self.innovations[index], self.H, self.R,
                                 self.frame.boxes[index], self.camera_frame)

    def distances_squared(self, P: np.ndarray, indices: np.ndarray) -> np.ndarray:
        """Squared Mahalanobis distances of the boxes `indices` given the state covariance P."""
        S = ekf.innovation_covariance(P, self.H, self.R)
        return ekf.mahalanobis_squared(np.ascontiguousarray(self.innovations[indices]), S)


def observe_boxes(frame: FrameBoxes, x_pred: np.ndarray, camera: CameraModel,
                  config: CameraConfig, tag_height: float, camera_frame: str = ""
                  ) -> BoxObservations:
    """Each box of a frame as an observation given the predicted state, or why it cannot be."""
    n, dof = len(frame.boxes), 2 if config.measurement == "pixel" else 1
    low = frame.scores < config.min_score
    _, lam = camera.project(tag_point(x_pred, tag_height))
    if lam <= 0.0:
        return BoxObservations(np.zeros((n, dof)), np.zeros((dof, len(x_pred))), np.eye(dof),
                               ["low_score" if weak else "behind_camera" for weak in low],
                               frame, camera_frame)
    plausible = _plausible_heights(frame.heights, camera.focal_length * config.person_height / lam,
                                   config.height_ratio_max)
    problems = ["low_score" if weak else None if fits else "implausible_size"
                for weak, fits in zip(low, plausible)]
    if config.measurement == "pixel":
        innovations, H, R = _pixel_rows(frame.pixels, x_pred, camera, config)
        return BoxObservations(innovations, H, R, problems, frame, camera_frame)
    points = camera.back_project(frame.pixels, lam)
    H = np.zeros((1, len(x_pred)))
    if config.measurement == "paper":
        H[0, 0] = 1.0
        return BoxObservations(points[:, :1] - x_pred[0], H, np.array([[config.sigma_obj**2]]),
                               problems, frame, camera_frame)
    direction = camera.image_plane_direction()
    H[0, POSITION_COLUMNS] = direction
    sigma_metric = config.sigma_pixels * lam / camera.focal_length
    R = np.array([[sigma_metric**2 + config.sigma_tag_offset**2]])
    innovations = ((points[:, :2] - x_pred[POSITION_COLUMNS]) @ direction)[:, None]
    return BoxObservations(innovations, H, R, problems, frame, camera_frame)


def observe_box(
    box: Box, x_pred: np.ndarray, camera: CameraModel, config: CameraConfig, tag_height: float,
    camera_frame: str = "",
) -> CameraObservation | str:
    """Observation of `box` given the predicted state, or the reason it cannot be one."""
    observed = observe_boxes(prepare_boxes([box], camera, config), x_pred, camera, config,
                             tag_height, camera_frame)
    return observed.problems[0] or observed.observation(0)


def _pixel_rows(pixels: np.ndarray, x_pred: np.ndarray, camera: CameraModel, config: CameraConfig
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    body = np.array([x_pred[0], x_pred[2], config.box_centre_height])
    predicted, _ = camera.project(body)
    J = camera.projection_jacobian(body)[:, :2]
    H = np.zeros((2, len(x_pred)))
    H[:, POSITION_COLUMNS] = J
    R = np.eye(2) * config.sigma_pixels**2 + J @ J.T * config.sigma_tag_offset**2
    return pixels - predicted, H, R


def _plausible_heights(heights: np.ndarray, expected: float, ratio_max: float) -> np.ndarray:
    """Box heights within a factor `ratio_max` of the expected person height (pixels)."""
    if ratio_max <= 0.0:
        return np.ones(len(heights), dtype=bool)
    ratio = heights / expected
    return (1.0 / ratio_max <= ratio) & (ratio <= ratio_max)
