"""The states a filter carries after its motion state (x, vx, y, vy), and their layout.

Ranges and boxes have errors that stay the same from one measurement to the next, so they are
states: each anchor's range bias and correlated error (module range_errors), and in a fused filter
with a pixel camera the tag's offset from the body a box shows (module lever_arm). `ErrorStates`
lays them out (which columns each anchor's ranges include, where the lever arm is) and gives each
its prediction model: decay rate, noise and prior variance (motion.predict).
"""
from __future__ import annotations

import math
from typing import Iterable

import numpy as np
from scipy.linalg import block_diag

from ..params import RangeErrorConfig
from . import lever_arm
from .motion import STATE_DIM

NO_COLUMNS = np.zeros(0, dtype=np.int64)
BIAS, SHARED, OWN = range(3)  # what an error column of a range is (range_errors.error_weights)


class ErrorStates:
    """The layout of the states after the motion state: the range bias state(s) (`bias`: one
    `common` to all anchors, one `per_anchor`, or `none`) and, with `correlated_sigma` > 0, the
    correlated errors: one state all anchors share and one of each anchor's own (module
    range_errors says how a range mixes them). Row k of `columns` are the states the ranges of
    anchor k (in the order of `anchor_ids`) include, of `kinds` what each is (BIAS, SHARED,
    OWN); every anchor has as many. `own[k]` is the index of anchor k's own correlated error in
    `decay` and `noise` (-1 without), `shared` the shared one's (-1 without), `gain_share` the
    share of its gain each state takes in a range update (`bias_gain` for the biases, 1 for the
    rest; module range_errors says why), `prior_covariance` the states' prior (diagonal, but
    for per-anchor biases with a `bias_spread`: a part all share plus each anchor's own).
    With `lever_sigma` > 0 (m, their prior sigma) the two lever-arm states of module lever_arm
    follow, which no range includes (`lever`: the first one's column)."""

    def __init__(self, config: RangeErrorConfig | None, anchor_ids: Iterable[str],
                 lever_sigma: float = 0.0) -> None:
        anchors = list(anchor_ids)
        states: list[tuple[float, float, float]] = []  # (decay rate 1/s, noise, prior variance)
        columns: dict[str, list[int]] = {anchor: [] for anchor in anchors}
        kinds: dict[str, list[int]] = {anchor: [] for anchor in anchors}
        correlated: list[int] = []
        with_correlated = config is not None and config.correlated_sigma > 0.0
        correlated_state = ((1.0 / config.correlated_time, config.correlated_sigma**2,
                             config.correlated_sigma**2) if with_correlated else None)
        self.bias = "none" if config is None or config.bias_sigma <= 0.0 else config.bias
        bias_state = (0.0, config.bias_walk**2, config.bias_sigma**2) if config else None
        if self.bias == "common":
            states.append(bias_state)
            for anchor in anchors:
                columns[anchor].append(STATE_DIM)
                kinds[anchor].append(BIAS)
        self.own = np.full(len(anchors), -1, dtype=np.int64)
        self.shared = -1
        if with_correlated:  # the part of the correlated error all anchors share
            self.shared = len(states)
            correlated.append(STATE_DIM + len(states))
            for anchor in anchors:
                columns[anchor].append(STATE_DIM + len(states))
                kinds[anchor].append(SHARED)
            states.append(correlated_state)
        for row, anchor in enumerate(anchors):
            if self.bias == "per_anchor":
                columns[anchor].append(STATE_DIM + len(states))
                kinds[anchor].append(BIAS)
                states.append(bias_state)
            if with_correlated:
                self.own[row] = len(states)
                columns[anchor].append(STATE_DIM + len(states))
                kinds[anchor].append(OWN)
                correlated.append(STATE_DIM + len(states))
                states.append(correlated_state)
        self.lever: int | None = None  # first of the two lever-arm states (module lever_arm)
        if lever_sigma > 0.0:
            self.lever = STATE_DIM + len(states)
            states += [(0.0, lever_arm.WALK, lever_sigma**2)] * 2
        shape = (len(anchors), len(columns[anchors[0]]) if anchors else 0)
        self.columns = np.array([columns[a] for a in anchors], dtype=np.int64).reshape(shape)
        self.kinds = np.array([kinds[a] for a in anchors], dtype=np.int64).reshape(shape)
        self.bias_column = {anchor: next(c for c, kind in zip(columns[anchor], kinds[anchor])
                                         if kind == BIAS)
                            for anchor in anchors} if self.bias != "none" else {}
        self.shared_columns = np.array([*range(STATE_DIM), *correlated], dtype=np.int64)
        self.gain_share = np.ones(STATE_DIM + len(states))  # what a range update may move
        if self.bias != "none":
            self.gain_share[list(set(self.bias_column.values()))] = config.bias_gain
        table = np.array(states, dtype=float).reshape(-1, 3)
        self.decay, self.noise = (np.ascontiguousarray(table[:, k]) for k in range(2))
        self.prior_covariance = np.diag(table[:, 2])
        if self.bias == "per_anchor" and config.bias_spread > 0.0:  # a common part and a spread
            biases = [column - STATE_DIM for column in self.bias_column.values()]
            self.prior_covariance[np.ix_(biases, biases)] = (config.bias_sigma**2
                                                             + config.bias_spread**2
                                                             * np.eye(len(biases)))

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
        prior = self.prior_covariance[self.lever - STATE_DIM:, self.lever - STATE_DIM:]
        return np.concatenate([x, np.zeros(len(prior))]), block_diag(P, prior)

    @property
    def dim(self) -> int:
        """Number of error states."""
        return len(self.decay)

    def bias_of(self, anchor: str, x: np.ndarray, P: np.ndarray) -> tuple[float, float]:
        """The range bias estimate of an anchor and its sigma in state (x, P), metres ((0, 0)
        without bias states; the same for all anchors with a common bias)."""
        if self.bias == "none":
            return 0.0, 0.0
        column = self.bias_column[anchor]
        return x.item(column), math.sqrt(P.item(column, column))

    def biases(self, x: np.ndarray, P: np.ndarray) -> dict[str, tuple[float, float]]:
        """{anchor: `bias_of` it} (empty without bias states)."""
        if self.bias == "none":
            return {}
        return {anchor: self.bias_of(anchor, x, P) for anchor in self.bias_column}
