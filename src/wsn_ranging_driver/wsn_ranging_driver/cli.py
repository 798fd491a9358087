"""Command-line glue shared by the executables: ``--help``, ``--ros-args`` and one-line errors."""
from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import yaml

from .config import ConfigError, ParamSpec

EXIT_USAGE = 2


def fail(program: str, message: str) -> int:
    """Print ``<program>: error: <message>`` as one line on stderr and return the usage exit code."""
    print(f"{program}: error: {' '.join(str(message).split())}", file=sys.stderr)
    return EXIT_USAGE


def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """Split ``argv`` into (own arguments, arguments inside ``--ros-args ... [--]`` sections)."""
    own: list[str] = []
    ros: list[str] = []
    inside = False
    for arg in argv:
        if arg == "--ros-args":
            inside = True
        elif inside and arg == "--":
            inside = False
        else:
            (ros if inside else own).append(arg)
    return own, ros


def params_files(ros_args: Sequence[str]) -> list[Path]:
    """The files named by ``--params-file FILE`` in ROS arguments."""
    return [Path(ros_args[i + 1]) for i, arg in enumerate(ros_args[:-1]) if arg == "--params-file"]


def load_node_params(path: Path, node_name: str) -> dict[str, Any]:
    """The ``<node_name>: ros__parameters:`` mapping of a ROS params file (also ``/**``); ``ValueError`` if unreadable."""
    try:
        document = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"params file '{path}': {exc}") from None
    if not isinstance(document, dict):
        raise ValueError(f"params file '{path}': expected a mapping of node names")
    params: dict[str, Any] = {}
    for key in ("/**", node_name, f"/{node_name}"):
        section = document.get(key) or {}
        params.update(section.get("ros__parameters") or {} if isinstance(section, dict) else {})
    return params


def help_text(program: str, doc: str, specs: Sequence[ParamSpec]) -> str:
    """Usage, the module's description and the parameter table."""
    lines = [f"usage: {program} [--help] [--ros-args [-p NAME:=VALUE ...] [--params-file FILE]]", "",
             doc.strip(), "", "parameters (name, default, meaning):"]
    lines += [f"  {spec.name} ({spec.default!r}): {spec.description}" for spec in specs]
    return "\n".join(lines)


def ros_main(program: str, doc: str, specs: Sequence[ParamSpec], args: Sequence[str] | None,
             run: Callable[[], None]) -> int:
    """Run a ROS executable: help, argument and parameter errors as one line with exit code 2."""
    import rclpy  # the ROS shell only; the parsers never import it

    argv = list(sys.argv[1:] if args is None else args)
    own, ros = split_ros_args(argv)
    if "-h" in own or "--help" in own:
        print(help_text(program, doc, specs))
        return 0
    if own:
        return fail(program, f"unexpected argument '{own[0]}' (ROS arguments go after --ros-args)")
    for path in params_files(ros):
        if not path.is_file():
            return fail(program, f"params file '{path}' not found")
    try:
        rclpy.init(args=[program, *argv])
    except Exception as exc:  # rclpy raises its own error types for bad --ros-args
        return fail(program, f"bad ROS arguments: {str(exc).splitlines()[0]}")
    try:
        run()
    except ConfigError as exc:
        return fail(program, str(exc))
    except KeyboardInterrupt:
        pass
    finally:
        rclpy.try_shutdown()
    return 0
