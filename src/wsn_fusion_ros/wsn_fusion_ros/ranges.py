"""Range measurement model to an anchor (Eq. 12-13, with the anchor-tag height difference)."""
import math
from typing import Sequence

import numpy as np
from scipy.optimize import least_squares

from .motion import STATE_DIM


def tag_point(x: np.ndarray, tag_height: float) -> np.ndarray:
    """3-D tag position (s_x, s_y, tag_height) of a state vector, metres."""
    return np.array([x[0], x[2], tag_height])


def predicted_range(x: np.ndarray, anchor: Sequence[float], tag_height: float) -> float:
    """h(x) of Eq. 12: distance from the tag (s_x, s_y, tag_height) to the anchor (X, Y, Z), m."""
    return math.sqrt((x[0] - anchor[0]) ** 2 + (x[2] - anchor[1]) ** 2 + (tag_height - anchor[2]) ** 2)


def range_jacobian(x: np.ndarray, anchor: Sequence[float], tag_height: float) -> np.ndarray:
    """H_i of Eq. 13 as a 4-vector; the height difference enters only through the distance."""
    distance = max(predicted_range(x, anchor, tag_height), 1e-9)
    H = np.zeros(STATE_DIM)
    H[0] = (x[0] - anchor[0]) / distance
    H[2] = (x[2] - anchor[1]) / distance
    return H


def multilaterate(
    anchors: Sequence[np.ndarray], distances: Sequence[float], tag_height: float,
    outlier_threshold: float = np.inf,
) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares tag position (x, y) from ranges to >= 3 anchors, and its 2x2 covariance factor.

    Returns the position and (J^T J)^-1, which times the range variance is the position covariance.
    A soft-L1 loss damps a multipath outlier; then the range with the largest residual beyond
    `outlier_threshold` (m) is dropped and the fit repeated, while more than 3 ranges are left.
    """
    anchor_xyz = np.asarray(anchors, dtype=float)
    measured = np.asarray(distances, dtype=float)
    # several starts (the anchors' centroid and the three nearest anchors): with anchors on walls
    # a single start can settle on the mirror image of the tag behind a wall
    starts = [anchor_xyz[:, :2].mean(axis=0), *anchor_xyz[np.argsort(measured)[:3], :2]]
    while True:
        position, jacobian, residual = _fit(anchor_xyz, measured, tag_height, starts)
        worst = int(np.argmax(np.abs(residual)))
        if abs(residual[worst]) <= outlier_threshold or len(measured) <= 3:
            return position, np.linalg.pinv(jacobian.T @ jacobian)
        anchor_xyz, measured = np.delete(anchor_xyz, worst, 0), np.delete(measured, worst)
        starts = [position]


def _fit(anchor_xyz: np.ndarray, measured: np.ndarray, tag_height: float,
         starts: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Best soft-L1 least-squares fit over the starts: position, Jacobian, residuals (m)."""
    def residuals(p: np.ndarray) -> np.ndarray:
        return np.linalg.norm(anchor_xyz - np.array([p[0], p[1], tag_height]), axis=1) - measured

    def jacobian(p: np.ndarray) -> np.ndarray:
        offset = np.array([p[0], p[1], tag_height]) - anchor_xyz
        return offset[:, :2] / np.maximum(np.linalg.norm(offset, axis=1), 1e-9)[:, None]

    solution = min((least_squares(residuals, start, jac=jacobian, loss="soft_l1", f_scale=0.5)
                    for start in starts), key=lambda fit: fit.cost)
    return solution.x, solution.jac, residuals(solution.x)
