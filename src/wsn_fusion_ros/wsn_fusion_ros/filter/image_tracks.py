"""Association over time: image-space tracks of person boxes, and which track is a tag's person.

A per-frame nearest box is wrong exactly when it hurts: the tagged person is missed for a few
frames (a nearer person hides them) while a neighbour's box sits inside the gate. Boxes are
therefore linked frame to frame into tracks (`BoxTracker`: constant-velocity centre, IoU
matching by scipy's linear_sum_assignment; a box that could continue either of two tracks
starts a new one instead, so where people meet identities are broken, never swapped), and a tag
uses only the boxes of the one track it is bound to (`TrackBinding`): bound after the same track
was its best, unambiguous box in `confirm_frames` frames in a row, released when that track ends
or its box fails the gates in `release_misses` frames in a row. A frame without the bound track's
box gives no camera update, whatever else is in view.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from people_detector.detections import Box

MAX_SHIFT = 0.4  # a box continues a track whose predicted centre is this near, in box heights
MAX_HEIGHT_RATIO = 1.5  # ... and whose height is within this factor
VELOCITY_GAIN = 0.3  # exponential smoothing of a track's centre velocity (box jitter is large)


class FrameTracks(NamedTuple):
    """The track id of each box of a frame, and every track still alive (seen or not)."""

    ids: list[int]
    live: frozenset[int]


@dataclass
class _Track:
    track_id: int
    box: Box
    stamp: float
    velocity: tuple[float, float] = (0.0, 0.0)  # box centre, pixels per second


def shifts(tracks: Sequence[_Track], stamp: float, boxes: Sequence[Box]) -> np.ndarray:
    """How far each box is from each track's predicted box (tracks x boxes): the centre distance
    in the track's box heights (its centre moved on at its velocity to `stamp`), infinite where
    the heights differ by more than a factor MAX_HEIGHT_RATIO."""
    if not tracks or not boxes:
        return np.zeros((len(tracks), len(boxes)))
    predicted = np.array([(t.box.u + t.velocity[0] * (stamp - t.stamp),
                           t.box.v + t.velocity[1] * (stamp - t.stamp), t.box.height)
                          for t in tracks])
    seen = np.array([(b.u, b.v, b.height) for b in boxes])
    height = predicted[:, None, 2]
    ratio = seen[None, :, 2] / height
    distance = np.hypot(seen[None, :, 0] - predicted[:, None, 0],
                        seen[None, :, 1] - predicted[:, None, 1]) / height
    return np.where((1.0 / MAX_HEIGHT_RATIO <= ratio) & (ratio <= MAX_HEIGHT_RATIO), distance,
                    np.inf)


class BoxTracker:
    """Tracks of one camera's boxes; a track not seen for `max_gap_s` seconds ends."""

    def __init__(self, max_gap_s: float) -> None:
        self.max_gap_s = max_gap_s
        self.tracks: dict[int, _Track] = {}
        self._next_id = 1

    def update(self, stamp: float, boxes: Sequence[Box]) -> FrameTracks:
        """Link one frame's boxes to the tracks (new ones for the rest)."""
        self.tracks = {k: t for k, t in self.tracks.items() if stamp - t.stamp <= self.max_gap_s}
        live = list(self.tracks.values())
        cost = shifts(live, stamp, boxes)
        ids: list[int | None] = [None] * len(boxes)
        if live and boxes:
            near_tracks = cost <= MAX_SHIFT
            doubtful = near_tracks.sum(axis=0) > 1  # boxes that could continue two tracks
            for row, column in zip(*linear_sum_assignment(np.minimum(cost, 1e6))):
                if near_tracks[row, column] and not doubtful[column]:
                    ids[column] = live[row].track_id
                    self._continue(live[row], stamp, boxes[column])
        for column, box in enumerate(boxes):
            if ids[column] is None:
                ids[column] = self._start(stamp, box)
        return FrameTracks(ids, frozenset(self.tracks))

    def _continue(self, track: _Track, stamp: float, box: Box) -> None:
        dt = stamp - track.stamp
        if dt > 0.0:
            measured = ((box.u - track.box.u) / dt, (box.v - track.box.v) / dt)
            track.velocity = tuple(old + VELOCITY_GAIN * (new - old)
                                   for old, new in zip(track.velocity, measured))
        track.box, track.stamp = box, stamp

    def _start(self, stamp: float, box: Box) -> int:
        track_id, self._next_id = self._next_id, self._next_id + 1
        self.tracks[track_id] = _Track(track_id, box, stamp)
        return track_id

    def reset(self) -> None:
        """Forget every track."""
        self.tracks.clear()


class TrackBinding:
    """The image track of one camera that is a tag's person, if known."""

    def __init__(self, confirm_frames: int, release_misses: int) -> None:
        self.confirm_frames = confirm_frames
        self.release_misses = release_misses
        self.track: int | None = None
        self._streak_track: int | None = None
        self._streak = 0
        self._misses = 0

    def allowed(self, track_ids: Sequence[int]) -> list[bool]:
        """Which boxes of a frame the tag may use: all while unbound, else the bound track's."""
        return [self.track is None or t == self.track for t in track_ids]

    def observe(self, tracks: FrameTracks, chosen: int | None) -> bool:
        """Record a frame's outcome: `chosen` the track of the box that passed every check (None:
        none did). Returns True when the tag may be updated with that box now (bound to it).
        A frame without the bound track's box (its person missed) neither counts nor binds."""
        if self.track is not None:
            if self.track not in tracks.live:
                self.track = None
            elif self.track not in tracks.ids:
                return False
            elif chosen == self.track:
                self._misses = 0
                return True
            else:
                self._misses += 1
                if self._misses >= self.release_misses:
                    self.track = None
                return False
        if chosen is None:
            self._streak_track, self._streak = None, 0
            return False
        self._streak = self._streak + 1 if chosen == self._streak_track else 1
        self._streak_track = chosen
        if self._streak >= self.confirm_frames:
            self.track, self._misses = chosen, 0
            return True
        return False

    def reset(self) -> None:
        """Forget the binding."""
        self.track, self._streak_track, self._streak, self._misses = None, None, 0, 0
