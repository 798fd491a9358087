"""The paper's Fig. 4a overlay: the predicted tag position and its foot point drawn on the image."""
from __future__ import annotations

import cv2
import numpy as np

from people_detector.imaging import drawable

from .filter.camera import CameraModel
from .filter.ranges import tag_point

TAG_COLOUR = (0, 0, 255)  # BGR red, as in the paper's figure


def draw_tag(frame: np.ndarray, camera: CameraModel, x: np.ndarray, tag_height: float,
             label: str) -> np.ndarray:
    """Draw the tag of state `x` (a dot) and a line down to its projection on the floor, in place.

    Points behind the camera, or projected far off the frame, are not drawn. Returns the frame.
    """
    tag = tag_point(x, tag_height)
    foot = np.array([tag[0], tag[1], 0.0])
    projected = [camera.project(p) for p in (tag, foot)]
    if any(lam <= 0.0 for _, lam in projected):
        return frame
    top, bottom = (drawable(*camera.distort(pixel)) for pixel, _ in projected)
    if top is None or bottom is None:
        return frame
    cv2.line(frame, top, bottom, TAG_COLOUR, 2)
    cv2.circle(frame, top, 5, TAG_COLOUR, -1)
    cv2.putText(frame, label, (top[0] + 6, top[1] - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                TAG_COLOUR, 1, cv2.LINE_AA)
    return frame
