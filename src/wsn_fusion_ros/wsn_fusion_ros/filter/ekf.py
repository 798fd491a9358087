"""The EKF measurement update (Eq. 3-6), with the Joseph form of Eq. 6 and chi-square gating.

The update functions are compiled with numba and take float64 arrays: for 4x4 matrices the
per-call overhead of numpy costs more than the arithmetic.
"""
from functools import lru_cache

import numpy as np
from numba import njit
from scipy.stats import chi2

from .linalg import cholesky, matmul, matvec, solve_cholesky, solve_spd


@njit(cache=True)
def innovation_covariance(P: np.ndarray, H: np.ndarray, R: np.ndarray) -> np.ndarray:
    """S = H P H^T + R (Eq. 3), summed over the columns where H is not zero only (a box sees a
    tag's position and lever arm, not its range errors): the dense product's sums in its order,
    less the terms that are exactly zero."""
    m, n = H.shape
    columns = np.empty(n, dtype=np.int64)
    used = 0
    for j in range(n):
        for i in range(m):
            if H[i, j] != 0.0:
                columns[used] = j
                used += 1
                break
    HP = np.zeros((m, used))
    for i in range(m):
        for a in range(used):
            h = H[i, columns[a]]
            for b in range(used):
                HP[i, b] += h * P[columns[a], columns[b]]
    S = np.zeros((m, m))
    for i in range(m):
        for j in range(m):
            for b in range(used):
                S[i, j] += HP[i, b] * H[j, columns[b]]
            S[i, j] += R[i, j]
    return S


@njit(cache=True)
def mahalanobis_squared(innovations: np.ndarray, S: np.ndarray) -> np.ndarray:
    """Squared Mahalanobis distances y^T S^-1 y of innovations y (the rows, k x m, sharing one
    innovation covariance S), chi-square distributed."""
    return np.sum(innovations * solve_spd(S, np.ascontiguousarray(innovations.T)).T, axis=1)


@njit(cache=True)
def mahalanobis_squared_each(innovations: np.ndarray, H: np.ndarray, P: np.ndarray,
                             R: np.ndarray, wanted: np.ndarray) -> np.ndarray:
    """Squared Mahalanobis distances (filters x rows) of several filters' innovations (filters x
    rows x m, the rows of one filter sharing its H, P and R), each with S = H P H^T + R (Eq. 3),
    where `wanted` (filters x rows) and infinite elsewhere: a camera frame's boxes as every tag
    sees them, in one compiled call (S factored once per filter, nothing allocated per row)."""
    count, rows, m = innovations.shape
    distances = np.full((count, rows), np.inf)
    y = np.empty(m)
    for k in range(count):
        L = cholesky(innovation_covariance(P[k], H[k], R[k]))
        for row in range(rows):
            if not wanted[k, row]:
                continue
            y[:] = innovations[k, row]
            solve_cholesky(L, y)
            d = 0.0
            for i in range(m):
                d += innovations[k, row, i] * y[i]
            distances[k, row] = d
    return distances


@njit(cache=True)
def update(
    x: np.ndarray, P: np.ndarray, innovation: np.ndarray, H: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """EKF update: gain K (Eq. 4), state (Eq. 5) and covariance in Joseph form.

    The Joseph form (I - K H) P (I - K H)^T + K R K^T equals Eq. 6 for the optimal gain but stays
    symmetric positive definite under rounding, which matters over long runs.
    """
    PHt = matmul(P, H.T)
    K = solve_spd(innovation_covariance(P, H, R), PHt.T).T
    I_KH = np.eye(x.shape[0]) - matmul(K, H)
    P_new = matmul(matmul(I_KH, P), I_KH.T) + matmul(matmul(K, R), K.T)
    return x + matvec(K, innovation), 0.5 * (P_new + P_new.T)


def update_scalar(
    x: np.ndarray, P: np.ndarray, innovation: float, h: np.ndarray, r: float, gate: float = 0.0
) -> tuple[np.ndarray, np.ndarray] | None:
    """`update` for one scalar measurement with row h and variance r; None when gated out.

    The innovation covariance is a scalar here, so the gain needs no matrix inverse: the fast path
    of sequential mode, where every range and camera measurement is a scalar update.
    """
    x_new, P_new, accepted = joseph_scalar(np.ascontiguousarray(x, dtype=np.float64),
                                           np.ascontiguousarray(P, dtype=np.float64),
                                           float(innovation),
                                           np.ascontiguousarray(h, dtype=np.float64),
                                           float(r), float(gate))
    return (x_new, P_new) if accepted else None


@njit(cache=True)
def joseph_scalar(x, P, innovation, h, r, gate):  # pragma: no cover  (compiled by numba)
    """The kernel of `update_scalar` for compiled callers: (x, P, accepted), the gate applied to
    innovation^2 / s (Eq. 3-5 and the Joseph form of Eq. 6)."""
    return joseph_scalar_shared(x, P, innovation, h, r, gate, np.ones(x.shape[0]))


@njit(cache=True)
def joseph_scalar_shared(x, P, innovation, h, r, gate, share):  # pragma: no cover  (numba)
    """`joseph_scalar` with each state taking `share` (0-1, one per state) of its optimal gain:
    a partial update (Schmidt 1966 at share 0, a consider state; Brink 2017 between). The Joseph
    form is the covariance for any gain, so the filter stays exact about what it did not learn;
    share 1 is the plain update.

    For one row h the Joseph form needs no matrix product: with M = (I - K h) P = P - K (P h)^T,
    (I - K h) P (I - K h)^T + r K K^T = M - (M h) K^T + r K K^T, O(n^2) for n states.
    """
    n = x.shape[0]
    PHt = np.zeros(n)
    for i in range(n):
        for j in range(n):
            PHt[i] += P[i, j] * h[j]
    s = r
    for i in range(n):
        s += h[i] * PHt[i]
    if gate > 0.0 and innovation * innovation > gate * s:
        return x, P, False
    K = share * PHt / s
    M = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            M[i, j] = P[i, j] - K[i] * PHt[j]
    Mh = np.zeros(n)
    for i in range(n):
        for j in range(n):
            Mh[i] += M[i, j] * h[j]
    P_new = np.empty((n, n))
    for i in range(n):
        for j in range(i + 1):  # symmetric by construction; rounding would make it drift
            P_new[i, j] = P_new[j, i] = (M[i, j] - Mh[i] * K[j] + M[j, i] - Mh[j] * K[i]) / 2.0 \
                + r * K[i] * K[j]
    return x + K * innovation, P_new, True


def passes_gate(distance_squared: float | np.ndarray, threshold: float) -> bool | np.ndarray:
    """Chi-square gate on a squared Mahalanobis distance, or on each of an array of them; a
    threshold <= 0 disables gating."""
    return np.logical_or(threshold <= 0.0, np.asarray(distance_squared) <= threshold)


@lru_cache(maxsize=64)  # scipy's chi2 ppf/cdf cost more than the update they gate
def gate_for_dof(threshold_1dof: float, dof: int) -> float:
    """The chi-square threshold with `dof` degrees of freedom and the tail probability that
    `threshold_1dof` has with one (0 stays 0: gating off)."""
    if threshold_1dof <= 0.0 or dof == 1:
        return threshold_1dof
    return float(chi2.ppf(chi2.cdf(threshold_1dof, 1), dof))
