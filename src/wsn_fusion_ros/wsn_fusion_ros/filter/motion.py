"""Constant-velocity motion model of the tag: state x = (s_x, v_x, s_y, v_y), metres and m/s (Eq. 8)."""
import numpy as np
from numba import njit

from .linalg import matmul, matvec

STATE_DIM = 4
POSITION_INDEX = (0, 2)


@njit(cache=True)
def transition_matrix(dt: float) -> np.ndarray:
    """F of Eq. 9 for a time step of `dt` seconds."""
    F = np.eye(STATE_DIM)
    F[0, 1] = dt
    F[2, 3] = dt
    return F


@njit(cache=True)
def process_noise(dt: float, q: float) -> np.ndarray:
    """Q of Eq. 10: white-acceleration noise of intensity `q` (m^2/s^3) over `dt` seconds, per axis."""
    Q = np.zeros((STATE_DIM, STATE_DIM))
    Q[0, 0] = Q[2, 2] = q * dt**3 / 3.0
    Q[0, 1] = Q[1, 0] = Q[2, 3] = Q[3, 2] = q * dt**2 / 2.0
    Q[1, 1] = Q[3, 3] = q * dt
    return Q


@njit(cache=True)
def predict(x: np.ndarray, P: np.ndarray, dt: float, q: float) -> tuple[np.ndarray, np.ndarray]:
    """EKF predict, Eq. 2 and 7: x = F x, P = F P F^T + Q (float arrays; compiled, as numpy's
    per-call overhead dominates 4x4 arithmetic)."""
    F = transition_matrix(dt)
    return matvec(F, x), matmul(matmul(F, P), F.T) + process_noise(dt, q)


def position(x: np.ndarray) -> np.ndarray:
    """The (s_x, s_y) part of a state vector."""
    return x[list(POSITION_INDEX)]


def position_covariance(P: np.ndarray) -> np.ndarray:
    """The 2x2 (s_x, s_y) block of a state covariance."""
    idx = list(POSITION_INDEX)
    return P[np.ix_(idx, idx)]
