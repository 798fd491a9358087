"""Property tests: valid frames among line noise, cut, merged and corrupted frames, split at random
points, come out of each dialect's parser exactly once and in order, and nothing raises.

The garbling is the emulator's (wsn_ranging_driver.emulation.garble): noise bytes 0x80..0xFF, so
noise itself never forms a frame and the set of frames that must survive is exact. Arbitrary
bytes are checked separately: no exception, only in-limit ranges."""
import random

from hypothesis import given, settings
from hypothesis import strategies as st

from wsn_ranging_driver.config import DIALECTS
from wsn_ranging_driver.dwm1001 import Dwm1001Parser
from wsn_ranging_driver.emulation import Epoch, Reading, encode_epoch, expected, garble
from wsn_ranging_driver.nlink import NlinkParser
from wsn_ranging_driver.rtb import RtbParser

PARSERS = {"rtb": RtbParser, "dwm1001": Dwm1001Parser, "nlink": NlinkParser}

readings = st.builds(Reading,
                     anchor_id=st.integers(1, 255).map(str),
                     range_m=st.integers(0, 99_99).map(lambda cm: cm / 100),
                     quality=st.integers(0, 100).map(lambda q: q / 100),
                     position=st.tuples(*[st.integers(-999, 999).map(lambda c: c / 100)] * 3))
epochs = st.builds(Epoch, time_s=st.just(0.0), tag_id=st.integers(1, 255).map(str),
                   readings=st.lists(readings, min_size=1, max_size=6))


def _split(data: bytes, cuts: list[int]) -> list[bytes]:
    points = sorted({c % (len(data) + 1) for c in cuts} | {0, len(data)})
    return [data[a:b] for a, b in zip(points, points[1:])]


def _run(dialect: str, stream: list, seed: int, cuts: list[int]):
    rng = random.Random(seed)
    frames = []
    for epoch in stream:
        for frame in encode_epoch(epoch, dialect):
            frames.append(garble(frame, dialect, rng) if rng.random() < 0.3 else frame)
    parser = PARSERS[dialect]()
    out = []
    for stamp, chunk in enumerate(_split(b"".join(f.data for f in frames), cuts)):
        out += parser.feed(chunk, stamp)
    want = [(None if dialect == "dwm1001" else t, a, r) for t, a, r in expected(frames)]  # dwm1001 has no tag
    return [(m.tag_id, m.anchor_id, m.range_m) for m in out], want, out


def _check(dialect, stream, seed, cuts):
    got, want, out = _run(dialect, stream, seed, cuts)
    assert got == want
    assert [m.stamp_ns for m in out] == sorted(m.stamp_ns for m in out)


@settings(max_examples=150, deadline=None)
@given(stream=st.lists(epochs, max_size=12), seed=st.integers(0, 2**32), cuts=st.lists(st.integers(0, 10**6), max_size=30))
def test_rtb_every_valid_frame_once_in_order(stream, seed, cuts):
    _check("rtb", stream, seed, cuts)


@settings(max_examples=150, deadline=None)
@given(stream=st.lists(epochs, max_size=12), seed=st.integers(0, 2**32), cuts=st.lists(st.integers(0, 10**6), max_size=30))
def test_dwm1001_every_valid_frame_once_in_order(stream, seed, cuts):
    _check("dwm1001", stream, seed, cuts)


@settings(max_examples=150, deadline=None)
@given(stream=st.lists(epochs, max_size=12), seed=st.integers(0, 2**32), cuts=st.lists(st.integers(0, 10**6), max_size=30))
def test_nlink_every_valid_frame_once_in_order(stream, seed, cuts):
    _check("nlink", stream, seed, cuts)


@settings(max_examples=200, deadline=None)
@given(data=st.binary(max_size=600), cuts=st.lists(st.integers(0, 600), max_size=20),
       dialect=st.sampled_from(DIALECTS))
def test_arbitrary_bytes_never_raise_and_yield_only_valid_ranges(data, cuts, dialect):
    parser = PARSERS[dialect]()
    out = [m for chunk in _split(data, cuts) for m in parser.feed(chunk, 0)]
    assert all(0.0 <= m.range_m <= parser.limits.max_range_m for m in out)
    assert len(parser._buf) <= len(data)
