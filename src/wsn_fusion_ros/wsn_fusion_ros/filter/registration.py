"""Passenger registration: is a tag inside the vehicle? (pure core, no rclpy)

Zones are polygons in the world frame (`registration.zones.<name>: [x1, y1, x2, y2, ...]`, m);
`registration.interior` names the ones that make up the vehicle interior, `registration.doors`
the zones whose edges shared with the interior are the doors (default: every other zone). Per tag
and filter (fused, and the WSN-only twin) the probability of being inside is the mass of the
position's Gaussian over the interior polygons, in closed form: the Gaussian is whitened, and the
transformed polygon's mass is the sum of the signed masses of the triangles (origin, v_i,
v_i+1), each exact through Owen's T function.

A `Registrar` turns the probabilities into a registered state. A person moves between inside and
outside only through a door, so the state may change only to the side the track (its mean) last
crossed into through a door line (within `door_margin`); a track that leaves through a wall is
noise. The decision is sequential: evidence for a side accumulates over time (a CUSUM of the log
odds), d(evidence)/dt = logit(P) - logit(enter_probability) for inside and logit(leave_probability)
- logit(P) for outside, floored at 0, |logit P| capped at `max_log_odds`; the state changes once
the evidence reaches `evidence` (log-odds x s) and its run has lasted `min_dwell_s`. A confident
crossing decides fast, a track hovering at the wall never accumulates. A crossing by a track that
was already at the door (its mean 2-4 s before within `approach_m` of the crossing point: someone
standing there, whose estimate wanders through the opening) needs `first_evidence`. So do the
first determination and any after a gap of `gap_s` without updates: there is no door crossing to
go by. A fused estimate while the tag's WSN-only twin has had no update for `gap_s` (no ranges:
predict-only, or camera boxes alone) is no evidence: the state is unknown then. While the tag
stands still (module `standing`: a zero-velocity fit of its ranges that the moving filter's
innovations have not refuted for `standing_min_s`), P(inside) is that fit's, whose covariance
shrinks with the ranges averaged down to a floor for the links' lasting errors
(`standing_link_sigma`); the door test still follows the filter's mean. States:
`unknown` until the track has started (and while it is predict-only), `inside`, `outside`. Each
change is a `Transition`: `boarded` (into inside), `alighted` (inside to outside) or `outside`
(the first determination of a tag that was never inside: a state, not an event), stamped with
the crossing (the time the track crossed the door line, interpolated between updates; for a
first determination, the first update).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, NamedTuple, Sequence

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import get_cython_function_address, intrinsic


UNKNOWN, INSIDE, OUTSIDE = "unknown", "inside", "outside"
BOARDED, ALIGHTED = "boarded", "alighted"
CERTAIN_RADIUS = 8.5  # whitened distance beyond which the mass is 0 or 1 (error < 1e-15)
APPROACH_S = (2.0, 4.0)  # s before a door crossing: where the track was then (its mean)
OWENS_T = get_cython_function_address("scipy.special.cython_special", "owens_t")  # T(h, a)


@dataclass(frozen=True)
class RegistrationConfig:
    """Validated registration settings: zones {name: (n, 2) counter-clockwise vertices}, the
    door lines ((2, 2) segments on the interior's boundary; none: every crossing counts)."""

    zones: dict[str, np.ndarray]
    interior: tuple[str, ...]
    enter_probability: float = 0.73
    leave_probability: float = 0.27
    min_dwell_s: float = 0.5
    evidence: float = 1.8
    first_evidence: float = 4.0
    max_log_odds: float = 4.0
    gap_s: float = 1.0
    door_margin: float = 0.1
    door_lines: tuple[np.ndarray, ...] = ()
    approach_m: float = 1.0
    standing_walk: float = 0.005
    standing_alarm: float = 3.0
    standing_min_s: float = 3.0
    standing_link_sigma: float = 0.1

    @property
    def interior_polygons(self) -> list[np.ndarray]:
        """The interior zones' vertices."""
        return [self.zones[name] for name in self.interior]

    @cached_property
    def enter_log_odds(self) -> float:
        """logit(enter_probability)."""
        return _logit(self.enter_probability)

    @cached_property
    def leave_log_odds(self) -> float:
        """logit(leave_probability)."""
        return _logit(self.leave_probability)

    @cached_property
    def packed_interior(self) -> Polygons:
        """The interior polygons packed for the kernels."""
        return pack_polygons(self.interior_polygons)


def shared_edges(a: np.ndarray, b: np.ndarray, tolerance: float = 1e-6) -> list[np.ndarray]:
    """The segments (2, 2) where an edge of polygon a and an edge of polygon b overlap."""
    result = []
    for i in range(len(a)):
        p, q = a[i], a[(i + 1) % len(a)]
        d = q - p
        length = float(np.hypot(*d))
        for j in range(len(b)):
            r, s = b[j], b[(j + 1) % len(b)]
            off_line = tolerance * length
            if abs(_cross(d, r - p)) > off_line or abs(_cross(d, s - p)) > off_line:
                continue  # not on the same line
            tr, ts = float(np.dot(r - p, d)) / length**2, float(np.dot(s - p, d)) / length**2
            lo, hi = max(0.0, min(tr, ts)), min(1.0, max(tr, ts))
            if (hi - lo) * length > tolerance:
                result.append(np.array([p + lo * d, p + hi * d]))
    return result


def parse_polygon(value: Any) -> np.ndarray:
    """A simple polygon [x1, y1, x2, y2, ...] as (n, 2) counter-clockwise vertices; ValueError
    saying what is wrong otherwise."""
    if not isinstance(value, (list, tuple)) or len(value) < 6 or len(value) % 2:
        raise ValueError(f"must be a list [x1, y1, x2, y2, ...] of at least 3 vertices "
                         f"(got {value!r})")
    if any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
           for v in value):
        raise ValueError(f"every coordinate must be a finite number (got {value!r})")
    vertices = np.asarray(value, dtype=float).reshape(-1, 2)
    problem = _not_simple(vertices)
    if problem:
        raise ValueError(f"not a simple polygon: {problem}")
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


def point_in_polygon(point: Sequence[float], vertices: np.ndarray | Sequence[Sequence[float]]
                     ) -> bool:
    """Even-odd rule: whether a point lies inside a polygon (boundary points: either)."""
    return _even_odd(float(point[0]), float(point[1]), np.asarray(vertices, dtype=float))


@njit(cache=True)
def _inside_any(x, y, vertices, ends):  # pragma: no cover
    """Whether (x, y) lies inside any of the packed polygons (Polygons)."""
    start = 0
    for end in ends:
        if _even_odd(x, y, vertices[start:end]):
            return True
        start = end
    return False


@njit(cache=True)
def _even_odd(x, y, vertices):  # pragma: no cover
    """point_in_polygon as a kernel: (x, y) against the (n, 2) vertices."""
    inside = False
    n = vertices.shape[0]
    for i in range(n):
        x1, y1 = vertices[i, 0], vertices[i, 1]
        x2, y2 = vertices[(i + 1) % n, 0], vertices[(i + 1) % n, 1]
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


class Polygons(NamedTuple):
    """Polygons packed for the kernels: every vertex (N, 2), and where each polygon ends."""

    vertices: np.ndarray
    ends: np.ndarray


def pack_polygons(polygons: Sequence[np.ndarray]) -> Polygons:
    """The polygons ((n, 2) vertices each) as Polygons."""
    vertices = [np.asarray(v, dtype=float).reshape(-1, 2) for v in polygons]
    return Polygons(np.concatenate(vertices) if vertices else np.zeros((0, 2)),
                    np.cumsum([len(v) for v in vertices], dtype=np.int64))


def inside_probability(mean: Sequence[float], cov: np.ndarray,
                       polygons: Sequence[np.ndarray] | Polygons) -> float:
    """P(position in any of the polygons) for a Gaussian N(mean, cov) (2-D, m, m^2); exact.

    The polygons must not overlap. cov is whitened by its Cholesky factor L (z = L^-1 (p - mean));
    the polygon's mass under the standard normal is the sum over its edges of the signed mass of
    the triangle (0, a, b), which is (angle swept)/(2 pi) - [T(d, tb) - T(d, ta)] with d the
    distance of the edge's line from the origin, ta, tb the tangents of the angles of a and b from
    its foot point and T Owen's T function (scipy's C function, called from the kernel).
    """
    packed = polygons if isinstance(polygons, Polygons) else pack_polygons(polygons)
    cov = np.asarray(cov, dtype=float)
    return _inside_probability(OWENS_T, float(mean[0]), float(mean[1]), cov.item(0, 0),
                               cov.item(0, 1), cov.item(1, 1), *packed)


def compile_kernels() -> None:
    """Have numba compile (or load from its cache) the registration's kernels with the types
    they are called with (tracker.compile_kernels calls this)."""
    square = pack_polygons([np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])])
    _inside_any(0.5, 0.5, *square)
    inside_probability(np.zeros(2), np.eye(2), square)
    point_in_polygon((0.5, 0.5), square.vertices)


@intrinsic
def _call_double(typingctx, address, h, a):  # pragma: no cover
    """Call the C function double f(double, double) at `address` (an integer: a kernel that
    takes a function as an argument is slow to call, one that keeps its pointer cannot be
    cached)."""
    def codegen(context, builder, signature, args):
        function = ir.FunctionType(ir.DoubleType(), [ir.DoubleType(), ir.DoubleType()])
        return builder.call(builder.inttoptr(args[0], function.as_pointer()), args[1:])
    return types.float64(types.intp, types.float64, types.float64), codegen


@njit(cache=True)
def _inside_probability(owens_t, mx, my, sxx, sxy, syy, vertices, ends):  # pragma: no cover
    """inside_probability as one kernel, Owen's T given as the address of its C function."""
    a = math.sqrt(max(sxx, 1e-18))
    b = sxy / a
    c = math.sqrt(max(syy - b * b, 1e-18))
    total, start = 0.0, 0
    for end in ends:
        n = end - start
        whitened = np.empty((n, 2))
        for i in range(n):
            z1 = (vertices[start + i, 0] - mx) / a
            whitened[i, 0], whitened[i, 1] = z1, (vertices[start + i, 1] - my - b * z1) / c
        total += _standard_mass(owens_t, whitened)
        start = end
    return min(max(total, 0.0), 1.0)


@njit(cache=True)
def _standard_mass(owens_t, w):  # pragma: no cover
    """Mass of the standard 2-D normal over a polygon (vertices `w` in whitened coordinates)."""
    n = w.shape[0]
    nearest = math.inf
    for i in range(n):
        ax, ay, bx, by = w[i, 0], w[i, 1], w[(i + 1) % n, 0], w[(i + 1) % n, 1]
        ex, ey = bx - ax, by - ay
        along = min(max(-(ax * ex + ay * ey) / (ex * ex + ey * ey), 0.0), 1.0)
        nearest = min(nearest, math.hypot(ax + along * ex, ay + along * ey))
    if nearest > CERTAIN_RADIUS:
        return 1.0 if _even_odd(0.0, 0.0, w) else 0.0
    sweep, owen = 0.0, 0.0
    for i in range(n):
        ax, ay, bx, by = w[i, 0], w[i, 1], w[(i + 1) % n, 0], w[(i + 1) % n, 1]
        ex, ey = bx - ax, by - ay
        length = math.hypot(ex, ey)
        cross = ax * by - ay * bx
        distance = abs(cross) / length
        if distance <= 1e-12:
            continue  # the edge's line passes through the mean: no mass either side
        tx, ty = ex / length, ey / length
        start, end = (ax * tx + ay * ty) / distance, (bx * tx + by * ty) / distance
        sign = math.copysign(1.0, cross)
        sweep += sign * (math.atan(end) - math.atan(start))
        owen += sign * (_call_double(owens_t, distance, end)
                         - _call_double(owens_t, distance, start))
    return sweep / (2 * math.pi) - owen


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


def _segment_crossings(a: np.ndarray, b: np.ndarray, polygons: Sequence[np.ndarray]
                       ) -> list[tuple[float, np.ndarray]]:
    """[(fraction along a->b, point)] where segment ab crosses the polygons' edges."""
    hits = []
    d = b - a
    for vertices in polygons:
        for p, q in zip(vertices, np.roll(vertices, -1, axis=0)):
            e = q - p
            denominator = _cross(d, e)
            if denominator == 0.0:
                continue
            t, u = _cross(p - a, e) / denominator, _cross(p - a, d) / denominator
            if 0.0 <= t <= 1.0 and 0.0 <= u <= 1.0:
                hits.append((t, a + t * d))
    return sorted(hits, key=lambda hit: hit[0])


def _distance_to_segment(point: np.ndarray, segment: np.ndarray) -> float:
    p, q = segment
    d = q - p
    t = float(np.clip(np.dot(point - p, d) / float(np.dot(d, d)), 0.0, 1.0))
    return float(np.hypot(*(p + t * d - point)))


@dataclass
class Registrar:
    """Door-gated sequential decision on one tag's inside probability (one filter)."""

    config: RegistrationConfig
    tag_id: str
    filter: str
    registered: str | None = None  # last confirmed inside/outside (kept over predict-only gaps)
    tracking: bool = False  # updates arrive (the track has started, not predict-only)
    probability: float | None = None
    since: float | None = None  # crossing stamp of the registered state
    _last: tuple | None = None  # stamp, position (or None), probability, inside (or None)
    _door_side: str | None = None  # the side the track last crossed into through a door
    _door_crossing: dict = field(default_factory=dict)  # side -> stamp of that door crossing
    _evidence: dict = field(default_factory=lambda: {INSIDE: 0.0, OUTSIDE: 0.0})
    _run_start: dict = field(default_factory=dict)  # side -> stamp its evidence run began
    _first: float | None = None
    _approached: dict = field(default_factory=dict)  # side -> the track came from afar
    _path: deque = field(default_factory=deque)  # (stamp, position) of the last APPROACH_S[1] s

    @property
    def state(self) -> str:
        """unknown, inside or outside: what is published."""
        return self.registered if self.tracking and self.registered else UNKNOWN

    def reset(self) -> None:
        """Forget everything (time went back)."""
        self.registered = self.probability = self.since = None
        self.tracking = False
        self._forget_path()

    def lost(self) -> None:
        """No updates (predict-only output): unknown until they come back. What the path was
        is forgotten by the stamps (`gap_s`), so that live and offline runs decide alike."""
        self.tracking = False

    def _forget_path(self) -> None:
        self._last = self._door_side = self._first = None
        self._door_crossing, self._run_start, self._approached = {}, {}, {}
        self._evidence = {INSIDE: 0.0, OUTSIDE: 0.0}
        self._path = deque()

    def update(self, stamp: float, probability: float, position: Sequence[float] | None = None
               ) -> Transition | None:
        """One filter update's P(inside) and, for the door test, its position mean (without it
        any crossing of P = 0.5 counts as through a door); returns the transition it confirms."""
        cfg = self.config
        self.tracking, self.probability = True, probability
        point = None if position is None else np.asarray(position, dtype=float)[:2]
        last = self._last
        if last is not None and stamp - last[0] > cfg.gap_s:
            self._forget_path()
            last = None
        if self._first is None:
            self._first = stamp
        inside = None if point is None else _inside_any(point.item(0), point.item(1),
                                                         *cfg.packed_interior)
        dt = 0.0
        if last is not None:
            dt = max(stamp - last[0], 0.0)
            if point is None or last[1] is None or inside != last[3]:  # else not crossed
                self._door_test(stamp, point, probability, inside)
        self._last = (stamp, point, probability, inside)
        if point is not None:
            path, horizon = self._path, stamp - APPROACH_S[1]
            path.append((stamp, point))
            while path[0][0] < horizon:
                path.popleft()
        cap = cfg.max_log_odds
        p = min(max(probability, 1e-300), 1.0)
        log_odds = cap if p >= 1.0 else max(-cap, min(cap, math.log(p) - math.log1p(-p)))
        target = None
        evidence, registered, door_side = self._evidence, self.registered, self._door_side
        for side, rate in ((INSIDE, log_odds - cfg.enter_log_odds),
                           (OUTSIDE, cfg.leave_log_odds - log_odds)):
            # evidence counts for the first determination, after a gap, or for the side the
            # track last crossed into through a door
            if registered is not None and door_side is not None and door_side != side:
                continue
            before = evidence[side]
            after = max(0.0, before + rate * dt)
            if after > 0.0 and before == 0.0:
                self._run_start[side] = stamp - dt
            evidence[side] = after
            if side == registered:
                continue
            needed = (cfg.evidence if door_side == side and registered
                      and self._approached.get(side, True) else cfg.first_evidence)
            dwell = stamp - self._run_start.get(side, stamp)
            if after >= needed and dwell >= cfg.min_dwell_s:
                target = side
        if target is None:
            return None
        previous = self.registered or UNKNOWN
        crossing = self._door_crossing.get(target) if self.registered else None
        crossing = self._first if crossing is None else crossing
        self.registered, self.since = target, crossing
        if self._door_side is None:
            self._door_side = target
        self._evidence = {INSIDE: 0.0, OUTSIDE: 0.0}
        event = BOARDED if target == INSIDE else ALIGHTED if previous == INSIDE else OUTSIDE
        return Transition(self.tag_id, self.filter, event, previous, target, crossing,
                          probability, stamp)

    def _door_test(self, stamp: float, point: np.ndarray | None, probability: float,
                   inside1: bool | None) -> None:
        """Record a crossing of the interior's boundary through a door since the last update
        (`inside1`: whether `point` is inside; with both points known, update calls this only
        when it differs from the last one's)."""
        t0, p0, prob0, _ = self._last
        if point is None or p0 is None:
            if (prob0 <= 0.5 < probability) or (prob0 >= 0.5 > probability):
                f = (0.5 - prob0) / (probability - prob0)
                self._crossed(INSIDE if probability > 0.5 else OUTSIDE, t0 + f * (stamp - t0))
            return
        hits = _segment_crossings(p0, point, self.config.interior_polygons)
        lines = self.config.door_lines
        for f, hit in reversed(hits):  # the last crossing on the way
            if not lines or min(_distance_to_segment(hit, line) for line in lines) <= (
                    self.config.door_margin + 1e-9):
                self._crossed(INSIDE if inside1 else OUTSIDE, t0 + f * (stamp - t0), hit)
                return

    def _crossed(self, side: str, stamp: float, point: np.ndarray | None = None) -> None:
        if side != self._door_side:
            self._evidence[side] = 0.0
            self._run_start.pop(side, None)
            # where was the track APPROACH_S before? (mean position; none known: from afar)
            before = [p for t, p in self._path
                      if stamp - APPROACH_S[1] <= t <= stamp - APPROACH_S[0]]
            self._approached[side] = (point is None or not before or float(
                np.hypot(*(np.mean(before, axis=0) - point))) >= self.config.approach_m)
        self._door_side = side
        self._door_crossing[side] = stamp


def _logit(p: float) -> float:
    return math.log(p) - math.log1p(-p)


@dataclass
class Registration:
    """Registrars of every tag, fused and WSN-only, fed with the live loop's estimates."""

    config: RegistrationConfig
    tag_ids: Sequence[str]
    transitions: list[Transition] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.registrars = {(tag, name): Registrar(self.config, tag, name)
                           for tag in self.tag_ids for name in ("fused", "wsn")}
        self._ranged: dict[str, float] = {}  # tag -> stamp of its WSN-only twin's last update
        self._standing: dict[str, tuple] = {}  # tag -> (standing estimate, its P(inside))

    def observe(self, tag_id: str, filter_name: str, stamp: float, mean: Sequence[float],
                cov: np.ndarray, standing: tuple[np.ndarray, np.ndarray] | None = None
                ) -> Transition | None:
        """One estimate (position mean, m, and 2x2 covariance, m^2) of a tag's filter, and the
        tag's standing estimate (module standing; mean, covariance) while it stands still:
        then P(inside) is the standing estimate's, the door test still follows the filter's
        mean. The WSN-only twin updates on ranges only: a fused estimate with the twin silent
        for gap_s (camera boxes alone) does not count, and the fused state is unknown
        meanwhile."""
        registrar = self.registrars[(tag_id, filter_name)]
        if filter_name == "wsn":
            self._ranged[tag_id] = stamp
        elif stamp - self._ranged.get(tag_id, -math.inf) > self.config.gap_s:
            registrar.lost()
            return None
        if standing is None:
            p = inside_probability(mean, cov, self.config.packed_interior)
        else:  # both filters pass the fit's one estimate: P(inside) once
            seen, p = self._standing.get(tag_id, (None, 0.0))
            if seen is not standing:
                p = inside_probability(*standing, self.config.packed_interior)
                self._standing[tag_id] = (standing, p)
        transition = registrar.update(stamp, p, mean)
        if transition is not None:
            self.transitions.append(transition)
        return transition

    def lost(self, tag_id: str) -> None:
        """The tag's output is predict-only: both its filters' states are unknown."""
        for name in ("fused", "wsn"):
            self.registrars[(tag_id, name)].lost()

    def reset(self) -> None:
        """Time went back: every registrar starts again."""
        self._ranged.clear()
        self._standing.clear()
        for registrar in self.registrars.values():
            registrar.reset()

    def take(self) -> list[Transition]:
        """The transitions since the last call, in order."""
        taken, self.transitions = self.transitions, []
        return taken
