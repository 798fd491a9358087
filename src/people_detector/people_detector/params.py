"""Parameter checking shared by the core and the nodes. No ROS imports."""
from __future__ import annotations

from typing import Any


class ParameterError(ValueError):
    """A setting out of range; the message names the parameter (shown as one line, exit code 2)."""


def require(name: str, ok: bool, rule: str, value: Any) -> None:
    """Raise ParameterError naming `name` unless `ok`."""
    if not ok:
        raise ParameterError(f"parameter '{name}' must be {rule} (got {value!r})")
