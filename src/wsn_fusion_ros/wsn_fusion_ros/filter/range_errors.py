"""What a range holds besides the distance, learned online from the ranges alone.

A range from the tag to anchor a is modelled as d = |s - a| + b_a + c_a + w (Eq. 12 plus errors):
- b_a, a bias of the anchor-tag link (antenna delay, an excess path through a wall), steady for
  minutes: a random walk with prior sigma `bias_sigma` (m) and drift `bias_walk` (m/sqrt(s)),
  either one state per anchor or one `common` to all anchors of the tag (the tag's antenna
  delay; the anchors' differences then count as correlated error);
- c_a, a correlated error (multipath that changes as the tag moves): a first-order Gauss-Markov
  process with stationary sigma `correlated_sigma` (m) and time constant `correlated_time` (s);
- w, white noise whose variance `NoiseLearner` learns per anchor from the innovations.
b_a and c_a are states appended to the motion state (`ErrorStates`), so the position covariance
carries their uncertainty: ranges at 100 Hz cannot average away an error that is the same from
one range to the next, and a filter that models it as white noise becomes over-confident.

What the ranges can tell apart: each epoch gives one range per anchor for 2 positions and two
error states per anchor, so the errors are separated only over time, by the changing geometry
as the tag moves and by their different time scales. A bias common to all anchors is observable
while the anchors surround the tag (like a receiver's clock offset); with the anchors to one side
it trades against the position along their mean direction. The split of an error between b and
c follows the priors: `correlated_sigma` and `correlated_time` are settings, not learned.
"""
from __future__ import annotations

from typing import Iterable

import numpy as np
from scipy.linalg import block_diag

from ..params import RangeErrorConfig
from . import lever_arm
from .motion import STATE_DIM

NO_COLUMNS = np.zeros(0, dtype=np.int64)


class ErrorStates:
    """The layout of the range error states after the motion state: the bias state(s) (`bias`:
    one `common` to all anchors, one `per_anchor`, or `none`) and, with `correlated_sigma` > 0,
    one correlated-error state per anchor. `columns[anchor]` are the states its ranges include.
    With `lever_sigma` > 0 (m, their prior sigma) the two lever-arm states of module lever_arm
    follow, which no range includes (`lever`: the first one's column)."""

    def __init__(self, config: RangeErrorConfig | None, anchor_ids: Iterable[str],
                 lever_sigma: float = 0.0) -> None:
        anchors = list(anchor_ids)
        states: list[tuple[float, float, float]] = []  # (decay rate 1/s, noise, prior variance)
        columns: dict[str, list[int]] = {anchor: [] for anchor in anchors}
        correlated: list[int] = []
        self.bias = "none" if config is None or config.bias_sigma <= 0.0 else config.bias
        bias_state = (0.0, config.bias_walk**2, config.bias_sigma**2) if config else None
        if self.bias == "common":
            states.append(bias_state)
            for anchor in anchors:
                columns[anchor].append(STATE_DIM)
        for anchor in anchors:
            if self.bias == "per_anchor":
                columns[anchor].append(STATE_DIM + len(states))
                states.append(bias_state)
            if config is not None and config.correlated_sigma > 0.0:
                columns[anchor].append(STATE_DIM + len(states))
                correlated.append(STATE_DIM + len(states))
                states.append((1.0 / config.correlated_time, config.correlated_sigma**2,
                               config.correlated_sigma**2))
        self.lever: int | None = None  # first of the two lever-arm states (module lever_arm)
        if lever_sigma > 0.0:
            self.lever = STATE_DIM + len(states)
            states += [(0.0, lever_arm.WALK, lever_sigma**2)] * 2
        self.columns = {anchor: np.array(cols, dtype=np.int64) for anchor, cols in columns.items()}
        self.shared_columns = np.array([*range(STATE_DIM), *correlated], dtype=np.int64)
        table = np.array(states, dtype=float).reshape(-1, 3)
        self.decay, self.noise, self.prior_variance = (np.ascontiguousarray(table[:, k])
                                                       for k in range(3))

    def take(self, x: np.ndarray, P: np.ndarray, other: ErrorStates
             ) -> tuple[np.ndarray, np.ndarray]:
        """A state of the `other` layout (with the same anchors) in this one: the motion and
        correlated-error states, which both layouts have; a bias state only `other` has is left
        out (a fused filter takes its twin's state without the twin's biases), lever-arm states
        only this one has start again from their prior."""
        if self.bias != "none":
            raise ValueError("a layout with bias states cannot take another's state")
        theirs = other.shared_columns
        x, P = x[theirs], P[np.ix_(theirs, theirs)]
        if self.lever is None:
            return x, P
        prior = self.prior_variance[self.lever - STATE_DIM:]
        return np.concatenate([x, np.zeros(len(prior))]), block_diag(P, np.diag(prior))

    @property
    def dim(self) -> int:
        """Number of error states."""
        return len(self.decay)

    def bias_of(self, anchor: str, x: np.ndarray, P: np.ndarray) -> tuple[float, float]:
        """The range bias estimate of an anchor and its sigma in state (x, P), metres ((0, 0)
        without bias states; the same for all anchors with a common bias)."""
        if self.bias == "none":
            return 0.0, 0.0
        column = self.columns[anchor][0]
        return float(x[column]), float(np.sqrt(P[column, column]))

    def biases(self, x: np.ndarray, P: np.ndarray) -> dict[str, tuple[float, float]]:
        """{anchor: `bias_of` it} (empty without bias states)."""
        if self.bias == "none":
            return {}
        return {anchor: self.bias_of(anchor, x, P) for anchor in self.columns}


class NoiseLearner:
    """Per-anchor white range variance by covariance matching: an exponential average (over
    about `window` ranges) of y^2 - h P h^T, the innovation's square less what the state's
    uncertainty explains (E[y^2] = h P h^T + r, Eq. 3), floored at `min_sigma`^2. A Range's own
    variance (or `range_sigma`) is only the starting value; window 0 keeps it."""

    def __init__(self, window: int, min_sigma: float) -> None:
        self.window, self.min_variance = window, min_sigma**2
        self.learned: dict[str, float] = {}

    def variance(self, anchor: str, given: float) -> float:
        """The variance to use for the next range of `anchor` (m^2)."""
        return self.learned.get(anchor, given) if self.window else given

    def learn(self, anchor: str, given: float, innovation: float, hph: float) -> None:
        """Take in one applied range's innovation (m) and h P h^T (m^2) before its update."""
        if not self.window:
            return
        alpha = 1.0 / self.window
        current = self.learned.get(anchor, given)
        self.learned[anchor] = max(self.min_variance,
                                   (1.0 - alpha) * current + alpha * (innovation**2 - hph))

    def sigmas(self) -> dict[str, float]:
        """{anchor: learned white range sigma, m}."""
        return {anchor: float(np.sqrt(v)) for anchor, v in self.learned.items()}
