"""Range errors as real UWB two-way ranging shows them, for the scenarios of sites we have not seen.

Every epoch (`epoch_rate` Hz, all anchors in turn) a range to anchor a is
    d = |tag - anchor_a| + b_a + c_a(t) + e_a(t) + w,
- b_a: the link's bias (antenna delays), drawn once: the tag's part uniform in `bias`, plus
  each anchor's own, uniform within +- `bias_spread`;
- c_a: correlated errors, first-order Gauss-Markov: multipath around the tag, common to all
  anchors (stationary sigma `common_sigma`), and around each anchor (`correlated_sigma`), each
  with a time constant drawn from `correlated_time`;
- e_a: non-line-of-sight excess paths, never negative: the carrier's body between the tag and
  the anchor (`body_excess`; the tag is in the hand beside the body, so from anchors in a cluster
  the body shadows all of them at once), a wall the direct path crosses (`walls`, each with its
  excess), and obstacles near the tag (episodes starting at `nlos_rate` per second, lasting
  `nlos_duration` s on average, each in a random direction from the tag, `nlos_width` rad wide,
  excess exponential with mean `nlos_excess` on every anchor seen in that direction: all of a
  cluster, one or two of anchors around the tag); under NLOS the white noise grows by
  `nlos_noise_factor`;
- w: white noise, sigma `sigma`.
Ranges go missing: one anchor in an epoch with probability `dropout`, all anchors in gaps that
start at `gap_rate` per second and last up to `gap_max` s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol, Sequence

import numpy as np

from ..filter.tracker import RangeMeasurement

RANGE_LIMIT = 100.0  # m: the max_range a simulated radio writes into its Ranges
Wall = tuple[tuple[float, float, float, float], float]  # (x1, y1, x2, y2) in m, excess in m
BODY_RADIUS = 0.12  # m: a body as a disc; the tag in the hand (0.15 m beside it) is outside


@dataclass(frozen=True)
class UwbErrors:
    """The range error figures of a site (module docstring), metres, seconds and hertz."""

    epoch_rate: float = 9.0
    sigma: float = 0.08
    datasheet_sigma: float = 0.15  # the Range's variance, as a driver would fill it
    bias: tuple[float, float] = (0.1, 0.3)
    bias_spread: float = 0.03
    common_sigma: float = 0.1
    correlated_sigma: float = 0.03
    correlated_time: tuple[float, float] = (0.5, 3.0)
    body_excess: float = 0.3
    nlos_rate: float = 0.05
    nlos_duration: float = 3.0
    nlos_width: float = 0.8
    nlos_excess: float = 0.4
    nlos_noise_factor: float = 2.0
    dropout: float = 0.03
    gap_rate: float = 0.03
    gap_max: float = 1.5
    walls: tuple[Wall, ...] = field(default=())


class Carrier(Protocol):
    """Who carries the tag (simulation.Person): where the tag and the body are at time t (s)."""

    def tag(self, t: float) -> np.ndarray: ...
    def body(self, t: float) -> np.ndarray: ...
    def present(self, t: float) -> bool: ...


class Standing:
    """A Carrier standing still at `spot` (x, y; m) facing `heading` (rad, 0: +y), the tag in the
    right hand 0.15 m beside the body."""

    def __init__(self, spot: Sequence[float], heading: float) -> None:
        self.spot, self.heading = np.asarray(spot, dtype=float), heading

    def tag(self, t: float) -> np.ndarray:
        return self.spot

    def body(self, t: float) -> np.ndarray:
        return self.spot - 0.15 * np.array([math.sin(self.heading), -math.cos(self.heading)])

    def present(self, t: float) -> bool:
        return True


@dataclass
class GaussMarkov:
    """A first-order Gauss-Markov error: stationary sigma (m), time constant (s), value (m)."""

    sigma: float
    tau: float
    value: float = 0.0

    def step(self, dt: float, rng: np.random.Generator) -> None:
        """Advance by dt seconds."""
        rho = np.exp(-dt / self.tau)
        self.value = rho * self.value + np.sqrt(1.0 - rho**2) * rng.normal(0.0, self.sigma)


@dataclass
class Obstacle:
    """An NLOS episode near the tag: the direction it blocks (rad) and its excess path (m);
    excess 0: none now."""

    bearing: float = 0.0
    excess: float = 0.0

    def step(self, errors: UwbErrors, dt: float, rng: np.random.Generator) -> None:
        """Advance the two-state chain by dt seconds."""
        if self.excess > 0.0:
            if rng.random() < dt / errors.nlos_duration:
                self.excess = 0.0
        elif rng.random() < errors.nlos_rate * dt:
            self.bearing = float(rng.uniform(-np.pi, np.pi))
            self.excess = float(rng.exponential(errors.nlos_excess))

    def blocks(self, errors: UwbErrors, tag: np.ndarray, anchor: np.ndarray) -> bool:
        """Whether the obstacle is on the direct path from the tag to the anchor."""
        bearing = np.arctan2(anchor[1] - tag[1], anchor[0] - tag[0])
        off = (bearing - self.bearing + np.pi) % (2 * np.pi) - np.pi
        return self.excess > 0.0 and abs(off) < errors.nlos_width / 2


def _gauss_markov(sigma: float, errors: UwbErrors, rng: np.random.Generator) -> GaussMarkov:
    """Started at its stationary distribution, its time constant drawn from the site's range."""
    return GaussMarkov(sigma, float(rng.uniform(*errors.correlated_time)),
                       float(rng.normal(0.0, sigma)))


def body_blocks(tag: np.ndarray, body: np.ndarray, anchor: np.ndarray) -> bool:
    """Whether the carrier's body (a disc around `body`, x y) cuts the path from the tag to the
    anchor (x y)."""
    return _segment_distance(body, tag, anchor[:2]) < BODY_RADIUS


def wall_excess(walls: tuple[Wall, ...], tag: np.ndarray, anchor: np.ndarray) -> float:
    """Excess path (m) of the walls the direct path from the tag to the anchor crosses."""
    return sum(excess for (x1, y1, x2, y2), excess in walls
               if _crosses(tag, anchor[:2], np.array([x1, y1]), np.array([x2, y2])))


def _segment_distance(point: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = np.clip(np.dot(point - a, ab) / max(np.dot(ab, ab), 1e-12), 0.0, 1.0)
    return float(np.linalg.norm(a + t * ab - point))


def _crosses(p: np.ndarray, q: np.ndarray, a: np.ndarray, b: np.ndarray) -> bool:
    """Whether segments pq and ab cross."""
    def side(u, v, w):
        return np.sign((v[0] - u[0]) * (w[1] - u[1]) - (v[1] - u[1]) * (w[0] - u[0]))
    return side(p, q, a) != side(p, q, b) and side(a, b, p) != side(a, b, q)


def draw_ranges(errors: UwbErrors, anchors: dict[str, tuple[float, float, float]],
                carrier: Carrier, tag_height: float, duration: float, start_stamp: float,
                rng: np.random.Generator) -> tuple[list[RangeMeasurement], dict[str, float]]:
    """One tag's ranges over a run (stamps from `start_stamp`, s) and each anchor's true bias
    (m, to compare filters with one given the truth)."""
    names = sorted(anchors)
    tag_bias = rng.uniform(*errors.bias)
    biases = {a: float(tag_bias + rng.uniform(-1.0, 1.0) * errors.bias_spread) for a in names}
    common = _gauss_markov(errors.common_sigma, errors, rng)
    own = {a: _gauss_markov(errors.correlated_sigma, errors, rng) for a in names}
    obstacles = [Obstacle() for _ in range(2)]
    positions = {a: np.asarray(anchors[a], dtype=float) for a in names}
    dt = 1.0 / errors.epoch_rate
    ranges, gap_until = [], -np.inf
    for t in np.arange(0.0, duration, dt):
        for process in (common, *own.values()):
            process.step(dt, rng)
        for obstacle in obstacles:
            obstacle.step(errors, dt, rng)
        if gap_until < t and rng.random() < errors.gap_rate * dt:
            gap_until = t + rng.uniform(0.2, errors.gap_max)
        if t < gap_until or not carrier.present(t):
            continue
        tag, body = carrier.tag(t), carrier.body(t)
        for k, anchor in enumerate(names):
            if rng.random() < errors.dropout:
                continue
            position = positions[anchor]
            excess = wall_excess(errors.walls, tag, position) + sum(
                o.excess for o in obstacles if o.blocks(errors, tag, position))
            if body_blocks(tag, body, position):
                excess += max(0.0, errors.body_excess * (1.0 + 0.3 * rng.standard_normal()))
            sigma = errors.sigma * (errors.nlos_noise_factor if excess > 0.0 else 1.0)
            true = float(np.linalg.norm(np.array([*tag, tag_height]) - position))
            distance = (true + biases[anchor] + common.value + own[anchor].value + excess
                        + rng.normal(0.0, sigma))
            ranges.append(RangeMeasurement(start_stamp + t + k * dt / len(names), anchor,
                                           float(abs(distance)), errors.datasheet_sigma**2, 0.0,
                                           RANGE_LIMIT))
    return ranges, biases
