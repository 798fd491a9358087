"""transceiver_emulator: play a scenario or a bag's ranges as serial frames of a dialect.

Without --port it opens a pseudo-terminal and prints the path of its device (point the driver's
``port`` parameter at it); with --port it writes to that device or pyserial URL. Frames follow
the source's time stamps (real time) unless --rate sets frames per second (0: as fast as the
port takes them). --garble FRACTION garbles that fraction of the frames (noise, cut, merged
frames, bad checksums). ``--ros-args --params-file FILE`` reads defaults from the file's
``transceiver_emulator: ros__parameters:`` section (keys as the long options, with underscores).
"""
from __future__ import annotations

import argparse
import itertools
import os
import sys
import time
import tty
from collections.abc import Iterable, Iterator
from pathlib import Path

from .cli import EXIT_USAGE, fail, load_node_params, params_files, split_ros_args
from .config import DIALECTS
from .emulation import Epoch, Frame, bag_epochs, encode_epoch, garbled, hallway_epochs

PROGRAM = "transceiver_emulator"


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    parser = argparse.ArgumentParser(prog=PROGRAM, description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dialect", choices=DIALECTS, default="rtb", help="output format (default rtb)")
    parser.add_argument("--port", help="device path or pyserial URL to write to (default: a new pty)")
    parser.add_argument("--link", type=Path, help="also make this symlink to the pty device")
    parser.add_argument("--baud", type=int, default=115200, help="baud for --port devices")
    parser.add_argument("--bag", type=Path, help="rosbag2 bag whose tags/<tag_id>/ranges to play (default: hallway pattern)")
    parser.add_argument("--tag-prefix", default="tag_", help="stripped from bag tag ids to get the address")
    parser.add_argument("--anchor-frame-prefix", default="anchor_", help="stripped from frame ids to get the anchor address")
    parser.add_argument("--tag-id", default="1", help="tag address of the built-in pattern")
    parser.add_argument("--rate", type=float, help="frames per second instead of real time (0: unpaced)")
    parser.add_argument("--garble", type=float, default=0.0, metavar="FRACTION", help="fraction of frames to garble")
    parser.add_argument("--count", type=int, help="stop after this many frames (default: the bag once, the pattern forever)")
    parser.add_argument("--seed", type=int, default=0, help="random seed of noise and garbling")
    return parser


def parse_args(argv: list[str]) -> argparse.Namespace:
    """Arguments with defaults from ``--ros-args --params-file`` files; ``SystemExit(2)`` on errors."""
    own, ros = split_ros_args(argv)
    parser = build_parser()
    for path in params_files(ros):
        try:
            defaults = load_node_params(path, PROGRAM)
        except ValueError as exc:
            parser.exit(EXIT_USAGE, f"{PROGRAM}: error: {exc}\n")
        unknown = sorted(set(defaults) - {a.dest for a in parser._actions})
        if unknown:
            parser.exit(EXIT_USAGE, f"{PROGRAM}: error: params file '{path}': unknown parameter '{unknown[0]}'\n")
        parser.set_defaults(**defaults)
    args = parser.parse_args(own)
    if not 0.0 <= args.garble <= 1.0:
        parser.error(f"--garble must be in [0, 1], got {args.garble}")
    if args.bag is not None and not args.bag.exists():
        parser.error(f"--bag: no bag at '{args.bag}'")
    if args.rate is not None and args.rate < 0:
        parser.error(f"--rate must be >= 0, got {args.rate}")
    return args


def _epochs(args: argparse.Namespace) -> Iterable[Epoch]:
    if args.bag is None:
        return hallway_epochs(tag_id=args.tag_id, seed=args.seed)
    return bag_epochs(args.bag, args.tag_prefix, args.anchor_frame_prefix)


def _timed_frames(epochs: Iterable[Epoch], dialect: str) -> Iterator[tuple[float, Frame]]:
    for epoch in epochs:
        for frame in encode_epoch(epoch, dialect):
            yield epoch.time_s, frame


def play(args: argparse.Namespace, write) -> int:
    """Write the frames with the requested pacing; return how many were written."""
    timed = _timed_frames(_epochs(args), args.dialect)
    if args.count is not None:
        timed = itertools.islice(timed, args.count)
    times, frames = _tee_times(timed)
    start_wall, start_t, sent = time.monotonic(), None, 0
    for frame in garbled(frames, args.dialect, args.garble, args.seed):
        t = next(times)
        start_t = t if start_t is None else start_t
        due = sent / args.rate if args.rate else (t - start_t if args.rate is None else 0.0)
        delay = start_wall + due - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        write(frame.data)
        sent += 1
    return sent


def _tee_times(timed: Iterator[tuple[float, Frame]]) -> tuple[Iterator[float], Iterator[Frame]]:
    first, second = itertools.tee(timed)
    return (t for t, _ in first), (f for _, f in second)


def _pty_writer(link: Path | None):
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    if link is not None:
        link.unlink(missing_ok=True)
        link.symlink_to(path)
    print(path, flush=True)

    def write(data: bytes) -> None:
        view = memoryview(data)
        while view:
            view = view[os.write(master, view):]
    return write


def _port_writer(url: str, baud: int):
    import serial

    port = serial.serial_for_url(url, baudrate=baud)
    return port.write


def main(argv: list[str] | None = None) -> int:
    """Console entry point of ``transceiver_emulator``."""
    args = parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
        write = _pty_writer(args.link) if args.port is None else _port_writer(args.port, args.baud)
        sent = play(args, write)
    except KeyboardInterrupt:
        return 0
    except (OSError, ValueError) as exc:  # includes serial.SerialException and unusable ids
        return fail(PROGRAM, str(exc))
    print(f"{PROGRAM}: sent {sent} frames", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
