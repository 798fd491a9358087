"""Benchmark of wsn_ranging_driver: parser throughput per dialect against a 921,600-baud line, and
the pty -> topic rate the node sustains with zero loss. Prints one Markdown section on stdout."""
from __future__ import annotations

import itertools
import os
import subprocess
import sys
import tempfile
import threading
import time
import tty
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Range

from wsn_ranging_driver.config import DIALECTS, PARAMETERS, validate
from wsn_ranging_driver.driver_node import RangingDriver
from wsn_ranging_driver.emulation import frames, garbled, hallway_epochs

LINE_BYTES_PER_S = 921_600 / 10  # 8N1: 10 bits per byte
PARSE_FRAMES = 20_000
CHUNK = 4096
RATES = [("rtb", 2000), ("rtb", 5000), ("rtb", 8000), ("dwm1001", 1000)]
RUN_S = 3.0
_WRITER = """
import os, sys, time
fd, rate, batch = int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
frames = open(sys.argv[4], 'rb').read().split(b'\\0')
start = time.monotonic()
for i in range(0, len(frames), batch):
    delay = start + i / rate - time.monotonic()
    if delay > 0:
        time.sleep(delay)
    view = memoryview(b''.join(frames[i:i + batch]))
    while view:
        view = view[os.write(fd, view):]
"""


def parser_throughput(dialect: str) -> tuple[float, float, float]:
    """(mean frame bytes, parsed frames/s, multiple of the 921,600-baud frame rate)."""
    stream = list(garbled(itertools.islice(frames(hallway_epochs(), dialect), PARSE_FRAMES), dialect, 0.05, 1))
    data = b"".join(f.data for f in stream)
    chunks = [data[i:i + CHUNK] for i in range(0, len(data), CHUNK)]
    config = validate({spec.name: spec.default for spec in PARAMETERS} | {"dialect": dialect})
    best = 0.0
    for _ in range(3):
        parser = config.make_parser()
        start = time.perf_counter()
        for stamp, chunk in enumerate(chunks):
            parser.feed(chunk, stamp)
        best = max(best, parser.frames / (time.perf_counter() - start))
    frame_bytes = len(data) / len(stream)
    return frame_bytes, best, best / (LINE_BYTES_PER_S / frame_bytes)


def sustained(dialect: str, rate: float, tmp: Path) -> tuple[int, int, int]:
    """(ranges sent, ranges published by the driver, ranges received) for ``RUN_S`` seconds of frames at ``rate`` per second."""
    stream = list(itertools.islice(frames(hallway_epochs(), dialect), int(rate * RUN_S)))
    want = sum(len(f.readings) for f in stream)
    (tmp / "frames").write_bytes(b"\0".join(f.data for f in stream))
    master, slave = os.openpty()
    tty.setraw(slave)
    context = rclpy.Context()
    rclpy.init(context=context)
    driver = RangingDriver(context=context, parameter_overrides=[
        Parameter("port", value=os.ttyname(slave)), Parameter("dialect", value=dialect)])
    counter = Node("bench_counter", context=context)
    received = []
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50000, reliability=ReliabilityPolicy.BEST_EFFORT,
                     durability=DurabilityPolicy.VOLATILE)
    counter.create_subscription(Range, "tags/tag_1/ranges", received.append, qos, raw=True)
    executors = [SingleThreadedExecutor(context=context) for _ in range(2)]
    for executor, node in zip(executors, (driver, counter)):
        executor.add_node(node)
        threading.Thread(target=executor.spin, daemon=True).start()
    try:
        _wait(lambda: driver.port_state == "connected", 5.0)
        subprocess.run([sys.executable, "-c", _WRITER, str(master), str(rate), "10", str(tmp / "frames")],
                       pass_fds=[master], check=True)
        _wait(lambda: len(received) >= want, 5.0)
        published = driver.published
    finally:
        driver.close()
        for executor in executors:
            executor.shutdown(timeout_sec=2.0)
        context.try_shutdown()
        os.close(master)
        os.close(slave)
    return want, published, len(received)


def _wait(condition, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.01)


def main() -> int:
    lines = ["## wsn_ranging_driver", "",
             "Command: `.venv/bin/python bench/bench_driver.py` (part of `make bench`). Parsers: "
             f"{PARSE_FRAMES} hallway frames (5 anchors; 5 % garbled) fed in {CHUNK}-byte chunks, best of 3; "
             "the line rate is 921,600 baud 8N1 (92,160 bytes/s) divided by the mean frame size. Target >= 50x.", "",
             "| dialect | bytes/frame | line frames/s | parser frames/s | multiple of line rate |",
             "|---|---:|---:|---:|---:|"]
    for dialect in DIALECTS:
        size, rate, multiple = parser_throughput(dialect)
        lines.append(f"| {dialect} | {size:.0f} | {LINE_BYTES_PER_S / size:,.0f} | {rate:,.0f} | {multiple:.0f}x |")
    lines += ["", f"pty -> topic: a separate process writes frames to a real pty at a fixed rate for {RUN_S:g} s; "
              "the driver node and a best-effort subscriber spin in-process (rclpy, Fast DDS). Zero loss means "
              "every range sent arrived. Target: 5,000 frames/s with zero loss.", "",
              "| dialect | frames/s offered | ranges/s | ranges sent | published by driver | received | loss |",
              "|---|---:|---:|---:|---:|---:|---:|"]
    with tempfile.TemporaryDirectory() as tmp:
        for dialect, rate in RATES:
            sent, published, got = sustained(dialect, rate, Path(tmp))
            per_frame = sent / (rate * RUN_S)
            lines.append(f"| {dialect} | {rate:,} | {rate * per_frame:,.0f} | {sent:,} | {published:,} | {got:,} "
                         f"| {sent - got:,} |")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
