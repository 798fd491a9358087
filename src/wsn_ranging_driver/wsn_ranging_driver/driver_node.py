"""ROS 2 node ``ranging_driver``: serial transceiver -> ``tags/<tag_id>/ranges`` (sensor_msgs/Range).

A reader thread reads the port, stamps each chunk with the node clock when the read returns,
feeds the dialect parser and publishes every measurement; the executor runs the diagnostics.
"""
from __future__ import annotations

import math
import sys
import threading
import time
from collections import Counter

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rcl_interfaces.msg import ParameterDescriptor
from sensor_msgs.msg import Range
from visualization_msgs.msg import Marker, MarkerArray

from .cli import ros_main
from .config import PARAMETERS, ConfigError, DriverConfig, coerce, validate
from .measurement import Measurement
from .serial_port import CONNECTED, ReconnectingPort

NODE_NAME = "ranging_driver"
# Sensor-data QoS (best effort, volatile); a deeper history than rclpy's default 5 keeps a burst
# of ranges parsed from one read from being overwritten before it is sent.
RANGE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                       reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
ANCHORS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
SKIP_LOG_PERIOD_S = 5.0
ANCHOR_MARKER_SIZE_M = 0.2


class RangingDriver(Node):
    """Reads one transceiver and publishes its ranges, anchor positions and diagnostics."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        try:
            self.config = self._read_config()
        except ConfigError:
            self.destroy_node()
            raise
        self._parser = self.config.make_parser()
        self._lock = threading.Lock()
        self._range_pubs: dict[str, rclpy.publisher.Publisher] = {}
        self._last_stamp: dict[str, int] = {}
        self._anchors: dict[str, tuple[float, float, float]] = {}
        self.published = 0
        self._diag_frames = 0
        self._logged_skips = 0
        self._skip_log_time = 0.0
        self._anchors_pub = self.create_publisher(MarkerArray, "anchors", ANCHORS_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self._port = ReconnectingPort(self.config.port, self.config.baud, self.config.reconnect_backoff_max,
                                      self._port_changed)
        self._stop = threading.Event()
        self._reader = threading.Thread(target=self._read_loop, name="ranging_driver_reader", daemon=True)
        self.create_timer(self.config.diagnostics_period, self._publish_diagnostics)
        self._reader.start()

    def close(self) -> None:
        """Stop reading and close the port."""
        self._stop.set()
        self._reader.join(timeout=2.0)
        self._port.close()

    def skipped(self) -> Counter[str]:
        """A snapshot of the parser's skip reasons and counts."""
        with self._lock:
            return Counter(self._parser.skipped)

    @property
    def port_state(self) -> str:
        """``connected`` or ``disconnected``."""
        return self._port.state

    @property
    def reconnects(self) -> int:
        """How often the port was reopened after it had been lost."""
        return self._port.reconnects

    def _read_config(self) -> DriverConfig:
        values = {}
        for spec in PARAMETERS:
            descriptor = ParameterDescriptor(description=spec.description, dynamic_typing=True)
            raw = self.declare_parameter(spec.name, spec.default, descriptor).value
            values[spec.name] = coerce(spec, raw)
        return validate(values)

    def _read_loop(self) -> None:
        clock = self.get_clock()
        while not self._stop.is_set():
            data = self._port.read(self._stop)
            if not data:
                continue
            stamp_ns = clock.now().nanoseconds
            with self._lock:
                measurements = self._parser.feed(data, stamp_ns)
            for measurement in measurements:
                self._publish_range(measurement)
            self._log_skips()

    def _publish_range(self, m: Measurement) -> None:
        tag = self.config.tag_id if m.tag_id is None else self.config.tag_prefix + m.tag_id
        stamp_ns = max(m.stamp_ns, self._last_stamp.get(tag, 0))
        self._last_stamp[tag] = stamp_ns
        msg = Range()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        msg.header.frame_id = self.config.anchor_frame_prefix + m.anchor_id
        msg.field_of_view = 2.0 * math.pi
        msg.min_range = self.config.min_range
        msg.max_range = self.config.max_range
        msg.range = m.range_m
        msg.variance = self.config.variance(m.quality)
        self._tag_publisher(tag).publish(msg)
        self.published += 1
        if m.anchor_position is not None and self._anchors.get(m.anchor_id) != m.anchor_position:
            self._anchors[m.anchor_id] = m.anchor_position
            self._publish_anchors()

    def _tag_publisher(self, tag: str) -> rclpy.publisher.Publisher:
        publisher = self._range_pubs.get(tag)
        if publisher is None:
            publisher = self.create_publisher(Range, f"tags/{tag}/ranges", RANGE_QOS)
            self._range_pubs[tag] = publisher
        return publisher

    def _publish_anchors(self) -> None:
        markers = MarkerArray()
        for index, (anchor_id, (x, y, z)) in enumerate(sorted(self._anchors.items())):
            marker = Marker()
            marker.header.frame_id = self.config.anchors_frame
            marker.header.stamp = self.get_clock().now().to_msg()
            marker.ns = self.config.anchor_frame_prefix + anchor_id
            marker.id = index
            marker.type = Marker.SPHERE
            marker.pose.position.x, marker.pose.position.y, marker.pose.position.z = x, y, z
            marker.pose.orientation.w = 1.0
            marker.scale.x = marker.scale.y = marker.scale.z = ANCHOR_MARKER_SIZE_M
            marker.color.r, marker.color.g, marker.color.b, marker.color.a = 1.0, 0.5, 0.0, 1.0
            markers.markers.append(marker)
        self._anchors_pub.publish(markers)

    def _port_changed(self, state: str, detail: str) -> None:
        if state == CONNECTED:
            self.get_logger().info(detail)
        else:
            self.get_logger().warning(detail)

    def _log_skips(self) -> None:
        now = time.monotonic()
        if now - self._skip_log_time < SKIP_LOG_PERIOD_S:
            return
        skipped = self.skipped()
        total = sum(skipped.values())
        if total > self._logged_skips:
            self._skip_log_time = now
            self._logged_skips = total
            reasons = ", ".join(f"{reason}={count}" for reason, count in sorted(skipped.items()))
            self.get_logger().warning(f"skipped bad input so far: {reasons}")

    def _publish_diagnostics(self) -> None:
        with self._lock:
            frames = self._parser.frames
            skipped = Counter(self._parser.skipped)
        rate = (frames - self._diag_frames) / self.config.diagnostics_period
        self._diag_frames = frames
        status = DiagnosticStatus()
        status.name = f"{NODE_NAME}: {self.config.port}"
        status.hardware_id = self.config.port
        connected = self._port.state == CONNECTED
        status.level = DiagnosticStatus.OK if connected else DiagnosticStatus.ERROR
        status.message = "receiving" if connected else "port unavailable, retrying"
        values = {"port_state": self._port.state, "dialect": self.config.dialect,
                  "frames_per_s": f"{rate:.1f}", "frames_total": frames,
                  "published_total": self.published, "reconnects": self._port.reconnects,
                  **{f"skipped_{reason}": count for reason, count in sorted(skipped.items())}}
        status.values = [KeyValue(key=key, value=str(value)) for key, value in values.items()]
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [status]
        self._diag_pub.publish(array)


def main(args: list[str] | None = None) -> int:
    """Console entry point of ``ranging_driver``."""
    return ros_main(NODE_NAME, __doc__, PARAMETERS, args, _run)


def _run() -> None:
    node = RangingDriver()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:  # rcl's error when a signal shut the context down mid-spin: the stop
        if rclpy.ok():
            raise
    finally:
        node.close()
        node.destroy_node()


if __name__ == "__main__":
    sys.exit(main())
