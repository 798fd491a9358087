"""The `camera/detections` wire layout: person boxes as a sensor_msgs/PointCloud2.

One cloud per processed frame, one point per person, float32 fields `u`, `v` (box centre, pixels),
`width`, `height` (pixels) and `score`; optionally `appearance`, a float32 field of count n (the
box's descriptor, module `appearance`), which a decoder that does not know it skips. A cloud of
width 0 says "frame processed, nobody found".
The functions take the message classes as an argument, so the same code serves rclpy messages
(`sensor_msgs.msg`) and rosbags messages (a typestore's `types`), and imports no ROS library.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any, Iterable

import numpy as np

FIELD_NAMES = ("u", "v", "width", "height", "score")
POINT_DTYPE = np.dtype([(name, "<f4") for name in FIELD_NAMES])
APPEARANCE_FIELD = "appearance"
FLOAT32 = 7  # sensor_msgs/PointField.FLOAT32


@dataclass(frozen=True)
class Box:
    """A person box in pixels: centre (u, v), size (width, height) and detector score."""

    u: float
    v: float
    width: float
    height: float
    score: float = 1.0

    @classmethod
    def from_corner(cls, x: float, y: float, width: float, height: float, score: float = 1.0) -> "Box":
        """Box from its top-left corner (MOTChallenge / OpenCV convention)."""
        return cls(x + width / 2.0, y + height / 2.0, width, height, score)

    @property
    def corner(self) -> tuple[float, float]:
        """Top-left corner (x, y) in pixels."""
        return self.u - self.width / 2.0, self.v - self.height / 2.0

    @property
    def valid(self) -> bool:
        """A finite centre and score and a positive, finite width and height."""
        return (math.isfinite(self.u) and math.isfinite(self.v) and math.isfinite(self.score)
                and 0.0 < self.width < math.inf and 0.0 < self.height < math.inf)


class DetectionsFormatError(ValueError):
    """A PointCloud2 that does not carry the detections layout."""


def rclpy_types() -> Any:
    """Message classes of the rclpy message packages (imported lazily: the core imports no ROS)."""
    from sensor_msgs.msg import PointCloud2, PointField

    return SimpleNamespace(PointCloud2=PointCloud2, PointField=PointField)


def rosbags_types(typestore: Any) -> Any:
    """Message classes of a rosbags typestore."""
    return SimpleNamespace(
        PointCloud2=typestore.types["sensor_msgs/msg/PointCloud2"],
        PointField=typestore.types["sensor_msgs/msg/PointField"],
    )


def encode(boxes: Iterable[Box], header: Any, types: Any, appearance: np.ndarray | None = None
           ) -> Any:
    """PointCloud2 (of the given message classes) carrying `boxes`, with `header` as given, and
    with `appearance` ((n, length) descriptors, one row per box) its `appearance` field."""
    boxes = list(boxes)
    layout = [(name, "<f4") for name in FIELD_NAMES]
    if appearance is not None:
        layout.append((APPEARANCE_FIELD, "<f4", (appearance.shape[1],)))
    points = np.zeros(len(boxes), dtype=np.dtype(layout))
    for name in FIELD_NAMES:
        points[name] = [getattr(b, name) for b in boxes]
    fields = [types.PointField(name=name, offset=4 * i, datatype=FLOAT32, count=1)
              for i, name in enumerate(FIELD_NAMES)]
    if appearance is not None:
        points[APPEARANCE_FIELD] = appearance
        fields.append(types.PointField(name=APPEARANCE_FIELD, offset=POINT_DTYPE.itemsize,
                                       datatype=FLOAT32, count=appearance.shape[1]))
    data = np.frombuffer(points.tobytes(), dtype=np.uint8)
    if not _is_rosbags(types):
        data = data.tobytes()
    return types.PointCloud2(
        header=header,
        height=1,
        width=len(points),
        fields=fields,
        is_bigendian=False,
        point_step=points.dtype.itemsize,
        row_step=points.dtype.itemsize * len(points),
        data=data,
        is_dense=True,
    )


def decode(cloud: Any) -> list[Box]:
    """Boxes of a detections PointCloud2 (rclpy or rosbags message); raises DetectionsFormatError."""
    count = int(cloud.width) * int(cloud.height)
    if count == 0:
        return []
    offsets = {f.name: int(f.offset) for f in cloud.fields if int(f.datatype) == FLOAT32}
    missing = [name for name in FIELD_NAMES if name not in offsets]
    if missing:
        raise DetectionsFormatError(f"detections cloud lacks float32 field(s) {', '.join(missing)}")
    step = int(cloud.point_step)
    outside = [name for name, offset in offsets.items() if not 0 <= offset <= step - 4]
    if outside:
        raise DetectionsFormatError(f"detections cloud field(s) {', '.join(outside)} lie outside "
                                    f"its {step}-byte point")
    points = _points(cloud, count, {name: (offset, 1) for name, offset in offsets.items()})
    columns = [points[name].tolist() for name in FIELD_NAMES]  # a column at a time: 5x faster
    return [Box(*values) for values in zip(*columns)]


def decode_appearance(cloud: Any) -> np.ndarray | None:
    """The boxes' descriptors (n, length) of a detections cloud, or None when it has none;
    raises DetectionsFormatError for a field that does not fit its points."""
    field = next((f for f in cloud.fields if f.name == APPEARANCE_FIELD), None)
    if field is None:
        return None
    count, step, offset = int(field.count), int(cloud.point_step), int(field.offset)
    points = int(cloud.width) * int(cloud.height)
    if int(field.datatype) != FLOAT32 or count < 1 or not 0 <= offset <= step - 4 * count:
        raise DetectionsFormatError(f"detections cloud field {APPEARANCE_FIELD} is not "
                                    f"float32 x n inside its {step}-byte point")
    values = _points(cloud, points, {APPEARANCE_FIELD: (offset, count)})[APPEARANCE_FIELD]
    return values.reshape(points, count).astype(np.float32)


def _points(cloud: Any, count: int, fields: dict[str, tuple[int, int]]) -> np.ndarray:
    """The cloud's `count` points as a structured array of its float32 `fields` ({name: (byte
    offset, values per point)}); DetectionsFormatError when the data is too short."""
    step, raw = int(cloud.point_step), bytes(cloud.data)
    if len(raw) < count * step:
        raise DetectionsFormatError(f"detections cloud has {len(raw)} bytes, needs {count} x {step}")
    f4 = (">" if cloud.is_bigendian else "<") + "f4"
    dtype = np.dtype({"names": list(fields),
                      "formats": [f4 if n == 1 else (f4, (n,)) for _, n in fields.values()],
                      "offsets": [offset for offset, _ in fields.values()], "itemsize": step})
    return np.frombuffer(raw, dtype=dtype, count=count)


def _is_rosbags(types: Any) -> bool:
    return types.PointCloud2.__module__.startswith("rosbags")
