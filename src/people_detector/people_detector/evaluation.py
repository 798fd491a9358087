"""MOTChallenge box files, detection scoring (precision, recall, F1 at an IoU) and the ROC AUC of
a score that should tell pairs apart (appearance). No ROS imports."""
from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Iterable, Iterator, Mapping, Sequence, TextIO

import numpy as np

from .detections import Box

IOU_THRESHOLD = 0.5


@dataclass(frozen=True)
class Score:
    """Detection counts and the rates derived from them."""

    true_positives: int
    false_positives: int
    false_negatives: int

    @property
    def precision(self) -> float:
        return self.true_positives / max(1, self.true_positives + self.false_positives)

    @property
    def recall(self) -> float:
        return self.true_positives / max(1, self.true_positives + self.false_negatives)

    @property
    def f1(self) -> float:
        p, r = self.precision, self.recall
        return 2 * p * r / (p + r) if p + r > 0 else 0.0

    def as_dict(self) -> dict[str, float]:
        """Counts and rates, for JSON."""
        return {**asdict(self), "precision": self.precision, "recall": self.recall, "f1": self.f1}


def iou(a: Box, b: Box) -> float:
    """Intersection over union of two boxes."""
    (ax, ay), (bx, by) = a.corner, b.corner
    iw = max(0.0, min(ax + a.width, bx + b.width) - max(ax, bx))
    ih = max(0.0, min(ay + a.height, by + b.height) - max(ay, by))
    inter = iw * ih
    union = a.width * a.height + b.width * b.height - inter
    return inter / union if union > 0 else 0.0


def match_frame(detected: Iterable[Box], truth: list[Box], threshold: float = IOU_THRESHOLD) -> Score:
    """Greedy matching, best score first, each truth box matched at most once at IoU >= threshold."""
    free = list(range(len(truth)))
    tp = fp = 0
    for box in sorted(detected, key=lambda b: -b.score):
        overlaps = [(iou(box, truth[j]), j) for j in free]
        best = max(overlaps, default=(0.0, -1))
        if best[0] >= threshold:
            free.remove(best[1])
            tp += 1
        else:
            fp += 1
    return Score(tp, fp, len(free))


def score_sequence(detected: Mapping[int, list[Box]], truth: Mapping[int, list[Box]],
                   threshold: float = IOU_THRESHOLD) -> Score:
    """Summed per-frame scores over every frame that has detections or ground truth."""
    tp = fp = fn = 0
    for frame in sorted(set(detected) | set(truth)):
        s = match_frame(detected.get(frame, []), truth.get(frame, []), threshold)
        tp, fp, fn = tp + s.true_positives, fp + s.false_positives, fn + s.false_negatives
    return Score(tp, fp, fn)


def read_mot(path: Path) -> dict[int, list[Box]]:
    """Boxes per frame of a MOTChallenge file (frame,id,x,y,w,h,conf,...); rows flagged 0 are ignored."""
    boxes: dict[int, list[Box]] = {}
    for frame, _, box in _mot_rows(path):
        boxes.setdefault(frame, []).append(box)
    return boxes


def read_mot_identities(path: Path) -> dict[int, dict[int, Box]]:
    """{frame: {person id: box}} of a MOTChallenge ground-truth file (rows flagged 0 ignored)."""
    people: dict[int, dict[int, Box]] = {}
    for frame, identity, box in _mot_rows(path):
        people.setdefault(frame, {})[identity] = box
    return people


def _mot_rows(path: Path) -> Iterator[tuple[int, int, Box]]:
    for number, line in enumerate(Path(path).read_text().splitlines(), 1):
        if not line.strip():
            continue
        cells = line.split(",")
        try:
            frame, identity, x, y, w, h = (int(float(cells[0])), int(float(cells[1])),
                                           *(float(c) for c in cells[2:6]))
            flag = float(cells[6]) if len(cells) > 6 else 1.0
        except (ValueError, IndexError):
            raise ValueError(f"{path}:{number}: not a MOTChallenge row: {line!r}") from None
        if flag != 0:
            yield frame, identity, Box.from_corner(x, y, w, h, flag)


def roc_auc(positives: Sequence[float], negatives: Sequence[float]) -> float:
    """Area under the ROC curve of scores that should rank `positives` above `negatives`: the
    probability that a random positive scores higher (ties count half; Mann-Whitney U)."""
    from scipy.stats import rankdata

    ranks = rankdata(np.concatenate([positives, negatives]))
    n_pos, n_neg = len(positives), len(negatives)
    return float((ranks[:n_pos].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def write_mot_rows(out: TextIO, frame: int, boxes: Iterable[Box]) -> None:
    """MOTChallenge detection rows `frame,-1,x,y,w,h,score,-1,-1,-1` of one frame."""
    for box in boxes:
        x, y = box.corner
        out.write(f"{frame},-1,{x:.1f},{y:.1f},{box.width:.1f},{box.height:.1f},{box.score:.4f},-1,-1,-1\n")


def appearance_pairs(descriptors: Mapping[int, Mapping[int, np.ndarray]], min_gap: int,
                     max_gap: int, similarity: Callable[[np.ndarray, np.ndarray], float]
                     ) -> tuple[list[float], list[float]]:
    """Similarities of every pair of boxes `min_gap`..`max_gap` frames apart ({frame: {person
    id: descriptor}}): (the same person's, two different people's)."""
    same, other = [], []
    for first, people in descriptors.items():
        for second in range(first + min_gap, first + max_gap + 1):
            for i, a in people.items():
                for j, b in descriptors.get(second, {}).items():
                    (same if i == j else other).append(similarity(a, b))
    return same, other
