"""The one pinhole camera model: projection (Eq. 14-16), back-projection (Eq. 17-18), distortion.

Extrinsics are given as the camera optical frame's pose in the world (WSN) frame: its origin and
the quaternion (x, y, z, w) rotating optical-frame vectors into the world. The optical frame is the
ROS one: z forward, x right, y down. Intrinsics come from sensor_msgs/CameraInfo K and D
(plumb_bob / rational_polynomial coefficients as OpenCV orders them).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property
from typing import NamedTuple, Sequence

import cv2
import numpy as np
from numba import njit  # error_model numpy: x / 0 is inf or nan, as numpy has it, not an error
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


class Pinhole(NamedTuple):
    """A camera's projection as the compiled kernels take it: A R and A t (Eq. 14),
    ((A R)^T (A R))^-1 (A R)^T (Eq. 18), R and t of [R|t] (Eq. 16), focal lengths fx, fy."""

    AR: np.ndarray
    At: np.ndarray
    normal_inverse: np.ndarray
    R: np.ndarray
    t: np.ndarray
    fx: float
    fy: float


@njit(cache=True, error_model="numpy")
def project_point(AR, At, p):  # pragma: no cover  (compiled by numba)
    """Eq. 14 at one world point p (3,): (u, v, lambda)."""
    h0 = AR[0, 0] * p[0] + AR[0, 1] * p[1] + AR[0, 2] * p[2] + At[0]
    h1 = AR[1, 0] * p[0] + AR[1, 1] * p[1] + AR[1, 2] * p[2] + At[1]
    h2 = AR[2, 0] * p[0] + AR[2, 1] * p[1] + AR[2, 2] * p[2] + At[2]
    return h0 / h2, h1 / h2, h2


@njit(cache=True, error_model="numpy")
def jacobian_into(R, t, fx, fy, p, out):  # pragma: no cover  (compiled by numba)
    """The 2x3 Jacobian d(u, v)/d p_W of Eq. 14 at world point p, written into `out`."""
    X = R[0, 0] * p[0] + R[0, 1] * p[1] + R[0, 2] * p[2] + t[0]
    Y = R[1, 0] * p[0] + R[1, 1] * p[1] + R[1, 2] * p[2] + t[1]
    Z = R[2, 0] * p[0] + R[2, 1] * p[1] + R[2, 2] * p[2] + t[2]
    a, b = fx / Z, -fx * X / Z**2
    c, d = fy / Z, -fy * Y / Z**2
    for i in range(3):
        out[0, i] = a * R[0, i] + b * R[2, i]
        out[1, i] = c * R[1, i] + d * R[2, i]


@njit(cache=True, error_model="numpy")
def back_project_into(normal_inverse, At, u, v, lam, out):  # pragma: no cover  (numba)
    """Eq. 18 for pixel (u, v) at scale lambda: the world point, written into `out` (3,)."""
    h0, h1, h2 = lam * u - At[0], lam * v - At[1], lam - At[2]
    for i in range(3):
        out[i] = normal_inverse[i, 0] * h0 + normal_inverse[i, 1] * h1 + normal_inverse[i, 2] * h2


@njit(cache=True, error_model="numpy")
def _project_all(AR, At, points):  # pragma: no cover  (compiled by numba)
    pixels, lam = np.empty((points.shape[0], 2)), np.empty(points.shape[0])
    for k in range(points.shape[0]):
        pixels[k, 0], pixels[k, 1], lam[k] = project_point(AR, At, points[k])
    return pixels, lam


@njit(cache=True, error_model="numpy")
def _jacobian_all(R, t, fx, fy, points):  # pragma: no cover  (compiled by numba)
    J = np.empty((points.shape[0], 2, 3))
    for k in range(points.shape[0]):
        jacobian_into(R, t, fx, fy, points[k], J[k])
    return J


@njit(cache=True, error_model="numpy")
def _back_project_all(normal_inverse, At, pixels, lam):  # pragma: no cover  (numba)
    points = np.empty((pixels.shape[0], 3))
    for k in range(pixels.shape[0]):
        back_project_into(normal_inverse, At, pixels[k, 0], pixels[k, 1], lam[k], points[k])
    return points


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
    def has_distortion(self) -> bool:
        """True when D has a non-zero coefficient."""
        return bool(np.any(self.D))

    @cached_property
    def pinhole(self) -> Pinhole:
        """The matrices the compiled projections take, fixed for a camera: computed once."""
        AR = self.K @ self.R
        return Pinhole(AR, self.K @ self.t, np.linalg.solve(AR.T @ AR, AR.T), self.R, self.t,
                       float(self.K[0, 0]), float(self.K[1, 1]))

    def project(self, point_world: Sequence[float] | np.ndarray
                ) -> tuple[np.ndarray, float | np.ndarray]:
        """Eq. 14: lambda p_C = A [R|t] p_W; returns the pixel (u, v) and lambda (depth, m), or
        pixels (..., 2) and lambdas (...) of points (..., 3)."""
        points = np.asarray(point_world, dtype=float)
        pin = self.pinhole
        pixels, lam = _project_all(pin.AR, pin.At, np.ascontiguousarray(points.reshape(-1, 3)))
        if points.ndim == 1:
            return pixels[0], float(lam[0])
        return pixels.reshape(points.shape[:-1] + (2,)), lam.reshape(points.shape[:-1])

    def back_project(self, pixel: Sequence[float] | np.ndarray, lam: float | np.ndarray
                     ) -> np.ndarray:
        """Eq. 17-18: the world point seen at `pixel` (u, v), or the points of pixels (..., 2),
        with homogeneous scale `lam` (or scales (..., 1) broadcasting with the pixels).

        Solves (A R) p_W = lambda p_C - A t by the normal equation of Eq. 18.
        """
        pixels, scales = np.asarray(pixel, dtype=float), np.asarray(lam, dtype=float)
        if scales.ndim:
            scales = scales[..., 0]
        shape = np.broadcast_shapes(pixels.shape[:-1], scales.shape)
        pin = self.pinhole
        points = _back_project_all(pin.normal_inverse, pin.At,
                                   np.array(np.broadcast_to(pixels, shape + (2,)).reshape(-1, 2)),
                                   np.array(np.broadcast_to(scales, shape).reshape(-1)))
        return points.reshape(shape + (3,))

    def projection_jacobian(self, point_world: Sequence[float] | np.ndarray) -> np.ndarray:
        """2x3 Jacobian d(u, v)/d p_W of the projection at a world point, or (..., 2, 3)."""
        points = np.asarray(point_world, dtype=float)
        pin = self.pinhole
        J = _jacobian_all(pin.R, pin.t, pin.fx, pin.fy,
                          np.ascontiguousarray(points.reshape(-1, 3)))
        return J.reshape(points.shape[:-1] + (2, 3))

    @cached_property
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
