"""Nooploop LinkTrack NodeFrame2 binary dialect: incremental parser and frame encoder.

Layout (facts from the public nooploop-dev/nlink_unpack sources): header byte 0x55, function
mark 0x04, uint16 little-endian total frame length, then role, id, system time and the tag's own
position/velocity/IMU block up to a fixed part of 119 bytes whose last byte is the node count;
then per node 13 bytes: role, id, distance int24 little-endian in mm, fp_rssi and rx_rssi as
uint8 (dBm = value / -2), uint32 system time, 2 reserved bytes; last the additive 8-bit checksum
of all previous bytes. The frame's id is the tag, the node ids are the anchors.

Quality: the gap rx_rssi - fp_rssi is small in line of sight and large when the first path is
weak (the LOS/NLOS heuristic of Decawave's APS006): a gap at or below ``los_gap_db`` maps to 1,
at or above ``nlos_gap_db`` to 0, linearly in between.
"""
from __future__ import annotations

import struct
from collections.abc import Sequence

from .measurement import Measurement, RangeLimits, StreamParser

HEADER = b"\x55\x04"
FIXED_PART = 119
NODE_SIZE = 13
MAX_NODES = 255
_MIN_LENGTH = FIXED_PART + 1
_MAX_LENGTH = FIXED_PART + MAX_NODES * NODE_SIZE + 1
_MAX_ROLE = 6
_LENGTH = struct.Struct("<H")


class NlinkParser(StreamParser):
    """Incremental parser of LinkTrack NodeFrame2 frames with resynchronisation."""

    def __init__(self, limits: RangeLimits | None = None, los_gap_db: float = 6.0,
                 nlos_gap_db: float = 10.0) -> None:
        super().__init__(limits)
        self.los_gap_db = los_gap_db
        self.nlos_gap_db = nlos_gap_db

    def _parse(self, out: list[Measurement]) -> int:
        buf = self._buf
        pos = 0
        while True:
            start = buf.find(HEADER, pos)
            if start < 0:
                keep = 1 if buf.endswith(HEADER[:1]) else 0
                return self._skip_to(pos, max(pos, len(buf) - keep))
            self._skip_to(pos, start)
            if len(buf) < start + 4:
                return start
            length = _announced_length(buf, start)
            if length and start + length > len(buf):
                if len(buf) >= start + FIXED_PART and not _header_ok(buf, start, length):
                    pos = self._skip_to(start, start + 1)
                    continue
                later = _next_valid(buf, start + 1, len(buf))
                if later < 0:
                    return start
                self.skipped["truncated"] += 1
                pos = self._skip_to(start, later)
            elif length and _header_ok(buf, start, length):
                pos = self._frame(start, length, out)
            else:
                pos = self._skip_to(start, start + 1)

    def _frame(self, start: int, length: int, out: list[Measurement]) -> int:
        """Handle a complete candidate frame; return the buffer index to continue from."""
        buf = self._buf
        inner = _next_valid(buf, start + 1, start + length)
        if inner >= 0:
            self.skipped["truncated"] += 1
            return self._skip_to(start, inner)
        if not _checksum_ok(buf, start, length):
            self.skipped["bad_checksum"] += 1
            return self._skip_to(start, start + 1)
        self.frames += 1
        stamp = self._stamp_at(start)
        tag_id = str(buf[start + 5])
        for node in range(start + FIXED_PART, start + length - 1, NODE_SIZE):
            self._node(buf, node, tag_id, stamp, out)
        return start + length

    def _node(self, buf: bytearray, node: int, tag_id: str, stamp: int,
              out: list[Measurement]) -> None:
        range_m = int.from_bytes(buf[node + 2:node + 5], "little", signed=True) / 1000.0
        if self._accept(range_m):
            gap_db = (buf[node + 6] - buf[node + 5]) / -2.0
            out.append(Measurement(tag_id, str(buf[node + 1]), range_m, self._quality(gap_db), stamp))

    def _quality(self, gap_db: float) -> float:
        span = self.nlos_gap_db - self.los_gap_db
        return min(1.0, max(0.0, (self.nlos_gap_db - gap_db) / span))

    def _skip_to(self, pos: int, end: int) -> int:
        if end > pos:
            self.skipped["garbage_bytes"] += end - pos
        return end


def _header_ok(buf: bytearray, start: int, length: int) -> bool:
    """Whether the fixed part at ``start`` agrees with the announced length (node count, role)."""
    count = buf[start + FIXED_PART - 1]
    return length == FIXED_PART + count * NODE_SIZE + 1 and buf[start + 4] <= _MAX_ROLE


def _announced_length(buf: bytearray, start: int) -> int:
    """The total frame length a header announces, or 0 when no NodeFrame2 can have it."""
    (length,) = _LENGTH.unpack_from(buf, start + 2)
    if length < _MIN_LENGTH or length > _MAX_LENGTH or (length - _MIN_LENGTH) % NODE_SIZE:
        return 0
    return length


def _checksum_ok(buf: bytearray, start: int, length: int) -> bool:
    return sum(buf[start:start + length - 1]) & 0xFF == buf[start + length - 1]


def _next_valid(buf: bytearray, pos: int, end: int) -> int:
    """Index of the first complete, checksum-valid frame starting in ``buf[pos:end]``, else -1."""
    while True:
        start = buf.find(HEADER, pos, end)
        if start < 0:
            return -1
        length = _announced_length(buf, start) if len(buf) >= start + 4 else 0
        if (length and start + length <= len(buf) and _header_ok(buf, start, length)
                and _checksum_ok(buf, start, length)):
            return start
        pos = start + 1


def encode_nlink(tag_id: int, nodes: Sequence[tuple[int, float, float, float]],
                 system_time_ms: int = 0) -> bytes:
    """One NodeFrame2 from (anchor id, range m, fp_rssi dBm, rx_rssi dBm) tuples."""
    frame = bytearray(FIXED_PART)
    frame[0:2] = HEADER
    frame[2:4] = _LENGTH.pack(FIXED_PART + len(nodes) * NODE_SIZE + 1)
    frame[4] = 2  # role: tag
    frame[5] = tag_id
    frame[6:10] = struct.pack("<I", system_time_ms & 0xFFFFFFFF)
    frame[FIXED_PART - 1] = len(nodes)
    for anchor_id, range_m, fp_rssi, rx_rssi in nodes:
        frame += bytes((1, anchor_id))
        frame += round(range_m * 1000.0).to_bytes(3, "little", signed=True)
        frame += bytes((_rssi_byte(fp_rssi), _rssi_byte(rx_rssi)))
        frame += struct.pack("<I", system_time_ms & 0xFFFFFFFF) + b"\x00\x00"
    frame.append(sum(frame) & 0xFF)
    return bytes(frame)


def _rssi_byte(dbm: float) -> int:
    return min(255, max(0, round(dbm * -2.0)))
