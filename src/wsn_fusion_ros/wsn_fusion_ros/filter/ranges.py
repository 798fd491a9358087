"""Range measurement model to an anchor (Eq. 12-13, with the anchor-tag height difference)."""
from functools import lru_cache
from typing import Sequence

import numpy as np
from numba import njit
from scipy.ndimage import minimum_filter
from scipy.optimize import least_squares


# soft-L1 scale (m) of the start-up fit: ranges off by more are damped as multipath
SOFT_L1_SCALE = 0.5
# cells per axis of the cost grid that picks the fit's starts
START_GRID_CELLS = 48
START_GRID_MARGIN = 1.0


def tag_point(x: np.ndarray, tag_height: float) -> np.ndarray:
    """3-D tag position (s_x, s_y, tag_height) of a state vector, metres."""
    return np.array([x[0], x[2], tag_height])


@njit(cache=True)
def predicted_range(x: np.ndarray, anchor: Sequence[float], tag_height: float) -> float:
    """h(x) of Eq. 12: distance from the tag (s_x, s_y, tag_height) to the anchor (X, Y, Z), m."""
    return np.sqrt((x[0] - anchor[0]) ** 2 + (x[2] - anchor[1]) ** 2 + (tag_height - anchor[2]) ** 2)


@njit(cache=True)
def range_jacobian(x: np.ndarray, anchor: Sequence[float], tag_height: float) -> np.ndarray:
    """H_i of Eq. 13 as a row over the state (range error states: 0); the height difference
    enters only through the distance."""
    distance = max(predicted_range(x, anchor, tag_height), 1e-9)
    H = np.zeros(x.shape[0])
    H[0] = (x[0] - anchor[0]) / distance
    H[2] = (x[2] - anchor[1]) / distance
    return H


def horizontal_gradients(position: Sequence[float], anchor_xyz: np.ndarray,
                         tag_height: float) -> np.ndarray:
    """d(range)/d(x, y) of the ranges from the tag at `position` (x, y) to each anchor row of
    `anchor_xyz` (n, 3): the rows of Eq. 13's position columns, (n, 2)."""
    offset = np.array([position[0], position[1], tag_height]) - anchor_xyz
    return offset[:, :2] / np.maximum(np.linalg.norm(offset, axis=1), 1e-9)[:, None]


@njit(cache=True)
def link_floor(x: np.ndarray, anchors: np.ndarray, rows: np.ndarray, tag_height: float,
               link_sigma: float) -> np.ndarray:  # pragma: no cover
    """The covariance floor (2x2, m^2) of a fix at state `x`'s position from the anchors of
    `rows`, each link with an error of `link_sigma` of its own beside the bias all share:
    sigma^2 (G^T G)^-1 over the position block, G's rows [u_a, 1] with u_a the horizontal range
    gradient (range_jacobian's position columns); zero without a fix (under three links, or
    G^T G singular)."""
    information = np.zeros((3, 3))
    gradient = np.ones(3)
    for row in rows:
        H = range_jacobian(x, anchors[row], tag_height)
        gradient[0], gradient[1] = H[0], H[2]
        information += np.outer(gradient, gradient)
    if len(rows) < 3 or np.linalg.cond(information) > 1e12:
        return np.zeros((2, 2))
    return link_sigma**2 * np.linalg.inv(information)[:2, :2]


def multilaterate(
    anchors: Sequence[np.ndarray], distances: Sequence[float], tag_height: float,
    outlier_threshold: float = np.inf,
) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares tag position (x, y) from ranges to >= 3 anchors, and its 2x2 covariance factor.

    Returns the position and (J^T J)^-1, which times the range variance is the position covariance.
    A soft-L1 loss damps a multipath outlier; then the range with the largest residual beyond
    `outlier_threshold` (m) is dropped and the fit repeated, while more than 3 ranges are left.
    Results are memoised: a tag's fused and WSN-only filters start from the same ranges.
    """
    position, geometry = _multilaterate(tuple(map(tuple, np.asarray(anchors, dtype=float))),
                                        tuple(map(float, distances)), float(tag_height),
                                        float(outlier_threshold))
    return position.copy(), geometry.copy()


@lru_cache(maxsize=16)
def _multilaterate(anchors: tuple, distances: tuple, tag_height: float, outlier_threshold: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    anchor_xyz, measured = np.array(anchors), np.array(distances)
    starts = _grid_starts(anchor_xyz, measured, tag_height)
    while True:
        position, jacobian, residual = _fit(anchor_xyz, measured, tag_height, starts)
        worst = int(np.argmax(np.abs(residual)))
        if abs(residual[worst]) <= outlier_threshold or len(measured) <= 3:
            return position, np.linalg.pinv(jacobian.T @ jacobian)
        anchor_xyz, measured = np.delete(anchor_xyz, worst, 0), np.delete(measured, worst)
        starts = [position]


multilaterate.cache_clear, multilaterate.cache_info = _multilaterate.cache_clear, _multilaterate.cache_info


def _grid_starts(anchor_xyz: np.ndarray, measured: np.ndarray, tag_height: float, count: int = 2
                 ) -> list[np.ndarray]:
    """The `count` lowest local minima of the soft-L1 cost on a grid, as starts of the fit.

    With anchors on walls the cost has a second minimum at the tag's mirror image behind a wall;
    a start in each basin lets the fit compare both. The grid spans the box every range allows
    (anchor +- horizontal radius, widened by a margin), or their union if the ranges disagree.
    """
    height = tag_height - anchor_xyz[:, 2]
    radius = np.sqrt(np.maximum(measured**2 - height**2, 0.0))[:, None]
    low = np.max(anchor_xyz[:, :2] - radius, axis=0) - START_GRID_MARGIN
    high = np.min(anchor_xyz[:, :2] + radius, axis=0) + START_GRID_MARGIN
    disagree = low > high
    low = np.where(disagree, np.min(anchor_xyz[:, :2] - radius, axis=0), low)
    high = np.where(disagree, np.max(anchor_xyz[:, :2] + radius, axis=0), high)
    gx, gy = np.meshgrid(np.linspace(low[0], high[0], START_GRID_CELLS),
                         np.linspace(low[1], high[1], START_GRID_CELLS), indexing="ij")
    predicted = np.sqrt((gx[..., None] - anchor_xyz[:, 0]) ** 2
                        + (gy[..., None] - anchor_xyz[:, 1]) ** 2 + height**2)
    cost = np.sum(np.sqrt(1.0 + ((predicted - measured) / SOFT_L1_SCALE) ** 2), axis=-1)
    minima = np.flatnonzero(cost == minimum_filter(cost, size=3, mode="nearest"))
    best = minima[np.argsort(cost.ravel()[minima])[:count]]
    return [np.array([gx.flat[i], gy.flat[i]]) for i in best]


def _fit(anchor_xyz: np.ndarray, measured: np.ndarray, tag_height: float,
         starts: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Best soft-L1 least-squares fit over the starts: position, Jacobian, residuals (m)."""
    def residuals(p: np.ndarray) -> np.ndarray:
        return np.linalg.norm(anchor_xyz - np.array([p[0], p[1], tag_height]), axis=1) - measured

    def jacobian(p: np.ndarray) -> np.ndarray:
        return horizontal_gradients(p, anchor_xyz, tag_height)

    solution = min((least_squares(residuals, start, jac=jacobian, loss="soft_l1",
                                  f_scale=SOFT_L1_SCALE) for start in starts),
                   key=lambda fit: fit.cost)
    return solution.x, solution.jac, residuals(solution.x)
