"""Range measurement model to an anchor (Eq. 12-13, with the anchor-tag height difference)."""
from typing import Sequence

import numpy as np
from scipy.optimize import least_squares

from .motion import STATE_DIM


def tag_point(x: np.ndarray, tag_height: float) -> np.ndarray:
    """3-D tag position (s_x, s_y, tag_height) of a state vector, metres."""
    return np.array([x[0], x[2], tag_height])


def predicted_range(x: np.ndarray, anchor: np.ndarray, tag_height: float) -> float:
    """h(x) of Eq. 12: distance from the tag to the anchor (X_j, Y_j, Z_j), metres."""
    return float(np.linalg.norm(tag_point(x, tag_height) - anchor))


def range_jacobian(x: np.ndarray, anchor: np.ndarray, tag_height: float) -> np.ndarray:
    """H_i of Eq. 13 as a 1x4 row; the height difference enters only through the distance."""
    diff = tag_point(x, tag_height) - anchor
    distance = max(float(np.linalg.norm(diff)), 1e-9)
    H = np.zeros((1, STATE_DIM))
    H[0, 0] = diff[0] / distance
    H[0, 2] = diff[1] / distance
    return H


def multilaterate(
    anchors: Sequence[np.ndarray], distances: Sequence[float], tag_height: float
) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares tag position (x, y) from ranges to >= 3 anchors, and its 2x2 covariance factor.

    Returns the position and (J^T J)^-1, which times the range variance is the position covariance.
    """
    anchor_xyz = np.asarray(anchors, dtype=float)
    measured = np.asarray(distances, dtype=float)

    def residuals(p: np.ndarray) -> np.ndarray:
        tag = np.array([p[0], p[1], tag_height])
        return np.linalg.norm(anchor_xyz - tag, axis=1) - measured

    start = anchor_xyz[:, :2].mean(axis=0)
    solution = least_squares(residuals, start, loss="soft_l1", f_scale=0.5)
    JtJ = solution.jac.T @ solution.jac
    return solution.x, np.linalg.pinv(JtJ)
