"""Camera calibration YAML (the format of ROS camera_calibration / camera_info_manager). No ROS imports."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

MATRIX_SHAPES = {"camera_matrix": (3, 3), "rectification_matrix": (3, 3), "projection_matrix": (3, 4)}


class CalibrationError(ValueError):
    """A calibration file that cannot be read; the message names the file and the key."""


@dataclass(frozen=True)
class Calibration:
    """Intrinsics of a camera, as sensor_msgs/CameraInfo carries them (row-major lists)."""

    width: int
    height: int
    camera_name: str
    k: tuple[float, ...]
    distortion_model: str
    d: tuple[float, ...]
    r: tuple[float, ...]
    p: tuple[float, ...]

    def camera_info_fields(self) -> dict[str, Any]:
        """Keyword arguments for a sensor_msgs/CameraInfo (all but the header)."""
        return {"width": self.width, "height": self.height, "k": list(self.k), "d": list(self.d),
                "distortion_model": self.distortion_model, "r": list(self.r), "p": list(self.p)}


def uncalibrated(width: int, height: int, camera_name: str = "camera") -> Calibration:
    """The CameraInfo of an uncalibrated camera: only the size, K = P = 0 (ROS convention)."""
    return Calibration(width, height, camera_name, (0.0,) * 9, "plumb_bob", (), (0.0,) * 9, (0.0,) * 12)


def load_calibration(path: Path) -> Calibration:
    """Calibration read from a ROS camera calibration YAML; raises CalibrationError."""
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise CalibrationError(f"calibration file '{path}': {' '.join(str(exc).split())}") from None
    if not isinstance(doc, dict):
        raise CalibrationError(f"calibration file '{path}': not a YAML mapping")
    try:
        return Calibration(
            width=int(_key(doc, "image_width", path)), height=int(_key(doc, "image_height", path)),
            camera_name=str(doc.get("camera_name", "camera")),
            k=_matrix(doc, "camera_matrix", path),
            distortion_model=str(_key(doc, "distortion_model", path)),
            d=tuple(float(v) for v in _key(_key(doc, "distortion_coefficients", path), "data", path)),
            r=_matrix(doc, "rectification_matrix", path), p=_matrix(doc, "projection_matrix", path))
    except CalibrationError:
        raise
    except (TypeError, ValueError) as exc:
        raise CalibrationError(f"calibration file '{path}': {exc}") from None


def _key(mapping: Any, key: str, path: Path) -> Any:
    if not isinstance(mapping, dict) or key not in mapping:
        raise CalibrationError(f"calibration file '{path}': missing key '{key}'")
    return mapping[key]


def _matrix(doc: dict, key: str, path: Path) -> tuple[float, ...]:
    rows, cols = MATRIX_SHAPES[key]
    data = _key(_key(doc, key, path), "data", path)
    if not isinstance(data, list) or len(data) != rows * cols:
        raise CalibrationError(f"calibration file '{path}': '{key}' needs {rows}x{cols} = {rows * cols} values")
    return tuple(float(v) for v in data)
