"""The detector backends and their parameters, shared by the node and `detect_video`. No ROS imports.

`ssd` (the default) is the SSDLite MobileNetV2 pedestrian model through cv2.dnn; `hog` is OpenCV's
HOG people detector with the tuned settings. Every parameter of both backends is validated,
whichever backend runs, so a bad value never waits for the day someone switches backends.
"""
from __future__ import annotations

from dataclasses import asdict
from typing import Any, Mapping

from .detector import HOG_RULES, PARAM_DOCS as HOG_PARAM_DOCS
from .detector import Detector, HogDetector, HogParams
from .params import Param, require
from .ssd import SSD_PARAM_DOCS, SSD_PARAM_NAMES, SSD_PREFIX, SSD_RULES, SsdDetector, SsdParams

BACKENDS = ("ssd", "hog")
DEFAULT_BACKEND = "ssd"
_SSD_DEFAULTS = asdict(SsdParams())
_HOG_DEFAULTS = asdict(HogParams())
DETECTOR_PARAMS: dict[str, Param] = {
    "backend": Param(DEFAULT_BACKEND, "people detector: 'ssd' (SSDLite MobileNetV2 pedestrian model, "
                                      "cv2.dnn) or 'hog' (OpenCV's HOG people detector, tuned); the "
                                      "other backend's parameters are checked but unused",
                     " or ".join(BACKENDS)),
    **{SSD_PREFIX + k: Param(_SSD_DEFAULTS[k], f"[ssd] {SSD_PARAM_DOCS[k]}", SSD_RULES.get(k, ("",))[0])
       for k in SSD_PARAM_NAMES},
    **{k: Param(_HOG_DEFAULTS[k], f"[hog] {HOG_PARAM_DOCS[k]}", HOG_RULES.get(k, ("",))[0])
       for k in _HOG_DEFAULTS},
}


def ssd_params(values: Mapping[str, Any]) -> SsdParams:
    """SSD settings from `ssd_*` parameter values (missing ones take the defaults); checks them."""
    return SsdParams(**{k: _typed(SSD_PREFIX + k, values[SSD_PREFIX + k]) for k in SSD_PARAM_NAMES
                        if SSD_PREFIX + k in values})


def hog_params(values: Mapping[str, Any]) -> HogParams:
    """HOG settings from parameter values (missing ones take the defaults); checks them."""
    return HogParams(**{k: _typed(k, values[k]) for k in _HOG_DEFAULTS if k in values})


def _typed(name: str, value: Any) -> Any:
    """`value` if it has the type of the parameter's default (an integer passes for a float)."""
    default = DETECTOR_PARAMS[name][0]
    kind = type(default)
    ok = isinstance(value, kind) and not (isinstance(value, bool) and kind is not bool)
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value, ok = float(value), True
    require(name, ok, f"of type {kind.__name__}", value)
    return value


def check_parameters(values: Mapping[str, Any]) -> tuple[str, SsdParams, HogParams]:
    """The backend and both backends' settings of `values`; raises ParameterError naming a bad one."""
    backend = values.get("backend", DEFAULT_BACKEND)
    require("backend", backend in BACKENDS, " or ".join(repr(b) for b in BACKENDS), backend)
    return backend, ssd_params(values), hog_params(values)


def make_detector(values: Mapping[str, Any]) -> Detector:
    """The detector that `values` (parameter name -> value, missing = default) select.

    Raises ParameterError naming a bad parameter, ModelError naming a missing or unusable model file.
    """
    backend, ssd, hog = check_parameters(values)
    return SsdDetector(ssd) if backend == "ssd" else HogDetector(hog)
