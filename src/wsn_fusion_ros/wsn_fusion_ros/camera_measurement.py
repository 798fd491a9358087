"""The camera measurement of the fusion (Fig. 3, lines 6-9): a person box as a linear observation.

Project the predicted tag position to get lambda (Eq. 14), back-project the box centre with that
lambda (Eq. 18-19) and observe the back-projected point. `paper`: its world x with H = [1 0 0 0]
and the fixed sigma_obj of Eq. 22. `image_plane`: its component along the image's horizontal axis
(any camera pose), with a variance that grows with depth, (sigma_px * lambda / f)^2.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from people_detector.detections import Box

from .camera import CameraModel
from .motion import STATE_DIM
from .params import CameraConfig
from .ranges import tag_point


@dataclass(frozen=True)
class CameraObservation:
    """A linear scalar observation z = H x + v, v ~ N(0, R), built from one box."""

    z: float
    H: np.ndarray
    R: float
    pixel: np.ndarray
    predicted_pixel: np.ndarray

    def innovation(self, x: np.ndarray) -> float:
        """z - H x."""
        return self.z - float(self.H @ x)


def observe_box(
    box: Box, x_pred: np.ndarray, camera: CameraModel, config: CameraConfig, tag_height: float
) -> CameraObservation | str:
    """Observation of `box` given the predicted state, or the reason it cannot be one."""
    if box.score < config.min_score:
        return "low_score"
    predicted_pixel, lam = camera.project(tag_point(x_pred, tag_height))
    if lam <= 0.0:
        return "behind_camera"
    if not _plausible_height(box.height, camera.focal_length * config.person_height / lam,
                             config.height_ratio_max):
        return "implausible_size"
    pixel = camera.undistort((box.u, box.v))
    point = camera.back_project(pixel, lam)
    if config.measurement == "paper":
        H = np.zeros(STATE_DIM)
        H[0] = 1.0
        return CameraObservation(float(point[0]), H, config.sigma_obj**2, pixel, predicted_pixel)
    direction = camera.image_plane_direction()
    H = np.zeros(STATE_DIM)
    H[0], H[2] = direction
    sigma_metric = config.sigma_pixels * lam / camera.focal_length
    R = sigma_metric**2 + config.sigma_tag_offset**2
    return CameraObservation(float(direction @ point[:2]), H, R, pixel, predicted_pixel)


def _plausible_height(height: float, expected: float, ratio_max: float) -> bool:
    """Box height within a factor `ratio_max` of the expected person height (pixels)."""
    return ratio_max <= 0.0 or 1.0 / ratio_max <= height / expected <= ratio_max
