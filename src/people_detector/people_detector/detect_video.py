"""`detect_video`: run the people detector over a video offline, write MOTChallenge boxes, score them.

The detector is the `ssd` backend unless `--backend hog` (or a params file's `backend`) says
otherwise. Rows are `frame,-1,x,y,w,h,score,-1,-1,-1` (frames counted from 1). With `--gt` (a MOTChallenge
ground-truth file) it prints precision, recall and F1 at IoU >= 0.5 and the detector's frames per
second, and writes them as JSON (`--metrics`).
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any, Iterable, Optional, Sequence, TextIO

import cv2
import numpy as np
import yaml

from .cli import OneLineParser, fail
from .backends import BACKENDS, DETECTOR_PARAMS, check_parameters, make_detector
from .detector import DefaultHogDetector, Detector, parse_roi
from .evaluation import read_mot, score_sequence, write_mot_rows
from .params import ParameterError
from .ssd import ModelError
from .video import VideoError, VideoReader


def build_parser() -> OneLineParser:
    """The command line of `detect_video`."""
    parser = OneLineParser(prog="detect_video", description=__doc__.split("\n\n")[0])
    parser.add_argument("video", type=Path, help="video file (anything OpenCV reads)")
    parser.add_argument("--gt", type=Path, help="MOTChallenge ground truth (frame,id,x,y,w,h,flag,...)")
    parser.add_argument("--output", type=Path, help="write the boxes here (MOTChallenge rows); default stdout")
    parser.add_argument("--metrics", type=Path,
                        help="with --gt: write the scores as JSON here (default: OUTPUT with suffix "
                             ".metrics.json, or detect_video.metrics.json)")
    parser.add_argument("--params", type=Path,
                        help="people_detector params YAML (people_detector: ros__parameters: ...) "
                             "for the detector settings (backend, ssd_*, HOG settings, roi_px); "
                             "default: the built-in settings")
    parser.add_argument("--backend", choices=BACKENDS,
                        help="detector backend (default: the params file's, else ssd)")
    parser.add_argument("--opencv-default", action="store_true",
                        help="use OpenCV's HOG with default settings instead (the HOG baseline)")
    parser.add_argument("--threads", type=int, default=-1,
                        help="cv2.setNumThreads value (-1 = OpenCV default, all cores)")
    return parser


def load_params(path: Path) -> dict[str, Any]:
    """The detector settings (and `roi_px`) of a people_detector params YAML; raises ParameterError."""
    try:
        doc = yaml.safe_load(path.read_text()) or {}
        section = doc["people_detector"]["ros__parameters"]
    except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise ParameterError(f"params file '{path}': no people_detector: ros__parameters: ({exc})") from None
    if not isinstance(section, dict):
        raise ParameterError(f"params file '{path}': people_detector: ros__parameters: is not a mapping")
    return {k: v for k, v in section.items() if k in DETECTOR_PARAMS or k == "roi_px"}


def build_detector(values: dict[str, Any], opencv_default: bool) -> Detector:
    """The detector of `values` (see load_params), or OpenCV's default HOG; raises ParameterError, ModelError."""
    if opencv_default:
        check_parameters(values)
        return DefaultHogDetector()
    return make_detector(values)


def run(frames: Iterable[np.ndarray], detector: Detector, roi: Any, out: TextIO) -> tuple[dict[int, list], float]:
    """Detect on every frame, writing rows to `out`; boxes per frame and the detector's seconds."""
    boxes, busy = {}, 0.0
    for number, frame in enumerate(frames, 1):
        start = time.perf_counter()
        boxes[number] = detector.detect(frame, roi)
        busy += time.perf_counter() - start
        write_mot_rows(out, number, boxes[number])
    return boxes, busy


def report(boxes: dict[int, list], busy_s: float, gt: Path, metrics_path: Path) -> None:
    """Score against the ground truth, print one summary line and write the JSON."""
    score = score_sequence(boxes, read_mot(gt))
    fps = len(boxes) / busy_s if busy_s > 0 else 0.0
    metrics = {**score.as_dict(), "iou_threshold": 0.5, "frames": len(boxes), "fps": fps}
    print(f"precision {score.precision:.3f}  recall {score.recall:.3f}  F1 {score.f1:.3f}  "
          f"{fps:.1f} frames/s ({len(boxes)} frames)", file=sys.stderr)
    metrics_path.write_text(json.dumps(metrics, indent=2) + "\n")


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Console entry point of `detect_video`."""
    args = build_parser().parse_args(argv)
    cv2.setNumThreads(args.threads)
    try:
        values = load_params(args.params) if args.params else {}
        if args.backend:
            values["backend"] = args.backend
        roi = parse_roi(values.get("roi_px", []))
        detector = build_detector(values, args.opencv_default)
        reader = VideoReader(str(args.video))
        if args.gt is not None and not args.gt.is_file():
            raise ParameterError(f"ground truth '{args.gt}' not found")
    except (ParameterError, ModelError, VideoError) as exc:
        fail("detect_video", str(exc))
    out = args.output.open("w") if args.output else sys.stdout
    try:
        boxes, busy = run(reader.frames(), detector, roi, out)
    finally:
        reader.close()
        if args.output:
            out.close()
    if args.gt:
        default = args.output.with_suffix(".metrics.json") if args.output else Path("detect_video.metrics.json")
        try:
            report(boxes, busy, args.gt, args.metrics or default)
        except ValueError as exc:
            fail("detect_video", str(exc))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
