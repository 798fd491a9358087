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
from numba import njit  # error_model numpy: x / 0 is inf or nan, as numpy has it, not an error

from people_detector.detections import Box

from . import ekf, lever_arm
from .camera import CameraModel, back_project_into, jacobian_into, project_point
from ..params import CameraConfig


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
    table = np.array([(b.u, b.v, b.height, b.score) for b in boxes], dtype=float).reshape(-1, 4)
    heights = table[:, 2]
    debiased = table[:, :2] - heights[:, None] * np.asarray(config.box_centre_bias, dtype=float)
    return FrameBoxes(boxes, table[:, 3], heights, camera.undistort(debiased))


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


MEASUREMENTS = ("paper", "image_plane", "pixel")  # camera.measurement, as _observe takes it
PAPER, IMAGE_PLANE, PIXEL = range(len(MEASUREMENTS))


def observe_frame(frame: FrameBoxes, states: np.ndarray, covariances: np.ndarray,
                  camera: CameraModel, config: CameraConfig, tag_height: float,
                  camera_frame: str = "", lever_column: int | None = None
                  ) -> FrameObservations:
    """Each box of a frame as an observation given each of several predicted states (rows of
    `states`, one per tag, with their `covariances`), computed for all the tags at once in one
    compiled call (_observe); `lever_column`: where the states keep the tag's offset from the
    body, if they do (module lever_arm; pixel measurement only)."""
    pin = camera.pinhole
    observed = _observe(
        np.ascontiguousarray(frame.pixels), np.ascontiguousarray(frame.heights),
        np.ascontiguousarray(frame.scores), np.ascontiguousarray(states, dtype=float),
        np.ascontiguousarray(covariances, dtype=float), *pin, camera.focal_length,
        camera.image_plane_direction, MEASUREMENTS.index(config.measurement), tag_height,
        config.person_height, config.height_ratio_max, config.min_score,
        config.box_centre_height, config.sigma_pixels, config.sigma_obj,
        config.sigma_tag_offset, config.lever_arm_sway,
        -1 if lever_column is None else lever_column)
    return FrameObservations(*observed, frame, camera_frame)


@njit(cache=True, error_model="numpy")
def _observe(pixels, heights, scores, states, covariances, AR, At, normal_inverse, R_cam, t_cam,
             fx, fy, focal, direction, kind, tag_height, person_height, ratio_max, min_score,
             centre_height, sigma_pixels, sigma_obj, sigma_offset, lever_sway,
             lever_column):  # pragma: no cover  (compiled by numba)
    """The kernel of observe_frame: (innovations, H, R, problems, distances) of FrameObservations.

    Per state: the tag's depth lambda (Eq. 14) gives the expected box height, against which a
    box's own is judged (`height_ratio_max`, 0: any), after its score and whether the tag is in
    front of the camera. `paper` back-projects each box centre at lambda (Eq. 18-19) and
    observes its world x (H = [1 0 0 0], sigma_obj^2, Eq. 22); `image_plane` the back-projected
    point along the image's horizontal axis, variance (sigma_px lambda / f)^2 plus the tag's
    offset; `pixel` the box centre against the projected body centre (the tag plus W l, module
    lever_arm, when `lever_column` >= 0: l there, W from the state's walking direction) with the
    projection's Jacobian J, R = sigma_px^2 I + J J^T spread^2 (the offset's spread:
    `lever_sway` while walking with a lever arm)."""
    count, size = states.shape
    n = pixels.shape[0]
    dof = 2 if kind == PIXEL else 1
    innovations = np.empty((count, n, dof))
    H, R = np.zeros((count, dof, size)), np.zeros((count, dof, dof))
    problems = np.empty((count, n), dtype=np.int64)
    point, J, W = np.empty(3), np.empty((2, 3)), np.empty((2, 2))
    for k in range(count):
        point[0], point[1], point[2] = states[k, 0], states[k, 2], tag_height
        lam = project_point(AR, At, point)[2]
        behind = lam <= 0.0
        depth = 1.0 if behind else lam
        expected = focal * person_height / depth
        for j in range(n):
            ratio = heights[j] / expected
            if scores[j] < min_score:
                problems[k, j] = LOW_SCORE
            elif behind:
                problems[k, j] = BEHIND_CAMERA
            elif ratio_max <= 0.0 or (1.0 / ratio_max <= ratio and ratio <= ratio_max):
                problems[k, j] = USABLE
            else:
                problems[k, j] = IMPLAUSIBLE_SIZE
        if kind == PIXEL:
            if lever_column >= 0:
                lever_arm.walking_frame_into(states[k], covariances[k], W)
            _observe_pixels(pixels, states[k], AR, At, R_cam, t_cam, fx, fy, centre_height,
                            sigma_pixels, sigma_offset, lever_sway, lever_column, W, point, J,
                            innovations[k], H[k], R[k])
            continue
        for j in range(n):
            back_project_into(normal_inverse, At, pixels[j, 0], pixels[j, 1], depth, point)
            if kind == PAPER:
                innovations[k, j, 0] = point[0] - states[k, 0]
            else:
                innovations[k, j, 0] = ((point[0] - states[k, 0]) * direction[0]
                                        + (point[1] - states[k, 2]) * direction[1])
        if kind == PAPER:
            H[k, 0, 0] = 1.0
            R[k, 0, 0] = sigma_obj**2
        else:
            H[k, 0, 0], H[k, 0, 2] = direction[0], direction[1]
            R[k, 0, 0] = (sigma_pixels * depth / focal)**2 + sigma_offset**2
    distances = ekf.mahalanobis_squared_each(innovations, H, covariances, R, problems == USABLE)
    return innovations, H, R, problems, distances


@njit(cache=True, error_model="numpy")
def _observe_pixels(pixels, state, AR, At, R_cam, t_cam, fx, fy, centre_height, sigma_pixels,
                    sigma_offset, lever_sway, lever_column, W, point, J, innovations, H,
                    R):  # pragma: no cover  (compiled by numba)
    """One state's pixel observations of every box (_observe), into innovations, H and R; W:
    its walking frame where `lever_column` >= 0."""
    bx, by, spread = state[0], state[2], sigma_offset
    if lever_column >= 0:
        ahead, left = state[lever_column], state[lever_column + 1]
        bx += W[0, 0] * ahead + W[0, 1] * left
        by += W[1, 0] * ahead + W[1, 1] * left
        if np.any(W != 0.0):
            spread = lever_sway
    point[0], point[1], point[2] = bx, by, centre_height
    u, v, _ = project_point(AR, At, point)
    jacobian_into(R_cam, t_cam, fx, fy, point, J)
    for a in range(2):
        H[a, 0], H[a, 2] = J[a, 0], J[a, 1]
        if lever_column >= 0:
            for c in range(2):
                H[a, lever_column + c] = J[a, 0] * W[0, c] + J[a, 1] * W[1, c]
        for b in range(2):
            R[a, b] = (J[a, 0] * J[b, 0] + J[a, 1] * J[b, 1]) * spread**2
        R[a, a] += sigma_pixels**2
    for j in range(pixels.shape[0]):
        innovations[j, 0] = pixels[j, 0] - u
        innovations[j, 1] = pixels[j, 1] - v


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


def compile_kernels(x: np.ndarray, P: np.ndarray) -> None:
    """Have numba compile (or load) the camera kernels with the types the filters use, for a
    state x and covariance P (tracker.compile_kernels)."""
    camera = CameraModel.from_pose(np.eye(3), np.zeros(5), np.ones(3), (0.0, 0.0, 0.0, 1.0))
    camera.project(np.ones(3))
    camera.projection_jacobian(np.ones(3))
    camera.back_project(np.ones(2), 1.0)
    one = np.ones(1)
    for lever_column in (-1, 2):
        _observe(np.ones((1, 2)), one, one, x[None, :], P[None], *camera.pinhole, 1.0,
                 np.ones(2), PIXEL, *[1.0] * 9, lever_column)
