"""Passenger registration: is a tag inside the vehicle? (pure core, no rclpy)

Zones are polygons in the world frame (`registration.zones.<name>: [x1, y1, x2, y2, ...]`, m);
`registration.interior` names the ones that make up the vehicle interior (the doors' lines are
where a path leaves an interior polygon). Per tag and filter (fused, and the WSN-only twin) the
probability of being inside is the mass of the position's Gaussian over the interior polygons,
in closed form: the Gaussian is whitened, and the transformed polygon's mass is the sum of the
signed masses of the triangles (origin, v_i, v_i+1), each exact through Owen's T function. A
`Registrar` turns the probabilities into a state with hysteresis: `unknown` until the track has
started (and while it is predict-only), `inside` once P stays above `enter_probability` for
`min_dwell_s`, `outside` once it stays below `leave_probability` for `min_dwell_s`. Each change
is a `Transition`: `boarded` (into inside), `alighted` (inside to outside) or `outside` (the first
determination of a tag that was never inside: a state, not an event), stamped with the crossing
(the time P last crossed 0.5 before the dwell run, interpolated between updates).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, NamedTuple, Sequence

import numpy as np
from scipy.special import owens_t

from ..params import ZONE_PREFIX, ParamError

UNKNOWN, INSIDE, OUTSIDE = "unknown", "inside", "outside"
BOARDED, ALIGHTED = "boarded", "alighted"
CERTAIN_RADIUS = 8.5  # whitened distance beyond which the mass is 0 or 1 (error < 1e-15)


@dataclass(frozen=True)
class RegistrationConfig:
    """Validated registration settings: zones {name: (n, 2) counter-clockwise vertices}."""

    zones: dict[str, np.ndarray]
    interior: tuple[str, ...]
    enter_probability: float = 0.9
    leave_probability: float = 0.1
    min_dwell_s: float = 0.5

    @property
    def interior_polygons(self) -> list[np.ndarray]:
        """The interior zones' vertices."""
        return [self.zones[name] for name in self.interior]


def registration_config(flat: Mapping[str, Any], values: Mapping[str, Any]
                        ) -> RegistrationConfig | None:
    """RegistrationConfig from flat params (zones) and the checked `registration.*` values;
    None when no zone is given. Raises ParamError naming the bad parameter in one line."""
    zones = {name[len(ZONE_PREFIX):]: parse_polygon(name, value)
             for name, value in flat.items() if name.startswith(ZONE_PREFIX)}
    if not zones:
        return None
    for name in zones:
        if not name or "." in name:
            raise ParamError(f"{ZONE_PREFIX}{name}: a zone is registration.zones.<name>: "
                             "[x1, y1, x2, y2, ...]")
    interior = tuple(values["registration.interior"])
    if not interior:
        raise ParamError("registration.interior: must name at least one zone")
    for name in interior:
        if name not in zones:
            raise ParamError(f"registration.interior: '{name}' is not a zone (zones: "
                             f"{', '.join(sorted(zones))})")
    for i, a in enumerate(interior):
        for b in interior[i + 1:]:
            if a == b or polygons_overlap(zones[a], zones[b]):
                raise ParamError(f"registration.interior: zones {a} and {b} overlap")
    enter, leave = values["registration.enter_probability"], values["registration.leave_probability"]
    if not leave < enter:
        raise ParamError(f"registration.leave_probability: must be below enter_probability "
                         f"(got {leave} >= {enter})")
    return RegistrationConfig(zones, interior, enter, leave, values["registration.min_dwell_s"])


def parse_polygon(name: str, value: Any) -> np.ndarray:
    """A simple polygon [x1, y1, x2, y2, ...] as (n, 2) counter-clockwise vertices."""
    if not isinstance(value, (list, tuple)) or len(value) < 6 or len(value) % 2:
        raise ParamError(f"{name}: must be a list [x1, y1, x2, y2, ...] of at least 3 vertices "
                         f"(got {value!r})")
    if any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
           for v in value):
        raise ParamError(f"{name}: every coordinate must be a finite number (got {value!r})")
    vertices = np.asarray(value, dtype=float).reshape(-1, 2)
    problem = _not_simple(vertices)
    if problem:
        raise ParamError(f"{name}: not a simple polygon: {problem}")
    return vertices if _signed_area(vertices) > 0 else vertices[::-1].copy()


def _signed_area(v: np.ndarray) -> float:
    w = np.roll(v, -1, axis=0)
    return 0.5 * float(np.sum(v[:, 0] * w[:, 1] - v[:, 1] * w[:, 0]))


def _not_simple(v: np.ndarray) -> str | None:
    n = len(v)
    edges = [(v[i], v[(i + 1) % n]) for i in range(n)]
    for i, (a, b) in enumerate(edges):
        if np.allclose(a, b):
            return f"vertex {i + 1} repeats the next one"
    for i in range(n):
        for j in range(i + 1, n):
            adjacent = j == i + 1 or (i == 0 and j == n - 1)
            if adjacent:
                a, b = edges[i] if j == i + 1 else edges[j]
                c = edges[j][1] if j == i + 1 else edges[i][1]
                if _cross(b - a, c - b) == 0 and np.dot(b - a, c - b) < 0:
                    return f"edges {i + 1} and {j + 1} fold back on each other"
            elif _segments_intersect(*edges[i], *edges[j]):
                return f"edges {i + 1} and {j + 1} cross"
    if abs(_signed_area(v)) < 1e-9:
        return "zero area"
    return None


def _cross(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _segments_intersect(a, b, c, d) -> bool:
    """Whether closed segments ab and cd share a point."""
    d1, d2 = _cross(b - a, c - a), _cross(b - a, d - a)
    d3, d4 = _cross(d - c, a - c), _cross(d - c, b - c)
    if ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0)) and 0 not in (d1, d2, d3, d4):
        return True

    def on(p, q, r):  # r on segment pq, given collinear
        return min(p[0], q[0]) <= r[0] <= max(p[0], q[0]) and min(p[1], q[1]) <= r[1] <= max(p[1], q[1])
    return ((d1 == 0 and on(a, b, c)) or (d2 == 0 and on(a, b, d)) or (d3 == 0 and on(c, d, a))
            or (d4 == 0 and on(c, d, b)))


def point_in_polygon(point: Sequence[float], vertices: np.ndarray) -> bool:
    """Even-odd rule: whether a point lies inside a polygon (boundary points: either)."""
    x, y = float(point[0]), float(point[1])
    inside = False
    for (x1, y1), (x2, y2) in zip(vertices, np.roll(vertices, -1, axis=0)):
        if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
            inside = not inside
    return inside


def polygons_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two simple polygons share interior (touching edges do not count)."""
    for i in range(len(a)):
        for j in range(len(b)):
            p, q, r, s = a[i], a[(i + 1) % len(a)], b[j], b[(j + 1) % len(b)]
            d = [_cross(q - p, r - p), _cross(q - p, s - p), _cross(s - r, p - r), _cross(s - r, q - r)]
            if d[0] * d[1] < 0 and d[2] * d[3] < 0:
                return True  # proper crossing
    centre_a, centre_b = _inner_point(a), _inner_point(b)
    return point_in_polygon(centre_a, b) or point_in_polygon(centre_b, a)


def _inner_point(v: np.ndarray) -> np.ndarray:
    """A point strictly inside a simple polygon (an ear's centroid)."""
    n = len(v)
    for i in range(n):
        p, q, r = v[i - 1], v[i], v[(i + 1) % n]
        centroid = (p + q + r) / 3.0
        if _cross(q - p, r - q) > 0 and point_in_polygon(centroid, v):
            return centroid
    return v.mean(axis=0)


def inside_probability(mean: Sequence[float], cov: np.ndarray,
                       polygons: Sequence[np.ndarray]) -> float:
    """P(position in any of the polygons) for a Gaussian N(mean, cov) (2-D, m, m^2); exact.

    The polygons must not overlap. cov is whitened by its Cholesky factor L (z = L^-1 (p - mean));
    the polygon's mass under the standard normal is the sum over its edges of the signed mass of
    the triangle (0, a, b), which is (angle swept)/(2 pi) - [T(d, tb) - T(d, ta)] with d the
    distance of the edge's line from the origin, ta, tb the tangents of the angles of a and b from
    its foot point and T Owen's T function.
    """
    sxx, sxy, syy = float(cov[0][0]), float(cov[0][1]), float(cov[1][1])
    a = math.sqrt(max(sxx, 1e-18))
    b = sxy / a
    c = math.sqrt(max(syy - b * b, 1e-18))
    total = 0.0
    for vertices in polygons:
        dx, dy = vertices[:, 0] - mean[0], vertices[:, 1] - mean[1]
        z1 = dx / a
        whitened = np.column_stack([z1, (dy - b * z1) / c])
        total += _standard_mass(whitened)
    return min(max(total, 0.0), 1.0)


def _standard_mass(w: np.ndarray) -> float:
    """Mass of the standard 2-D normal over a polygon (vertices in whitened coordinates)."""
    start, end = w, np.roll(w, -1, axis=0)
    edge = end - start
    length2 = np.einsum("ij,ij->i", edge, edge)
    along = np.clip(-np.einsum("ij,ij->i", start, edge) / length2, 0.0, 1.0)
    nearest = start + along[:, None] * edge
    if np.sqrt(np.einsum("ij,ij->i", nearest, nearest).min()) > CERTAIN_RADIUS:
        return 1.0 if point_in_polygon((0.0, 0.0), w) else 0.0
    length = np.sqrt(length2)
    cross = start[:, 0] * end[:, 1] - start[:, 1] * end[:, 0]
    d = np.abs(cross) / length
    ok = d > 1e-12
    d, length, cross = d[ok], length[ok], cross[ok]
    tangent = edge[ok] / length[:, None]
    ta = np.einsum("ij,ij->i", start[ok], tangent) / d
    tb = np.einsum("ij,ij->i", end[ok], tangent) / d
    mass = (np.arctan(tb) - np.arctan(ta)) / (2 * np.pi) - (owens_t(d, tb) - owens_t(d, ta))
    return float(np.sum(np.sign(cross) * mass))


class Transition(NamedTuple):
    """A change of a tag's registered state (from one filter)."""

    tag_id: str
    filter: str
    event: str  # boarded, alighted, or outside (first determination, never inside before)
    previous: str  # unknown, inside or outside
    state: str  # inside or outside
    crossing_stamp: float  # s: P last crossed 0.5 before the dwell run (first update if never)
    probability: float  # P(inside) at confirmation
    stamp: float  # s: the update that confirmed it (the event's time)


@dataclass
class Registrar:
    """Hysteresis of one tag's inside probability (one filter)."""

    config: RegistrationConfig
    tag_id: str
    filter: str
    registered: str | None = None  # last confirmed inside/outside (kept over predict-only gaps)
    tracking: bool = False  # updates arrive (the track has started, not predict-only)
    probability: float | None = None
    since: float | None = None  # crossing stamp of the registered state
    _run: str | None = None
    _run_start: float = 0.0
    _previous: tuple[float, float] | None = None
    _up: float | None = None
    _down: float | None = None
    _first: float | None = None

    @property
    def state(self) -> str:
        """unknown, inside or outside: what is published."""
        return self.registered if self.tracking and self.registered else UNKNOWN

    def reset(self) -> None:
        """Forget everything (time went back)."""
        self.registered = self.probability = self.since = None
        self.lost()

    def lost(self) -> None:
        """No updates (predict-only output): unknown, and a dwell run must start again."""
        self.tracking = False
        self._run = self._previous = self._up = self._down = self._first = None

    def update(self, stamp: float, probability: float) -> Transition | None:
        """One filter update's P(inside); returns the transition it confirms, if any."""
        self.tracking, self.probability = True, probability
        if self._first is None:
            self._first = stamp
        if self._previous is not None:
            t0, p0 = self._previous
            if (p0 <= 0.5 < probability) or (p0 >= 0.5 > probability):
                crossing = t0 + (0.5 - p0) / (probability - p0) * (stamp - t0)
                if probability > 0.5:
                    self._up = crossing
                else:
                    self._down = crossing
        self._previous = (stamp, probability)
        side = (INSIDE if probability > self.config.enter_probability else
                OUTSIDE if probability < self.config.leave_probability else None)
        if side != self._run:
            self._run, self._run_start = side, stamp
        if side is None or side == self.registered or stamp - self._run_start < self.config.min_dwell_s:
            return None
        crossing = self._up if side == INSIDE else self._down
        crossing = self._first if crossing is None else crossing
        previous = self.registered or UNKNOWN
        self.registered, self.since = side, crossing
        event = BOARDED if side == INSIDE else ALIGHTED if previous == INSIDE else OUTSIDE
        return Transition(self.tag_id, self.filter, event, previous, side, crossing, probability,
                          stamp)


@dataclass
class Registration:
    """Registrars of every tag, fused and WSN-only, fed with the live loop's estimates."""

    config: RegistrationConfig
    tag_ids: Sequence[str]
    transitions: list[Transition] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.registrars = {(tag, name): Registrar(self.config, tag, name)
                           for tag in self.tag_ids for name in ("fused", "wsn")}
        self._polygons = self.config.interior_polygons

    def observe(self, tag_id: str, filter_name: str, stamp: float, mean: Sequence[float],
                cov: np.ndarray) -> Transition | None:
        """One estimate (position mean, m, and 2x2 covariance, m^2) of a tag's filter."""
        p = inside_probability(mean, cov, self._polygons)
        transition = self.registrars[(tag_id, filter_name)].update(stamp, p)
        if transition is not None:
            self.transitions.append(transition)
        return transition

    def lost(self, tag_id: str) -> None:
        """The tag's output is predict-only: both its filters' states are unknown."""
        for name in ("fused", "wsn"):
            self.registrars[(tag_id, name)].lost()

    def reset(self) -> None:
        """Time went back: every registrar starts again."""
        for registrar in self.registrars.values():
            registrar.reset()

    def take(self) -> list[Transition]:
        """The transitions since the last call, in order."""
        taken, self.transitions = self.transitions, []
        return taken
