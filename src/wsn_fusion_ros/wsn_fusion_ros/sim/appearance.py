"""What the simulated people look like: each box's appearance descriptor (issue 27).

The descriptor has `people_detector.appearance`'s layout: per body part a normalised colour
histogram, stored as its square root. Each person (a box's identity label) has a signature, a
histogram per part drawn from a Dirichlet of concentration `diversity` per bin; a share `alike`
of the people dress alike (90 % of their signature is one common histogram: the dark coats of a
winter street). What a camera sees of a person wanders: the look is the signature mixed with a
random histogram, by a share drawn from U(0, 2 `drift_share`) afresh on average every
`drift_time_s` (turning, a bag swapped hand, partial occlusion). A box is a Dirichlet view of
the look with concentration `view_concentration` (pixel noise, the box's misfit), lit by the
frame's lighting: a share `lighting` x (u / image width) of a fixed illuminant histogram. A
merged box mixes its people's views equally; clutter is a fresh random histogram.

The defaults come close to what the descriptor gives on TUD-Campus's true identities
(bench/bench_appearance.py: median similarity of the same person frame to frame 0.99, 1-3 s
apart 0.89, of two people 0.65; ROC AUC 0.997 and 0.784); test_simulation_appearance.py
measures the simulated crowd's.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from people_detector.descriptor import LENGTH, PART_LENGTH, PARTS
from people_detector.detections import Box

from .identity import people_in


@dataclass(frozen=True)
class AppearanceModel:
    """How people look to the simulated cameras (see the module docstring)."""

    diversity: float = 0.15
    alike: float = 0.6
    drift_share: float = 0.4
    drift_time_s: float = 2.0
    view_concentration: float = 400.0
    lighting: float = 0.1


def descriptors(frames: Sequence[tuple[float, Sequence[Box], str]],
                identities: Sequence[Sequence[str]], image_width: float,
                rng: np.random.Generator, model: AppearanceModel = AppearanceModel()
                ) -> list[np.ndarray]:
    """One (boxes, LENGTH) float32 array per frame, for the frames' boxes and their labels."""
    signatures: dict[str, np.ndarray] = {}
    looks: dict[tuple[str, str], tuple[float, np.ndarray]] = {}
    illuminant = _random_histogram(rng, model.diversity)
    common = _random_histogram(rng, model.diversity)

    def look(person: str, camera: str, stamp: float) -> np.ndarray:
        if person not in signatures:
            share = 0.9 if rng.random() < model.alike else 0.0
            signatures[person] = ((1 - share) * _random_histogram(rng, model.diversity)
                                  + share * common)
        last = looks.get((person, camera))
        if last is None or rng.random() < 1.0 - np.exp(-(stamp - last[0]) / model.drift_time_s):
            wander, share = (_random_histogram(rng, model.diversity),
                             rng.uniform(0.0, 2.0 * model.drift_share))
            last = (stamp, (1 - share) * signatures[person] + share * wander)
        looks[(person, camera)] = (stamp, last[1])
        return last[1]

    result = []
    for (stamp, boxes, camera), labels in zip(frames, identities, strict=True):
        rows = []
        for box, label in zip(boxes, labels, strict=True):
            people = people_in(label)
            seen = (np.mean([_view(look(p, camera, stamp), model, rng) for p in people], axis=0)
                    if people else _random_histogram(rng, model.diversity))  # clutter
            share = model.lighting * float(np.clip(box.u / image_width, 0.0, 1.0))
            rows.append(np.sqrt((1 - share) * seen + share * illuminant).ravel())
        result.append(np.array(rows, np.float32).reshape(-1, LENGTH))
    return result


def _random_histogram(rng: np.random.Generator, concentration: float) -> np.ndarray:
    """(parts, PART_LENGTH) histograms, each summing to 1."""
    return rng.dirichlet(np.full(PART_LENGTH, concentration), size=len(PARTS))


def _view(look: np.ndarray, model: AppearanceModel, rng: np.random.Generator) -> np.ndarray:
    return np.array([rng.dirichlet(model.view_concentration * part + 1e-3) for part in look])
