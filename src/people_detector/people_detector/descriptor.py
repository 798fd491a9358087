"""The layout of a box's appearance descriptor and its arithmetic, without OpenCV (the fusion
reads descriptors; module `appearance` computes them from pixels).

Per body part (`PARTS`, fractions of the box height) a colour histogram of PART_LENGTH bins,
normalised to sum 1 and stored as its square root, so the dot product of two parts is their
Bhattacharyya coefficient; a descriptor is the parts one after the other, LENGTH floats.
"""
from __future__ import annotations

import numpy as np

PARTS = ((0.15, 0.5), (0.5, 0.9))  # fractions of the box height: upper and lower body
HUE_BINS, SATURATION_BINS, VALUE_BINS = 8, 3, 8
PART_LENGTH = HUE_BINS * SATURATION_BINS + VALUE_BINS
LENGTH = PART_LENGTH * len(PARTS)


def fits(descriptors: np.ndarray, boxes: int) -> bool:
    """Whether descriptors (rows) can be those of `boxes` boxes: one finite LENGTH row each."""
    return descriptors.shape == (boxes, LENGTH) and bool(np.all(np.isfinite(descriptors)))


def similarity(a: np.ndarray, b: np.ndarray) -> float:
    """Mean Bhattacharyya coefficient of two descriptors' parts, in [0, 1]."""
    return float(np.dot(a, b)) / len(PARTS)


def similarities(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """`similarity` of every row of `a` (m, LENGTH) with every row of `b` (n, LENGTH): (m, n)."""
    return (a @ b.T) / len(PARTS)


def blend(template: np.ndarray, descriptor: np.ndarray, weight: float) -> np.ndarray:
    """A running template: (1 - weight) template + weight descriptor, each part brought back to
    unit length so that it stays a descriptor (the square root of a normalised histogram has
    length 1); a new array."""
    mixed = ((1.0 - weight) * template + weight * descriptor).reshape(len(PARTS), PART_LENGTH)
    norms = np.linalg.norm(mixed, axis=1, keepdims=True)
    return (mixed / np.where(norms > 0.0, norms, 1.0)).reshape(-1).astype(np.float32)
