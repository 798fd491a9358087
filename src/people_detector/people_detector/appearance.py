"""What a person looks like: a colour descriptor per box, to tell people apart (no ROS).

A box is split into the upper body (the torso, below the head) and the lower body (the legs),
each its central part across (the box's edges are mostly background). Per part, a histogram
in HSV: chromatic pixels (saturation and value both at least `CHROMA_MIN`) by hue and
saturation, whose ratio survives a change of brightness; the achromatic rest (grey, black,
white clothes) by value. Each part's histogram is normalised to sum 1 and stored as its square
root, so the dot product of two parts is their Bhattacharyya coefficient (1: the same colours,
0: none shared); `similarity` averages it over the parts. An empty part (a box off the frame)
is all zeros and matches nothing.
"""
from __future__ import annotations

import cv2
import numpy as np

from .descriptor import HUE_BINS, LENGTH, PART_LENGTH, PARTS, SATURATION_BINS, VALUE_BINS
from .detections import Box

CENTRE_WIDTH = 0.6  # fraction of the box width kept, centred
CHROMA_MIN = 40  # of 255: below it in saturation or value, hue is noise


def describe(frame: np.ndarray, box: Box) -> np.ndarray:
    """The descriptor (float32, LENGTH) of a box in a BGR frame."""
    parts = []
    for top, bottom in PARTS:
        pixels = _crop(frame, box, top, bottom)
        parts.append(_part_histogram(pixels) if pixels.size else np.zeros(PART_LENGTH, np.float32))
    return np.concatenate(parts)


def describe_all(frame: np.ndarray, boxes: list[Box]) -> np.ndarray:
    """The descriptors (n, LENGTH) of a frame's boxes."""
    return np.array([describe(frame, box) for box in boxes], np.float32).reshape(-1, LENGTH)


def _crop(frame: np.ndarray, box: Box, top: float, bottom: float) -> np.ndarray:
    """The pixels of one part of a box, clipped to the frame."""
    height, width = frame.shape[:2]
    x0, y0 = box.corner
    half = box.width * CENTRE_WIDTH / 2.0
    left, right = int(max(box.u - half, 0)), int(min(box.u + half, width))
    upper = int(max(y0 + top * box.height, 0))
    lower = int(min(y0 + bottom * box.height, height))
    return frame[upper:lower, left:right] if right > left and lower > upper else frame[:0, :0]


def _part_histogram(pixels: np.ndarray) -> np.ndarray:
    """The square root of a part's normalised hue-saturation + value histogram."""
    hsv = cv2.cvtColor(np.ascontiguousarray(pixels), cv2.COLOR_BGR2HSV)
    chromatic = ((hsv[..., 1] >= CHROMA_MIN) & (hsv[..., 2] >= CHROMA_MIN)).astype(np.uint8)
    colour = cv2.calcHist([hsv], [0, 1], chromatic, [HUE_BINS, SATURATION_BINS],
                          [0, 180, CHROMA_MIN, 256])
    grey = cv2.calcHist([hsv], [2], 1 - chromatic, [VALUE_BINS], [0, 256])
    histogram = np.concatenate([colour.ravel(), grey.ravel()])
    total = histogram.sum()
    return np.sqrt(histogram / total).astype(np.float32) if total else histogram.astype(np.float32)
