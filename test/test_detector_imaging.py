"""Image conversion without cv_bridge: encodings round-trip, step and endianness honoured, bad input rejected."""
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import CompressedImage, Image

from people_detector import imaging
from people_detector.detections import Box

RNG = np.random.default_rng(4)
COLOUR = RNG.integers(0, 256, (7, 5, 3), dtype=np.uint8)
GREY = cv2.cvtColor(cv2.cvtColor(COLOUR, cv2.COLOR_BGR2GRAY), cv2.COLOR_GRAY2BGR)


@pytest.mark.parametrize("encoding", ["bgr8", "rgb8", "bgra8", "rgba8"])
def test_colour_encodings_round_trip_through_cdr(encoding):
    msg = Image(**imaging.bgr_to_image_fields(COLOUR, encoding))
    back = deserialize_message(serialize_message(msg), Image)
    assert np.array_equal(imaging.image_to_bgr(back), COLOUR)


def test_rgb8_really_is_red_first():
    fields = imaging.bgr_to_image_fields(COLOUR, "rgb8")
    assert fields["data"][:3] == bytes(COLOUR[0, 0, ::-1])


def test_mono8_round_trips_grey_frames():
    assert np.array_equal(imaging.image_to_bgr(Image(**imaging.bgr_to_image_fields(GREY, "mono8"))), GREY)


@pytest.mark.parametrize("bigendian", [False, True])
def test_mono16_round_trips_grey_frames_in_either_byte_order(bigendian):
    fields = imaging.bgr_to_image_fields(GREY, "mono16", bigendian)
    assert fields["is_bigendian"] is bigendian and fields["step"] == 2 * GREY.shape[1]
    frame = imaging.image_to_bgr(SimpleNamespace(**fields))
    low, high = int(GREY.min()), int(GREY.max())  # mono16 is stretched to the full 8-bit range
    expected = np.round((GREY.astype(float) - low) * 255 / (high - low)).astype(np.uint8)
    assert np.array_equal(frame, expected)


def test_mono16_big_endian_bytes_are_read_big_endian():
    values = np.array([[0, 256, 65535]], dtype=">u2")
    msg = SimpleNamespace(height=1, width=3, encoding="mono16", is_bigendian=True, step=6, data=values.tobytes())
    assert imaging.image_to_bgr(msg)[0, :, 0].tolist() == [0, 1, 255]


@settings(max_examples=30, deadline=None)
@given(width=st.integers(1, 9), height=st.integers(1, 6), pad=st.integers(0, 13),
       encoding=st.sampled_from(sorted(imaging.ENCODINGS)), seed=st.integers(0, 2**16))
def test_row_padding_in_step_is_skipped(width, height, pad, encoding, seed):
    frame = np.random.default_rng(seed).integers(0, 256, (height, width, 3), dtype=np.uint8)
    fields = imaging.bgr_to_image_fields(frame, encoding)
    rows = np.frombuffer(fields["data"], np.uint8).reshape(height, fields["step"])
    padded = np.hstack([rows, np.full((height, pad), 0xAB, np.uint8)])
    tight = imaging.image_to_bgr(SimpleNamespace(**fields))
    loose = imaging.image_to_bgr(SimpleNamespace(**{**fields, "step": fields["step"] + pad, "data": padded.tobytes()}))
    assert np.array_equal(tight, loose)


@pytest.mark.parametrize("fmt", ["jpeg", "png"])
def test_compressed_round_trip(fmt):
    frame = cv2.resize(COLOUR, (64, 48), interpolation=cv2.INTER_NEAREST)
    msg = CompressedImage(format=fmt, data=imaging.bgr_to_compressed(frame, fmt))
    back = imaging.compressed_to_bgr(deserialize_message(serialize_message(msg), CompressedImage))
    error = np.abs(back.astype(int) - frame)
    assert back.shape == frame.shape
    assert error.max() == 0 if fmt == "png" else error.mean() < 15  # jpeg is lossy


def test_image_transport_style_format_string_is_accepted():
    msg = SimpleNamespace(format="rgb8; jpeg compressed bgr8", data=imaging.bgr_to_compressed(COLOUR, "jpeg"))
    assert imaging.compressed_to_bgr(msg).shape == COLOUR.shape


def good_image(**changes):
    return SimpleNamespace(**{**imaging.bgr_to_image_fields(COLOUR, "bgr8"), **changes})


@pytest.mark.parametrize("msg, reason", [
    (good_image(encoding="yuv422"), imaging.UNKNOWN_ENCODING),
    (good_image(encoding="BGR8"), imaging.UNKNOWN_ENCODING),
    (good_image(data=COLOUR.tobytes()[:-1]), imaging.SIZE_MISMATCH),
    (good_image(data=COLOUR.tobytes() + b"\0"), imaging.SIZE_MISMATCH),
    (good_image(step=14, data=COLOUR.tobytes()[:98]), imaging.SIZE_MISMATCH),  # step < width x 3
    (good_image(height=0, width=0, step=0, data=b""), imaging.SIZE_MISMATCH),
])
def test_malformed_images_are_rejected_with_a_reason(msg, reason):
    with pytest.raises(imaging.ImageRejected) as caught:
        imaging.image_to_bgr(msg)
    assert caught.value.reason == reason


@pytest.mark.parametrize("fmt, data, reason", [
    ("jpeg", b"\xff\xd8 certainly not a jpeg", imaging.UNDECODABLE),
    ("png", b"", imaging.UNDECODABLE),
    ("tiff", b"II*\0", imaging.UNKNOWN_ENCODING),
])
def test_bad_compressed_images_are_rejected_with_a_reason(fmt, data, reason):
    with pytest.raises(imaging.ImageRejected) as caught:
        imaging.compressed_to_bgr(SimpleNamespace(format=fmt, data=data))
    assert caught.value.reason == reason


def test_encoder_refuses_unknown_encodings():
    with pytest.raises(ValueError, match="yuv"):
        imaging.bgr_to_image_fields(COLOUR, "yuv422")
    with pytest.raises(ValueError, match="gif"):
        imaging.bgr_to_compressed(COLOUR, "gif")


def test_debug_drawing_marks_the_box_and_leaves_the_input_alone():
    frame = np.zeros((100, 100, 3), np.uint8)
    drawn = imaging.draw_boxes(frame, [Box.from_corner(20, 30, 40, 50, 0.5)])
    assert frame.max() == 0
    assert tuple(drawn[30, 40]) == (0, 255, 0) and drawn[55, 40].max() == 0  # edge drawn, inside empty


def test_boxes_far_off_the_frame_or_no_boxes_are_not_drawn_instead_of_raising():
    """OpenCV takes int32 pixels: a box at 1e30 px (finite, so a valid box) or a NaN one raised
    in the debug image's callback."""
    frame = np.zeros((100, 100, 3), np.uint8)
    far = [Box(1e30, 10.0, 5.0, 5.0), Box(10.0, 10.0, 1e12, 1e12), Box(3e9, 10.0, 5.0, 5.0),
           Box(float("nan"), 10.0, 5.0, 5.0), Box(50.0, 50.0, 0.0, 0.0)]
    drawn = imaging.draw_boxes(frame, [*far, Box.from_corner(20, 30, 40, 50, 0.5)])
    assert np.array_equal(drawn, imaging.draw_boxes(frame, [Box.from_corner(20, 30, 40, 50, 0.5)]))
    assert imaging.drawable(12.4, -3.6) == (12, -4) and imaging.drawable(float("nan"), 0.0) is None
