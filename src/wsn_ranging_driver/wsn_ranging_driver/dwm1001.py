"""Decawave/Qorvo DWM1001 tag shell ``lec`` CSV dialect: incremental parser and line encoder.

One line per ranging epoch: ``DIST,<n>,AN0,<id_hex4>,<x>,<y>,<z>,<dist>,AN1,...`` and an
optional ``POS,<x>,<y>,<z>,<qf>`` tail (metres). The lines carry anchor positions but no tag id
(the driver's ``tag_id`` parameter names the tag) and no per-range quality. At high update rates
the module emits garbled or merged lines: the parser reads from the last ``DIST,`` of a line and
rejects the line unless its anchor count and fields are consistent.
"""
from __future__ import annotations

import math
import re
from collections.abc import Sequence

from .measurement import LineParser, Measurement, hex_address

_ANCHOR_FIELDS = 6  # ANi, id, x, y, z, dist
_POS_FIELDS = 5  # POS, x, y, z, qf
_ANCHOR_ID = re.compile(rb"[0-9A-Fa-f]{4}")


class Dwm1001Parser(LineParser):
    """Incremental parser of DWM1001 ``lec`` lines."""

    def _line(self, line: bytes, offset: int, out: list[Measurement]) -> None:
        cut = line.rfind(b"DIST,")
        if cut < 0:
            if line.strip():
                self.skipped["garbage_line"] += 1
            return
        if cut > 0:
            self.skipped["merged_garbage"] += 1
        fields = line[cut:].rstrip().split(b",")
        anchors = self._anchors(fields)
        if anchors is None:
            self.skipped["malformed"] += 1
            return
        self.frames += 1
        stamp = self._stamp_at(offset + cut)
        for anchor_id, position, range_m in anchors:
            if self._accept(range_m):
                out.append(Measurement(None, anchor_id, range_m, None, stamp, position))

    @staticmethod
    def _anchors(fields: list[bytes]) -> list[tuple[str, tuple[float, float, float] | None, float]] | None:
        """The (anchor id, position, range) triples of a split line, or ``None`` if malformed."""
        try:
            count = int(fields[1])
        except (IndexError, ValueError):
            return None
        body = 2 + count * _ANCHOR_FIELDS
        if count < 1 or len(fields) not in (body, body + _POS_FIELDS):
            return None
        if len(fields) > body and (fields[body] != b"POS" or not _numbers(fields[body + 1:])):
            return None
        anchors = []
        for i in range(count):
            tag, anchor, x, y, z, dist = fields[2 + i * _ANCHOR_FIELDS:2 + (i + 1) * _ANCHOR_FIELDS]
            numbers = _numbers((x, y, z, dist))
            if tag != b"AN%d" % i or _ANCHOR_ID.fullmatch(anchor) is None or numbers is None:
                return None
            anchor_id = hex_address(anchor)
            position = (numbers[0], numbers[1], numbers[2])
            anchors.append((anchor_id, position if all(map(math.isfinite, position)) else None,
                            numbers[3]))
        return anchors


def _numbers(fields: Sequence[bytes]) -> list[float] | None:
    """Decimal fields as floats (``nan``/``inf`` kept, for the range check), ``None`` if any is not a number."""
    try:
        return [float(f) for f in fields]
    except ValueError:
        return None


def encode_dwm1001(anchors: Sequence[tuple[str, tuple[float, float, float], float]],
                   position: tuple[float, float, float, int] | None = None) -> bytes:
    """One ``lec`` line from (anchor id hex, (x, y, z) m, range m) triples and an optional POS."""
    parts = [f"DIST,{len(anchors)}"]
    for i, (anchor_id, (x, y, z), range_m) in enumerate(anchors):
        parts.append(f"AN{i},{int(anchor_id, 16):04X},{x:.2f},{y:.2f},{z:.2f},{range_m:.2f}")
    if position is not None:
        x, y, z, qf = position
        parts.append(f"POS,{x:.2f},{y:.2f},{z:.2f},{qf}")
    return (",".join(parts) + "\r\n").encode()

