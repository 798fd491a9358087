"""Whose each simulated box is: the identity CSV written beside a simulated bag (not in it).

Header `t,frame_id,u,v,person`, one row per box of every detections frame, in the bag's order:
`t` the frame's header stamp (s, the float that `bagio.stamp_seconds` reads back), `frame_id`
the camera optical frame id, `u`, `v` the box centre (px) as the detections cloud carries it
(float32-rounded), `person` the tag id of a tagged person's box, `person_<k>` of an untagged
person, `merged:<a>+<b>` of one box over several people, `false_positive` of clutter. Floats are
written with `repr`, so reading them back gives the same values: (t, frame_id, u, v) of a decoded
box looks its row up exactly.
"""
from __future__ import annotations

import csv
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from people_detector.detections import Box

from .simulation import FALSE_POSITIVE

HEADER = ("t", "frame_id", "u", "v", "person")
IdentityKey = tuple[float, str, float, float]
IdentityRow = tuple[float, str, float, float, str]


def identity_rows(frames: Sequence[tuple[float, Sequence[Box], str]],
                  identities: Sequence[Sequence[str]]) -> list[IdentityRow]:
    """Rows of a simulated run: its frames (stamp, boxes, frame id) and each box's person."""
    return [(float(stamp), frame_id, _float32(box.u), _float32(box.v), person)
            for (stamp, boxes, frame_id), people in zip(frames, identities, strict=True)
            for box, person in zip(boxes, people, strict=True)]


def write_identity(path: str | Path, rows: Iterable[IdentityRow]) -> None:
    """Write identity rows as CSV (header `t,frame_id,u,v,person`)."""
    with open(path, "w", newline="") as out:
        writer = csv.writer(out)
        writer.writerow(HEADER)
        writer.writerows((repr(t), frame_id, repr(u), repr(v), person)
                         for t, frame_id, u, v, person in rows)


def read_identity(path: str | Path) -> dict[IdentityKey, str]:
    """{(t, frame_id, u, v): person} of an identity CSV; raises ValueError on a bad file."""
    with open(path, newline="") as source:
        reader = csv.reader(source)
        if tuple(next(reader, ())) != HEADER:
            raise ValueError(f"{path}: not an identity CSV (header {','.join(HEADER)})")
        return {(float(t), frame_id, float(u), float(v)): person
                for t, frame_id, u, v, person in reader}


def people_in(person: str) -> tuple[str, ...]:
    """The people one box is of, by its identity label: one, several for a merged box, none for
    clutter."""
    if person == FALSE_POSITIVE:
        return ()
    return tuple(person.removeprefix("merged:").split("+"))


def _float32(value: float) -> float:
    """The value as a float32 field of the detections cloud carries it."""
    return float(np.float32(value))
