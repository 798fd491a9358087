"""`people_detector` node: camera images in, person boxes (`camera/detections`) out.

The subscriber only parks the newest image; a worker thread takes it, converts, detects and
publishes. An image that arrives while the previous one still waits replaces it (counted as
dropped), so the detector always works on the newest frame and never builds up a queue.
"""
from __future__ import annotations

import threading
import time
from collections import Counter
from typing import Any, Optional

import cv2
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.task import Future
from sensor_msgs.msg import CompressedImage, Image, PointCloud2
from std_msgs.msg import Header

from . import appearance, detections, imaging
from .backends import DETECTOR_PARAMS, make_detector
from .cli import declare_parameters, run_node
from .detector import Detector, parse_roi
from .params import Param, require
from .pipeline import LatestSlot, RateMeter

DETECTIONS_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
NODE_PARAMS: dict[str, Param] = {
    "image_transport": Param("raw", "'raw' subscribes camera/image_raw (Image), 'compressed' "
                                    "camera/image_raw/compressed (CompressedImage, jpeg or png)",
                             "'raw' or 'compressed'"),
    "publish_debug_image": Param(False, "also publish camera/debug_image with the boxes drawn"),
    "appearance": Param(True, "append each box's appearance descriptor (colour histograms of the "
                              "upper and lower body, people_detector.appearance) to the "
                              "detections as the float32 field `appearance`"),
    "roi_px": Param([0, 0, 0, 0], "search region [x, y, width, height] in px; all zeros = whole frame",
                    "[x, y, width, height] with x, y >= 0 and width, height > 0, or all zeros"),
    "opencv_threads": Param(-1, "OpenCV worker threads (cv2.setNumThreads): -1 = OpenCV default "
                                "(all cores), 0 = none, n = n threads", ">= -1"),
    "diagnostics_period_s": Param(1.0, "period of the diagnostics message, s", "> 0"),
}
ALL_PARAMS = {**NODE_PARAMS, **DETECTOR_PARAMS}


class PeopleDetectorNode(Node):
    """Subscribes to camera images, publishes detections, debug image and diagnostics."""

    def __init__(self, detector: Optional[Detector] = None, **kwargs: Any) -> None:
        super().__init__("people_detector", **kwargs)
        self.done = Future()
        values = declare_parameters(self, ALL_PARAMS)
        self._check(values)
        self._roi = parse_roi(values["roi_px"])
        cv2.setNumThreads(int(values["opencv_threads"]))
        self._detector = detector or make_detector(values)
        self._compressed = values["image_transport"] == "compressed"
        self._appearance = values["appearance"]
        self._slot: LatestSlot[tuple[Any, float]] = LatestSlot()
        self._input_rate, self._processed_rate = RateMeter(), RateMeter()
        self.rejected: Counter[str] = Counter()
        self.processed = 0
        self._latency_s: list[float] = []
        self._detections = self.create_publisher(PointCloud2, "camera/detections", DETECTIONS_QOS)
        self._debug = (self.create_publisher(Image, "camera/debug_image", qos_profile_sensor_data)
                       if values["publish_debug_image"] else None)
        self._diagnostics = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        topic, kind = (("camera/image_raw/compressed", CompressedImage) if self._compressed
                       else ("camera/image_raw", Image))
        self.create_subscription(kind, topic, self._on_image, qos_profile_sensor_data)
        self.create_timer(values["diagnostics_period_s"], self._publish_diagnostics)
        self._stop = threading.Event()
        self._worker = threading.Thread(target=self._work, name="people_detector", daemon=True)
        self._worker.start()
        backend = "custom" if detector else values["backend"]
        self.get_logger().info(f"detecting people on {self.resolve_topic_name(topic)} ({backend} backend)")

    @property
    def dropped(self) -> int:
        """Frames replaced by a newer one before the detector took them."""
        return self._slot.dropped

    @property
    def received(self) -> int:
        """Frames that arrived on the image topic."""
        return self._slot.received

    def destroy_node(self) -> None:
        """Stop the worker thread, then the node."""
        self._stop.set()
        self._worker.join(timeout=5.0)
        super().destroy_node()

    @staticmethod
    def _check(values: dict[str, Any]) -> None:
        require("image_transport", values["image_transport"] in ("raw", "compressed"),
                "'raw' or 'compressed'", values["image_transport"])
        require("opencv_threads", values["opencv_threads"] >= -1, ">= -1", values["opencv_threads"])
        require("diagnostics_period_s", values["diagnostics_period_s"] > 0, "> 0",
                values["diagnostics_period_s"])

    def _on_image(self, msg: Any) -> None:
        self._input_rate.tick()
        self._slot.put((msg, time.monotonic()))

    def _work(self) -> None:
        while not self._stop.is_set():
            item = self._slot.take(timeout_s=0.1)
            if item is not None:
                self._process(*item)

    def _process(self, msg: Any, received_at: float) -> None:
        try:
            frame = imaging.compressed_to_bgr(msg) if self._compressed else imaging.image_to_bgr(msg)
        except imaging.ImageRejected as exc:
            self.rejected[exc.reason] += 1
            self.get_logger().warning(f"image rejected: {exc}", throttle_duration_sec=5.0)
            return
        boxes = self._detector.detect(frame, self._roi)
        descriptors = appearance.describe_all(frame, boxes) if self._appearance else None
        self._detections.publish(detections.encode(boxes, msg.header, detections.rclpy_types(),
                                                   descriptors))
        if self._debug is not None:
            fields = imaging.bgr_to_image_fields(imaging.draw_boxes(frame, boxes))
            self._debug.publish(Image(header=msg.header, **fields))
        self.processed += 1
        self._processed_rate.tick()
        self._latency_s.append(time.monotonic() - received_at)

    def _publish_diagnostics(self) -> None:
        latency, self._latency_s = self._latency_s, []
        values = {"input_fps": self._input_rate.rate_hz(), "processed_fps": self._processed_rate.rate_hz(),
                  "latency_ms": 1000.0 * sum(latency) / len(latency) if latency else 0.0,
                  "received": self.received, "processed": self.processed, "dropped": self.dropped,
                  "rejected": sum(self.rejected.values()),
                  **{f"rejected_{reason}": n for reason, n in sorted(self.rejected.items())}}
        idle = values["input_fps"] == 0.0
        status = DiagnosticStatus(
            level=DiagnosticStatus.WARN if idle else DiagnosticStatus.OK, name="people_detector: detection",
            message="no images" if idle else "detecting", hardware_id=self.get_name(),
            values=[KeyValue(key=k, value=f"{v:.2f}" if isinstance(v, float) else str(v)) for k, v in values.items()])
        header = Header(stamp=self.get_clock().now().to_msg())
        self._diagnostics.publish(DiagnosticArray(header=header, status=[status]))


def main(argv: Optional[list[str]] = None) -> int:
    """Console entry point of `people_detector`."""
    return run_node("people_detector", __doc__.splitlines()[0], PeopleDetectorNode, ALL_PARAMS, argv)


if __name__ == "__main__":
    raise SystemExit(main())
