"""Transceiver emulation core (no rclpy, no serial): epochs from a scenario or a bag, encoded as
frames of a dialect, optionally garbled the way real links garble them.

Garbling models line noise as bytes 0x80..0xFF (framing errors; a newline may fall inside), cut
frames (the rest of the frame lost) and merged frames (a line terminator lost) or, for the binary
dialect, a bad checksum. Noise never forms a frame, so the frames that stay valid are known exactly.
"""
from __future__ import annotations

import math
import random
import re
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from .dwm1001 import encode_dwm1001
from .nlink import FIXED_PART, encode_nlink
from .rtb import encode_rtb

HALLWAY_ANCHORS_M = {"1": (0.0, 2.0, 2.2), "2": (2.5, 6.0, 2.2), "3": (0.0, 10.0, 2.2),
                     "4": (2.5, 14.0, 2.2), "5": (0.0, 18.0, 2.2)}
HALLWAY_LENGTH_M = 20.0
_RSSI_M_DBM = -80.0
_TAG_TOPIC = re.compile(r"(?:^|/)tags/([^/]+)/ranges$")


@dataclass
class Reading:
    """One range of an epoch: anchor address, range in m, quality 0..1 (or None), position if known."""

    anchor_id: str
    range_m: float
    quality: float | None = None
    position: tuple[float, float, float] | None = None


@dataclass
class Epoch:
    """The ranges of one tag measured at one time (seconds)."""

    time_s: float
    tag_id: str
    readings: list[Reading] = field(default_factory=list)


@dataclass
class Frame:
    """Bytes to send, and the readings the driver must publish from them (empty when garbled)."""

    data: bytes
    tag_id: str
    readings: list[Reading]


def hallway_epochs(rate_hz: float = 10.0, tag_id: str = "1", seed: int = 0,
                   sigma_m: float = 0.05) -> Iterator[Epoch]:
    """Endless epochs of a tag walking up and down a 2.5 m x 20 m hallway at 1 m/s, 5 wall anchors."""
    rng = random.Random(seed)
    step = 0
    while True:
        t = step / rate_hz
        phase = (t % (2 * HALLWAY_LENGTH_M)) / HALLWAY_LENGTH_M
        y = 1.0 + (HALLWAY_LENGTH_M - 2.0) * (phase if phase < 1.0 else 2.0 - phase)
        tag = (1.25 + 0.3 * math.sin(t), y, 1.0)
        readings = []
        for anchor_id, anchor in HALLWAY_ANCHORS_M.items():
            distance = math.dist(tag, anchor) + rng.gauss(0.0, sigma_m)
            readings.append(Reading(anchor_id, round(max(distance, 0.0), 2), round(rng.uniform(0.6, 1.0), 2), anchor))
        yield Epoch(t, tag_id, readings)
        step += 1


def bag_epochs(path: Path, tag_prefix: str = "tag_", anchor_prefix: str = "anchor_") -> list[Epoch]:
    """Epochs from the ``tags/<tag_id>/ranges`` sensor_msgs/Range topics of a rosbag2 bag.

    Ranges of one tag with the same header stamp form one epoch; the tag and anchor addresses
    are the ids without ``tag_prefix`` / ``anchor_prefix``. A variance becomes no quality (the
    dialects' own quality figures cannot be recovered from it)."""
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.typesys import Stores, get_typestore

    try:
        return _read_bag(path, tag_prefix, anchor_prefix, AnyReader, get_typestore(Stores.ROS2_JAZZY))
    except AnyReaderError as exc:
        raise ValueError(f"bag '{path}': {exc}") from None


def _read_bag(path: Path, tag_prefix: str, anchor_prefix: str, reader_type, typestore) -> list[Epoch]:
    epochs: dict[tuple[str, int], Epoch] = {}
    with reader_type([Path(path)], default_typestore=typestore) as reader:
        connections = [c for c in reader.connections
                       if c.msgtype == "sensor_msgs/msg/Range" and _TAG_TOPIC.search(c.topic)]
        for connection, _, raw in reader.messages(connections=connections):
            msg = reader.deserialize(raw, connection.msgtype)
            tag = _strip(_TAG_TOPIC.search(connection.topic).group(1), tag_prefix)
            stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            epoch = epochs.setdefault((tag, stamp_ns), Epoch(stamp_ns / 1e9, tag))
            epoch.readings.append(Reading(_strip(msg.header.frame_id, anchor_prefix), float(msg.range)))
    return sorted(epochs.values(), key=lambda e: e.time_s)


def _strip(name: str, prefix: str) -> str:
    return name[len(prefix):] if name.startswith(prefix) else name


def encode_epoch(epoch: Epoch, dialect: str) -> list[Frame]:
    """The frames a transceiver of ``dialect`` sends for one epoch (``ValueError`` for unusable ids)."""
    try:
        if dialect == "rtb":
            return [Frame(encode_rtb(epoch.tag_id, r.anchor_id, r.range_m, r.quality), epoch.tag_id, [r])
                    for r in epoch.readings]
        if dialect == "dwm1001":
            anchors = [(r.anchor_id, r.position or (0.0, 0.0, 0.0), r.range_m) for r in epoch.readings]
            return [Frame(encode_dwm1001(anchors), epoch.tag_id, list(epoch.readings))]
        nodes = [(int(r.anchor_id), r.range_m, *_rssi_pair(r.quality)) for r in epoch.readings]
        return [Frame(encode_nlink(int(epoch.tag_id), nodes, round(epoch.time_s * 1000)), epoch.tag_id,
                      list(epoch.readings))]
    except (ValueError, OverflowError) as exc:
        raise ValueError(f"{dialect} cannot carry tag '{epoch.tag_id}' / anchors "
                         f"{[r.anchor_id for r in epoch.readings]}: {exc}") from None


def _rssi_pair(quality: float | None, los_gap_db: float = 6.0, nlos_gap_db: float = 10.0) -> tuple[float, float]:
    """(fp_rssi, rx_rssi) in dBm whose gap maps back to ``quality`` with the default thresholds."""
    gap_db = nlos_gap_db - (1.0 if quality is None else quality) * (nlos_gap_db - los_gap_db)
    return _RSSI_M_DBM - gap_db, _RSSI_M_DBM


def frames(epochs: Iterable[Epoch], dialect: str) -> Iterator[Frame]:
    """All frames of a sequence of epochs."""
    for epoch in epochs:
        yield from encode_epoch(epoch, dialect)


def noise(rng: random.Random) -> bytes:
    """Line noise: 1..24 bytes 0x80..0xFF, sometimes with a newline inside (never first)."""
    data = bytearray(rng.randrange(0x80, 0x100) for _ in range(rng.randint(1, 24)))
    if len(data) > 1 and rng.random() < 0.3:
        data.insert(rng.randrange(1, len(data)), 0x0A)
    return bytes(data)


def garble(frame: Frame, dialect: str, rng: random.Random) -> Frame:
    """One garbled variant of a frame: noise before it (frame stays valid), cut, merged or bad checksum."""
    kind = rng.choice(("noise", "cut", "merge"))
    data = frame.data
    if kind == "noise":
        return Frame(noise(rng) + data, frame.tag_id, frame.readings)
    if kind == "cut":
        return Frame(data[:rng.randrange(1, _cut_limit(data, dialect))], frame.tag_id, [])
    if dialect == "rtb":  # the block runs into the next one without its [DONE]
        return Frame(data[:data.rindex(b"[DONE]")], frame.tag_id, [])
    if dialect == "dwm1001":
        return Frame(data.rstrip(b"\r\n"), frame.tag_id, [])
    return Frame(data[:-1] + bytes(((data[-1] + 1) & 0xFF,)), frame.tag_id, [])


def _cut_limit(data: bytes, dialect: str) -> int:
    """Cuts end before the bytes that would let the rest of the stream complete the frame."""
    if dialect == "rtb":
        return len(data) - 3  # the closing ']' of [DONE] is lost
    if dialect == "dwm1001":
        return data.rindex(b",") + 1  # at least the last field is lost
    return FIXED_PART - 1  # the node count byte is lost


def garbled(frames_in: Iterable[Frame], dialect: str, fraction: float, seed: int = 0) -> Iterator[Frame]:
    """Frames with ``fraction`` of them garbled."""
    rng = random.Random(seed)
    for frame in frames_in:
        yield garble(frame, dialect, rng) if fraction > 0 and rng.random() < fraction else frame


def expected(frame_list: Sequence[Frame]) -> list[tuple[str, str, float]]:
    """(tag, anchor, range m) of every reading the driver must publish, in order."""
    return [(f.tag_id, r.anchor_id, r.range_m) for f in frame_list for r in f.readings]
