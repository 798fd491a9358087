"""Is a tag standing still? A zero-velocity fit of its ranges beside the moving filter (pure core).

The constant-velocity filter (module motion) cannot average the ranges of a person standing
still: its white-acceleration noise keeps the velocity uncertain, so its position covariance stays
at what about a second of ranges gives and its mean wanders with it (across the tram car, where
the anchors alternate walls 4 m apart: sigma_x 0.6-0.7 m, excursions of 2 m). A `StandingFit` per
tag keeps a second estimate under the hypothesis that the tag stands still: a copy of the tag's
WSN-only filter, the same state (position and range error states: bias, correlated errors) and
the same range model (the filter's learned white noise, its error-state noise resized by the
whiteness test of module range_errors run on the fit's own innovations, its gate), whose
velocity is held at zero and whose position is a random walk of `walk` m^2/s (a person shifting
from foot to foot). It takes every range that filter applied (module tracker's range_update, no
Huber weight: a fit that is off towards the anchors sees every range longer than predicted and
would hardly come back; the gate takes the multipath outliers that matter). Its covariance so
shrinks with the number of ranges averaged as far as the correlated errors allow: a fit that
counted them at their long-run variance as white noise instead, as this one once did, averaged
seconds-long errors as if independent and was beaten by the moving filter, which models them,
on almost every range (under real-UWB errors it held 0-10 % of a standing passenger's time).

Whether the tag does stand still is a sequential test (Page's CUSUM) of the log-likelihood ratio
of each range under the moving filter (its innovation and innovation variance h P h^T + r,
TagTracker's `last_innovation`) against the fit (its own, alike): g = max(0, g + nll_standing -
nll_moving), the negative log-likelihoods with the same Huber tail beyond `huber_k` for excess
ranges (multipath only lengthens a range, in both models alike). Both models carry the same
range errors, so the test weighs the motion models only. A person who walks off leaves the fit
behind, its innovations grow and g rises quickly; one standing still gives the fit the smaller
innovation variance and g stays near 0. Once g exceeds `alarm` (nats) the tag is moving: the fit
starts again from the moving filter's state. After that filter (re)starts the fit waits `min_s`
for it to settle: begun at a coarse first fix, a fit without velocity converged over-confidently
beside its error (an EKF far from its linearisation point) and registered a person on the
platform aboard. The fit's estimate is offered (`estimate`) once it has run `min_s` without an
alarm, long enough for a walker to raise one.

Some errors last as long as the stand: the body's shadow on the links behind it, an obstacle
beside the tag. They are neither white nor the correlated error of about a second that the
filter models, so averaging removes none of them, and their pattern over the links moves the
fit (under real-UWB errors a passenger seated 0.45 m inside the far wall, one link 0.5 m longer
than the rest, was fitted 0.7 m outward with sigma 0.16 m: registered outside). The fit's
covariance therefore keeps a floor: the position covariance of a least-squares fix of the links
heard in the last `min_s`, each with an error of `link_sigma` (m) of its own, beside the bias all
links share, sigma^2 (G^T G)^-1 over the position block for G's rows [u_a, 1], u_a the
horizontal range gradient of anchor a. It moves no estimate, only how sure the fit is.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from . import motion
from .range_errors import CorrelationLearner, learn_whiteness
from .ranges import link_floor
from .tracker import range_update

if TYPE_CHECKING:
    from .tracker import RangeMeasurement, TagTracker

VELOCITY = [1, 3]  # its velocity columns, held at zero by the fit
FLOOR_REFRESH_S = 0.5  # s between recomputations of the covariance floor (the fit moves slowly)


@njit(cache=True)
def _huber_nll(e, k):  # pragma: no cover  (compiled by numba)
    """Negative log-likelihood (less the log of the scale) of a normalised innovation e with a
    Huber tail for e > k (an excess range), k = 0: Gaussian."""
    return k * e - 0.5 * k * k if 0.0 < k < e else 0.5 * e * e


@njit(cache=True)
def _standing_step(x, P, dt, walk, error_decay, error_noise, correlated_noise, anchors, row,
                   error_columns, error_kinds, own_error, shared_error, gain_share, distance,
                   tag_height, gate, huber_k, moving_innovation, moving_hph, variance, g, stamp,
                   whiteness, memory, max_gap, whiteness_gain, limit):  # pragma: no cover
    """One range of anchor `row` the moving filter applied (its innovation, h P h^T and
    variance), as one kernel: the fit predicted over dt (no velocity: the position's random
    walk instead) and updated with the filter's variance (range_update), the CUSUM statistic
    g moved by the range's log-likelihood ratio (module docstring), and the fit's whiteness
    test run as the filter's (tracker._sequential_step). Returns (x, P, g)."""
    x, P = motion.predict(x, P, dt, 0.0, error_decay, error_noise)
    P[0, 0] += walk * dt  # the position's random walk (x and y, motion.POSITION_INDEX)
    P[2, 2] += walk * dt
    x, P, _, innovation, hph = range_update(
        x, P, anchors, row, error_columns[row], error_kinds[row], gain_share, distance, variance,
        tag_height, gate, 0.0)
    s_fit, s_moving = hph + variance, moving_hph + variance
    step = (_huber_nll(innovation / math.sqrt(s_fit), huber_k) + 0.5 * math.log(s_fit)
            - _huber_nll(moving_innovation / math.sqrt(s_moving), huber_k)
            - 0.5 * math.log(s_moving))
    if shared_error >= 0 and memory:  # wasted when g raises the alarm: start() forgets it
        learn_whiteness(whiteness, row, stamp, innovation, s_fit, memory, max_gap,
                        whiteness_gain, limit, error_noise, correlated_noise, own_error[row],
                        shared_error, True)
    return x, P, max(0.0, g + step)


class StandingFit:
    """Zero-velocity fit of one tag and the CUSUM test of it against the moving filter."""

    def __init__(self, walk: float, alarm: float, min_s: float, huber_k: float = 0.0,
                 gate: float = 0.0, link_sigma: float = 0.0) -> None:
        self.walk, self.alarm, self.min_s = walk, alarm, min_s
        self.huber_k, self.gate, self.link_sigma = huber_k, gate, link_sigma
        self.reset()

    def reset(self) -> None:
        """Forget the fit (the next range starts it from the moving filter)."""
        self.stamp: float | None = None
        self.started = -math.inf
        self.x: np.ndarray | None = None
        self.P: np.ndarray | None = None
        self.g = 0.0
        self.moving_since = -math.inf  # when the moving filter last (re)started
        self.heard: dict[int, float] = {}  # anchor row -> stamp of its last range in the fit
        self.floor = np.zeros((2, 2))  # the links' lasting errors' share (module docstring)
        self.floor_stamp = -math.inf
        self._offered: tuple | None = None  # (stamp, estimate) last made, until the fit changes

    def start(self, stamp: float, moving: TagTracker) -> None:
        """(Re)start the fit at the moving filter's state and covariance, velocity zeroed, with
        its error-state noise (motion.predict) and whiteness test settings (range_errors.
        CorrelationLearner), which the fit then runs on its own innovations."""
        self.stamp, self.started, self.g = stamp, stamp, 0.0
        self.x = moving.x.copy()
        self.x[VELOCITY] = 0.0
        self.P = moving.P.copy()
        self.P[VELOCITY, :] = 0.0
        self.P[:, VELOCITY] = 0.0
        self.noise = moving.errors.noise.copy()
        self.correlation = CorrelationLearner(moving.correlation.memory, moving.correlation.gain,
                                              len(moving.anchor_rows))
        self.heard, self.floor_stamp = {}, -math.inf
        self._offered = None

    def add_range(self, m: RangeMeasurement, moving: TagTracker) -> None:
        """One range the moving filter (the tag's WSN-only TagTracker) has just applied."""
        applied = moving.last_innovation  # None: the filter has just (re)started
        self._offered = None
        if applied is None:
            self.reset()
            self.moving_since = m.stamp
            return
        if self.x is None:  # waiting for the moving filter to settle (module docstring)
            if m.stamp - self.moving_since >= self.min_s:
                self.start(m.stamp, moving)
            return
        dt = max(m.stamp - self.stamp, 0.0)
        self.stamp = m.stamp
        errors, row, whiteness = moving.errors, moving.anchor_index[m.anchor_id], self.correlation
        self.x, self.P, self.g = _standing_step(
            self.x, self.P, dt, self.walk, errors.decay, self.noise, moving.correlated_noise,
            moving.anchor_rows, row, errors.columns, errors.kinds, errors.own,
            errors.shared, errors.gain_share, m.distance, moving.config.tag_height,
            self.gate, self.huber_k, *applied, self.g, m.stamp, whiteness.state,
            whiteness.memory, whiteness.max_gap, whiteness.gain, whiteness.limit)
        if self.g > self.alarm:  # moving: start again where the moving filter is
            self.start(m.stamp, moving)
            return
        self.heard[row] = m.stamp
        if self.link_sigma and m.stamp - self.floor_stamp >= FLOOR_REFRESH_S:
            self._refresh_floor(m.stamp, moving)

    def _refresh_floor(self, stamp: float, moving: TagTracker) -> None:
        """The covariance floor of the links heard in the last `min_s` (module docstring)."""
        self.floor_stamp = stamp
        rows = np.array([row for row, heard in self.heard.items() if stamp - heard <= self.min_s],
                        dtype=np.int64)
        self.floor = link_floor(self.x, moving.anchor_rows, rows, moving.config.tag_height,
                                self.link_sigma)

    def standing(self, stamp: float) -> bool:
        """Whether the fit has run `min_s` without an alarm by `stamp`."""
        return self.stamp is not None and stamp - self.started >= self.min_s

    def estimate(self, stamp: float) -> tuple[np.ndarray, np.ndarray] | None:
        """The standing estimate at `stamp` (position mean, m, and 2x2 covariance, m^2), or None
        while the tag is not known to stand still; the same object again for the same stamp
        until the fit changes (the tag's two filters ask for each range)."""
        if not self.standing(stamp):
            return None
        if self._offered is None or self._offered[0] != stamp:
            grow = self.walk * max(stamp - self.stamp, 0.0)
            cov = motion.position_covariance(self.P).copy()
            cov[0, 0] += grow  # (the random walk's, as P + grow I; np.eye costs more than this)
            cov[1, 1] += grow
            self._offered = (stamp, (motion.position(self.x).copy(), cov + self.floor))
        return self._offered[1]


def compile_kernels() -> None:
    """Have numba compile (or load from its cache) the fit's kernel with the types it is called
    with (live.compile_kernels calls this)."""
    x, P, none = np.zeros(motion.STATE_DIM), np.eye(motion.STATE_DIM), np.zeros(0)
    columns = np.zeros((1, 0), dtype=np.int64)
    _standing_step(x, P, 0.1, 0.01, none, none, none, np.ones((1, 3)), 0, columns, columns,
                   np.full(1, -1), -1, np.ones(motion.STATE_DIM), 1.0, 1.0, 0.0, 0.0, 0.1, 0.01,
                   0.04, 0.0, 1.0, np.zeros((1, 5)), 0.0, 1.0, 1.0, 10.0)
