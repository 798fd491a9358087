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

from typing import NamedTuple

import numpy as np

from people_detector.detections import Box

from .camera import CameraModel
from ..params import CameraConfig
from .ranges import tag_point

POSITION_COLUMNS = [0, 2]


class CameraObservation(NamedTuple):
    """Innovation y (at the predicted state), Jacobian H (m x 4) and noise R (m x m) of one box."""

    innovation: np.ndarray
    H: np.ndarray
    R: np.ndarray
    box: Box
    camera_frame: str

    @property
    def dof(self) -> int:
        """Number of measured components (1, or 2 for a pixel)."""
        return len(self.innovation)


def observe_box(
    box: Box, x_pred: np.ndarray, camera: CameraModel, config: CameraConfig, tag_height: float,
    camera_frame: str = "",
) -> CameraObservation | str:
    """Observation of `box` given the predicted state, or the reason it cannot be one."""
    if box.score < config.min_score:
        return "low_score"
    _, lam = camera.project(tag_point(x_pred, tag_height))
    if lam <= 0.0:
        return "behind_camera"
    if not _plausible_height(box.height, camera.focal_length * config.person_height / lam,
                             config.height_ratio_max):
        return "implausible_size"
    pixel = camera.undistort(_debiased_centre(box, config))
    if config.measurement == "pixel":
        return _pixel_observation(box, pixel, x_pred, camera, config, camera_frame)
    point = camera.back_project(pixel, lam)
    H = np.zeros((1, len(x_pred)))
    if config.measurement == "paper":
        H[0, 0] = 1.0
        return CameraObservation(np.array([point[0] - x_pred[0]]), H,
                                 np.array([[config.sigma_obj**2]]), box, camera_frame)
    direction = camera.image_plane_direction()
    H[0, POSITION_COLUMNS] = direction
    sigma_metric = config.sigma_pixels * lam / camera.focal_length
    R = np.array([[sigma_metric**2 + config.sigma_tag_offset**2]])
    return CameraObservation(np.array([direction @ (point[:2] - x_pred[POSITION_COLUMNS])]), H, R,
                             box, camera_frame)


def _pixel_observation(box: Box, pixel: np.ndarray, x_pred: np.ndarray, camera: CameraModel,
                       config: CameraConfig, camera_frame: str) -> CameraObservation:
    body = np.array([x_pred[0], x_pred[2], config.box_centre_height])
    predicted, _ = camera.project(body)
    J = camera.projection_jacobian(body)[:, :2]
    H = np.zeros((2, len(x_pred)))
    H[:, POSITION_COLUMNS] = J
    R = np.eye(2) * config.sigma_pixels**2 + J @ J.T * config.sigma_tag_offset**2
    return CameraObservation(pixel - predicted, H, R, box, camera_frame)


def _debiased_centre(box: Box, config: CameraConfig) -> tuple[float, float]:
    """The box centre less the detector's mean offset (`box_centre_bias`, in box heights)."""
    bias_u, bias_v = config.box_centre_bias
    return box.u - bias_u * box.height, box.v - bias_v * box.height


def _plausible_height(height: float, expected: float, ratio_max: float) -> bool:
    """Box height within a factor `ratio_max` of the expected person height (pixels)."""
    return ratio_max <= 0.0 or 1.0 / ratio_max <= height / expected <= ratio_max
