"""`fusion_node`: the live EKF fusion of ranges and person detections (thin ROS shell over live.py).

Subscribes `tags/<tag_id>/ranges`, `camera/detections` and `camera/camera_info` (and
`<name>/detections`, `<name>/camera_info` of each further camera `cameras.<name>`); publishes
`fused_pose`, `odometry`, `wsn_pose` (one set under `tags/<tag_id>/` per tag when several are
tracked), `anchors` with the covariance ellipses, and `diagnostics`; with registration zones
also `registration/state` (latched, who is inside now) and `registration/events` (boarded and
alighted; the WSN-only twin's on `registration/wsn_events`), as diagnostic_msgs/DiagnosticArray.
"""
from __future__ import annotations

import array
import sys
import time
from collections import Counter

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, PointCloud2, Range
from visualization_msgs.msg import MarkerArray

from people_detector.detections import DetectionsFormatError, decode
from people_detector.imaging import ImageRejected, bgr_to_image_fields, draw_boxes, image_to_bgr

from . import messages
from .bag.bagio import stamp_seconds
from .cli import params_file_problem, spin_until_stopped
from .evaluation import camera_models, frame_appearance, range_from_msg, ranges_topic
from .filter.camera import camera_info_problem
from .filter.camera_check import OK, STOPPED, CameraPoseCheck
from .filter.live import LiveFusion, Output, compile_kernels, range_source
from .overlay import draw_tag
from .filter.registration import OUTSIDE, UNKNOWN, Transition
from .params import (MAIN_CAMERA, NODE_SCHEMA, PATTERN_SCHEMA, SCHEMA, ParamError, ParamSpec,
                     build_config, node_settings)

NAME = "fusion_node"
READY_LOG = "ready: tracking"  # start-up line, after every publisher and subscription exists
ROS_OWN_PARAMETERS = ("use_sim_time", "start_type_description_service")
RELIABLE = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                     durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
# Ranges come in bursts (one read of a transceiver, many tags): a deep best-effort queue keeps a
# busy node from overwriting them; best effort stays compatible with every publisher.
RANGES_IN = QoSProfile(depth=200, reliability=QoSReliabilityPolicy.BEST_EFFORT)
# The per-tag topics carry no QoS event handlers: each one costs the executor a waitable on every
# wait, which matters with dozens of tags (150 tags: two per range subscription were a third of
# the node's executor time). An incompatible subscriber, or a publisher of another type, is
# reported on its own side; a best-effort volatile subscription is compatible with every publisher.
QUIET = PublisherEventCallbacks(use_default_callbacks=False)
QUIET_IN = SubscriptionEventCallbacks(use_default_callbacks=False)
# Registration events are kept for a backend that (re)connects late: it deduplicates by
# (tag_id, event, crossing_stamp).
EVENTS = QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE,
                    durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)


def declare_parameters(node: Node) -> dict:
    """Declare the schema (with descriptions) over the overrides; returns flat {name: value}."""
    flat = {}
    for name, parameter in node.get_parameters_by_prefix("").items():
        if name not in ROS_OWN_PARAMETERS and not name.startswith("qos_overrides."):
            flat[name] = _plain(parameter.value)
    for spec in SCHEMA + NODE_SCHEMA:
        value = flat.get(spec.name, spec.default)
        if node.has_parameter(spec.name):
            node.undeclare_parameter(spec.name)
        node.declare_parameter(spec.name, value, _descriptor(spec))
    return flat


def _descriptor(spec: ParamSpec) -> ParameterDescriptor:
    return ParameterDescriptor(description=spec.description, dynamic_typing=True)


def _plain(value: object) -> object:
    return list(value) if isinstance(value, (array.array, tuple)) else value


class FusionNode(Node):
    """ROS wiring of LiveFusion."""

    def __init__(self, **node_options) -> None:
        super().__init__(NAME, automatically_declare_parameters_from_overrides=True, **node_options)
        flat = declare_parameters(self)
        self.config = build_config(flat)
        self.settings = node_settings(flat)
        self.get_logger().info("loading the filter kernels (the first start after an install "
                               "compiles them: about 20 s)")
        compile_kernels()  # before any subscription exists
        self.cameras = camera_models(self.config, {})
        self.fusion = LiveFusion(self.config, self.cameras, self.settings["reorder_window"],
                                 self.settings["time_jump"], self.settings["frame_wait"])
        self.counts: Counter[str] = Counter()
        self.last_range: dict[str, float] = {}
        self.last_detection: float | None = None
        self.last_boxes: dict[str, list] = {}
        self.published: Counter[str] = Counter()
        self._make_publishers()
        self._make_subscriptions()
        self.create_timer(max(self.settings["reorder_window"] / 2, 0.005), self._flush)
        self.create_timer(self.settings["output_period"], self._watch_ranges)
        self.create_timer(self.settings["diagnostics_period"], self._publish_diagnostics)
        self.create_timer(self.settings["output_period"], self._publish_markers)
        self.latest_fused: dict[str, object] = {}
        self.registration_shown: dict[str, tuple] = {}  # per tag: what its state shows, status
        self.pairs_shown: tuple[dict, dict] = ({}, {})  # diagnostics' KeyValues: last, this publish
        self.published_at_last_diagnostics: Counter[str] = Counter()
        self.anchors_pub.publish(messages.anchor_markers(self.config.anchors,
                                                         self.config.world_frame))
        if self.config.registration:
            self._publish_registration_state()  # every tag unknown, for a latched subscriber
        self.add_on_set_parameters_callback(self._refuse_parameter_changes)
        self.get_logger().info(f"{READY_LOG} {', '.join(self.config.tag_ids)} with "
                               f"{len(self.config.cameras)} camera(s)")

    def _refuse_parameter_changes(self, parameters: list) -> SetParametersResult:
        """Any node on the domain can call the parameter services: the running filters' settings
        are fixed at start-up (a params file), so a change is refused with the reason and counted;
        rclpy's own parameters (use_sim_time) stay settable."""
        for parameter in parameters:
            if parameter.name not in ROS_OWN_PARAMETERS:
                self.counts["rejected_parameter_changes"] += 1
                return SetParametersResult(successful=False, reason=(
                    f"{parameter.name}: fusion_node applies parameters at start-up only; restart "
                    "it with a new params file (the running filters are left as they are)"))
        return SetParametersResult(successful=True)

    def _ros_time(self) -> float:
        """The node's clock (ROS time, the bag's /clock with use_sim_time), s."""
        return self.get_clock().now().nanoseconds * 1e-9

    def _prefix(self, tag_id: str) -> str:
        return "" if len(self.config.tag_ids) == 1 else f"tags/{tag_id}/"

    def _make_publishers(self) -> None:
        self.pose_pub, self.odom_pub, self.wsn_pub = {}, {}, {}
        for tag in self.config.tag_ids:
            prefix = self._prefix(tag)
            self.pose_pub[tag] = self.create_publisher(PoseWithCovarianceStamped,
                                                       prefix + "fused_pose", RELIABLE,
                                                       event_callbacks=QUIET)
            self.odom_pub[tag] = self.create_publisher(Odometry, prefix + "odometry", RELIABLE,
                                                       event_callbacks=QUIET)
            self.wsn_pub[tag] = self.create_publisher(PoseWithCovarianceStamped,
                                                      prefix + "wsn_pose", RELIABLE,
                                                      event_callbacks=QUIET)
        self.anchors_pub = self.create_publisher(MarkerArray, "anchors", LATCHED)
        self.debug_pub = self.create_publisher(Image, "camera/debug_image", qos_profile_sensor_data)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        if self.config.registration:
            self.registration_pub = self.create_publisher(DiagnosticArray, "registration/state",
                                                          LATCHED)
            self.events_pub = {"fused": self.create_publisher(DiagnosticArray,
                                                              "registration/events", EVENTS),
                               "wsn": self.create_publisher(DiagnosticArray,
                                                            "registration/wsn_events", EVENTS)}

    def _make_subscriptions(self) -> None:
        for tag in self.config.tag_ids:
            self.create_subscription(Range, ranges_topic(tag), self._on_range_of(tag), RANGES_IN,
                                     event_callbacks=QUIET_IN)
        for spec in self.config.cameras:
            self.create_subscription(PointCloud2, f"{spec.name}/detections", self._on_detections,
                                     RELIABLE)
            self.create_subscription(CameraInfo, f"{spec.name}/camera_info", self._on_camera_info,
                                     qos_profile_sensor_data)
        if self.config.cameras and self.settings["publish_debug_image"]:
            self.create_subscription(Image, f"{MAIN_CAMERA}/image_raw", self._on_image,
                                     qos_profile_sensor_data)

    def _on_range_of(self, tag_id: str):
        def on_range(msg: Range) -> None:
            self.last_range[tag_id] = time.monotonic()
            self._publish(self.fusion.add_range(tag_id, range_from_msg(msg), time.monotonic(),
                                                self._ros_time()))
        return on_range

    def _on_detections(self, msg: PointCloud2) -> None:
        """Detections of any configured camera, known by their optical frame id."""
        if msg.header.frame_id not in self.cameras:
            self.counts["rejected_detections.unknown_camera_frame"] += 1
            return
        try:
            boxes = decode(msg)
        except DetectionsFormatError:
            self.counts["rejected_detections.malformed"] += 1
            return
        appearance = frame_appearance(msg, self.counts)
        self.last_detection, self.last_boxes[msg.header.frame_id] = time.monotonic(), boxes
        self._publish(self.fusion.add_detections(stamp_seconds(msg.header), boxes, time.monotonic(),
                                                 msg.header.frame_id, self._ros_time(), appearance))

    def _on_camera_info(self, msg: CameraInfo) -> None:
        frame_id = msg.header.frame_id
        if frame_id not in self.cameras:
            self.counts["rejected_camera_info.unknown_camera_frame"] += 1
            return
        if problem := camera_info_problem(msg.k, msg.d, msg.distortion_model):
            self.counts[f"rejected_camera_info.{problem}"] += 1
            return
        current = self.cameras[frame_id]
        camera = current.with_intrinsics(msg.k, msg.d)
        if not (camera.K == current.K).all() or list(camera.D) != list(current.D):
            self.cameras[frame_id] = camera
            self.fusion.set_camera(frame_id, camera)
            self.counts["camera_info_updates"] += 1

    def _on_image(self, msg: Image) -> None:
        """camera/debug_image: the latest boxes and each tag predicted to the image stamp."""
        camera = self.cameras[self.config.cameras[0].frame_id]
        try:
            frame = draw_boxes(image_to_bgr(msg), self.last_boxes.get(self.config.cameras[0].frame_id,
                                                                       []))
        except ImageRejected as rejected:
            self.counts[f"rejected_images.{rejected.reason}"] += 1
            return
        for tag_id, tracker in self.fusion.fused.items():
            estimate = tracker.predicted(stamp_seconds(msg.header))
            if estimate is not None:
                draw_tag(frame, camera, estimate.x, self.config.tag_height, tag_id)
        self.debug_pub.publish(Image(header=msg.header, **bgr_to_image_fields(frame)))

    def _flush(self) -> None:
        self._publish(self.fusion.flush(time.monotonic(), self._ros_time()))

    def _publish(self, outputs: list[Output]) -> None:
        for output in outputs:
            self._publish_estimate(output.tag_id, output.filter, output.estimate)
        if self.fusion.registration and outputs:
            self._publish_registration(self.fusion.registration.take())

    def _publish_registration(self, transitions: list[Transition], changed: bool = False) -> None:
        """Each boarded/alighted event on its filter's event topic, and the state when it changed
        (a tag's first `outside` is a state, not an event)."""
        for transition in transitions:
            if transition.event != OUTSIDE:
                self.events_pub[transition.filter].publish(_event_message(transition))
        if transitions or changed:
            self._publish_registration_state()

    def _publish_registration_state(self) -> None:
        """`registration/state`: one status per tag (message: the fused state), latched. A tag's
        status is built again only when what it shows has changed (published on every event)."""
        registrars = self.fusion.registration.registrars
        array_msg = DiagnosticArray()
        array_msg.header.stamp = self.get_clock().now().to_msg()
        array_msg.header.frame_id = self.config.world_frame
        for tag_id in self.config.tag_ids:
            shown = tuple((registrar.state, "" if registrar.probability is None
                           else f"{registrar.probability:.4f}",
                           "" if registrar.since is None else f"{registrar.since:.9f}")
                          for registrar in (registrars[(tag_id, "fused")],
                                            registrars[(tag_id, "wsn")]))
            if self.registration_shown.get(tag_id, (None,))[0] != shown:
                self.registration_shown[tag_id] = (shown, _registration_status(tag_id, shown))
            array_msg.status.append(self.registration_shown[tag_id][1])
        self.registration_pub.publish(array_msg)

    def _publish_estimate(self, tag_id: str, which: str, estimate) -> None:
        frame, height = self.config.world_frame, self.config.tag_height
        sigma_z = self.settings["tag_height_sigma"]
        self.published[which] += 1
        if which == "fused":
            self.latest_fused[tag_id] = estimate
        if which == "wsn":
            _publish_if_heard(self.wsn_pub[tag_id],
                              lambda: messages.pose_message(estimate, frame, height, sigma_z))
            return
        _publish_if_heard(self.pose_pub[tag_id],
                          lambda: messages.pose_message(estimate, frame, height, sigma_z))
        _publish_if_heard(self.odom_pub[tag_id], lambda: messages.odometry_message(
            estimate, frame, tag_id, height, sigma_z))

    def _watch_ranges(self) -> None:
        """Predict-only output for tags whose ranges stopped (sensor_timeout).

        The prediction runs in the measurements' time base (last stamp plus the wall time since
        that range arrived), so it is right whether stamps are wall, sim or device time.
        """
        now = time.monotonic()
        for tag_id, tracker in self.fusion.fused.items():
            last = self.last_range.get(tag_id)
            if last is None or now - last < self.settings["sensor_timeout"] or not tracker.initialised:
                continue
            self.counts[f"predict_only.{tag_id}"] += 1
            if self.fusion.registration:
                before = self.fusion.registration.registrars[(tag_id, "fused")].state
                self.fusion.registration.lost(tag_id)
                self._publish_registration([], changed=before != UNKNOWN)
            self._publish_estimate(tag_id, "fused", tracker.predicted(tracker.stamp + now - last))

    def _publish_markers(self) -> None:
        """`anchors`: the anchors and each tag's 2-sigma covariance ellipse, as one latched array
        (a late subscriber gets the anchors and the latest ellipses)."""
        if self.anchors_pub.get_subscription_count() == 0:
            return
        markers = messages.anchor_markers(self.config.anchors, self.config.world_frame)
        for index, (tag_id, estimate) in enumerate(sorted(self.latest_fused.items())):
            markers.markers.append(messages.covariance_ellipse(
                estimate, self.config.world_frame, tag_id, index, self.config.tag_height))
        self.anchors_pub.publish(markers)

    def key_values(self, values: dict) -> list[KeyValue]:
        """Diagnostic key-value pairs of a dict, as strings; a pair shown by the last publish or
        this one is the same message object (building one is most of a publish's cost: 150
        tags show about 5,000 pairs a second, most of them unchanged)."""
        previous, current = self.pairs_shown
        pairs = []
        for key, value in values.items():
            pair = (str(key), str(value))
            shown = current.get(pair) or previous.get(pair) or KeyValue(key=pair[0], value=pair[1])
            current[pair] = shown
            pairs.append(shown)
        return pairs

    def _publish_diagnostics(self) -> None:
        """One status per tag: its filter's counts, the node's, its own range source's and the
        cameras' stamp offsets. What every tag's status shares is built once."""
        period, before = self.settings["diagnostics_period"], self.published_at_last_diagnostics
        rates = {f"{which}_updates_per_s": f"{(self.published[which] - before[which]) / period:.1f}"
                 for which in ("fused", "wsn")}
        self.published_at_last_diagnostics = Counter(self.published)
        array_msg = DiagnosticArray()
        array_msg.header.stamp = self.get_clock().now().to_msg()
        now = time.monotonic()
        offsets = self.fusion.stamps.offsets()
        ranges = {range_source(tag_id) for tag_id in self.fusion.fused}
        cameras = {f"stamp_offset_s.{source}": f"{offset:.3f}"  # every source but the ranges
                   for source, offset in offsets.items() if source not in ranges}
        shared = self.key_values({**self.fusion.counts, **self.counts,
                                  "seconds_since_detection": "never" if self.last_detection is None
                                  else f"{now - self.last_detection:.2f}",
                                  "published_fused": self.published["fused"],
                                  "published_wsn": self.published["wsn"], **rates, **cameras})
        for tag_id, tracker in self.fusion.fused.items():
            last = self.last_range.get(tag_id)
            stale = last is None or now - last >= self.settings["sensor_timeout"]
            status = DiagnosticStatus(name=f"{self.get_name()}: {tag_id}", hardware_id=tag_id)
            status.level = DiagnosticStatus.WARN if stale else DiagnosticStatus.OK
            status.message = "no ranges: predict only" if stale else "tracking"
            values = {**tracker.counts, "initialised": tracker.initialised,
                      "seconds_since_range": "never" if last is None else f"{now - last:.2f}"}
            source = range_source(tag_id)
            if source in offsets:
                values[f"stamp_offset_s.{source}"] = f"{offsets[source]:.3f}"
            if tracker.initialised:
                values["sigma_x_m"] = f"{tracker.P[0, 0] ** 0.5:.3f}"
                values["sigma_y_m"] = f"{tracker.P[2, 2] ** 0.5:.3f}"
            values.update(_range_error_values(self.fusion.wsn[tag_id].range_errors()))
            values.update({f"lever_arm_{key}": f"{value:.3f}"
                           for key, value in tracker.lever_arm().items()})
            status.values = self.key_values(values) + shared
            array_msg.status.append(status)
        self.pairs_shown = (self.pairs_shown[1], {})  # what this publish did not show is dropped
        array_msg.status += [camera_check_status(self.get_name(), frame_id, check)
                             for frame_id, check in sorted(self.fusion.camera_checks.items())]
        self.diagnostics_pub.publish(array_msg)
        if self.fusion.registration:
            self._publish_registration_state()  # the probabilities, refreshed


def camera_check_status(node: str, frame_id: str, check: CameraPoseCheck) -> DiagnosticStatus:
    """The diagnostic of a camera's pose check (module camera_check): WARN
    `camera_pose_suspect` while its boxes disagree with the radio, and `not used` once stopped."""
    status = DiagnosticStatus(name=f"{node}: camera {frame_id}", hardware_id=frame_id)
    if check.state == OK:
        status.level, status.message = DiagnosticStatus.OK, "pose agrees with the radio"
    else:
        status.level = DiagnosticStatus.WARN
        status.message = "camera_pose_suspect" + (": not used" if check.state == STOPPED else "")
    du, dv = check.offset_px
    status.values = [KeyValue(key=k, value=v) for k, v in (
        ("state", check.state), ("statistic_chi2", f"{check.statistic:.2f}"),
        ("threshold_chi2", f"{check.chi2:.2f}"), ("mean_offset_px", f"{du:.1f}, {dv:.1f}"))]
    return status


def _registration_status(tag_id: str, shown: tuple) -> DiagnosticStatus:
    """A tag's registration/state status from what its fused and WSN-only registrars show:
    ((state, probability, since) of each, as text)."""
    (state, _, _), _ = shown
    status = DiagnosticStatus(name=f"registration: {tag_id}", hardware_id=tag_id, message=state,
                              level=DiagnosticStatus.WARN if state == UNKNOWN
                              else DiagnosticStatus.OK)
    values = {"tag_id": tag_id}
    for prefix, (state, probability, since) in zip(("", "wsn_"), shown):
        values.update({f"{prefix}state": state, f"{prefix}probability": probability,
                       f"{prefix}since": since})
    status.values = _key_values(values)
    return status


def _key_values(values: dict) -> list[KeyValue]:
    """Diagnostic key-value pairs of a dict, as strings."""
    return [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]


def _range_error_values(learned: dict[str, dict[str, float]]) -> dict[str, str]:
    """Diagnostic values of what the radio-only filter learned per anchor (module range_errors):
    range_bias_m.<anchor>, range_bias_sigma_m.<anchor>, range_noise_sigma_m.<anchor>."""
    return {f"range_{key}.{anchor}": f"{value:.3f}" for anchor, values in sorted(learned.items())
            for key, value in values.items()}


def _event_message(transition: Transition) -> DiagnosticArray:
    """A registration event: header stamp = the crossing, one status (message = the event)."""
    array_msg = DiagnosticArray()
    sec = int(transition.crossing_stamp // 1)
    array_msg.header.stamp.sec = sec
    array_msg.header.stamp.nanosec = min(int(round((transition.crossing_stamp - sec) * 1e9)),
                                         999_999_999)
    values = {"tag_id": transition.tag_id, "event": transition.event,
              "previous": transition.previous, "crossing_stamp": f"{transition.crossing_stamp:.9f}",
              "probability": f"{transition.probability:.4f}",
              "confirmed_stamp": f"{transition.stamp:.9f}", "filter": transition.filter}
    array_msg.status.append(DiagnosticStatus(
        level=DiagnosticStatus.OK, name=f"registration: {transition.tag_id}",
        hardware_id=transition.tag_id, message=transition.event,
        values=[KeyValue(key=k, value=v) for k, v in values.items()]))
    return array_msg


def _publish_if_heard(publisher, make_message) -> None:
    """Build and publish only when someone subscribes (building messages is most of the cost)."""
    if publisher.get_subscription_count() > 0:
        publisher.publish(make_message())


def usage() -> str:
    """--help text: the parameters with their defaults and descriptions."""
    lines = [f"usage: {NAME} [--help] [--ros-args --params-file FILE | -p NAME:=VALUE ...]", "",
             __doc__.strip(), "", "parameters (ROS params YAML, section fusion_node or /**; "
             "reference: docs/parameters.md):"]
    lines += [f"  {s.name}: {s.description}" for s in PATTERN_SCHEMA]
    lines += [f"  {s.name} (default {s.default!r}): {s.description}" for s in SCHEMA + NODE_SCHEMA]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Console entry point (`ros2 run wsn_fusion_ros fusion_node`)."""
    args = sys.argv if argv is None else argv
    own = args[1: args.index("--ros-args")] if "--ros-args" in args else args[1:]
    if "-h" in own or "--help" in own:
        print(usage())
        return 0
    if own:
        print(f"{NAME}: error: unexpected arguments {' '.join(own)} (see --help)", file=sys.stderr)
        return 2
    problem = params_file_problem(args)
    if problem:
        print(f"{NAME}: error: {problem}", file=sys.stderr)
        return 2
    try:
        rclpy.init(args=args)
    except Exception as error:  # rclpy reports a bad --params-file or --ros-args this way
        print(f"{NAME}: error: {str(error).strip().splitlines()[0]}", file=sys.stderr)
        return 2
    try:
        node = FusionNode()
    except ParamError as error:
        print(f"{NAME}: error: {error}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    try:
        spin_until_stopped(node, events=node.settings["executor"] == "events")
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
