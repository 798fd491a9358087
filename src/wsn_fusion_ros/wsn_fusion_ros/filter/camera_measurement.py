"""The camera measurement of the fusion (Fig. 3, lines 6-9): a person box as an observation.

`paper`: project the predicted tag position to get lambda (Eq. 14), back-project the box centre
with that lambda (Eq. 18-19) and observe the back-projected point's world x with H = [1 0 0 0]
and the fixed sigma_obj of Eq. 22 (a camera looking along world y, as in the paper).
`image_plane`: the same back-projected point's component along the image's horizontal axis (any
camera pose); its variance grows with depth, (sigma_px * lambda / f)^2 plus the tag's offset from
the body.
`pixel`: the undistorted box centre (u, v) itself, against the projection of the predicted body
centre (the tag less its learned offset from the body, module lever_arm), with the projection's
Jacobian: for a tilted camera v carries depth, which tells apart people lined up along the
camera's axis.
"""
from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np

from people_detector.detections import Box

from . import ekf, lever_arm
from .camera import CameraModel
from ..params import CameraConfig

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


PROBLEMS = (None, "low_score", "behind_camera", "implausible_size")  # BoxObservations.problems
USABLE, LOW_SCORE, BEHIND_CAMERA, IMPLAUSIBLE_SIZE = range(len(PROBLEMS))


class BoxObservations(NamedTuple):
    """Every box of a frame as an observation from one predicted state: innovation rows (n x m)
    and the H and R they share; problems[i] is why box i cannot be one (an index into PROBLEMS,
    USABLE when it can); distances[i] is box i's squared Mahalanobis distance y^T S^-1 y, with
    S = H P H^T + R (Eq. 3) for the predicted covariance P (infinite for a box with a
    problem)."""

    innovations: np.ndarray
    H: np.ndarray
    R: np.ndarray
    problems: np.ndarray
    frame: FrameBoxes
    camera_frame: str
    distances: np.ndarray

    @property
    def dof(self) -> int:
        """Number of measured components of each box (1, or 2 for a pixel)."""
        return self.innovations.shape[1]

    def observation(self, index: int) -> CameraObservation:
        """Box `index` as a CameraObservation."""
        return CameraObservation(self.innovations[index], self.H, self.R,
                                 self.frame.boxes[index], self.camera_frame)


class FrameObservations(NamedTuple):
    """BoxObservations of one frame from several predicted states at once, stacked: row k of
    each array is state k's (innovations (tags x boxes x m), H (tags x m x n), R (tags x m x m),
    problems and distances (tags x boxes)); `seen(k)` is state k's BoxObservations, made only
    for the states that need one."""

    innovations: np.ndarray
    H: np.ndarray
    R: np.ndarray
    problems: np.ndarray
    distances: np.ndarray
    frame: FrameBoxes
    camera_frame: str

    @property
    def dof(self) -> int:
        """Number of measured components of each box (1, or 2 for a pixel)."""
        return self.innovations.shape[2]

    def seen(self, k: int) -> BoxObservations:
        """State k's observations of the boxes."""
        return BoxObservations(self.innovations[k], self.H[k], self.R[k], self.problems[k],
                               self.frame, self.camera_frame, self.distances[k])

    def each(self) -> list[BoxObservations]:
        """Every state's observations, in order."""
        return [self.seen(k) for k in range(len(self.H))]


def observe_frame(frame: FrameBoxes, states: np.ndarray, covariances: np.ndarray,
                  camera: CameraModel, config: CameraConfig, tag_height: float,
                  camera_frame: str = "", lever: lever_arm.LeverArm | None = None
                  ) -> FrameObservations:
    """Each box of a frame as an observation given each of several predicted states (rows of
    `states`, one per tag, with their `covariances`), computed for all the tags at once;
    `lever`: where the states keep the tag's offset from the body, if they do (module
    lever_arm; pixel measurement only)."""
    count, size = states.shape
    dof = 2 if config.measurement == "pixel" else 1
    tags = np.column_stack([states[:, 0], states[:, 2], np.full(count, tag_height)])
    _, lam = camera.project(tags)
    behind = lam <= 0.0
    depth = np.where(behind, 1.0, lam)
    expected = camera.focal_length * config.person_height / depth
    problems = np.where(_plausible_heights(frame.heights[None, :], expected[:, None],
                                           config.height_ratio_max), USABLE, IMPLAUSIBLE_SIZE)
    problems[behind, :] = BEHIND_CAMERA
    problems[:, frame.scores < config.min_score] = LOW_SCORE
    H = np.zeros((count, dof, size))
    if config.measurement == "pixel":
        body_xy = states[:, POSITION_COLUMNS] if lever is None else lever.bodies(states)
        body = np.column_stack([body_xy, np.full(count, config.box_centre_height)])
        predicted, _ = camera.project(body)
        J = camera.projection_jacobian(body)[:, :, :2]
        H[:, :, POSITION_COLUMNS] = J
        spread = np.full(count, config.sigma_tag_offset)
        if lever is not None:
            H[:, :, lever.column:lever.column + 2] = J @ lever.frames
            spread[lever.walking] = config.lever_arm_sway
        offset = J @ J.transpose(0, 2, 1) * (spread**2)[:, None, None]
        R = np.eye(2) * config.sigma_pixels**2 + offset
        innovations = np.empty((count, len(frame.pixels), 2))
        for axis in range(2):  # per axis: broadcasting over a last axis of 2 is slow in numpy
            np.subtract(frame.pixels[None, :, axis], predicted[:, axis, None],
                        out=innovations[:, :, axis])
    else:
        points = camera.back_project(frame.pixels[None, :, :], depth[:, None, None])
        if config.measurement == "paper":
            H[:, 0, 0] = 1.0
            R = np.full((count, 1, 1), config.sigma_obj**2)
            innovations = points[:, :, :1] - states[:, None, :1]
        else:
            direction = camera.image_plane_direction()
            H[:, 0, POSITION_COLUMNS] = direction
            sigma_metric = config.sigma_pixels * depth / camera.focal_length
            R = (sigma_metric**2 + config.sigma_tag_offset**2).reshape(count, 1, 1)
            innovations = ((points[:, :, :2] - states[:, None, POSITION_COLUMNS]) @ direction
                           )[:, :, None]
    distances = ekf.mahalanobis_squared_each(*(np.ascontiguousarray(a, dtype=float)
                                               for a in (innovations, H, covariances, R)),
                                             problems == USABLE)
    return FrameObservations(innovations, H, R, problems, distances, frame, camera_frame)


def observe_box(
    box: Box, x_pred: np.ndarray, camera: CameraModel, config: CameraConfig, tag_height: float,
    camera_frame: str = "",
) -> CameraObservation | str:
    """Observation of `box` given the predicted state, or the reason it cannot be one."""
    x_pred = np.asarray(x_pred, dtype=float)
    observed = observe_frame(prepare_boxes([box], camera, config), x_pred[None, :],
                             np.zeros((1, len(x_pred), len(x_pred))), camera, config,
                             tag_height, camera_frame).seen(0)
    problem = PROBLEMS[observed.problems[0]]
    return problem or observed.observation(0)


def _plausible_heights(heights: np.ndarray, expected: np.ndarray, ratio_max: float) -> np.ndarray:
    """Box heights within a factor `ratio_max` of the expected person heights (pixels)."""
    ratio = heights / expected
    return (ratio_max <= 0.0) | ((1.0 / ratio_max <= ratio) & (ratio <= ratio_max))
