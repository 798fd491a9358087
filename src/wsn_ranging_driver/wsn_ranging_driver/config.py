"""Driver parameters: names, defaults, descriptions (with units) and start-up validation (no rclpy)."""
from __future__ import annotations

import importlib.util
import math
import re
from dataclasses import dataclass
from typing import Any

from .measurement import RangeLimits, StreamParser
from .dwm1001 import Dwm1001Parser
from .nlink import NlinkParser
from .rtb import RtbParser

DIALECTS = ("rtb", "dwm1001", "nlink")
MAX_RECONNECT_BACKOFF_S = 2.0
_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


class ConfigError(ValueError):
    """A parameter value that cannot work; the message names the parameter."""

    def __init__(self, name: str, problem: str) -> None:
        super().__init__(f"parameter '{name}': {problem}")
        self.name = name


@dataclass(frozen=True)
class ParamSpec:
    """One driver parameter: default, description, unit and the values `validate` accepts."""

    name: str
    default: Any
    description: str
    unit: str = ""
    valid: str = ""


PARAMETERS = (
    ParamSpec("port", "/dev/ttyUSB0", "serial device path or pyserial URL (socket://, rfc2217://, loop://)",
              valid="a device path or pyserial URL"),
    ParamSpec("baud", 115200, "serial line speed in baud (DWM1001 shell 115200, LinkTrack 921600)",
              unit="baud", valid="> 0"),
    ParamSpec("dialect", "rtb", "transceiver output format: " + ", ".join(DIALECTS),
              valid="one of " + ", ".join(DIALECTS)),
    ParamSpec("tag_id", "tag_1", "tag id of the topic tags/<tag_id>/ranges for dialects without a tag address (dwm1001)",
              valid="a topic name token ([A-Za-z_][A-Za-z0-9_]*)"),
    ParamSpec("tag_prefix", "tag_", "prefix of the tag id for dialects that report the tag address (rtb, nlink): tag_<address>",
              valid="a topic name token start"),
    ParamSpec("anchor_frame_prefix", "anchor_", "header.frame_id of a range is <prefix><anchor address>",
              valid="not empty"),
    ParamSpec("anchors_frame", "map", "frame_id of the anchor position markers (dwm1001 reports positions)",
              valid="not empty"),
    ParamSpec("range_sigma", 0.1, "range standard deviation in m used where the dialect reports no quality",
              unit="m", valid="> 0"),
    ParamSpec("use_quality", True, "map the dialect's quality figure (RTB DQF, LinkTrack RSSI gap) to the variance"),
    ParamSpec("quality_sigma_best", 0.05, "range standard deviation in m at the best quality (DQF 100 %, LOS)",
              unit="m", valid="> 0"),
    ParamSpec("quality_sigma_worst", 1.0, "range standard deviation in m at the worst quality (DQF 0 %, NLOS)",
              unit="m", valid="> 0"),
    ParamSpec("nlink_los_gap_db", 6.0, "LinkTrack rx_rssi - fp_rssi gap in dB at or below which quality is best",
              unit="dB"),
    ParamSpec("nlink_nlos_gap_db", 10.0, "LinkTrack rx_rssi - fp_rssi gap in dB at or above which quality is worst",
              unit="dB", valid="> nlink_los_gap_db"),
    ParamSpec("min_range", 0.0, "smallest accepted range in m; smaller ones are rejected and counted",
              unit="m", valid=">= 0"),
    ParamSpec("max_range", 100.0, "largest accepted range in m; larger ones are rejected and counted",
              unit="m", valid="> min_range"),
    ParamSpec("reconnect_backoff_max", 2.0, "longest wait in s between tries to (re)open the port, at most 2",
              unit="s", valid="in (0, 2]"),
    ParamSpec("diagnostics_period", 1.0, "period in s of the diagnostics message",
              unit="s", valid="> 0"),
)


@dataclass(frozen=True)
class DriverConfig:
    """Validated driver settings."""

    port: str
    baud: int
    dialect: str
    tag_id: str
    tag_prefix: str
    anchor_frame_prefix: str
    anchors_frame: str
    range_sigma: float
    use_quality: bool
    quality_sigma_best: float
    quality_sigma_worst: float
    nlink_los_gap_db: float
    nlink_nlos_gap_db: float
    min_range: float
    max_range: float
    reconnect_backoff_max: float
    diagnostics_period: float

    def make_parser(self) -> StreamParser:
        """A fresh incremental parser of the configured dialect."""
        limits = RangeLimits(self.min_range, self.max_range)
        if self.dialect == "rtb":
            return RtbParser(limits)
        if self.dialect == "dwm1001":
            return Dwm1001Parser(limits)
        return NlinkParser(limits, self.nlink_los_gap_db, self.nlink_nlos_gap_db)

    def variance(self, quality: float | None) -> float:
        """Range variance in m^2 for a normalised quality (0..1) or ``None`` (no figure)."""
        if quality is None or not self.use_quality:
            return self.range_sigma ** 2
        sigma = self.quality_sigma_worst + (self.quality_sigma_best - self.quality_sigma_worst) * quality
        return sigma ** 2


def coerce(spec: ParamSpec, value: Any) -> Any:
    """A raw parameter value converted to the spec's type (int accepted for float); ``ConfigError`` otherwise."""
    kind = type(spec.default)
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if type(value) is not kind:
        raise ConfigError(spec.name, f"expected {_KIND_NAMES[kind]}, got {value!r}")
    return value


_KIND_NAMES = {str: "a string", int: "an integer", float: "a number", bool: "true or false"}


def validate(values: dict[str, Any]) -> DriverConfig:
    """Check raw parameter values; raise ``ConfigError`` naming the first bad one."""
    _check_port(values["port"])
    _require(values, "baud", values["baud"] > 0, "must be a positive number of baud")
    _require(values, "dialect", values["dialect"] in DIALECTS, f"must be one of {', '.join(DIALECTS)}")
    _require(values, "tag_id", bool(_TOKEN.fullmatch(values["tag_id"])), "must be a topic name token ([A-Za-z_][A-Za-z0-9_]*)")
    _require(values, "tag_prefix", bool(_TOKEN.fullmatch(values["tag_prefix"])), "must be a topic name token start ([A-Za-z_][A-Za-z0-9_]*)")
    _require(values, "anchor_frame_prefix", bool(values["anchor_frame_prefix"].strip()), "must not be empty")
    _require(values, "anchors_frame", bool(values["anchors_frame"].strip()), "must not be empty")
    for name in ("range_sigma", "quality_sigma_best", "quality_sigma_worst", "diagnostics_period"):
        _require(values, name, _positive(values[name]), "must be a positive finite number")
    _require(values, "nlink_nlos_gap_db", values["nlink_nlos_gap_db"] > values["nlink_los_gap_db"],
             "must be larger than nlink_los_gap_db")
    _require(values, "min_range", math.isfinite(values["min_range"]) and values["min_range"] >= 0.0,
             "must be a finite number of metres >= 0")
    _require(values, "max_range", values["max_range"] > values["min_range"], "must be larger than min_range")
    _require(values, "reconnect_backoff_max", 0.0 < values["reconnect_backoff_max"] <= MAX_RECONNECT_BACKOFF_S,
             f"must be in (0, {MAX_RECONNECT_BACKOFF_S}] s")
    return DriverConfig(**values)


def _check_port(port: str) -> None:
    if not port.strip():
        raise ConfigError("port", "must be a device path or a pyserial URL, got an empty string")
    scheme, sep, _ = port.partition("://")
    if sep and not _known_url_scheme(scheme):
        raise ConfigError("port", f"unknown pyserial URL scheme '{scheme}://' in '{port}'")


def _known_url_scheme(scheme: str) -> bool:
    if not re.fullmatch(r"[a-z0-9_]+", scheme):
        return False
    return importlib.util.find_spec(f"serial.urlhandler.protocol_{scheme}") is not None


def _positive(value: float) -> bool:
    return math.isfinite(value) and value > 0.0


def _require(values: dict[str, Any], name: str, ok: bool, problem: str) -> None:
    if not ok:
        raise ConfigError(name, f"{problem}, got {values[name]!r}")
