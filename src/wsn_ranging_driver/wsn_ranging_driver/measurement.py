"""Measurements, range limits and the incremental-parser base shared by all dialects (no rclpy)."""
from __future__ import annotations

import math
from bisect import bisect_right
from collections import Counter
from dataclasses import dataclass


@dataclass(slots=True)
class Measurement:
    """One range from a tag to an anchor, as a dialect reports it.

    ``tag_id`` is the tag's device address (``None`` where the dialect does not carry it),
    ``quality`` is normalised to 0..1 (1 = best; ``None`` where the dialect has no figure),
    ``stamp_ns`` is the host time the chunk holding the frame's first byte was read, and
    ``anchor_position`` is (x, y, z) in metres where the dialect reports it.
    """

    tag_id: str | None
    anchor_id: str
    range_m: float
    quality: float | None
    stamp_ns: int
    anchor_position: tuple[float, float, float] | None = None


@dataclass(frozen=True, slots=True)
class RangeLimits:
    """Accepted measurement interval in metres; anything outside is rejected with a reason."""

    min_range_m: float = 0.0
    max_range_m: float = 1000.0

    def reject_reason(self, range_m: float) -> str | None:
        """The skip reason for an invalid range, or ``None`` when it is acceptable."""
        if not math.isfinite(range_m):
            return "not_finite"
        if range_m < 0.0:
            return "negative"
        if range_m < self.min_range_m:
            return "below_min_range"
        if range_m > self.max_range_m:
            return "above_max_range"
        return None


def hex_address(text: bytes | str) -> str:
    """A device address in hex digits, normalised: lower case, no leading zeros (``0x000A`` -> ``a``)."""
    return format(int(text, 16), "x")


class StreamParser:
    """Base of the incremental parsers: a byte buffer, receive stamps and counted skip reasons.

    ``feed(data, stamp_ns)`` may be called with any split of the stream; a frame is parsed once
    all of its bytes arrived. Subclasses implement ``_parse(out)``: consume complete frames from
    ``self._buf``, append measurements to ``out`` and return how many bytes were consumed.
    """

    max_buffer = 1 << 16

    def __init__(self, limits: RangeLimits | None = None) -> None:
        self.limits = limits or RangeLimits()
        self.skipped: Counter[str] = Counter()
        self.frames = 0
        self._buf = bytearray()
        self._base = 0
        self._trail_offsets: list[int] = []
        self._trail_stamps: list[int] = []
        self._chunk_offset = 0
        self._chunk_stamp = 0

    def feed(self, data: bytes, stamp_ns: int) -> list[Measurement]:
        """Add received bytes (read at host time ``stamp_ns``); return the completed measurements."""
        self._chunk_offset = self._base + len(self._buf)
        self._chunk_stamp = stamp_ns
        self._trail_offsets.append(self._chunk_offset)
        self._trail_stamps.append(stamp_ns)
        self._buf += data
        out: list[Measurement] = []
        consumed = self._parse(out)
        if len(self._buf) - consumed > self.max_buffer:
            self.skipped["overflow_bytes"] += len(self._buf) - consumed
            consumed = len(self._buf)
        self._consume(consumed)
        return out

    def _parse(self, out: list[Measurement]) -> int:
        raise NotImplementedError

    def _stamp_at(self, offset: int) -> int:
        """Receive stamp of the byte at buffer index ``offset``."""
        position = self._base + offset
        if position >= self._chunk_offset:
            return self._chunk_stamp
        return self._trail_stamps[bisect_right(self._trail_offsets, position) - 1]

    def _accept(self, range_m: float) -> bool:
        """Check a range against the limits, counting the reason when it is rejected."""
        reason = self.limits.reject_reason(range_m)
        if reason is None:
            return True
        self.skipped[reason] += 1
        return False

    def _consume(self, count: int) -> None:
        if count:
            del self._buf[:count]
            self._base += count
        keep = bisect_right(self._trail_offsets, self._base) - 1
        if keep > 0:
            del self._trail_offsets[:keep]
            del self._trail_stamps[:keep]


class LineParser(StreamParser):
    """Base for line-oriented ASCII dialects: hands complete lines to ``_line``."""

    def _parse(self, out: list[Measurement]) -> int:
        buf = self._buf
        end = buf.rfind(b"\n")
        if end < 0:
            return 0
        start = 0
        for line in bytes(buf[:end]).split(b"\n"):
            self._line(line, start, out)
            start += len(line) + 1
        return end + 1

    def _line(self, line: bytes, offset: int, out: list[Measurement]) -> None:
        raise NotImplementedError
