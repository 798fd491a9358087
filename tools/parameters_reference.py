"""Writes docs/parameters.md from the nodes' parameter schemas (`make docs`).

Every node's parameters come from the schema the node declares them from: fusion_node's
`wsn_fusion_ros.params`, ranging_driver's `wsn_ranging_driver.config`, people_detector's and
video_source's parameter tables. test/test_docs.py fails when the file is stale.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Iterable, NamedTuple

from people_detector.detector_node import ALL_PARAMS as DETECTOR_PARAMS
from people_detector.video_source_node import PARAMS as VIDEO_SOURCE_PARAMS
from wsn_fusion_ros import params as fusion
from wsn_ranging_driver.config import PARAMETERS as DRIVER_PARAMETERS

OUTPUT = Path(__file__).resolve().parents[1] / "docs" / "parameters.md"
UNIT_SUFFIXES = {"_px": "px", "_s": "s", "_hz": "Hz"}  # people_detector names carry their unit


class Row(NamedTuple):
    name: str
    kind: str
    default: str
    unit: str
    valid: str
    description: str


def fusion_rows() -> list[Row]:
    """fusion_node: the schema, the node-only settings and the user-named ones."""
    rows = []
    for spec in fusion.PATTERN_SCHEMA + fusion.SCHEMA + fusion.NODE_SCHEMA:
        kind = spec.kind.__name__ + (f"[{spec.length}]" if spec.length else "")
        default = "required" if spec.default is None else _value(spec.default)
        valid = spec.check.text if spec.check else ""
        rows.append(Row(spec.name, kind, default, spec.unit, valid, spec.description))
    return rows


def driver_rows() -> list[Row]:
    return [Row(s.name, type(s.default).__name__, _value(s.default), s.unit, s.valid, s.description)
            for s in DRIVER_PARAMETERS]


def table_rows(params: dict[str, Any]) -> list[Row]:
    """people_detector and video_source: {name: Param(default, description, valid)}."""
    return [Row(name, type(p.default).__name__, _value(p.default), _unit(name), p.valid,
                p.description) for name, p in params.items()]


def _unit(name: str) -> str:
    return next((unit for suffix, unit in UNIT_SUFFIXES.items() if name.endswith(suffix)), "")


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    return f'"{value}"' if isinstance(value, str) else str(value)


def _cell(text: str) -> str:
    """Table-cell text: pipes escaped, and angle brackets, which Markdown would take for HTML."""
    return (text.replace("|", "\\|").replace("<", "&lt;").replace(">", "&gt;")
            .replace("\n", " "))


def section(title: str, intro: str, rows: Iterable[Row]) -> list[str]:
    lines = [f"## {title}", "", intro, "", "| name | type | default | unit | valid | description |",
             "|---|---|---|---|---|---|"]
    lines += ["| " + " | ".join([f"`{row.name}`", row.kind, f"`{_cell(row.default)}`", row.unit,
                                 _cell(row.valid), _cell(row.description)]) + " |" for row in rows]
    return lines + [""]


def render() -> str:
    """The whole reference, as Markdown."""
    lines = ["# Parameters", "",
             "Every parameter of every node: name, type, default, unit, the values it accepts and "
             "what it does. Generated from the schemas by `make docs` (`tools/parameters_reference.py`); "
             "do not edit by hand. A bad value stops the node with one line naming the parameter "
             "(exit code 2).", "",
             "Set them in a ROS params YAML (`<node name or /**>: ros__parameters: {...}`, nested "
             "maps flatten to the dotted names) passed with `--ros-args --params-file FILE`, or one "
             "at a time with `-p name:=value`. `evaluate` and `simulate --params-out` read and "
             "write the same YAML as `fusion_node`.", ""]
    lines += section("fusion_node (wsn_fusion_ros)", "The same params file serves `fusion_node` and "
                     "`evaluate` (section `fusion_node:` or `/**`). Names with `<...>` are chosen "
                     "by the user. Defaults run the bundled demo; `bags/<scenario>.yaml` are complete "
                     "examples.", fusion_rows())
    lines += section("ranging_driver (wsn_ranging_driver)", "Serial transceiver driver; section "
                     "`ranging_driver:` (see src/wsn_ranging_driver/README.md).", driver_rows())
    lines += section("people_detector (people_detector)", "Camera frames to person boxes; section "
                     "`people_detector:`. Parameters marked [ssd] or [hog] belong to that backend.",
                     table_rows(DETECTOR_PARAMS))
    lines += section("video_source (people_detector)", "A video file or camera as "
                     "`camera/image_raw` and `camera/camera_info`; section `video_source:`.",
                     table_rows(VIDEO_SOURCE_PARAMS))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=Path, default=OUTPUT)
    args = parser.parse_args(argv)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(render())
    print(f"wrote {args.output}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
