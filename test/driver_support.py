"""Helpers for the wsn_ranging_driver tests: a real pseudo-terminal and an in-process ROS graph."""
from __future__ import annotations

import contextlib
import os
import threading
import time
import tty
from collections.abc import Callable, Iterator
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Range

from wsn_ranging_driver.driver_node import RangingDriver


class Pty:
    """A pseudo-terminal in raw mode, reachable through a stable symlink (like /dev/serial/by-id)."""

    def __init__(self, link: Path) -> None:
        self.link = link
        self.master = -1
        self.slave = -1
        self.open()

    def open(self) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.link.unlink(missing_ok=True)
        self.link.symlink_to(os.ttyname(self.slave))

    def close(self) -> None:
        """Unplug: the device vanishes and readers get an error."""
        self.link.unlink(missing_ok=True)
        for fd in (self.master, self.slave):
            os.close(fd)
        self.master = self.slave = -1

    def write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            view = view[os.write(self.master, view):]


class RangeCollector(Node):
    """Subscribes to a range topic (best effort, deep history) and keeps every message as CDR bytes."""

    def __init__(self, context: rclpy.Context, topic: str) -> None:
        super().__init__("range_collector", context=context)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50000,
                         reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
        self.raw: list[bytes] = []
        self.create_subscription(Range, topic, self.raw.append, qos, raw=True)

    def messages(self) -> list[Range]:
        """The received messages, decoded."""
        return [deserialize_message(data, Range) for data in self.raw]


def write_frames(pty: Pty, frames: list, received: Callable[[], int], window: int = 800,
                 batch: int = 20) -> None:
    """Write emulated frames in batches, never more than ``window`` ranges ahead of the subscriber.

    Best-effort delivery drops what a slow subscriber cannot take; the window makes the test
    check that nothing is lost or duplicated by the driver, whatever the machine's speed."""
    sent = 0
    for i in range(0, len(frames), batch):
        wait_for(lambda: received() >= sent - window, 10.0)
        chunk = frames[i:i + batch]
        pty.write(b"".join(f.data for f in chunk))
        sent += sum(len(f.readings) for f in chunk)


@contextlib.contextmanager
def ros_context() -> Iterator[rclpy.Context]:
    """A private rclpy context, shut down afterwards."""
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        context.try_shutdown()


@contextlib.contextmanager
def spinning(context: rclpy.Context, *nodes: Node) -> Iterator[None]:
    """Spin each node in its own single-threaded executor thread (rclpy's fastest way)."""
    executors = [SingleThreadedExecutor(context=context) for _ in nodes]
    threads = []
    for executor, node in zip(executors, nodes):
        executor.add_node(node)
        threads.append(threading.Thread(target=executor.spin, daemon=True))
        threads[-1].start()
    try:
        yield
    finally:
        for executor, thread in zip(executors, threads):
            executor.shutdown(timeout_sec=2.0)
            thread.join(timeout=2.0)


def make_driver(context: rclpy.Context, **params) -> RangingDriver:
    """A driver node with parameter overrides."""
    overrides = [Parameter(name, value=value) for name, value in params.items()]
    return RangingDriver(context=context, parameter_overrides=overrides)


def wait_for(condition: Callable[[], bool], timeout_s: float) -> bool:
    """Poll until ``condition()`` holds or the timeout passes."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.005)
    return condition()
