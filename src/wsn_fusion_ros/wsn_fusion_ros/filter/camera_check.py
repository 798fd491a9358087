"""Has a camera moved? Its boxes against the radio, over time.

In each frame, a tag's radio twin lends the check its one box near the twin's prediction whose
size fits a person at the twin's depth (none when two fit: among others, a wrong box would lend
its offset; none when the radio places the tag no better than a tenth of its distance from the
camera), whether or not the fused filter takes it: an innovation y against the twin's
prediction with covariance S = H P H^T + R (the twin never sees the camera, so it cannot follow
a camera that has turned). With the camera where the params say, the whitened innovations
e = L^-1 y (L L^T = S) have mean zero; a bumped camera shifts every box the same way. The check
keeps an exponentially weighted mean of e over `window` seconds and tests it against what that
mean would be by chance: T = n |mean|^2 with n the independent innovations in the window (the
radio's errors last about CORRELATION_S, so one per CORRELATION_S of the time the innovations
span, at most window / CORRELATION_S), chi-square with 2 degrees of freedom. A camera whose T
exceeds `chi2` is suspect until T falls below half of `chi2`; `stop_after` seconds suspect, it is
not used until then. With `camera.pose_check_offset_share` > 0 the fused filters count that share
of the mean raw offset o as an error of unknown sign in every box, before that and below the
threshold too: R + share o o^T. A camera where the params say has o of a few pixels and loses
little; a turned one, o of tens of pixels, stops pulling the fused track with it long before the
test can tell (a 3 degree pan on hallway_tilted: flagged after 2.9 s).
"""
from __future__ import annotations

import math

import numpy as np

CORRELATION_S = 1.0  # s: how long the radio twin's position error lasts
POSE_CHECK_GATE = 18.4  # chi-square, 2 dof, 99.99 %: a box farther from the radio is nobody's
POSE_CHECK_SIZE = 0.3  # |log(box height / a person's at the tag's depth)| of the tag's own box
POSE_CHECK_NEAR = 0.1  # radio sigma / depth beyond which the projection is too far from linear
OK, SUSPECT, STOPPED = "ok", "suspect", "stopped"


class CameraPoseCheck:
    """The check of one camera (see the module docstring)."""

    def __init__(self, window: float, chi2: float, stop_after: float) -> None:
        self.window, self.chi2, self.stop_after = window, chi2, stop_after
        self.mean = np.zeros(2)
        self.offset_px = np.zeros(2)  # the same mean of the raw innovations, pixels
        self.weight = 0.0  # exponentially weighted count of innovations in the window
        self.span = 0.0  # s, the same weighting of the time they span
        self.stamp: float | None = None
        self.suspect_since: float | None = None
        self.stopped_at: float | None = None  # stamp of the latest stop
        self.state = OK

    def observe(self, stamp: float, innovation: np.ndarray, white: np.ndarray) -> None:
        """Take one pixel innovation (2,) against the radio twin and the same whitened,
        L^-1 y with L L^T = S its covariance."""
        step = 0.0 if self.stamp is None else max(stamp - self.stamp, 0.0)
        keep = math.exp(-step / self.window)
        self.weight = keep * self.weight + 1.0
        self.span = keep * self.span + step
        share = 1.0 / self.weight
        self.mean += share * (white - self.mean)
        self.offset_px += share * (innovation - self.offset_px)
        self.stamp = stamp if self.stamp is None else max(stamp, self.stamp)
        self._judge(self.stamp)

    @property
    def statistic(self) -> float:
        """T = n |mean|^2 of the whitened innovations in the window: n of them independent,
        one per CORRELATION_S of the time they span (at least one, at most all)."""
        independent = min(self.weight, max(1.0, self.span / CORRELATION_S))
        return float(independent * self.mean @ self.mean)

    def _judge(self, stamp: float) -> None:
        if self.statistic < 0.5 * self.chi2:  # agrees again (hysteresis: not on the edge)
            self.state, self.suspect_since = OK, None
        elif self.statistic > self.chi2 and self.state == OK:
            self.state, self.suspect_since = SUSPECT, stamp
        if self.state == SUSPECT and stamp - self.suspect_since >= self.stop_after:
            self.state, self.stopped_at = STOPPED, stamp

    @property
    def offset_covariance(self) -> np.ndarray:
        """o o^T (pixels^2) of the mean raw offset o: what a box of this camera may be off by
        beyond its noise, sign unknown (camera.pose_check_offset_share of it joins R)."""
        return np.outer(self.offset_px, self.offset_px)

    @property
    def in_use(self) -> bool:
        """Whether the fused filters may use the camera."""
        return self.state != STOPPED

    def reset(self) -> None:
        """Forget everything (the filters started again)."""
        self.__init__(self.window, self.chi2, self.stop_after)
