"""The camera may only help (DESIGN.md §6): the fused filter checked against its radio-only twin.

In a crowd the camera's box can belong to somebody else. A fused filter that took it becomes
confident in the wrong place and, gating against its own state, would then refuse the very ranges
that contradict it. Three guards keep it honest, each against the WSN-only twin that sees the
same ranges and no camera (so no box can pull it away):
- a box is used only where the twin agrees it may be the tag (its distance from the twin's
  prediction inside a gate: tracker.frame_candidates);
- a frame whose best box has a rival of nearly the same likelihood gives no update (`ambiguous`),
  unless the rival is where the best box is, within the measurement noise (`distinct`): two
  people that one box could be either of give the same measurement;
- after every update the fused position must stay consistent with the twin's
  (`twin_distance_squared` within the integrity gate); when it does not, the fused filter takes
  the twin's state and ignores the camera for a hold-off time (the tracker counts the event).
The tracker also takes the twin's verdict on each range instead of gating it itself.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from . import ekf
from .camera_measurement import BoxObservations


def twin_distance_squared(fused_x: np.ndarray, twin_x: np.ndarray, twin_P: np.ndarray) -> float:
    """Squared Mahalanobis distance (2 dof) of the fused position from the twin's, in the twin's
    position covariance: the twin's error spread is what the difference may show when the fused
    estimate is right (a conservative stand-in for the covariance of the difference)."""
    # Python floats: arithmetic on numpy scalars costs twice as much
    dx, dy = fused_x.item(0) - twin_x.item(0), fused_x.item(2) - twin_x.item(2)
    a, b, c = twin_P.item(0, 0), twin_P.item(0, 2), twin_P.item(2, 2)
    determinant = a * c - b * b
    if determinant <= 0.0:
        return 0.0
    return float((c * dx * dx - 2.0 * b * dx * dy + a * dy * dy) / determinant)


def distinct(seen: BoxObservations, best: int, rivals: np.ndarray) -> np.ndarray:
    """Which boxes `rivals` are not where box `best` is: the difference of their measurements
    exceeds the measurement noise R, by a squared Mahalanobis distance over its degrees of
    freedom."""
    if not len(rivals):
        return np.zeros(0, dtype=bool)
    difference = seen.innovations[rivals] - seen.innovations[best]
    return ekf.mahalanobis_squared(np.ascontiguousarray(difference), seen.R) > seen.dof


def ambiguous_rivals(seen: BoxObservations, best: int, best_d2: float, rivals: np.ndarray,
                     rivals_d2: np.ndarray, margin_chi2: float) -> bool:
    """`ambiguous` for box `best` (squared distance best_d2) of a frame seen as `seen` against
    the boxes `rivals` (squared distances rivals_d2), leaving out the rivals where it is
    (`distinct`)."""
    if margin_chi2 <= 0.0 or not len(rivals):
        return False
    return ambiguous(best_d2, rivals_d2[distinct(seen, best, rivals)], margin_chi2)


def ambiguous(best: float, rivals: Sequence[float], margin_chi2: float) -> bool:
    """True when a rival box's squared distance is within `margin_chi2` of the best one's: the
    likelihood ratio exp(margin / 2) that would tell them apart is not there (0 disables)."""
    return margin_chi2 > 0.0 and any(d2 - best < margin_chi2 for d2 in rivals)
