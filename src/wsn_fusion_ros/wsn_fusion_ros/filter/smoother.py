"""Fixed-interval smoothing of a filter's estimates (Rauch-Tung-Striebel), offline only.

The filter's estimate at a stamp has seen only the measurements before it; the smoothed one has
seen the whole recording, so it neither lags behind a walker nor carries one range's noise for
long. The smoother runs backwards over the motion states (Eq. 8-10), the range error states
marginalised out: C_k = P_k F^T P_{k+1|k}^-1, x_k^s = x_k + C_k (x_{k+1}^s - F x_k),
P_k^s = P_k + C_k (P_{k+1}^s - P_{k+1|k}) C_k^T.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from .motion import STATE_DIM, process_noise, transition_matrix
from .tracker import Estimate


def rts_smooth(estimates: Sequence[Estimate], q: float) -> list[Estimate]:
    """The estimates (of one filter, in stamp order) smoothed; motion states (x, vx, y, vy) only,
    process noise intensity `q` (m^2/s^3) as the filter's."""
    if len(estimates) < 2:
        return list(estimates)
    x = [e.x[:STATE_DIM] for e in estimates]
    P = [e.P[:STATE_DIM, :STATE_DIM] for e in estimates]
    smoothed_x, smoothed_P = [x[-1]], [P[-1]]
    for k in range(len(estimates) - 2, -1, -1):
        dt = max(estimates[k + 1].stamp - estimates[k].stamp, 0.0)
        F = transition_matrix(dt)
        predicted = F @ P[k] @ F.T + process_noise(dt, q)
        gain = np.linalg.solve(predicted.T, (P[k] @ F.T).T).T
        smoothed_x.append(x[k] + gain @ (smoothed_x[-1] - F @ x[k]))
        smoothed_P.append(P[k] + gain @ (smoothed_P[-1] - predicted) @ gain.T)
    return [e._replace(x=sx, P=sP) for e, sx, sP in zip(estimates, smoothed_x[::-1],
                                                          smoothed_P[::-1])]
