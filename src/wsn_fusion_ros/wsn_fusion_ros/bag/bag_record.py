"""`bag_record`: record topics of the ROS graph, undecoded, into a new MCAP bag (rosbag2 v9).

Topic types come from the graph, looked up again every DISCOVERY_PERIOD seconds so that topics
appearing later are recorded too; each topic's publishers' offered QoS is recorded (adapted to one
profile, as rosbag2 does). Ctrl-C (SIGINT) or SIGTERM closes the bag with its metadata.
"""
from __future__ import annotations

import argparse
import sys
from functools import partial
from pathlib import Path
from typing import Sequence

import rclpy
from rclpy.node import Node

from .. import cli
from .bag_graph import from_profile, message_class, to_profile
from .bag_plan import absolute_topic, adapted_qos, is_recorded_by_all
from .bagio import BagWriter

PROG = "bag_record"
DISCOVERY_PERIOD = 0.2  # s
SUBSCRIPTION_DEPTH = 100  # queue of the recorder's subscriptions, whatever the publishers keep


class Recorder:
    """Subscribes (raw) to the wanted topics as they appear and writes what arrives."""

    def __init__(self, node: Node, writer: BagWriter, requested: Sequence[str] | None) -> None:
        self._node = node
        self._writer = writer
        self._requested = None if requested is None else {absolute_topic(t) for t in requested}
        self._recording: set[str] = set()
        self._unrecordable: set[str] = set()
        self.counts: dict[str, int] = {}
        self.discover()
        node.create_timer(DISCOVERY_PERIOD, self.discover)

    def _wanted(self, topic: str) -> bool:
        if topic in self._recording or topic in self._unrecordable:
            return False
        return is_recorded_by_all(topic) if self._requested is None else topic in self._requested

    def discover(self) -> None:
        """Start recording every wanted topic that now has a publisher."""
        for topic, types in self._node.get_topic_names_and_types():
            if self._wanted(topic):
                self._start(topic, types)

    def _start(self, topic: str, types: Sequence[str]) -> None:
        offers = [from_profile(i.qos_profile)
                  for i in self._node.get_publishers_info_by_topic(topic)]
        if not offers:
            return  # only subscribers so far: the offered QoS is not known yet
        log = self._node.get_logger()
        if len(types) > 1:
            log.warning(f"{topic} has several types {types}: recording {types[0]}")
        recorded_qos = adapted_qos(offers)
        try:
            msg_class = message_class(types[0])
            self._writer.add_topic(topic, types[0], recorded_qos)
        except Exception as error:  # unknown to this environment or to the bag's typestore
            log.warning(f"{topic} not recorded: {str(error).splitlines()[0]}")
            self._unrecordable.add(topic)
            return
        profile = to_profile(recorded_qos)
        profile.depth = max(profile.depth, SUBSCRIPTION_DEPTH)
        self._node.create_subscription(msg_class, topic, partial(self._write, topic), profile,
                                       raw=True)
        self._recording.add(topic)
        self.counts[topic] = 0
        log.info(f"recording {topic} ({types[0]})")

    def _write(self, topic: str, data: bytes) -> None:
        self._writer.write_raw(topic, data, self._node.get_clock().now().nanoseconds)
        self.counts[topic] += 1


def build_parser() -> cli.OneLineParser:
    """The command line of bag_record."""
    parser = cli.OneLineParser(prog=PROG, description=(
        "Record topics into a new rosbag2 bag (MCAP, version 9: Jazzy's `ros2 bag play` reads it) "
        "with raw subscriptions and each topic's offered QoS. Ctrl-C stops and closes the bag. "
        "ROS arguments go after --ros-args."))
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="BAG",
                        help="bag folder to create (must not exist)")
    parser.add_argument("--all", action="store_true",
                        help="record every topic, also those appearing later "
                        "(not /rosout, /parameter_events, hidden topics)")
    parser.add_argument("topics", nargs="*", metavar="TOPIC", help="topics to record")
    return parser


def record(args: argparse.Namespace, argv: Sequence[str]) -> None:
    """Record until interrupted, then close the bag."""
    if args.all == bool(args.topics):
        raise ValueError("give either --all or one or more topics")
    writer = BagWriter(args.output)
    rclpy.init(args=[PROG, *argv])
    node = rclpy.create_node(PROG)
    try:
        with writer:
            recorder = Recorder(node, writer, None if args.all else args.topics)
            cli.spin_until_stopped(node)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    total = sum(recorder.counts.values())
    print(f"{PROG}: wrote {total} messages on {len(recorder.counts)} topics to {args.output}",
          file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(cli.strip_ros_args(argv))
    return cli.run(PROG, lambda: record(args, argv))


if __name__ == "__main__":
    sys.exit(main())
