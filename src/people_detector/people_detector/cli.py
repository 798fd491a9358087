"""Command-line glue for the executables: `--help`, one-line errors with exit code 2, node start-up."""
from __future__ import annotations

import argparse
import sys
from typing import Any, Callable, NoReturn, Optional, Sequence

from .params import Param, ParameterError
from .ssd import ModelError

EXIT_USAGE = 2


class OneLineParser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line (`prog: error: ...`) and exit code 2."""

    def error(self, message: str) -> NoReturn:
        fail(self.prog, message)


def fail(program: str, message: str) -> NoReturn:
    """Print `program: error: message` as one line on stderr and exit with code 2."""
    print(f"{program}: error: {' '.join(str(message).split())}", file=sys.stderr)
    raise SystemExit(EXIT_USAGE)


def run_node(program: str, description: str, make_node: Callable[[], Any], parameters: dict[str, Param],
             argv: Optional[Sequence[str]] = None) -> int:
    """Start a ROS node: parse `--help`, init rclpy with `--ros-args`, spin until done or Ctrl-C."""
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.utilities import remove_ros_args

    argv = list(sys.argv if argv is None else argv)
    table = "\n".join(f"  {name} (default {p.default!r}): {p.description}" for name, p in parameters.items())
    parser = OneLineParser(prog=program, description=description, formatter_class=argparse.RawDescriptionHelpFormatter,
                           epilog=f"ROS arguments: --ros-args [-p NAME:=VALUE] [--params-file FILE]\n\n"
                                  f"parameters:\n{table}")
    try:
        own_args = remove_ros_args(argv)[1:]
    except Exception as exc:  # rclpy's RCLError for a bad --ros-args section or params file
        fail(program, f"bad ROS arguments: {str(exc).splitlines()[0]}")
    parser.parse_args(own_args)
    rclpy.init(args=argv)
    node, executor = None, SingleThreadedExecutor()
    try:
        node = make_node()
        executor.add_node(node)
        executor.spin_until_future_complete(node.done)
    except (ParameterError, ParameterException, ModelError) as exc:
        fail(program, str(exc))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:  # rcl's error when a signal shut the context down mid-spin (its wait
        if rclpy.ok():  # set refused): that is the stop
            raise
    finally:
        executor.shutdown()  # before rclpy shuts down, or the executor's clean-up fails at exit
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def declare_parameters(node: Any, specs: dict[str, Param]) -> dict[str, Any]:
    """Declare each `name: Param` on `node`; the values as set at start-up."""
    from rcl_interfaces.msg import ParameterDescriptor

    return {name: node.declare_parameter(name, default, ParameterDescriptor(description=doc)).value
            for name, (default, doc, _) in specs.items()}
