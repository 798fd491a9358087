"""Is a tag standing still? A zero-velocity fit of its ranges beside the moving filter (pure core).

The constant-velocity filter (module motion) cannot average the ranges of a person standing
still: its white-acceleration noise keeps the velocity uncertain, so its position covariance stays
at what about a second of ranges gives and its mean wanders with it (across the tram car, where
the anchors alternate walls 4 m apart: sigma_x 0.6-0.7 m, excursions of 2 m). A `StandingFit` per
tag keeps a second estimate under the hypothesis that the tag stands still: the position alone,
a random walk of `walk` m^2/s (a person shifting from foot to foot), updated (scalar EKF) by every
range the tag's WSN-only filter applied, with that filter's range model: its bias estimate taken
off the range and its variance added, its learned white noise, and the correlated error of
module range_errors (sigma_c, time constant tau) counted at its long-run variance
sigma_c^2 (1 + rho) / (1 - rho), rho = exp(-dt / tau) with dt since the anchor's previous range
(what an average over many ranges of a first-order Gauss-Markov error keeps); a range outside
the range gate (`gate`, chi-square of one range's innovation) updates nothing. The fit's
covariance so shrinks honestly with the number of ranges averaged. (No Huber weight on excess
ranges here: a fit that is off towards the anchors sees every range longer than predicted and
would hardly come back; the gate takes the multipath outliers that matter.)

Whether the tag does stand still is a sequential test (Page's CUSUM) of the log-likelihood ratio
of each range under the moving filter (its innovation and innovation variance, TagTracker's
`last_innovation`) against the fit (innovation variance h P h^T + the range's marginal variance,
white + sigma_c^2): g = max(0, g + nll_standing - nll_moving), the negative log-likelihoods with
the same Huber tail beyond `huber_k` for excess ranges (multipath only lengthens a range, in both
models alike). A person who walks off leaves the fit behind, its innovations grow and g rises
quickly; one standing still gives the fit the smaller innovation variance and g stays near 0.
Once g exceeds `alarm` (nats) the tag is moving: the fit starts again from the moving filter's
position and covariance (as it does when that filter (re)starts). The fit's estimate is offered
(`estimate`) once it has run `min_s` without an alarm, long enough for a walker to raise one.
"""
from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np


def _huber_nll(e: float, k: float) -> float:
    """Negative log-likelihood (less the log of the scale) of a normalised innovation e with a
    Huber tail for e > k (an excess range), k = 0: Gaussian."""
    return k * e - 0.5 * k * k if 0.0 < k < e else 0.5 * e * e


class StandingFit:
    """Zero-velocity position fit of one tag and the CUSUM test of it against the moving filter."""

    def __init__(self, anchors: Mapping[str, Sequence[float]], tag_height: float, walk: float,
                 alarm: float, min_s: float, correlated_sigma: float = 0.0,
                 correlated_time: float = 1.0, huber_k: float = 0.0, gate: float = 0.0) -> None:
        self.anchors = {a: (float(p[0]), float(p[1]), float(p[2]) - tag_height)
                        for a, p in anchors.items()}  # height above the tag
        self.walk, self.alarm, self.min_s = walk, alarm, min_s
        self.correlated_variance, self.correlated_time = correlated_sigma**2, correlated_time
        self.huber_k, self.gate = huber_k, gate
        self.reset()

    def reset(self) -> None:
        """Forget the fit (the next range starts it from the moving filter)."""
        self.stamp: float | None = None
        self.started = -math.inf
        self.x = self.y = self.pxx = self.pxy = self.pyy = 0.0
        self.g = 0.0
        self.last_range: dict[str, float] = {}  # anchor -> stamp of its previous range

    def start(self, stamp: float, mean: Sequence[float], cov: np.ndarray) -> None:
        """(Re)start the fit at the moving filter's position mean (m) and 2x2 covariance (m^2)."""
        self.stamp, self.started, self.g = stamp, stamp, 0.0
        self.x, self.y = float(mean[0]), float(mean[1])
        self.pxx, self.pxy, self.pyy = float(cov[0][0]), float(cov[0][1]), float(cov[1][1])

    def add_range(self, stamp: float, anchor_id: str, distance: float, variance: float,
                  moving: tuple[float, float] | None, mean: Sequence[float], cov: np.ndarray
                  ) -> None:
        """One range the moving filter applied: the range less that filter's bias estimate (m),
        its variance there (white + bias, m^2), the filter's (innovation, innovation variance)
        for it (None: the filter has just (re)started), and the filter's position mean and
        covariance after it (where the fit starts again)."""
        if moving is None or self.stamp is None:
            self.start(stamp, mean, cov)
            self.last_range[anchor_id] = stamp
            return
        dt = max(stamp - self.stamp, 0.0)
        self.stamp = stamp
        grow = self.walk * dt
        pxx, pxy, pyy = self.pxx + grow, self.pxy, self.pyy + grow
        ax, ay, az = self.anchors[anchor_id]
        dx, dy = self.x - ax, self.y - ay
        predicted = math.sqrt(dx * dx + dy * dy + az * az)
        hx, hy = dx / predicted, dy / predicted
        hph = hx * (hx * pxx + hy * pxy) + hy * (hx * pxy + hy * pyy)
        innovation = distance - predicted
        s = hph + variance + self.correlated_variance  # one range's innovation variance
        step = _huber_nll(innovation / math.sqrt(s), self.huber_k) + 0.5 * math.log(s)
        s_moving = moving[1]
        step -= _huber_nll(moving[0] / math.sqrt(s_moving), self.huber_k) + 0.5 * math.log(s_moving)
        self.g = max(0.0, self.g + step)
        if self.g > self.alarm:  # moving: start again where the moving filter is
            self.start(stamp, mean, cov)
            self.last_range[anchor_id] = stamp
            return
        previous = self.last_range.get(anchor_id)
        self.last_range[anchor_id] = stamp
        rho = (math.exp(-(stamp - previous) / self.correlated_time)
               if previous is not None and self.correlated_variance > 0.0 else 0.0)
        r = variance + self.correlated_variance * (1.0 + rho) / (1.0 - rho)
        s_fit = hph + r
        if self.gate > 0.0 and innovation * innovation > self.gate * s:
            self.pxx, self.pxy, self.pyy = pxx, pxy, pyy  # an outlier for the fit
            return
        kx, ky = (pxx * hx + pxy * hy) / s_fit, (pxy * hx + pyy * hy) / s_fit
        self.x += kx * innovation
        self.y += ky * innovation
        # Joseph form for the scalar update: (I - k h) P (I - k h)^T + k r k^T
        a11, a12, a21, a22 = 1.0 - kx * hx, -kx * hy, -ky * hx, 1.0 - ky * hy
        b11, b12 = a11 * pxx + a12 * pxy, a11 * pxy + a12 * pyy
        b21, b22 = a21 * pxx + a22 * pxy, a21 * pxy + a22 * pyy
        self.pxx = b11 * a11 + b12 * a12 + kx * kx * r
        self.pxy = b11 * a21 + b12 * a22 + kx * ky * r
        self.pyy = b21 * a21 + b22 * a22 + ky * ky * r

    def standing(self, stamp: float) -> bool:
        """Whether the fit has run `min_s` without an alarm by `stamp`."""
        return self.stamp is not None and stamp - self.started >= self.min_s

    def estimate(self, stamp: float) -> tuple[np.ndarray, np.ndarray] | None:
        """The standing estimate at `stamp` (position mean, m, and 2x2 covariance, m^2), or None
        while the tag is not known to stand still."""
        if not self.standing(stamp):
            return None
        grow = self.walk * max(stamp - self.stamp, 0.0)
        return (np.array([self.x, self.y]),
                np.array([[self.pxx + grow, self.pxy], [self.pxy, self.pyy + grow]]))
