"""Parameter checking shared by the core and the nodes. No ROS imports."""
from __future__ import annotations

from typing import Any, NamedTuple


class ParameterError(ValueError):
    """A setting out of range; the message names the parameter (shown as one line, exit code 2)."""


def require(name: str, ok: bool, rule: str, value: Any) -> None:
    """Raise ParameterError naming `name` unless `ok`."""
    if not ok:
        raise ParameterError(f"parameter '{name}' must be {rule} (got {value!r})")


class Param(NamedTuple):
    """A declared node parameter: default, description (units in the name or here) and the rule
    its values must follow (docs/parameters.md prints it; empty: any value of the type)."""

    default: Any
    description: str
    valid: str = ""
