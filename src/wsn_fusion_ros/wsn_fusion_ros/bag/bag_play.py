"""`bag_play`: publish a rosbag2 bag's raw messages with their recorded types and QoS, and /clock.

The player never decodes a message: the CDR bytes of the bag go onto the wire as recorded, paced
by the recorded log times (scaled by --rate), while /clock carries the bag time so that nodes
with `use_sim_time` follow the bag.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Sequence

import rclpy
from builtin_interfaces.msg import Time
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from . import bagio

from .. import cli
from .bag_graph import message_class, to_profile
from .bag_plan import CLOCK_TOPIC, Pacer, adapted_qos, playback_start_ns, select_topics

PROG = "bag_play"
ACK_TIMEOUT = 2.0  # s, for the last reliable messages at the end
LINGER = 0.5  # s, for the last best-effort messages at the end
PLAYING_LOG = "playing"  # logged once subscribers are matched, before the first message
CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)  # as rclcpp ClockQoS


class Player:
    """Publishes the selected topics of one bag, paced, with /clock; one pass per `play_once`."""

    def __init__(self, node: Node, bag: Path, topics: Sequence[bagio.TopicInfo], start_ns: int,
                 rate: float, clock_hz: float) -> None:
        self._node = node
        self._bag = bag
        self._start_ns = start_ns
        self._rate = rate
        self._clock_period = 1.0 / clock_hz
        self._next_clock = 0.0
        self._clock = node.create_publisher(Clock, CLOCK_TOPIC, CLOCK_QOS)
        self._publishers = self._create_publishers(topics)

    def _create_publishers(self, topics: Sequence[bagio.TopicInfo]) -> dict[str, Publisher]:
        """One publisher per topic whose type is installed, with its recorded QoS."""
        publishers = {}
        for info in topics:
            try:
                msg_class = message_class(info.msgtype)
            except ValueError as error:
                self._node.get_logger().warning(f"{info.topic} not played: {error}")
                continue
            publishers[info.topic] = self._node.create_publisher(
                msg_class, info.topic, to_profile(adapted_qos(info.offered_qos)))
        if not publishers:
            raise ValueError(f"{self._bag}: none of the selected topics has an installed type")
        return publishers

    def wait_for_subscribers(self, timeout_s: float = 0.0) -> bool:
        """Wait until every played topic has a matched subscription; False on shutdown.

        With `timeout_s` > 0, RuntimeError naming the topics still without one after that long.
        """
        self._node.get_logger().info("waiting for a subscriber on each of "
                                     + ", ".join(self._publishers))
        deadline = time.monotonic() + timeout_s
        while rclpy.ok():
            lonely = [t for t, p in self._publishers.items() if p.get_subscription_count() == 0]
            if not lonely:
                return True
            if timeout_s > 0 and time.monotonic() > deadline:
                raise RuntimeError(f"no subscriber on {', '.join(lonely)} after {timeout_s:g} s "
                                   "(--wait-timeout)")
            time.sleep(0.05)
        return False

    def play_once(self, wall_start: float) -> int:
        """Publish one pass from the start time, the first message due at wall_start.

        Returns the number of messages published; stops early when ROS shuts down.
        """
        pacer = Pacer(self._start_ns, wall_start, self._rate)
        published = 0
        for message in bagio.read_raw(self._bag, self._publishers, self._start_ns):
            if not self._wait_until(pacer, message.log_time_ns):
                break
            self._publishers[message.topic].publish(message.data)
            published += 1
        return published

    def finish(self) -> None:
        """Let subscribers take the last messages before the publishers go.

        Reliable ones acknowledge them; best-effort ones cannot, so the player lingers a moment
        (exiting at once lost the last best-effort message now and then in the tests).
        """
        for publisher in self._publishers.values():
            publisher.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT))
        time.sleep(LINGER)

    def _wait_until(self, pacer: Pacer, log_time_ns: int) -> bool:
        """Sleep until a message is due, publishing /clock meanwhile; False on shutdown."""
        due = pacer.due(log_time_ns)
        while rclpy.ok():
            now = time.monotonic()
            if now >= self._next_clock:
                bag_now = min(max(pacer.bag_time_ns(now), self._start_ns), log_time_ns)
                self._publish_clock(bag_now)
                self._next_clock = now + self._clock_period
            if now >= due:
                return True
            time.sleep(min(due, self._next_clock) - now)
        return False

    def _publish_clock(self, bag_time_ns: int) -> None:
        sec, nanosec = divmod(bag_time_ns, 1_000_000_000)
        self._clock.publish(Clock(clock=Time(sec=sec, nanosec=nanosec)))


def build_parser() -> cli.OneLineParser:
    """The command line of bag_play."""
    parser = cli.OneLineParser(prog=PROG, description=(
        "Play a rosbag2 bag (MCAP or sqlite3) through DDS: each topic's raw messages with its "
        "recorded type and QoS, paced by the recorded log times, and /clock with the bag time "
        "(for nodes with use_sim_time). ROS arguments go after --ros-args."))
    parser.add_argument("bag", type=Path, help="bag folder (with metadata.yaml) or bag file")
    parser.add_argument("--rate", type=float, default=1.0,
                        help="playback speed factor (default 1.0; 10 = ten times faster)")
    parser.add_argument("--loop", action="store_true", help="play the bag again and again")
    parser.add_argument("--topics", nargs="+", metavar="TOPIC",
                        help="play only these topics (default: all)")
    parser.add_argument("--start-offset", type=float, default=0.0, metavar="S",
                        help="start S seconds into the bag (default 0)")
    parser.add_argument("--wait-for-subscribers", action="store_true",
                        help="before the first message, wait until every played topic has a "
                        "subscriber (then --delay)")
    parser.add_argument("--wait-timeout", type=float, default=0.0, metavar="S",
                        help="with --wait-for-subscribers: give up after S seconds (wall) with "
                        "an error naming the topics still without a subscriber (default 0: wait "
                        "forever)")
    parser.add_argument("--delay", type=float, default=1.0, metavar="S",
                        help="wait S seconds (wall) before the first message so that subscribers "
                        "discover the publishers (default 1.0)")
    parser.add_argument("--clock-rate", type=float, default=40.0, metavar="HZ",
                        help="how often /clock is published, wall clock (default 40)")
    return parser


def play(args: argparse.Namespace, argv: Sequence[str]) -> None:
    """Check the arguments and the bag, then play it until done or interrupted."""
    for name in ("rate", "clock_rate"):
        if getattr(args, name) <= 0:
            raise ValueError(f"--{name.replace('_', '-')} must be > 0")
    for name in ("delay", "wait_timeout"):
        if getattr(args, name) < 0:
            raise ValueError(f"--{name.replace('_', '-')} must be >= 0")
    info = bagio.bag_info(args.bag)
    topics = [info.topics[t] for t in select_topics(info.topics, args.topics)]
    start_ns = playback_start_ns(info, args.start_offset)
    rclpy.init(args=[PROG, *argv])
    node = rclpy.create_node(PROG)
    try:
        player = Player(node, args.bag, topics, start_ns, args.rate, args.clock_rate)
        if args.wait_for_subscribers and not player.wait_for_subscribers(args.wait_timeout):
            return
        wall_start = time.monotonic() + args.delay
        node.get_logger().info(f"{PLAYING_LOG} {args.bag} at rate {args.rate:g} in {args.delay:g} s")
        while player.play_once(wall_start) and args.loop and rclpy.ok():
            wall_start = time.monotonic()
        if rclpy.ok():  # played through, not stopped by a signal
            player.finish()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:  # rcl refuses a publish racing a signal's shutdown: that is the stop
        if rclpy.ok():
            raise
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(cli.strip_ros_args(argv))
    return cli.run(PROG, lambda: play(args, argv))


if __name__ == "__main__":
    sys.exit(main())
