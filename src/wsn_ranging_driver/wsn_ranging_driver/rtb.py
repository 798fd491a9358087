"""Atmel Ranging Toolbox (RTB, AT86RF233) ASCII dialect: incremental parser and frame encoder.

A measurement block is ``[RESULT] <distance_cm> <dqf_percent> 0x<initiator> 0x<reflector>``,
optionally followed by per-antenna-pair lines ``[PAIR_NO_<i>] <distance_cm> <dqf>``, and closed
by ``[DONE]``. A failed ranging prints ``[ERROR] -1 0 0x<init> 0x<refl> 0x<status>`` and
``[DONE]``. The initiator is the tag, the reflector the anchor. The firmware's human-readable
lines (``RTB_SUCCESS``, ``Distance = 734 cm``, ``DQF = 87 %``, ``Dist: ... | DQF: ...``) are
counted as ``info_line`` and carry no measurement. A block is published when its ``[DONE]``
arrives; its stamp is the receive time of the ``[RESULT]`` line's first byte.
"""
from __future__ import annotations

import re

from .measurement import LineParser, Measurement, RangeLimits, hex_address

_HEX = rb"0x([0-9A-Fa-f]{1,4})"
_RESULT = re.compile(rb"\[RESULT\][ \t]+(-?\d{1,6})[ \t]+(\d{1,3})[ \t]+" + _HEX + rb"[ \t]+" + _HEX)
_PAIR = re.compile(rb"\[PAIR_NO_\d{1,3}\][ \t]+-?\d{1,6}[ \t]+\d{1,3}")
_ERROR = re.compile(rb"\[ERROR\][ \t]+-?\d+[ \t]+\d+[ \t]+" + _HEX + rb"[ \t]+" + _HEX + rb"[ \t]+0x[0-9A-Fa-f]{1,4}")
_INFO = re.compile(rb"RTB_[A-Z_]+|Distance[ \t]*=.*|DQF[ \t]*=.*|Dist:.*\|[ \t]*DQF:.*")
_ABSORB = object()  # the rest of a block that was already counted (error or rejected value)


class RtbParser(LineParser):
    """Incremental parser of the RTB ASCII output."""

    def __init__(self, limits: RangeLimits | None = None) -> None:
        super().__init__(limits)
        self._pending: Measurement | object | None = None

    def _line(self, line: bytes, offset: int, out: list[Measurement]) -> None:
        cut = line.find(b"[")
        if cut == 0 and line.find(b"[", 1) < 0:
            self._segment(line.rstrip(), offset, out)
            return
        if cut < 0:
            self._segment(line.strip(), offset, out)
            return
        if line[:cut].strip():
            self.skipped["merged_garbage"] += 1
        for segment in line[cut + 1:].split(b"["):  # several tags on a line: line ends were lost
            self._segment(b"[" + segment.rstrip(), offset + cut, out)
            cut += len(segment) + 1

    def _segment(self, line: bytes, offset: int, out: list[Measurement]) -> None:
        if line.startswith(b"[RESULT]"):
            self._result(line, offset)
        elif line == b"[DONE]":
            self._done(out)
        elif line.startswith(b"[PAIR_NO_"):
            self._pair(line)
        elif line.startswith(b"[ERROR]"):
            self._error(line)
        elif _INFO.fullmatch(line):
            self.skipped["info_line"] += 1
        elif line:
            self.skipped["garbage_line"] += 1

    def _open_block(self) -> None:
        if self._pending is not None:
            self.skipped["truncated"] += 1
            self._pending = None

    def _result(self, line: bytes, offset: int) -> None:
        self._open_block()
        match = _RESULT.fullmatch(line)
        if match is None:
            self.skipped["malformed"] += 1
            return
        distance_cm, dqf, initiator, reflector = match.groups()
        range_m = int(distance_cm) / 100.0
        quality = int(dqf)
        if quality > 100:
            self.skipped["bad_quality"] += 1
            self._pending = _ABSORB
        elif self._accept(range_m):
            self._pending = Measurement(hex_address(initiator), hex_address(reflector), range_m,
                                        quality / 100.0, self._stamp_at(offset))
        else:
            self._pending = _ABSORB

    def _pair(self, line: bytes) -> None:
        if self._pending is None:
            self.skipped["orphan_line"] += 1
        elif _PAIR.fullmatch(line) is None:
            self.skipped["malformed"] += 1
            self._pending = None

    def _error(self, line: bytes) -> None:
        self._open_block()
        self.skipped["device_error" if _ERROR.fullmatch(line) else "malformed"] += 1
        self._pending = _ABSORB

    def _done(self, out: list[Measurement]) -> None:
        pending, self._pending = self._pending, None
        if pending is None:
            self.skipped["orphan_line"] += 1
        elif pending is not _ABSORB:
            self.frames += 1
            out.append(pending)


def encode_rtb(tag_id: str, anchor_id: str, range_m: float, quality: float | None,
               pairs: int = 0) -> bytes:
    """One RTB measurement block (``quality`` 0..1 becomes the DQF percent; ``None`` -> 100)."""
    distance_cm = round(range_m * 100.0)
    dqf = 100 if quality is None else round(quality * 100.0)
    lines = [f"[RESULT] {distance_cm} {dqf} 0x{int(tag_id, 16):04X} 0x{int(anchor_id, 16):04X}"]
    lines += [f"[PAIR_NO_{i}] {distance_cm} {dqf}" for i in range(pairs)]
    lines.append("[DONE]")
    return ("\r\n".join(lines) + "\r\n").encode()
