"""People detector on the TUD-Campus video: the SSD backend against tuned HOG and OpenCV's HOG defaults.

Prints one Markdown section. Precision, recall and F1 at IoU >= 0.5 against the MOTChallenge
ground truth. Speed: frames per second of the whole pipeline (decode the video file -> boxes) and
of the detector alone (frames decoded beforehand); the best of a few interleaved passes, so a busy
host hurts every detector alike. A second table runs the same frames downscaled to 0.4x
(256x192, people 52-124 px tall). Skips (prints a note) when ../shared/data is absent.
"""
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import cv2

from people_detector.detections import Box
from people_detector.detector import (OPENCV_SAMPLE_SHRINK, DefaultHogDetector, HogDetector, HogParams,
                                      refine_window)
from people_detector.evaluation import read_mot, score_sequence
from people_detector.ssd import SsdDetector, SsdParams
from people_detector.video import VideoReader

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "video-tud-campus"
VIDEO = DATA / "TUD-Campus.mp4"
PASSES = 7  # timed passes of each detector; the slow OpenCV-default HOG runs in the first SLOW_PASSES only
SLOW_PASSES = 3
THREADS = os.cpu_count() or 1
SMALL_SCALE = 0.4
UPSCALE = 2.5  # OpenCV's default HOG sees the small frames upscaled back to about the original size
TARGET_F1, TARGET_FPS, TARGET_SMALL_F1 = 0.80, 25.0, 0.70
SENSITIVITY_WIDTHS_PX = (320, 352, 368, 380, 400, 416)


def detect_frames(detector, frames):
    """Boxes per frame (frames numbered from 1)."""
    return {k: detector.detect(f) for k, f in enumerate(frames, 1)}


def pipeline_pass(detector):
    """Boxes per frame and seconds of one pass decode -> boxes over the video file."""
    start = time.perf_counter()
    reader = VideoReader(str(VIDEO))
    boxes = detect_frames(detector, reader.frames())
    reader.close()
    return boxes, time.perf_counter() - start


def timed(runs, frames, slow):
    """Boxes, best detector-only frames/s, best whole-pipeline frames/s and least CPU ms per frame
    (this process, all threads; detector only) of each detector.

    `runs` maps a name to (detector, frame transform or None); a transformed run (the small-people
    benchmark) has no whole-pipeline time. Passes interleave the detectors; those named in `slow`
    take part in the first SLOW_PASSES passes only.
    """
    detect_s = {name: float("inf") for name in runs}
    cpu_s = dict(detect_s)
    pipeline_s = {name: float("inf") for name, (_, transform) in runs.items() if transform is None}
    boxes = {}
    prepared = {name: [transform(f) for f in frames] if transform else frames for name, (_, transform) in runs.items()}
    for number in range(PASSES):
        for name, (detector, _) in runs.items():
            if name in slow and number >= SLOW_PASSES:
                continue
            start, cpu = time.perf_counter(), time.process_time()
            boxes[name] = detect_frames(detector, prepared[name])
            detect_s[name] = min(detect_s[name], time.perf_counter() - start)
            cpu_s[name] = min(cpu_s[name], time.process_time() - cpu)
            if name in pipeline_s:
                pipeline_s[name] = min(pipeline_s[name], pipeline_pass(detector)[1])
    n = len(frames)
    return (boxes, {k: n / s for k, s in detect_s.items()}, {k: n / s for k, s in pipeline_s.items()},
            {k: 1000.0 * s / n for k, s in cpu_s.items()})


def scaled(boxes, factor):
    """Boxes (per frame) scaled by `factor` about the image origin."""
    return {k: [Box(b.u * factor, b.v * factor, b.width * factor, b.height * factor, b.score) for b in v]
            for k, v in boxes.items()}


def shrunk(boxes):
    """Boxes shrunk as OpenCV's peopledetect sample does."""
    return {k: [Box.from_corner(*refine_window((*b.corner, b.width, b.height), OPENCV_SAMPLE_SHRINK), b.score)
                for b in v] for k, v in boxes.items()}


def resize(factor):
    """A frame transform: resize by `factor`."""
    interpolation = cv2.INTER_AREA if factor < 1 else cv2.INTER_LINEAR
    return lambda frame: cv2.resize(frame, None, fx=factor, fy=factor, interpolation=interpolation)


def input_size_sensitivity(params, frames, truth):
    """(input size, F1) of the SSD at 4:3 input sizes around the default."""
    results = []
    for width in SENSITIVITY_WIDTHS_PX:
        size = (width, round(width * 3 / 4))
        detector = SsdDetector(replace(params, input_width_px=size[0], input_height_px=size[1]))
        results.append((size, score_sequence(detect_frames(detector, frames), truth).f1))
    return results


def row(name, score, fps, base_fps, cpu_ms, pipeline=None):
    pipe = f"{pipeline:.1f}" if pipeline is not None else "–"
    return (f"| {name} | {score.precision:.3f} | {score.recall:.3f} | {score.f1:.3f} | {pipe} | {fps:.1f} "
            f"| {fps / base_fps:.2f} | {cpu_ms:.0f} |")


def verdict(ok):
    return "met" if ok else "NOT met"


def main() -> int:
    title = "## People detector on TUD-Campus (SSD backend, HOG beside it)"
    if not DATA.is_dir():
        print(f"{title}\n\nSkipped: {DATA} not present.")
        return 0
    cv2.setNumThreads(THREADS)
    load_before = os.getloadavg()[0]
    frames = list(VideoReader(str(VIDEO)).frames())
    truth = read_mot(DATA / "gt" / "gt.txt")
    small_truth = scaled(truth, SMALL_SCALE)
    ssd, hog = SsdParams(), HogParams()
    small_hog = HogParams(min_person_height_px=hog.min_person_height_px * SMALL_SCALE)
    runs = {"ssd": (SsdDetector(ssd), None), "tuned": (HogDetector(hog), None),
            "default": (DefaultHogDetector(), None),
            "small ssd": (SsdDetector(ssd), resize(SMALL_SCALE)),
            "small tuned": (HogDetector(small_hog), resize(SMALL_SCALE)),
            "small default": (DefaultHogDetector(), lambda f: resize(UPSCALE)(resize(SMALL_SCALE)(f)))}
    for detector, _ in runs.values():
        detector.detect(frames[0])  # first-call set-up (network allocation) outside the timing
    boxes, fps, pipeline, cpu_ms = timed(runs, frames, slow={"default", "small default"})
    scores = {
        "ssd": score_sequence(boxes["ssd"], truth), "tuned": score_sequence(boxes["tuned"], truth),
        "default": score_sequence(boxes["default"], truth),
        "default shrunk": score_sequence(shrunk(boxes["default"]), truth),
        "small ssd": score_sequence(boxes["small ssd"], small_truth),
        "small tuned": score_sequence(boxes["small tuned"], small_truth),
        "small default": score_sequence(scaled(shrunk(boxes["small default"]), 1 / UPSCALE), small_truth)}
    base = fps["default"]
    load_after = os.getloadavg()[0]
    sensitivity = ", ".join(f"{w}x{h} F1 {f1:.3f}" for (w, h), f1 in input_size_sensitivity(ssd, frames, truth))
    header = ["| detector | precision | recall | F1 | fps decode → boxes | fps detector | detector fps / HOG default "
              "| CPU ms / frame |", "|---|---|---|---|---|---|---|---|"]
    heights = sorted(b.height for v in small_truth.values() for b in v)
    lines = [
        title, "",
        f"Full sequence: {len(frames)} frames {frames[0].shape[1]}x{frames[0].shape[0]}, "
        f"{sum(map(len, truth.values()))} ground-truth people; IoU >= 0.5, greedy one-to-one matching. "
        f"cv2.setNumThreads({THREADS}) (= cores here), OpenCV {cv2.__version__}; fps = best of {PASSES} "
        f"interleaved passes ({SLOW_PASSES} for OpenCV's default HOG), of the whole pipeline "
        "(VideoReader decode -> boxes) and of the detector alone; CPU ms / frame = this process's CPU time "
        "(both threads) per frame, detector alone, least of the passes: less sensitive to other jobs "
        "than wall time (on two free cores, fps is at most about 2000 / that). 1-minute load average "
        f"{load_before:.1f} before and {load_after:.1f} after the timed passes (above {THREADS}: other "
        f"jobs shared the {THREADS} cores). "
        "Reproduce: `python bench/bench_detector.py`; one detector: "
        "`detect_video TUD-Campus.mp4 --gt gt/gt.txt [--backend hog | --opencv-default] --threads 2`.", "",
        *header,
        row(f"**SSD** (people_detector default: SSDLite MobileNetV2, input {ssd.input_width_px}x{ssd.input_height_px}, "
            f"score >= {ssd.score_threshold}, NMS IoU {ssd.nms_iou_threshold})",
            scores["ssd"], fps["ssd"], base, cpu_ms["ssd"], pipeline["ssd"]),
        row("HOG tuned (`--backend hog`)", scores["tuned"], fps["tuned"], base, cpu_ms["tuned"], pipeline["tuned"]),
        row("OpenCV HOG defaults (winStride 8x8, padding 32x32, scale 1.05), raw boxes",
            scores["default"], fps["default"], base, cpu_ms["default"], pipeline["default"]),
        row("OpenCV HOG defaults, boxes shrunk as OpenCV's peopledetect sample",
            scores["default shrunk"], fps["default"], base, cpu_ms["default"], pipeline["default"]),
        "",
        f"SSD against tuned HOG: F1 {scores['ssd'].f1 / scores['tuned'].f1:.2f}x, detector fps "
        f"{fps['ssd'] / fps['tuned']:.2f}x. Target F1 >= {TARGET_F1} at >= {TARGET_FPS:g} fps decode -> boxes: "
        f"{verdict(scores['ssd'].f1 >= TARGET_F1 and pipeline['ssd'] >= TARGET_FPS)}.", "",
        f"Small people: the same frames downscaled {SMALL_SCALE}x with INTER_AREA "
        f"({frames[0].shape[1] * SMALL_SCALE:.0f}x{frames[0].shape[0] * SMALL_SCALE:.0f}, people "
        f"{heights[0]:.0f}-{heights[-1]:.0f} px tall), ground truth scaled alike; fps of the detector on the "
        "small frames (the OpenCV-default row includes its upscaling).", "",
        *header,
        row(f"**SSD** (same settings; the frame is resized to the {ssd.input_width_px}x{ssd.input_height_px} input)",
            scores["small ssd"], fps["small ssd"], base, cpu_ms["small ssd"]),
        row(f"HOG tuned, min_person_height_px {small_hog.min_person_height_px:g} (scaled with the frame: "
            f"{small_hog.resize_factor:.2f}x upscale)", scores["small tuned"], fps["small tuned"], base,
            cpu_ms["small tuned"]),
        row(f"OpenCV HOG defaults on a {UPSCALE}x upscaled copy, boxes shrunk as the sample",
            scores["small default"], fps["small default"], base, cpu_ms["small default"]),
        "",
        f"Target small-people F1 >= {TARGET_SMALL_F1}: {verdict(scores['small ssd'].f1 >= TARGET_SMALL_F1)} "
        f"(SSD F1 {scores['small ssd'].f1 / max(scores['small tuned'].f1, 1e-9):.2f}x tuned HOG's).", "",
        "The SSD and HOG settings were tuned on this same sequence (no held-out set), so the F1 values are "
        "optimistic for other scenes. How much SSD's F1 depends on the exact input size (4:3 inputs, same "
        f"score and NMS settings): {sensitivity}. HOG settings: frame scaled by {hog.resize_factor:.2f}, win_stride_px "
        f"{hog.win_stride_px}, padding_px {hog.padding_px}, scale_step {hog.scale_step}, hit_threshold "
        f"{hog.hit_threshold}, NMS IoU {hog.nms_iou_threshold}, box shrink x {hog.box_shrink_x} / top "
        f"{hog.box_shrink_top} / height {hog.box_height_fraction}.",
    ]
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
