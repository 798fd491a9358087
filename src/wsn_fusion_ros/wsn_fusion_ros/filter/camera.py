"""The one pinhole camera model: projection (Eq. 14-16), back-projection (Eq. 17-18), distortion.

Extrinsics are given as the camera optical frame's pose in the world (WSN) frame: its origin and
the quaternion (x, y, z, w) rotating optical-frame vectors into the world. The optical frame is the
ROS one: z forward, x right, y down. Intrinsics come from sensor_msgs/CameraInfo K and D
(plumb_bob / rational_polynomial coefficients as OpenCV orders them).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property
from typing import Sequence

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

# OpenCV's default 5 iterations leave pixels of error near the corners of strongly distorted lenses.
UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-9)
DISTORTION_LENGTHS = (0, 4, 5, 8, 12, 14)  # the coefficient counts OpenCV's model takes
DISTORTION_MODELS = ("", "plumb_bob", "rational_polynomial")  # CameraInfo models that are it


def camera_info_problem(K: Sequence[float], D: Sequence[float], distortion_model: str) -> str | None:
    """Why a CameraInfo's intrinsics cannot be used, or None: `non_finite` K or D, `uncalibrated`
    (zero focal lengths: a camera without a calibration), `unsupported_distortion` (another
    model, e.g. a fisheye's equidistant, or a coefficient count OpenCV does not take)."""
    k, d = np.asarray(K, dtype=float), np.asarray(D, dtype=float)
    if not (np.isfinite(k).all() and np.isfinite(d).all()):
        return "non_finite"
    if len(k) != 9 or k[0] <= 0.0 or k[4] <= 0.0:
        return "uncalibrated"
    if distortion_model not in DISTORTION_MODELS or len(d) not in DISTORTION_LENGTHS:
        return "unsupported_distortion"
    return None


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics A (=K), distortion D, and the optical frame's pose in the world."""

    K: np.ndarray
    D: np.ndarray
    position: np.ndarray
    world_from_optical: np.ndarray

    @classmethod
    def from_pose(
        cls,
        K: Sequence[float] | np.ndarray,
        D: Sequence[float] | np.ndarray,
        position: Sequence[float],
        orientation_xyzw: Sequence[float],
    ) -> "CameraModel":
        """Camera from 3x3 (or row-major 9) K, distortion D, position (m) and quaternion (x, y, z, w)."""
        rotation = Rotation.from_quat(np.asarray(orientation_xyzw, dtype=float)).as_matrix()
        return cls(
            K=np.asarray(K, dtype=float).reshape(3, 3),
            D=np.asarray(D, dtype=float).ravel(),
            position=np.asarray(position, dtype=float),
            world_from_optical=rotation,
        )

    def with_intrinsics(self, K: Sequence[float], D: Sequence[float]) -> "CameraModel":
        """The same pose with intrinsics from a CameraInfo (K row-major, D)."""
        return replace(self, K=np.asarray(K, dtype=float).reshape(3, 3),
                       D=np.asarray(D, dtype=float).ravel())

    @cached_property
    def R(self) -> np.ndarray:
        """Rotation world -> camera of the extrinsic matrix [R|t] (Eq. 16)."""
        return self.world_from_optical.T

    @cached_property
    def t(self) -> np.ndarray:
        """Translation of [R|t] (Eq. 16): the world origin in camera coordinates."""
        return -self.R @ self.position

    @cached_property
    def focal_length(self) -> float:
        """Mean focal length f of Eq. 15, pixels."""
        return float(0.5 * (self.K[0, 0] + self.K[1, 1]))

    @cached_property
    def _AR(self) -> np.ndarray:
        return self.K @ self.R

    @cached_property
    def _back_projection(self) -> tuple[np.ndarray, np.ndarray]:
        """((AR)^T (AR))^-1 (AR)^T and A t of Eq. 18, fixed for a camera: computed once."""
        AR = self._AR
        return np.linalg.solve(AR.T @ AR, AR.T), self.K @ self.t

    @cached_property
    def has_distortion(self) -> bool:
        """True when D has a non-zero coefficient."""
        return bool(np.any(self.D))

    def project(self, point_world: Sequence[float] | np.ndarray
                ) -> tuple[np.ndarray, float | np.ndarray]:
        """Eq. 14: lambda p_C = A [R|t] p_W; returns the pixel (u, v) and lambda (depth, m), or
        pixels (k, 2) and lambdas (k,) of points (k, 3)."""
        points = np.asarray(point_world, dtype=float)
        homogeneous = points @ self._AR.T + self._back_projection[1]
        lam = homogeneous[..., 2]
        pixel = homogeneous[..., :2] / lam[..., None]
        return (pixel, float(lam)) if points.ndim == 1 else (pixel, lam)

    def back_project(self, pixel: Sequence[float] | np.ndarray, lam: float | np.ndarray
                     ) -> np.ndarray:
        """Eq. 17-18: the world point seen at `pixel` (u, v), or the points of pixels (..., 2),
        with homogeneous scale `lam` (or scales (..., 1) broadcasting with the pixels).

        Solves (A R) p_W = lambda p_C - A t by the normal equation of Eq. 18.
        """
        normal_inverse, At = self._back_projection
        pixels = np.asarray(pixel, dtype=float)
        homogeneous = np.concatenate([pixels, np.ones(pixels.shape[:-1] + (1,))], axis=-1)
        return (lam * homogeneous - At) @ normal_inverse.T

    def projection_jacobian(self, point_world: Sequence[float] | np.ndarray) -> np.ndarray:
        """2x3 Jacobian d(u, v)/d p_W of the projection at a world point, or (k, 2, 3) at k."""
        p_cam = np.asarray(point_world, dtype=float) @ self.R.T + self.t
        X, Y, Z = p_cam[..., 0], p_cam[..., 1], p_cam[..., 2]
        fx, fy = self.K[0, 0], self.K[1, 1]
        d_pixel_d_cam = np.zeros(Z.shape + (2, 3))
        d_pixel_d_cam[..., 0, 0], d_pixel_d_cam[..., 0, 2] = fx / Z, -fx * X / Z**2
        d_pixel_d_cam[..., 1, 1], d_pixel_d_cam[..., 1, 2] = fy / Z, -fy * Y / Z**2
        return d_pixel_d_cam @ self.R

    def image_plane_direction(self) -> np.ndarray:
        """Unit vector in the world (x, y) plane along the image's horizontal axis (optical x)."""
        axis = self.world_from_optical[:2, 0]
        return axis / np.linalg.norm(axis)

    def undistort(self, pixel: Sequence[float] | np.ndarray) -> np.ndarray:
        """Pixel (u, v), or pixels (n, 2), with lens distortion D removed, in the same (ideal
        pinhole) pixel coordinates."""
        pixels = np.asarray(pixel, dtype=np.float64)
        if not self.has_distortion or not pixels.size:
            return pixels
        return cv2.undistortPointsIter(pixels.reshape(-1, 1, 2), self.K, self.D, None, self.K,
                                       UNDISTORT_CRITERIA).reshape(pixels.shape)

    def distort(self, pixel: Sequence[float]) -> np.ndarray:
        """Inverse of `undistort`: where an ideal pinhole pixel appears through the lens."""
        if not self.has_distortion:
            return np.asarray(pixel, dtype=float)
        normalized = np.linalg.solve(self.K, np.array([pixel[0], pixel[1], 1.0]))
        rays = normalized.reshape(1, 1, 3)
        image, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), self.K, self.D)
        return image.reshape(2)


def look_at_orientation(position: Sequence[float], target: Sequence[float]) -> np.ndarray:
    """Quaternion (x, y, z, w) of an optical frame at `position` looking at `target`, image x level."""
    forward = np.asarray(target, dtype=float) - np.asarray(position, dtype=float)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    return Rotation.from_matrix(np.column_stack([right, down, forward])).as_quat()
