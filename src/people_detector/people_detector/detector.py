"""People detectors: a frame (BGR uint8 array) in, person boxes with scores out. No ROS imports.

`HogDetector` is OpenCV's Dalal-Triggs HOG people detector with the settings tuned for speed and
accuracy (see README): the frame is rescaled so the smallest person of interest fills the HOG
window, windows are kept above a hit threshold, overlapping windows are merged by non-maximum
suppression, and each window is shrunk to the person inside it (HOG windows carry a margin of
background around the person; ground-truth boxes are tight).
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Callable, Optional, Protocol, Sequence

import cv2
import numpy as np

from .detections import Box
from .params import require

HOG_WINDOW_PX = (64, 128)  # width, height of the default people detector's window
HOG_PERSON_HEIGHT_PX = 96.0  # height of the person inside that window (Dalal & Triggs 2005)

Roi = tuple[int, int, int, int]  # x, y, width, height in pixels


class Detector(Protocol):
    """Anything that finds people in a frame."""

    def detect(self, frame: np.ndarray, roi: Optional[Roi] = None) -> list[Box]:
        """Boxes (pixels of `frame`) of the people in `frame`, searched inside `roi` if given."""


HOG_RULES: dict[str, tuple[str, Callable[[Any], bool]]] = {  # name: (valid values, test of HogParams)
    "min_person_height_px": ("> 0", lambda p: p.min_person_height_px > 0),
    "win_stride_px": ("> 0", lambda p: p.win_stride_px > 0),
    "padding_px": (">= 0", lambda p: p.padding_px >= 0),
    "scale_step": ("> 1", lambda p: p.scale_step > 1.0),
    "nms_iou_threshold": ("in (0, 1]", lambda p: 0.0 < p.nms_iou_threshold <= 1.0),
    "box_shrink_x": ("in [0, 0.5)", lambda p: 0.0 <= p.box_shrink_x < 0.5),
    "box_shrink_top": ("in [0, 1)", lambda p: 0.0 <= p.box_shrink_top < 1.0),
    "box_height_fraction": ("in (0, 1 - box_shrink_top]",
                            lambda p: 0.0 < p.box_height_fraction <= 1.0 - p.box_shrink_top),
}


@dataclass(frozen=True)
class HogParams:
    """Settings of the HOG people detector (field names are the ROS parameter names)."""

    min_person_height_px: float = 148.0
    win_stride_px: int = 8
    padding_px: int = 16
    scale_step: float = 1.1
    hit_threshold: float = -0.15
    nms_iou_threshold: float = 0.3
    box_shrink_x: float = 0.15
    box_shrink_top: float = 0.11
    box_height_fraction: float = 0.75

    def __post_init__(self) -> None:
        for name, (rule, ok) in HOG_RULES.items():
            require(name, ok(self), rule, getattr(self, name))

    @property
    def resize_factor(self) -> float:
        """Frame scale that maps `min_person_height_px` onto the HOG window's person (>1 = upscale)."""
        return HOG_PERSON_HEIGHT_PX / self.min_person_height_px


PARAM_NAMES = tuple(f.name for f in fields(HogParams))
PARAM_DOCS = {
    "min_person_height_px": "smallest person height to find, px; frames are rescaled so it fills the HOG "
                            "window (96 px person): < 96 upscales small frames, > 96 downscales for speed",
    "win_stride_px": "HOG window stride, px of the rescaled frame",
    "padding_px": "HOG padding around the frame, px of the rescaled frame",
    "scale_step": "ratio between HOG pyramid levels (> 1; smaller is slower and finer)",
    "hit_threshold": "minimum SVM score of a window (the box score); lower finds more, with more false alarms",
    "nms_iou_threshold": "non-maximum suppression: drop a box overlapping a better one by more than this IoU",
    "box_shrink_x": "fraction of the HOG window width cut from each side to get the tight person box",
    "box_shrink_top": "fraction of the HOG window height cut from the top",
    "box_height_fraction": "height of the person box as a fraction of the HOG window height",
}
# The shrink of OpenCV's samples/cpp/peopledetect.cpp: 10 % off each side, 7 % off the top, 80 % tall.
OPENCV_SAMPLE_SHRINK = HogParams(box_shrink_x=0.1, box_shrink_top=0.07, box_height_fraction=0.8)


class HogDetector:
    """OpenCV HOG people detector with rescaling, hit threshold, NMS and box refinement."""

    def __init__(self, params: HogParams = HogParams()) -> None:
        self.params = params
        self._hog = cv2.HOGDescriptor()
        self._hog.setSVMDetector(cv2.HOGDescriptor_getDefaultPeopleDetector())

    def detect(self, frame: np.ndarray, roi: Optional[Roi] = None) -> list[Box]:
        """Person boxes in `frame` pixels, best score first; only inside `roi` when given."""
        x0, y0, region = crop(frame, roi)
        factor = self.params.resize_factor
        image = _rescale(region, factor)
        if image.shape[0] < HOG_WINDOW_PX[1] or image.shape[1] < HOG_WINDOW_PX[0]:
            return []
        p = self.params
        rects, weights = self._hog.detectMultiScale(
            image, hitThreshold=p.hit_threshold, winStride=(p.win_stride_px,) * 2,
            padding=(p.padding_px,) * 2, scale=p.scale_step, groupThreshold=0)
        scores = np.ravel(weights)
        keep = non_maximum_suppression(rects, scores, p.nms_iou_threshold)
        return [self._refine(rects[i], float(scores[i]), factor, x0, y0) for i in keep]

    def _refine(self, rect: Sequence[float], score: float, factor: float, x0: int, y0: int) -> Box:
        x, y, w, h = refine_window([float(v) / factor for v in rect], self.params)
        return Box.from_corner(x0 + x, y0 + y, w, h, score)


class DefaultHogDetector:
    """OpenCV's HOG people detector exactly as `detectMultiScale` runs it by default (baseline)."""

    def __init__(self, shrink: bool = False) -> None:
        self._hog = cv2.HOGDescriptor()
        self._hog.setSVMDetector(cv2.HOGDescriptor_getDefaultPeopleDetector())
        self._refine = OPENCV_SAMPLE_SHRINK if shrink else None

    def detect(self, frame: np.ndarray, roi: Optional[Roi] = None) -> list[Box]:
        """Boxes of winStride 8x8, padding 32x32, scale 1.05, grouping threshold 2."""
        x0, y0, region = crop(frame, roi)
        rects, weights = self._hog.detectMultiScale(region, winStride=(8, 8), padding=(32, 32), scale=1.05)
        scores = np.ravel(weights) if len(weights) else np.ones(len(rects))
        boxes = []
        for rect, score in zip(rects, scores):
            x, y, w, h = refine_window(rect, self._refine) if self._refine else map(float, rect)
            boxes.append(Box.from_corner(x0 + x, y0 + y, w, h, float(score)))
        return boxes


def refine_window(rect: Sequence[float], params: HogParams) -> tuple[float, float, float, float]:
    """Tight person box (x, y, w, h) inside a HOG window: drop the side, top and bottom margins."""
    x, y, w, h = (float(v) for v in rect)
    return (x + params.box_shrink_x * w, y + params.box_shrink_top * h,
            w * (1.0 - 2.0 * params.box_shrink_x), h * params.box_height_fraction)


def non_maximum_suppression(rects: np.ndarray, scores: np.ndarray, iou_threshold: float) -> list[int]:
    """Indices of the boxes that survive greedy NMS (OpenCV's NMSBoxes), best score first."""
    if len(rects) == 0:
        return []
    shifted = (scores - scores.min() + 1.0).astype(float).tolist()  # NMSBoxes keeps scores > threshold >= 0
    keep = cv2.dnn.NMSBoxes([list(map(float, r)) for r in rects], shifted, 0.0, iou_threshold)
    return [int(i) for i in np.ravel(keep)]


def parse_roi(values: Sequence[int], name: str = "roi_px") -> Optional[Roi]:
    """ROI from [x, y, width, height] pixels; all zeros (or empty) means the whole frame."""
    values = list(values)
    if not values or all(v == 0 for v in values):
        return None
    ok = len(values) == 4 and min(values[:2]) >= 0 and min(values[2:]) > 0
    require(name, ok, "[x, y, width, height] with x, y >= 0 and width, height > 0, "
            "or all zeros for the whole frame", values)
    return tuple(int(v) for v in values)  # type: ignore[return-value]


def crop(frame: np.ndarray, roi: Optional[Roi]) -> tuple[int, int, np.ndarray]:
    """Offset (x, y) and view of the `roi` part of `frame` (the whole frame when `roi` is None)."""
    if roi is None:
        return 0, 0, frame
    x, y, w, h = roi
    return x, y, frame[y:y + h, x:x + w]


def _rescale(image: np.ndarray, factor: float) -> np.ndarray:
    if abs(factor - 1.0) < 1e-3:
        return image
    interpolation = cv2.INTER_AREA if factor < 1.0 else cv2.INTER_LINEAR
    return cv2.resize(image, None, fx=factor, fy=factor, interpolation=interpolation)
