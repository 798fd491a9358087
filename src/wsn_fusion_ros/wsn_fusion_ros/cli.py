"""Shared command-line behaviour: known errors end in one line and exit code 2, no traceback."""
from __future__ import annotations

import argparse
import sys
from typing import Callable, Sequence

import yaml
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

from .bag.bagio import BagError
from .params import ParamError

EXPECTED_ERRORS: tuple[type[Exception], ...] = (ParamError, BagError, OSError, ValueError,
                                                RuntimeError)


def run(prog: str, body: Callable[[], int | None]) -> int:
    """Run a command body; expected errors print `prog: error: ...` and return 2."""
    try:
        return body() or 0
    except KeyboardInterrupt:
        return 130
    except EXPECTED_ERRORS as error:
        print(f"{prog}: error: {(str(error).splitlines() or [repr(error)])[0]}", file=sys.stderr)
        return 2


class OneLineParser(argparse.ArgumentParser):
    """ArgumentParser whose usage errors are one line (`prog: error: ...`, exit 2), no usage dump."""

    def error(self, message: str) -> None:  # argparse's hook; it must not return
        print(f"{self.prog}: error: {message} (see --help)", file=sys.stderr)
        sys.exit(2)


def parser(prog: str, description: str) -> argparse.ArgumentParser:
    """An ArgumentParser whose usage errors exit 2 with one line."""
    return OneLineParser(prog=prog, description=description)


def strip_ros_args(argv: Sequence[str]) -> list[str]:
    """The command-line arguments without any `--ros-args ...` blocks (as rcl reads them)."""
    return remove_ros_args(["prog", *argv])[1:]


def params_file_problem(argv: Sequence[str]) -> str | None:
    """Why a `--params-file` given after `--ros-args` cannot be read, or None.

    rcl reports this itself in several lines; checking first keeps the error to one line.
    """
    argv = list(argv)
    for index, arg in enumerate(argv[:-1]):
        if arg == "--params-file":
            path = argv[index + 1]
            try:
                with open(path, encoding="utf-8") as handle:
                    yaml.safe_load(handle)
            except (OSError, yaml.YAMLError) as error:
                return f"--params-file {path}: {str(error).strip().splitlines()[0]}"
    return None


EVENTS_SPIN_S = 0.1  # s: the EventsExecutor returns to Python at least this often


def spin_until_stopped(node: Node, events: bool = False) -> None:
    """Spin until Ctrl-C (SIGINT) or SIGTERM; rclpy 7.1 raises ExternalShutdownException too, and
    rcl's error (RuntimeError) when the signal shut the context down while a wait set was made.
    With `events`, on rclpy.experimental's EventsExecutor one callback at a time: its spin()
    stays in C++ and never sees the signal."""
    try:
        if events:
            executor = EventsExecutor()
            executor.add_node(node)
            while rclpy.ok():
                executor.spin_once(timeout_sec=EVENTS_SPIN_S)
        else:
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if rclpy.ok():
            raise
