"""Appearance descriptor on TUD-Campus's ground-truth identities (issue 27): can it tell the same
person from another, frame to frame and across 1-3 s gaps, and what does a box cost?

Each ground-truth box of the 71 frames gets `people_detector.appearance.describe`; every pair of
boxes the given number of frames apart is scored by `descriptor.similarity`; the ROC AUC is the
probability that a same-person pair scores above a different-people pair. Cost: the wall time of
`describe` per box, least of 5 passes, against `cv2.cvtColor` of the same crops (the baseline,
measured in the same run). Skips (prints a note) when ../shared/data is absent.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import cv2
import numpy as np

from people_detector import appearance, descriptor
from people_detector.evaluation import appearance_pairs, read_mot_identities, roc_auc
from people_detector.video import VideoReader

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "video-tud-campus"
TITLE = "## Appearance descriptor on TUD-Campus identities (people_detector.appearance)"
FPS = 25
GAPS = (("next frame", 1, 1), ("1-3 s apart", FPS, 3 * FPS))


def per_box_ms(frames: list[np.ndarray], people: dict) -> tuple[float, float]:
    """Least-of-5 wall time per box (ms) of describe, and of a BGR->HSV conversion of the box."""
    boxes = [(frames[k - 1], box) for k, found in people.items() for box in found.values()]
    def timed(work) -> float:
        best = np.inf
        for _ in range(5):
            start = time.perf_counter()
            for frame, box in boxes:
                work(frame, box)
            best = min(best, time.perf_counter() - start)
        return 1000.0 * best / len(boxes)
    def convert(frame: np.ndarray, box) -> None:
        x, y = (max(int(c), 0) for c in box.corner)
        cv2.cvtColor(frame[y:y + int(box.height), x:x + int(box.width)], cv2.COLOR_BGR2HSV)
    return timed(appearance.describe), timed(convert)


def main() -> int:
    if not DATA.is_dir():
        print(f"{TITLE}\n\nSkipped: {DATA} not present.")
        return 0
    people = read_mot_identities(DATA / "gt" / "gt.txt")
    frames = list(VideoReader(str(DATA / "TUD-Campus.mp4")).frames())
    descriptors = {k: {i: appearance.describe(frames[k - 1], box) for i, box in found.items()}
                   for k, found in people.items()}
    lines = [TITLE, "", "`python bench/bench_appearance.py`. The 359 ground-truth boxes of the 71 "
             f"frames (8 people, {FPS} fps, much occlusion), each described by colour histograms "
             f"of its upper and lower body ({descriptor.LENGTH} floats); every pair of boxes the "
             "gap apart is scored by their mean Bhattacharyya coefficient. AUC: the probability "
             "that a same-person pair scores above a pair of two people (0.5: chance).", "",
             "| pairs | same person | other people | ROC AUC | median similarity same / other |",
             "|---|---|---|---|---|"]
    for name, low, high in GAPS:
        same, other = appearance_pairs(descriptors, low, high, descriptor.similarity)
        lines.append(f"| {name} | {len(same)} | {len(other)} | **{roc_auc(same, other):.3f}** | "
                     f"{np.median(same):.2f} / {np.median(other):.2f} |")
    cost, baseline = per_box_ms(frames, people)
    lines += ["", f"Cost: {cost:.3f} ms per box ({cost / baseline:.1f}x the BGR->HSV conversion of "
              f"the box alone, {baseline:.3f} ms, in the same run)."]
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
