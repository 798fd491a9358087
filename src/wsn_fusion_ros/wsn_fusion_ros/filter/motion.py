"""Constant-velocity motion model of the tag: state x = (s_x, v_x, s_y, v_y), metres and m/s (Eq. 8),
followed by any range error states (module range_errors)."""
import numpy as np
from numba import njit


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
def predict(x: np.ndarray, P: np.ndarray, dt: float, q: float, error_decay: np.ndarray,
            error_noise: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """EKF predict, Eq. 2 and 7: x = F x, P = F P F^T + Q, for the motion state and the range
    error states after it (module range_errors; none: empty arrays).

    F is Eq. 9 on the motion state and exp(-dt * error_decay[k]) on error state k (1 for a
    random walk, decay 0); Q is Eq. 10 plus, per error state, error_noise[k] * dt for a random
    walk (noise: m^2/s) or error_noise[k] * (1 - exp(-2 dt decay)) for a first-order Gauss-Markov
    process (noise: its stationary variance, m^2). F has this sparse structure, so F P F^T is done
    as row and column operations in O(n^2) rather than two dense products (compiled: numpy's
    per-call overhead dominates small matrices).
    """
    x_new, P_new = np.empty_like(x), np.empty_like(P)
    _predict_into(x, P, dt, q, error_decay, error_noise, x_new, P_new)
    return x_new, P_new


@njit(cache=True)
def _predict_into(x, P, dt, q, error_decay, error_noise, x_new, P_new):  # pragma: no cover
    """`predict` written into x_new and P_new: the row operations of F P, then the column
    operations of (F P) F^T, in place (each reads only rows and columns it leaves as they were)."""
    n = x.shape[0]
    phi = np.ones(n)  # F's diagonal on the error states (1 on the motion state and random walks)
    for k in range(n - STATE_DIM):
        if error_decay[k] > 0.0:
            phi[STATE_DIM + k] = np.exp(-dt * error_decay[k])
    x_new[:] = x * phi
    x_new[0] += dt * x[1]
    x_new[2] += dt * x[3]
    P_new[:, :] = P
    for j in range(n):
        P_new[0, j] += dt * P[1, j]
        P_new[2, j] += dt * P[3, j]
    for i in range(STATE_DIM, n):
        for j in range(n):
            P_new[i, j] *= phi[i]
    for i in range(n):
        P_new[i, 0] += dt * P_new[i, 1]
        P_new[i, 2] += dt * P_new[i, 3]
        for j in range(STATE_DIM, n):
            P_new[i, j] *= phi[j]
    position, cross, velocity = q * dt**3 / 3.0, q * dt**2 / 2.0, q * dt  # Q of Eq. 10
    for i in (0, 2):
        P_new[i, i] += position
        P_new[i, i + 1] += cross
        P_new[i + 1, i] += cross
        P_new[i + 1, i + 1] += velocity
    for k in range(n - STATE_DIM):
        rate = error_decay[k]
        P_new[STATE_DIM + k, STATE_DIM + k] += (error_noise[k] * (1.0 - np.exp(-2.0 * dt * rate))
                                                if rate > 0.0 else error_noise[k] * dt)


@njit(cache=True)
def predict_each(stamps: np.ndarray, states: np.ndarray, covariances: np.ndarray, stamp: float,
                 q: float, error_decay: np.ndarray, error_noises: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`predict` of several filters of one state layout (rows of `states`, at `stamps`, with
    their `covariances` and `error_noises`) to `stamp`, in one compiled call (a camera frame
    predicts every tag); a filter already past `stamp` stays as it is. Returns the stamps
    (each filter's, or `stamp`), states and covariances."""
    reached, predicted = np.empty_like(stamps), np.empty_like(states)
    spread = np.empty_like(covariances)
    for k in range(states.shape[0]):
        reached[k] = max(stamp, stamps[k])
        _predict_into(states[k], covariances[k], max(0.0, stamp - stamps[k]), q, error_decay,
                      error_noises[k], predicted[k], spread[k])
    return reached, predicted, spread


NO_ERROR_STATES = np.zeros(0)  # error_decay and error_noise of a filter with no error states


_POSITION = slice(POSITION_INDEX[0], POSITION_INDEX[1] + 1, POSITION_INDEX[1] - POSITION_INDEX[0])


def position(x: np.ndarray) -> np.ndarray:
    """The (s_x, s_y) part of a state vector (a view: the filters replace states, never change
    them in place; slicing costs a tenth of indexing by a list)."""
    return x[_POSITION]


def position_covariance(P: np.ndarray) -> np.ndarray:
    """The 2x2 (s_x, s_y) block of a state covariance (a view, as `position`)."""
    return P[_POSITION, _POSITION]
