"""What a range holds besides the distance, learned online from the ranges alone.

A range from the tag to anchor a is modelled as d = |s - a| + b_a + c_a + w (Eq. 12 plus errors):
- b_a, a bias of the anchor-tag link (antenna delay, an excess path through a wall), steady for
  minutes: a random walk with prior sigma `bias_sigma` (m) and drift `bias_walk` (m/sqrt(s)),
  either one state per anchor or one `common` to all anchors of the tag (the tag's antenna
  delay; the anchors' differences then count as correlated error); per anchor with a
  `bias_spread`, the biases share the tag's part (sigma `bias_sigma`) and differ by the anchors'
  own delays (sigma `bias_spread`) in their prior covariance. A range moves a bias by
  `bias_gain` of its Kalman gain only (a partial update, ekf.joseph_scalar_shared): where the
  geometry leaves the bias nearly unobservable (anchors to one side, or nearly in a line) a
  full update lets the bias follow each small misfit of the ranges and trade it against the
  position; the partial one learns what persists while the Joseph form keeps the covariance
  exact for the gain used, so the prior's uncertainty is only given up as fast as it is learned;
- c_a, a correlated error (multipath that changes as the tag moves): a first-order Gauss-Markov
  process with stationary sigma `correlated_sigma` (m) and time constant `correlated_time` (s).
  Links whose paths leave the tag in the same direction share their multipath (the body, the
  floor and walls near the tag), links in different directions do not: c_a = g_a c + sqrt(1 -
  g_a^2) e_a, with c shared by all anchors, e_a the anchor's own (both Gauss-Markov, as above)
  and g_a = clip(u_a . mean(u), 0, 1) for u the unit directions from the predicted tag to the
  anchors. So anchors in a cluster far away (a vehicle, one end of a corridor) see one common
  error, which leaves their range differences, the tag's bearing, free; anchors around the tag
  see errors of their own. No setting says which site it is: the geometry does;
- w, white noise whose variance `NoiseLearner` learns per anchor from the innovations.
b_a and c_a are states appended to the motion state (module error_states), so the position
covariance carries their uncertainty: ranges at 100 Hz cannot average away an error that is the
same from one range to the next, and a filter that models it as white noise becomes over-confident.

What the ranges can tell apart: each epoch gives one range per anchor for 2 positions and two
error states per anchor, so the errors are separated only over time, by the changing geometry
as the tag moves and by their different time scales. A bias common to all anchors is observable
while the anchors surround the tag (like a receiver's clock offset); with the anchors to one side
it trades against the position along their mean direction. The split of an error between b and
c follows the priors: `correlated_sigma` and `correlated_time` are settings, not learned.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .error_states import BIAS, SHARED


class NoiseLearner:
    """Per-anchor white range variance by covariance matching: an exponential average (over
    about `window` ranges) of y^2 - h P h^T, the innovation's square less what the state's
    uncertainty explains (E[y^2] = h P h^T + r, Eq. 3), floored at `min_sigma`^2. A Range's own
    variance (or `range_sigma`) is only the starting value; window 0 keeps it. `learned` holds
    each anchor's (rows 0..`anchors`-1, the tracker's anchor_index; NaN until its first range),
    for the compiled `noise_variance` and `learn_noise`."""

    def __init__(self, window: int, min_sigma: float, anchors: int) -> None:
        self.window, self.min_variance = window, min_sigma**2
        self.learned = np.full(anchors, np.nan)

    def sigmas(self) -> dict[int, float]:
        """{anchor row: learned white range sigma, m}, of the anchors that have one."""
        return {int(row): float(np.sqrt(self.learned[row]))
                for row in np.flatnonzero(~np.isnan(self.learned))}


@njit(cache=True)
def noise_variance(learned, row, given, window):  # pragma: no cover  (compiled by numba)
    """The variance to use for the next range of anchor `row` (NoiseLearner; m^2): the learned
    one, or `given` (the Range's own) before the first or with `window` 0."""
    return learned[row] if window and not math.isnan(learned[row]) else given


@njit(cache=True)
def learn_noise(learned, row, given, innovation, hph, window,
                min_variance):  # pragma: no cover  (compiled by numba)
    """Take in one applied range of anchor `row`: its innovation (m) and h P h^T (m^2) before
    its update (NoiseLearner)."""
    if not window:
        return
    alpha = 1.0 / window
    current = noise_variance(learned, row, given, window)
    learned[row] = max(min_variance, (1.0 - alpha) * current + alpha * (innovation**2 - hph))


RHO, SPREAD, PREVIOUS_STAMP, PREVIOUS_Z, SEEN = range(5)  # CorrelationLearner.state's columns


class CorrelationLearner:
    """How large each anchor's correlated error is now, from whether its innovations are white:
    in a filter whose model fits, successive innovations of an anchor are uncorrelated (Mehra
    1970), whatever share of them the position's uncertainty has. Their normalised lag-one
    product, averaged with time constant `memory` (s), raises the variance of the anchor's own
    correlated error by exp(`gain` x average) while positive (an error that lasts longer than
    the model allows: a wall or a body in the way), within [1, `limit`]; the shared error's by
    the mean of the averages of the anchors that have one.

    The average is an estimate with a spread of its own: for white innovations the products
    have mean 0 and variance 1 and are uncorrelated, so it scatters with variance `spread`, the
    sum of its squared weights (about alpha / 2 for weight alpha per product; +-0.16 for an
    anchor ranged 4 times a second, 5 s memory). exp(gain x average) of a scattered average is
    too large on the mean by exp(gain^2 spread / 2) (a log-normal's mean), which read a
    white-noise tag's scatter as correlated error: variance 2-10x on its anchors a fifth of the
    time. The factor is therefore exp(gain x (average - gain x spread / 2)), whose mean is
    exp(gain x the true average) for a normal scatter.

    Anchors are rows 0..`anchors`-1 (the tracker's anchor_index); `state` holds each one's
    average (RHO), its SPREAD, the PREVIOUS_STAMP and PREVIOUS_Z of its last innovation and
    whether it has an average yet (SEEN), for the compiled `learn` (learn_whiteness)."""

    def __init__(self, memory: float, gain: float, anchors: int, limit: float = 10.0,
                 max_gap: float = 1.0) -> None:
        self.memory, self.gain, self.limit, self.max_gap = memory, gain, limit, max_gap
        self.state = np.zeros((anchors, 5))
        self.state[:, PREVIOUS_STAMP] = np.nan  # no innovation yet

    def scale(self, anchor: int) -> float:
        """The factor on the variance of an anchor's own correlated error."""
        return _scale(self.state[anchor, RHO], self.state[anchor, SPREAD], self.gain, self.limit)

    def shared_scale(self) -> float:
        """The factor on the variance of the correlated error all anchors share (the mean of
        the anchors' averages, whose spread is the sum of theirs over n^2)."""
        return _shared_scale(self.state, self.gain, self.limit)

    @property
    def spread(self) -> np.ndarray:
        """Each anchor's average's variance for white innovations."""
        return self.state[:, SPREAD]

    def learn(self, anchor: int, stamp: float, innovation: float, variance: float,
              noise: np.ndarray | None = None, base: np.ndarray | None = None, own: int = 0,
              shared: int = 0) -> None:
        """Take in one applied range's innovation (m) and its variance (m^2, h P h^T + r); given
        `noise` (an ErrorStates.noise array), set its anchor's own correlated error (index
        `own`) and the shared one (`shared`) to `base` (the same at scale 1) times their
        scales."""
        resize = noise is not None
        learn_whiteness(self.state, anchor, stamp, innovation, variance, self.memory,
                        self.max_gap, self.gain, self.limit, noise if resize else _NO_NOISE,
                        base if resize else _NO_NOISE, own, shared, resize)


_NO_NOISE = np.zeros(0)


@njit(cache=True)
def _scale(rho, spread, gain, limit):  # pragma: no cover  (compiled by numba)
    exponent = gain * (rho - 0.5 * gain * spread)
    return min(max(math.exp(min(exponent, 700.0)), 1.0), limit)


@njit(cache=True)
def _shared_scale(state, gain, limit):  # pragma: no cover  (compiled by numba)
    n, rho, spread = 0, 0.0, 0.0
    for k in range(state.shape[0]):
        if state[k, SEEN]:
            n += 1
            rho += state[k, RHO]
            spread += state[k, SPREAD]
    return _scale(rho / n, spread / n**2, gain, limit) if n else 1.0


@njit(cache=True)
def learn_whiteness(state, anchor, stamp, innovation, variance, memory, max_gap, gain, limit,
                    noise, base, own, shared, resize):  # pragma: no cover  (compiled by numba)
    """CorrelationLearner.learn as one kernel (`state`: CorrelationLearner.state)."""
    z = innovation / math.sqrt(variance)
    row = state[anchor]
    elapsed = stamp - row[PREVIOUS_STAMP]  # NaN without a previous innovation: not <= max_gap
    if memory and elapsed <= max_gap:
        alpha = 1.0 - math.exp(-elapsed / memory)
        row[RHO] += alpha * (z * row[PREVIOUS_Z] - row[RHO])
        row[SPREAD] = (1.0 - alpha)**2 * row[SPREAD] + alpha**2
        row[SEEN] = 1.0
    row[PREVIOUS_STAMP], row[PREVIOUS_Z] = stamp, z
    if resize:
        noise[own] = base[own] * _scale(row[RHO], row[SPREAD], gain, limit)
        noise[shared] = base[shared] * _shared_scale(state, gain, limit)


@njit(cache=True)
def error_weights(position, anchors, anchor_index, kinds, tag_height):  # pragma: no cover
    """How a range to anchor `anchor_index` (a row of `anchors`, m) includes its error states
    of `kinds` (error_states.BIAS, SHARED, OWN) with the tag at `position` (x, y; m): 1 for a
    bias, g_a for the shared correlated error, sqrt(1 - g_a^2) for the anchor's own (module
    docstring)."""
    n = anchors.shape[0]
    mean_x = mean_y = mean_z = 0.0  # of the unit directions; then anchor_index's own
    own_x = own_y = own_z = 0.0
    for k in range(n):
        dx, dy = anchors[k, 0] - position[0], anchors[k, 1] - position[1]
        dz = anchors[k, 2] - tag_height
        norm = max(np.sqrt(dx * dx + dy * dy + dz * dz), 1e-9)
        mean_x += dx / norm / n
        mean_y += dy / norm / n
        mean_z += dz / norm / n
        if k == anchor_index:
            own_x, own_y, own_z = dx / norm, dy / norm, dz / norm
    share = min(1.0, max(0.0, own_x * mean_x + own_y * mean_y + own_z * mean_z))
    weights = np.empty(kinds.shape[0])
    for k in range(kinds.shape[0]):
        if kinds[k] == BIAS:
            weights[k] = 1.0
        elif kinds[k] == SHARED:
            weights[k] = share
        else:
            weights[k] = np.sqrt(1.0 - share * share)
    return weights
