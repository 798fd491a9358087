"""sensor_msgs/Image and CompressedImage <-> BGR numpy frames, without cv_bridge. No ROS imports.

The functions read message attributes only (`height`, `width`, `encoding`, `is_bigendian`,
`step`, `data`; `format`, `data`), so they serve rclpy and rosbags messages alike. A message
that cannot be a valid image raises `ImageRejected` with a short `reason` that callers count.
"""
from __future__ import annotations

from typing import Any

import cv2
import numpy as np

# encoding -> (channels, numpy dtype, OpenCV conversion to BGR or None)
ENCODINGS: dict[str, tuple[int, type, Any]] = {
    "bgr8": (3, np.uint8, None),
    "rgb8": (3, np.uint8, cv2.COLOR_RGB2BGR),
    "bgra8": (4, np.uint8, cv2.COLOR_BGRA2BGR),
    "rgba8": (4, np.uint8, cv2.COLOR_RGBA2BGR),
    "mono8": (1, np.uint8, cv2.COLOR_GRAY2BGR),
    "mono16": (1, np.uint16, cv2.COLOR_GRAY2BGR),
}
_FROM_BGR = {"rgb8": cv2.COLOR_BGR2RGB, "bgra8": cv2.COLOR_BGR2BGRA, "rgba8": cv2.COLOR_BGR2RGBA,
             "mono8": cv2.COLOR_BGR2GRAY, "mono16": cv2.COLOR_BGR2GRAY}
COMPRESSED_FORMATS = {"jpeg": ".jpg", "png": ".png"}

UNKNOWN_ENCODING = "unknown_encoding"
SIZE_MISMATCH = "size_mismatch"
UNDECODABLE = "undecodable"


class ImageRejected(ValueError):
    """A message that is not a usable image; `reason` is one of the module's reason constants."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


def image_to_bgr(msg: Any) -> np.ndarray:
    """BGR uint8 frame (height x width x 3) of a sensor_msgs/Image; raises ImageRejected.

    mono16 frames are stretched to the full 8-bit range per frame (HOG ignores global contrast).
    """
    if msg.encoding not in ENCODINGS:
        raise ImageRejected(UNKNOWN_ENCODING, f"encoding {msg.encoding!r} is not one of {', '.join(ENCODINGS)}")
    channels, dtype, to_bgr = ENCODINGS[msg.encoding]
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    row_bytes = width * channels * np.dtype(dtype).itemsize
    raw = np.frombuffer(msg.data, dtype=np.uint8)
    if height == 0 or width == 0 or step < row_bytes or raw.size != step * height:
        raise ImageRejected(SIZE_MISMATCH, f"{raw.size} data bytes for {width}x{height} {msg.encoding} "
                                           f"with step {step} (needs step >= {row_bytes}, data = step x height)")
    order = ">" if msg.is_bigendian else "<"
    rows = raw.reshape(height, step)[:, :row_bytes]
    pixels = np.ascontiguousarray(rows).view(np.dtype(dtype).newbyteorder(order)).reshape(height, width, channels)
    if dtype is np.uint16:
        pixels = cv2.normalize(pixels.astype(np.float32), None, 0, 255, cv2.NORM_MINMAX, dtype=cv2.CV_8U)
    return np.ascontiguousarray(pixels) if to_bgr is None else cv2.cvtColor(pixels, to_bgr)


def compressed_to_bgr(msg: Any) -> np.ndarray:
    """BGR uint8 frame of a sensor_msgs/CompressedImage (jpeg or png); raises ImageRejected."""
    fmt = str(msg.format).lower()
    if not any(name in fmt for name in ("jpeg", "jpg", "png")):
        raise ImageRejected(UNKNOWN_ENCODING, f"compressed format {msg.format!r} is neither jpeg nor png")
    raw = np.frombuffer(msg.data, dtype=np.uint8)
    frame = cv2.imdecode(raw, cv2.IMREAD_COLOR) if raw.size else None
    if frame is None:
        raise ImageRejected(UNDECODABLE, f"{raw.size} bytes do not decode as {msg.format!r}")
    return frame


def bgr_to_image_fields(frame: np.ndarray, encoding: str = "bgr8", bigendian: bool = False) -> dict[str, Any]:
    """Fields (height, width, encoding, is_bigendian, step, data) of a sensor_msgs/Image of `frame`."""
    if encoding not in ENCODINGS:
        raise ValueError(f"encoding {encoding!r} is not one of {', '.join(ENCODINGS)}")
    pixels = cv2.cvtColor(frame, _FROM_BGR[encoding]) if encoding in _FROM_BGR else frame
    if encoding == "mono16":
        pixels = pixels.astype(np.uint16) * 257
        pixels = pixels.astype(pixels.dtype.newbyteorder(">" if bigendian else "<"))
    pixels = np.ascontiguousarray(pixels)
    height, width = pixels.shape[:2]
    return {"height": height, "width": width, "encoding": encoding,
            "is_bigendian": bool(bigendian and encoding == "mono16"),
            "step": pixels.nbytes // height, "data": pixels.tobytes()}


def bgr_to_compressed(frame: np.ndarray, fmt: str = "jpeg", jpeg_quality: int = 90) -> bytes:
    """JPEG or PNG bytes of a BGR frame (the `data` of a CompressedImage whose `format` is `fmt`)."""
    if fmt not in COMPRESSED_FORMATS:
        raise ValueError(f"compressed format {fmt!r} is not one of {', '.join(COMPRESSED_FORMATS)}")
    options = [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)] if fmt == "jpeg" else []
    ok, encoded = cv2.imencode(COMPRESSED_FORMATS[fmt], frame, options)
    if not ok:
        raise ValueError(f"OpenCV could not encode a {frame.shape} frame as {fmt}")
    return encoded.tobytes()


DRAW_LIMIT_PX = 1e5  # OpenCV draws int32 pixels; anything this far off the frame is not drawn


def drawable(x: float, y: float) -> tuple[int, int] | None:
    """(x, y) as the integer pixel OpenCV draws at, or None when it is not finite or further off
    the frame than DRAW_LIMIT_PX (a point near the camera's plane projects to huge pixels)."""
    if not (abs(x) <= DRAW_LIMIT_PX and abs(y) <= DRAW_LIMIT_PX):  # NaN too
        return None
    return int(round(x)), int(round(y))


def draw_boxes(frame: np.ndarray, boxes: Any) -> np.ndarray:
    """Copy of `frame` with each box drawn in green and its score written above it (boxes that
    are no boxes, or far off the frame, left out)."""
    canvas = frame.copy()
    for box in boxes:
        x, y = box.corner
        top_left, bottom_right = drawable(x, y), drawable(x + box.width, y + box.height)
        if not box.valid or top_left is None or bottom_right is None:
            continue
        cv2.rectangle(canvas, top_left, bottom_right, (0, 255, 0), 2)
        cv2.putText(canvas, f"{box.score:.2f}", (top_left[0], max(top_left[1] - 4, 10)),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 255, 0), 1, cv2.LINE_AA)
    return canvas
