"""Association over time: image-space tracks of person boxes, and which track is a tag's person.

A per-frame nearest box is wrong exactly when it hurts: the tagged person is missed for a few
frames (a nearer person hides them) while a neighbour's box sits inside the gate. Boxes are
therefore linked frame to frame into tracks (`BoxTracker`: constant-velocity centre, matching
by scipy's linear_sum_assignment). Where people meet, identities are broken, never swapped: a
link that another nearly as cheap could replace (a swap of two links, a coasting track, a spare
box), or a box reshaped as when someone joins or leaves it, ends every track that box could
continue and starts a new one, so no stale copy lingers to spoil the next frames. A tag uses
only the boxes of the one track it is bound to (`TrackBinding`): bound after the same track was
its best, unambiguous box in `confirm_frames` frames in a row close to the radio's estimate,
released when that track ends, its box fails the gates in `release_misses` frames in a row or
its boxes leave the radio's estimate; where it ended in a meeting that as many boxes left as
tracks entered (people side by side, all in view), the binding goes on with the one the tag
chose. A frame without the bound track's box gives no camera update, whatever else is in view.
"""
from __future__ import annotations

from collections import Counter, deque
from dataclasses import dataclass, field
from functools import cached_property
from typing import Sequence

import numpy as np
from numba import njit
from scipy.optimize import linear_sum_assignment

from people_detector.descriptor import blend, similarities, similarity
from people_detector.detections import Box

MAX_SHIFT = 0.4  # a box continues a track whose predicted centre is this near, in box heights
MAX_HEIGHT_RATIO = 1.5  # ... and whose height is within this factor
VELOCITY_GAIN = 0.3  # exponential smoothing of a track's centre velocity (box jitter is large)
SHAPE_CHANGE = 1.3  # a box this much wider or taller, or narrower or shorter, than its track's
# last one is another person joining or leaving it (a merged box), not a link
SWAP_MARGIN = 0.2  # a link is doubtful when another is within this (box heights) of as cheap
LOOK_WEIGHT = 1.0  # box heights of link cost per unit of appearance dissimilarity (1 - similarity)
LOOK_MEMORY = 0.3  # weight of a box's descriptor in its track's running appearance template
UNLIKE_SIMILARITY = 0.7  # a track less like the tag's lost one than this is somebody else
LOST_LOOK_S = 5.0  # how long a lost track's look is remembered (people change how they look)


@dataclass(frozen=True)
class FrameTracks:
    """The track id of each box of a frame, every track still alive (seen or not), and the
    tracks started this frame where people met: {new track: the tracks, all seen on their last
    frame together, that its box could have continued}."""

    ids: list[int]
    live: frozenset[int]
    met: dict[int, frozenset[int]] = field(default_factory=dict)
    looks: dict[int, np.ndarray] = field(default_factory=dict)  # live tracks' appearance templates
    stamp: float = 0.0  # of the frame, s

    @cached_property
    def id_array(self) -> np.ndarray:
        """`ids` as an array, once per frame (every tag asks)."""
        return np.array(self.ids, dtype=np.int64)

    @cached_property
    def id_set(self) -> frozenset[int]:
        """`ids` as a set, once per frame (every tag asks)."""
        return frozenset(self.ids)

    @cached_property
    def _started_where(self) -> dict[int, list[int]]:
        """{ended track: the tracks started this frame where it ended}, once per frame (every
        tag asks)."""
        started: dict[int, list[int]] = {}
        for new, ended in self.met.items():
            for track in ended:
                started.setdefault(track, []).append(new)
        return started

    def started_where(self, track: int) -> list[int]:
        """The tracks started this frame where `track` ended in a meeting (empty: it did not)."""
        return self._started_where.get(track, [])

    def successors(self, track: int) -> frozenset[int]:
        """The tracks started this frame where `track` ended, when as many boxes came out of
        that meeting as tracks went in: nobody was hidden or merged, only which box is whose is
        unsure. Empty when `track` did not end so, or a box was lost. Once per track and frame
        (every tag that saw it asks)."""
        known = self._successors
        if track not in known:
            new = tuple(self.started_where(track))
            if new not in self._went_in:  # the tracks of one meeting share their successors
                self._went_in[new] = len(set().union(*(self.met[t] for t in new)))
            known[track] = frozenset(new) if len(new) >= self._went_in[new] else frozenset()
        return known[track]

    @cached_property
    def _successors(self) -> dict[int, frozenset[int]]:
        return {}

    @cached_property
    def _went_in(self) -> dict[tuple[int, ...], int]:
        """{tracks started in a meeting: how many tracks went into it}, as successors asks."""
        return {}


@dataclass
class _Track:
    track_id: int
    box: Box
    stamp: float
    velocity: tuple[float, float] = (0.0, 0.0)  # box centre, pixels per second
    look: np.ndarray | None = None  # running appearance template (descriptor module)


def shifts(tracks: Sequence[_Track], stamp: float, boxes: Sequence[Box]) -> np.ndarray:
    """How far each box is from each track's predicted box (tracks x boxes): the centre distance
    in the track's box heights (its centre moved on at its velocity to `stamp`), infinite where
    the heights differ by more than a factor MAX_HEIGHT_RATIO."""
    return _table_shifts(_track_table(tracks), stamp, _box_table(boxes))


def _track_table(tracks: Sequence[_Track]) -> np.ndarray:
    """Rows (u, v, width, height, u velocity, v velocity, stamp) of the tracks' last boxes."""
    return np.array([(t.box.u, t.box.v, t.box.width, t.box.height, *t.velocity, t.stamp)
                     for t in tracks]).reshape(-1, 7)


def _box_table(boxes: Sequence[Box]) -> np.ndarray:
    """Rows (u, v, width, height) of the boxes."""
    return np.array([(b.u, b.v, b.width, b.height) for b in boxes]).reshape(-1, 4)


def _table_shifts(known: np.ndarray, stamp: float, seen: np.ndarray) -> np.ndarray:
    """shifts of a _track_table's tracks and a _box_table's boxes."""
    ahead = stamp - known[:, 6]
    predicted = np.column_stack([known[:, 0] + known[:, 4] * ahead,
                                 known[:, 1] + known[:, 5] * ahead, known[:, 3]])
    return _centre_shifts(predicted, seen)


def look_costs(tracks: Sequence[_Track], appearance: np.ndarray) -> np.ndarray:
    """What the boxes' `appearance` descriptors add to each link's cost (tracks x boxes):
    LOOK_WEIGHT x (1 - similarity of the track's template and the box's descriptor); 0 for a
    track without a template."""
    cost = np.zeros((len(tracks), len(appearance)))
    known = [k for k, t in enumerate(tracks) if t.look is not None]
    if known:
        templates = np.array([tracks[k].look for k in known])
        cost[known] = LOOK_WEIGHT * (1.0 - similarities(templates, appearance))
    return cost


@njit(cache=True)
def doubtful_links(cost: np.ndarray, rows: np.ndarray, columns: np.ndarray
                   ) -> np.ndarray:  # pragma: no cover  (compiled by numba)
    """Which links (rows[i], columns[i]) of an assignment of tracks (rows) to boxes (columns) of
    cost `cost` (infinite: no link) another is nearly as cheap as, within SWAP_MARGIN: a
    coasting track for the box, a spare box for the track, or the swap with another link."""
    linked_column = np.full(cost.shape[0], -1)
    linked_column[rows] = columns
    spare_columns = np.ones(cost.shape[1], dtype=np.bool_)
    spare_columns[columns] = False
    doubtful = np.zeros(len(rows), dtype=np.bool_)
    for i in range(len(rows)):
        row, column = rows[i], columns[i]
        bar = cost[row, column] + SWAP_MARGIN
        for other in range(cost.shape[0]):
            if other == row or not np.isfinite(cost[other, column]):
                continue
            linked = linked_column[other]
            if linked < 0:  # a coasting track
                doubtful[i] = doubtful[i] or cost[other, column] < bar
            else:  # the swap with the other's link
                doubtful[i] = doubtful[i] or (cost[other, column] + cost[row, linked]
                                              - cost[other, linked]) < bar
        for spare in np.flatnonzero(spare_columns):
            doubtful[i] = doubtful[i] or cost[row, spare] < bar
    return doubtful


def _met(tracks: Sequence[_Track], stamps: np.ndarray, near: np.ndarray
         ) -> list[frozenset[int]]:
    """Per column of `near` (tracks x boxes: which tracks each box could have continued), the ids
    of those tracks (last seen at `stamps`) seen last, on the same frame (empty for a column
    without any)."""
    latest = np.where(near, stamps[:, None], -np.inf).max(axis=0, initial=-np.inf)
    together = near & (stamps[:, None] == latest[None, :])
    columns, rows = np.nonzero(together.T)  # by column, then row
    ids = np.array([t.track_id for t in tracks], dtype=np.int64)[rows].tolist()
    ends = np.cumsum(np.bincount(columns, minlength=near.shape[1])).tolist()
    return [frozenset(ids[start:end]) for start, end in zip([0, *ends], ends)]


def _reshaped(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """Whether each box of `after` (rows width, height) is more than SHAPE_CHANGE wider, taller,
    narrower or shorter than the box of `before` it would continue."""
    ratios = after / before
    return np.any((ratios > SHAPE_CHANGE) | (ratios < 1.0 / SHAPE_CHANGE), axis=1)


@njit(cache=True)
def _centre_shifts(reference: np.ndarray, seen: np.ndarray
                   ) -> np.ndarray:  # pragma: no cover  (compiled by numba)
    """Centre distances (reference rows x seen rows) in the reference's box heights, infinite
    where the heights differ by more than a factor MAX_HEIGHT_RATIO; reference rows are (u, v,
    height), seen rows (u, v, width, height) as _box_table's."""
    shift = np.full((reference.shape[0], seen.shape[0]), np.inf)
    for i in range(reference.shape[0]):
        u, v, height = reference[i, 0], reference[i, 1], reference[i, 2]
        for j in range(seen.shape[0]):
            ratio = seen[j, 3] / height
            if 1.0 / MAX_HEIGHT_RATIO <= ratio <= MAX_HEIGHT_RATIO:
                shift[i, j] = np.hypot(seen[j, 0] - u, seen[j, 1] - v) / height
    return shift


class BoxTracker:
    """Tracks of one camera's boxes; a track not seen for `max_gap_s` seconds ends."""

    def __init__(self, max_gap_s: float) -> None:
        self.max_gap_s = max_gap_s
        self.tracks: dict[int, _Track] = {}
        self._next_id = 1

    def update(self, stamp: float, boxes: Sequence[Box], appearance: np.ndarray | None = None
               ) -> FrameTracks:
        """Link one frame's boxes to the tracks (new ones for the rest); with the boxes'
        `appearance` descriptors (boxes x LENGTH) a link costs its centre shift plus how unlike
        the box looks to its track (look_costs), so where people meet the one who looks like a
        track continues it instead of the track breaking."""
        self.tracks = {k: t for k, t in self.tracks.items() if stamp - t.stamp <= self.max_gap_s}
        live = list(self.tracks.values())
        known, seen = _track_table(live), _box_table(boxes)
        cost = _table_shifts(known, stamp, seen)
        cost[cost > MAX_SHIFT] = np.inf
        if appearance is not None:
            cost = cost + look_costs(live, appearance)
        rows, columns = linear_sum_assignment(np.minimum(cost, 1e6))
        linked = np.isfinite(cost[rows, columns])
        rows, columns = rows[linked], columns[linked]
        doubtful = doubtful_links(cost, rows, columns) | _reshaped(known[rows, 2:4],
                                                                   seen[columns, 2:4])
        ids = np.zeros(len(boxes), dtype=int)
        looks = [None] * len(boxes) if appearance is None else list(appearance)
        for row, column in zip(rows[~doubtful], columns[~doubtful]):
            ids[column] = live[row].track_id
            self._continue(live[row], stamp, boxes[column], looks[column])
        near_doubtful = np.isfinite(cost[:, columns[doubtful]])
        broken = near_doubtful.any(axis=1)
        broken[rows[~doubtful]] = False
        for row in np.flatnonzero(broken):  # every track a doubtful box could continue: no
            del self.tracks[live[row].track_id]  # stale copy lingers to spoil the next frames
        for column in np.flatnonzero(ids == 0):
            ids[column] = self._start(stamp, boxes[column], looks[column])
        near = near_doubtful & broken[:, None]
        several = np.flatnonzero(near.sum(axis=0) > 1)  # a meeting needs two tracks at least
        met = dict(zip(ids[columns[doubtful][several]].tolist(),
                       _met(live, known[:, 6], near[:, several])))
        return FrameTracks([int(k) for k in ids], frozenset(self.tracks),
                           {k: v for k, v in met.items() if len(v) > 1},
                           {k: t.look for k, t in self.tracks.items() if t.look is not None}, stamp)

    def _continue(self, track: _Track, stamp: float, box: Box, look: np.ndarray | None) -> None:
        dt = stamp - track.stamp
        if dt > 0.0:
            (old_u, old_v), u, v = (track.velocity, (box.u - track.box.u) / dt,
                                    (box.v - track.box.v) / dt)
            track.velocity = (old_u + VELOCITY_GAIN * (u - old_u),
                              old_v + VELOCITY_GAIN * (v - old_v))
        track.box, track.stamp = box, stamp
        if look is not None:
            track.look = look if track.look is None else blend(track.look, look, LOOK_MEMORY)

    def _start(self, stamp: float, box: Box, look: np.ndarray | None) -> int:
        track_id, self._next_id = self._next_id, self._next_id + 1
        self.tracks[track_id] = _Track(track_id, box, stamp, look=look)
        return track_id

    def reset(self) -> None:
        """Forget every track."""
        self.tracks.clear()


class TrackBinding:
    """The image track of one camera that is a tag's person, if known.

    Evidence is the radio's: each box used, or offered to bind, carries its squared Mahalanobis
    distance per degree of freedom from the radio-only twin's prediction. A track is bound, and
    stays bound, only while the mean of that over its last `confirm_frames` boxes is within
    `evidence_limit` (0: any box that passed the gates): a person hiding the tag, or walking
    off with its track, sits off the radio's estimate frame after frame. While none is bound, a
    track that was the tag's best box `unbound_frames` times in a row is used where its distance
    is within `unbound_limit` (0: no update before the binding). With appearance (the tracks'
    looks, BoxTracker) a bound track that ended without a successor leaves its look behind for
    LOST_LOOK_S: a track that looks unlike it (UNLIKE_SIMILARITY) is somebody else where the tag
    was lost, and is neither bound nor used, so the binding waits for the tagged person to come
    back. `counts` (shared with the tag's filter, for diagnostics) counts bindings, releases by
    the radio's evidence and by the gates, and boxes refused as maybe hiding the tag or as
    unlike the lost track."""

    def __init__(self, confirm_frames: int, release_misses: int, evidence_limit: float = 0.0,
                 unbound_limit: float = 0.0, counts: Counter[str] | None = None,
                 unbound_frames: int = 2) -> None:
        self.counts = Counter() if counts is None else counts  # events, for diagnostics
        self.confirm_frames = confirm_frames
        self.release_misses = release_misses
        self.evidence_limit = evidence_limit
        self.unbound_limit = unbound_limit
        self.unbound_frames = unbound_frames
        self.track: int | None = None
        self._streak_track: int | None = None
        self._streak = 0
        self._misses = 0
        self._evidence: deque[float] = deque(maxlen=confirm_frames)
        self._contested: set[int] = set()
        self._last_chosen: int | None = None
        self._look: np.ndarray | None = None  # the bound track's appearance template
        self._lost_look: np.ndarray | None = None  # that of a bound track that ended unresolved
        self._lost_at = -np.inf  # when it ended, s

    def allowed(self, tracks: FrameTracks) -> np.ndarray | None:
        """Which boxes of a frame the tag may use (None: every one): the bound track's; while
        unbound, any but the one track left where the tag's bound track met another person and
        fewer boxes came out than went in (the tag may be hidden behind that person) unless
        another such track is in view too."""
        if self._contested:
            self._contested &= tracks.live
        own = self._last_chosen if self.track is None else self.track
        ended_here = tracks.started_where(own) if own is not None else []
        if ended_here and not tracks.successors(own):
            self._contested.update(ended_here)
        if self.track is None and own is not None and own not in tracks.live:
            self._last_chosen = None  # it ended: no later frame starts tracks where it ended
        if self.track is not None and self.track in tracks.live:
            return tracks.id_array == self.track
        in_view = self._contested & tracks.id_set if self._contested else ()
        if len(in_view) != 1:
            return None
        allowed = tracks.id_array != next(iter(in_view))  # alone: not taken
        self.counts["rejected_detections.maybe_hiding_tag"] += int(np.count_nonzero(~allowed))
        return allowed

    @property
    def idle(self) -> bool:
        """Whether a frame without a box for the tag can change nothing (no track bound, none
        being confirmed, none watched: `allowed` would offer every box, `observe` of no box does
        nothing), so that assign_detections skips it: a binding that never saw the tag, or one
        that let its track go."""
        return (self.track is None and self._streak_track is None and self._last_chosen is None
                and not self._contested)

    def observe(self, tracks: FrameTracks, chosen: int | None, radio_distance: float = 0.0
                ) -> bool:
        """Record a frame's outcome: `chosen` the track of the box that passed every check (None:
        none did), `radio_distance` that box's squared Mahalanobis distance per degree of freedom
        from the radio twin. Returns True when the tag may be updated with that box now (bound
        to it). A frame without the bound track's box (its person missed) neither counts nor
        binds."""
        if self.track is not None and self.track not in tracks.live:
            if chosen is not None and chosen in tracks.successors(self.track):
                self.track = chosen  # the people are all in view: the radio tells which is whose
                self.counts["camera_tracks.followed"] += 1
            else:
                lost = self._look
                self._release()
                self._lost_look, self._lost_at = lost, tracks.stamp  # to know the person again
        if self.track is not None:
            self._look = tracks.looks.get(self.track, self._look)
            if self.track not in tracks.ids:
                return False
            elif chosen == self.track:
                self._evidence.append(radio_distance)
                if self._agrees():
                    self._misses = 0
                    return True
                self._release()  # its boxes have left the radio's estimate: someone else's now
                self.counts["camera_tracks.released_by_radio"] += 1
                return False
            else:
                self._misses += 1
                if self._misses >= self.release_misses:
                    self._release()
                    self.counts["camera_tracks.released_by_gates"] += 1
                return False
        if chosen is None:
            self._start_streak(None)
            return False
        resemblance = self._resemblance(tracks, chosen)
        if resemblance is not None and resemblance < UNLIKE_SIMILARITY:
            self.counts["rejected_detections.unlike_lost_track"] += 1
            self._start_streak(None)  # someone else where the tag was lost: not theirs to bind
            return False
        self._last_chosen = chosen
        if chosen != self._streak_track and self._streak_track not in tracks.met.get(chosen, ()):
            self._start_streak(chosen)
        self._streak_track = chosen
        self._streak += 1
        self._evidence.append(radio_distance)
        if self._streak >= self.confirm_frames and self._agrees():
            self.track, self._misses, self._lost_look = chosen, 0, None
            self.counts["camera_tracks.bound"] += 1
            return True
        return (self.unbound_limit > 0.0 and self._streak >= self.unbound_frames
                and radio_distance <= self.unbound_limit)

    def _resemblance(self, tracks: FrameTracks, chosen: int) -> float | None:
        """How like the tag's lost track (ended within LOST_LOOK_S) `chosen` looks; None when
        either look is unknown."""
        if self._lost_look is not None and tracks.stamp - self._lost_at > LOST_LOOK_S:
            self._lost_look = None
        look = tracks.looks.get(chosen)
        return None if self._lost_look is None or look is None else similarity(self._lost_look,
                                                                               look)

    def _agrees(self) -> bool:
        if self.evidence_limit <= 0.0:
            return True
        evidence = self._evidence  # np.mean's sum and division, without its wrapper
        return float(np.add.reduce(np.array(evidence))) / len(evidence) <= self.evidence_limit

    def _start_streak(self, track: int | None) -> None:
        self._streak_track, self._streak = track, 0
        self._evidence.clear()

    def _release(self) -> None:
        self.track, self._misses, self._look, self._lost_look = None, 0, None, None
        self._start_streak(None)

    def reset(self) -> None:
        """Forget the binding."""
        self._release()
        self._contested.clear()
        self._last_chosen = None
