"""Unit tests of the wsn_ranging_driver dialect parsers (pure Python, no ROS)."""
import math

import pytest

from wsn_ranging_driver.dwm1001 import Dwm1001Parser, encode_dwm1001
from wsn_ranging_driver.measurement import RangeLimits
from wsn_ranging_driver.nlink import FIXED_PART, NlinkParser, encode_nlink
from wsn_ranging_driver.rtb import RtbParser, encode_rtb

RTB_BLOCK = b"[RESULT] 734 87 0x0001 0x000A\r\n[PAIR_NO_0] 731 90\r\n[PAIR_NO_1] 738 84\r\n[DONE]\r\n"
DWM_LINE = (b"DIST,2,AN0,1151,5.00,8.00,2.25,6.44,AN1,0CA8,0.00,8.00,2.25,6.50,"
            b"POS,2.55,2.01,1.71,98\r\n")


def test_rtb_block_gives_tag_anchor_range_and_dqf():
    parser = RtbParser()
    [m] = parser.feed(RTB_BLOCK, 42)
    assert (m.tag_id, m.anchor_id, m.range_m, m.quality, m.stamp_ns) == ("1", "a", 7.34, 0.87, 42)
    assert m.anchor_position is None
    assert parser.frames == 1 and not parser.skipped


def test_rtb_error_blocks_and_human_readable_lines_are_counted_not_measured():
    text = (b"RTB_SUCCESS\r\nDistance = 734 cm\r\nDQF = 87 %\r\nDist: 734 cm | DQF: 87 %\r\n"
            b"[ERROR] -1 0 0x0001 0x0002 0x0003\r\n[DONE]\r\n")
    parser = RtbParser()
    assert parser.feed(text, 0) == []
    assert parser.skipped == {"info_line": 4, "device_error": 1}


def test_rtb_block_without_done_is_truncated_and_next_block_survives():
    parser = RtbParser()
    out = parser.feed(b"[RESULT] 100 50 0x1 0x2\r\n" + RTB_BLOCK, 0)
    assert [m.range_m for m in out] == [7.34]
    assert parser.skipped["truncated"] == 1


def test_rtb_tags_merged_on_one_line_are_still_parsed():
    parser = RtbParser()
    [m] = parser.feed(b"\xff\xfe[RESULT] 250 99 0x0003 0x0004[DONE]\r\n", 0)
    assert (m.tag_id, m.anchor_id, m.range_m) == ("3", "4", 2.5)
    assert parser.skipped["merged_garbage"] == 1


@pytest.mark.parametrize("block, reason", [
    (b"[RESULT] -5 80 0x1 0x2\r\n[DONE]\r\n", "negative"),
    (b"[RESULT] 20000 80 0x1 0x2\r\n[DONE]\r\n", "above_max_range"),
    (b"[RESULT] 10 80 0x1 0x2\r\n[DONE]\r\n", "below_min_range"),
    (b"[RESULT] 500 180 0x1 0x2\r\n[DONE]\r\n", "bad_quality"),
    (b"[RESULT] 5x0 80 0x1 0x2\r\n[DONE]\r\n", "malformed"),
])
def test_rtb_invalid_numbers_are_rejected_with_a_reason(block, reason):
    parser = RtbParser(RangeLimits(0.2, 100.0))
    assert parser.feed(block, 0) == []
    assert parser.skipped[reason] == 1


def test_stamp_is_the_read_time_of_the_frames_first_byte():
    parser = RtbParser()
    data = b"noise\r\n" + RTB_BLOCK + RTB_BLOCK
    first, second = len(b"noise\r\n") + 3, len(b"noise\r\n") + len(RTB_BLOCK) + 3
    out = parser.feed(data[:first], 10) + parser.feed(data[first:second], 20) + parser.feed(data[second:], 30)
    assert [m.stamp_ns for m in out] == [10, 20]


def test_dwm1001_line_gives_ranges_and_anchor_positions():
    parser = Dwm1001Parser()
    out = parser.feed(DWM_LINE, 7)
    assert [(m.tag_id, m.anchor_id, m.range_m, m.quality) for m in out] == [
        (None, "1151", 6.44, None), (None, "ca8", 6.5, None)]
    assert out[0].anchor_position == (5.0, 8.0, 2.25)
    assert parser.frames == 1


def test_dwm1001_without_pos_and_merged_lines():
    plain = encode_dwm1001([("0001", (1.0, 2.0, 3.0), 4.25)])
    parser = Dwm1001Parser()
    out = parser.feed(b"DIST,2,AN0,1151,5.00,8." + plain + DWM_LINE[:30] + DWM_LINE, 0)
    assert [m.range_m for m in out] == [4.25, 6.44, 6.5]
    assert parser.skipped["merged_garbage"] == 2


@pytest.mark.parametrize("line, reason", [
    (b"DIST,1,AN0,0001,1.00,2.00,3.00,nan\r\n", "not_finite"),
    (b"DIST,1,AN0,0001,1.00,2.00,3.00,-1.20\r\n", "negative"),
    (b"DIST,2,AN0,0001,1.00,2.00,3.00,1.20\r\n", "malformed"),
    (b"DIST,1,AN0,00G1,1.00,2.00,3.00,1.20\r\n", "malformed"),
    (b"DIST,1,AN0,0001,1.00,2.00,3.00,1.20,POS,1,2\r\n", "malformed"),
    (b"hello\r\n", "garbage_line"),
])
def test_dwm1001_invalid_lines_are_rejected_with_a_reason(line, reason):
    parser = Dwm1001Parser()
    assert parser.feed(line, 0) == []
    assert parser.skipped[reason] == 1


def test_nlink_frame_layout_and_decoding():
    frame = encode_nlink(7, [(3, 7.342, -82.0, -78.0), (4, 12.5, -90.0, -78.0)])
    assert frame[:2] == b"\x55\x04" and int.from_bytes(frame[2:4], "little") == len(frame)
    assert len(frame) == FIXED_PART + 2 * 13 + 1 and sum(frame[:-1]) & 0xFF == frame[-1]
    parser = NlinkParser()
    out = parser.feed(frame, 5)
    assert [(m.tag_id, m.anchor_id, m.range_m) for m in out] == [("7", "3", 7.342), ("7", "4", 12.5)]
    assert out[0].quality == 1.0 and out[1].quality == 0.0  # 4 dB gap: LOS; 12 dB gap: NLOS


def test_nlink_quality_is_linear_between_los_and_nlos_gaps():
    [m] = NlinkParser().feed(encode_nlink(1, [(2, 3.0, -86.0, -78.0)]), 0)
    assert math.isclose(m.quality, 0.5)


def test_nlink_bad_checksum_and_garbage_resync():
    good = encode_nlink(1, [(2, 3.0, -80.0, -78.0)])
    bad = good[:-1] + bytes(((good[-1] + 1) & 0xFF,))
    parser = NlinkParser()
    out = parser.feed(b"\x55\x04\x99" + bad + good[:60], 0) + parser.feed(good[60:] + good, 1)
    assert [m.stamp_ns for m in out] == [0, 1]
    assert parser.skipped["bad_checksum"] == 1 and parser.skipped["garbage_bytes"] > 0


@pytest.mark.parametrize("cut", [100, 130])
def test_nlink_truncated_frame_followed_by_a_frame(cut):
    good = encode_nlink(1, [(2, 3.0, -80.0, -78.0)] * 3)
    parser = NlinkParser()
    out = parser.feed(good[:cut] + good, 0)
    assert len(out) == 3 and parser.frames == 1
    assert parser.skipped["garbage_bytes"] == cut
    # past the node count byte, the cut frame is recognised by the valid frame starting inside it
    assert parser.skipped["truncated"] == (1 if cut > FIXED_PART else 0)


def test_nlink_negative_distance_rejected():
    parser = NlinkParser()
    assert parser.feed(encode_nlink(1, [(2, -0.5, -80.0, -78.0)]), 0) == []
    assert parser.skipped["negative"] == 1


def test_encoders_round_trip_through_the_parsers():
    assert RtbParser().feed(encode_rtb("1a", "2", 3.21, 0.5, pairs=2), 0)[0].range_m == 3.21
    assert Dwm1001Parser().feed(encode_dwm1001([("2", (0, 0, 0), 9.99)], (1, 2, 3, 50)), 0)[0].anchor_id == "2"
