"""The EKF measurement update (Eq. 3-6), with the Joseph form of Eq. 6 and chi-square gating."""
from functools import lru_cache

import numpy as np
from scipy.stats import chi2


def innovation_covariance(P: np.ndarray, H: np.ndarray, R: np.ndarray) -> np.ndarray:
    """S = H P H^T + R (Eq. 3)."""
    return H @ P @ H.T + R


def mahalanobis_squared(innovation: np.ndarray, S: np.ndarray) -> float:
    """Squared Mahalanobis distance y^T S^-1 y of an innovation y, chi-square distributed."""
    return float(innovation @ np.linalg.solve(S, innovation))


def update(
    x: np.ndarray, P: np.ndarray, innovation: np.ndarray, H: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """EKF update: gain K (Eq. 4), state (Eq. 5) and covariance in Joseph form.

    The Joseph form (I - K H) P (I - K H)^T + K R K^T equals Eq. 6 for the optimal gain but stays
    symmetric positive definite under rounding, which matters over long runs.
    """
    S = innovation_covariance(P, H, R)
    K = np.linalg.solve(S, H @ P).T
    I_KH = np.eye(len(x)) - K @ H
    P_new = I_KH @ P @ I_KH.T + K @ R @ K.T
    return x + K @ innovation, 0.5 * (P_new + P_new.T)


def passes_gate(distance_squared: float, threshold: float) -> bool:
    """Chi-square gate on a squared Mahalanobis distance; a threshold <= 0 disables gating."""
    return threshold <= 0.0 or distance_squared <= threshold


def gate_for_dof(threshold_1dof: float, dof: int) -> float:
    """The chi-square threshold with `dof` degrees of freedom and the tail probability that
    `threshold_1dof` has with one (0 stays 0: gating off)."""
    if threshold_1dof <= 0.0 or dof == 1:
        return threshold_1dof
    return float(chi2.ppf(chi2.cdf(threshold_1dof, 1), dof))


def scalar_distance_squared(P: np.ndarray, h: np.ndarray, r: float, innovation: float) -> float:
    """Squared Mahalanobis distance y^2 / s of a scalar innovation, s = h P h^T + r (Eq. 3)."""
    return innovation * innovation / (float(h @ P @ h) + r)


def update_scalar(
    x: np.ndarray, P: np.ndarray, innovation: float, h: np.ndarray, r: float, gate: float = 0.0
) -> tuple[np.ndarray, np.ndarray] | None:
    """`update` for one scalar measurement with row h and variance r; None when gated out.

    The innovation covariance is a scalar here, so the gain needs no matrix inverse: the fast path
    of sequential mode, where every range and camera measurement is a scalar update.
    """
    PHt = P @ h
    s = float(PHt @ h) + r
    if gate > 0.0 and innovation * innovation > gate * s:
        return None
    K = PHt / s
    I_KH = _identity(len(x)) - np.multiply.outer(K, h)
    P_new = I_KH @ P @ I_KH.T + np.multiply.outer(r * K, K)
    return x + K * innovation, P_new


@lru_cache(maxsize=8)
def _identity(n: int) -> np.ndarray:
    identity = np.eye(n)
    identity.flags.writeable = False
    return identity
