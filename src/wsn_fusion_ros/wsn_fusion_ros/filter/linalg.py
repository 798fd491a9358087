"""Dense products and solves at the filter's sizes (4 states, at most 8 rows), compiled as loops.

At these sizes numba's calls into BLAS and LAPACK cost more than the arithmetic, and compiling
numba's `np.linalg.solve` takes about ten seconds per kernel that uses it.
"""
import numpy as np
from numba import njit


@njit(cache=True)
def matmul(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A @ B; a zero of A adds nothing to the sums and is skipped (I - K H is mostly I)."""
    out = np.zeros((A.shape[0], B.shape[1]))
    for i in range(A.shape[0]):
        for k in range(A.shape[1]):
            a = A[i, k]
            if a == 0.0:
                continue
            for j in range(B.shape[1]):
                out[i, j] += a * B[k, j]
    return out


@njit(cache=True)
def matvec(A: np.ndarray, v: np.ndarray) -> np.ndarray:
    """A @ v."""
    out = np.zeros(A.shape[0])
    for i in range(A.shape[0]):
        for k in range(A.shape[1]):
            out[i] += A[i, k] * v[k]
    return out


@njit(cache=True)
def cholesky(S: np.ndarray) -> np.ndarray:
    """The lower-triangular L with L L^T = S, for a symmetric positive definite S."""
    n = S.shape[0]
    L = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            value = S[i, j]
            for k in range(j):
                value -= L[i, k] * L[j, k]
            L[i, j] = np.sqrt(value) if i == j else value / L[j, j]
    return L


@njit(cache=True)
def solve_cholesky(L: np.ndarray, x: np.ndarray) -> None:
    """Overwrite the vector x with S^-1 x, S = L L^T (forward, then back substitution)."""
    n = L.shape[0]
    for i in range(n):
        value = x[i]
        for k in range(i):
            value -= L[i, k] * x[k]
        x[i] = value / L[i, i]
    for i in range(n - 1, -1, -1):
        value = x[i]
        for k in range(i + 1, n):
            value -= L[k, i] * x[k]
        x[i] = value / L[i, i]


@njit(cache=True)
def solve_spd(S: np.ndarray, B: np.ndarray) -> np.ndarray:
    """S^-1 B for a symmetric positive definite S (an innovation covariance), by Cholesky."""
    L = cholesky(S)
    X = B.copy()
    column = np.empty(S.shape[0])
    for j in range(B.shape[1]):
        column[:] = X[:, j]
        solve_cholesky(L, column)
        X[:, j] = column
    return X
