"""Frames of a video file or camera device (OpenCV VideoCapture), with optional looping. No ROS imports."""
from __future__ import annotations

from pathlib import Path
from typing import Iterator, Optional

import cv2
import numpy as np

DEFAULT_FPS = 30.0


class VideoError(ValueError):
    """A video source that cannot be opened or read."""


class VideoReader:
    """Reads BGR frames from a file path, a device path (/dev/video0) or a device index ("0")."""

    def __init__(self, source: str, loop: bool = False) -> None:
        self.source, self.loop = source, loop
        self.is_device = source.isdigit() or source.startswith("/dev/")
        if not self.is_device and not Path(source).is_file():
            raise VideoError(f"video file '{source}' not found")
        self._capture = cv2.VideoCapture(int(source) if source.isdigit() else source)
        if not self._capture.isOpened():
            raise VideoError(f"OpenCV cannot open video source '{source}'")

    @property
    def fps(self) -> float:
        """The source's frame rate, frames/s (DEFAULT_FPS when it does not say)."""
        fps = self._capture.get(cv2.CAP_PROP_FPS)
        return fps if np.isfinite(fps) and 0 < fps < 1000 else DEFAULT_FPS

    def read(self) -> Optional[np.ndarray]:
        """The next frame; at the end of a file the first frame again when looping, else None."""
        ok, frame = self._capture.read()
        if not ok and self.loop and not self.is_device:
            self._capture.set(cv2.CAP_PROP_POS_FRAMES, 0)
            ok, frame = self._capture.read()
        return frame if ok else None

    def frames(self) -> Iterator[np.ndarray]:
        """All frames to the end (forever when looping)."""
        while (frame := self.read()) is not None:
            yield frame

    def close(self) -> None:
        """Release the file or device."""
        self._capture.release()
