"""Detections shared out among several tags: global nearest neighbour with gating.

Each tag's filter scores every usable box by the squared Mahalanobis distance of its camera
observation; scipy's linear_sum_assignment picks the assignment of least total distance, so a
box is used for at most one tag, and a pair outside the chi-square gate is never made.
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from people_detector.detections import Box

from . import ekf
from .tracker import Estimate, TagTracker

OUTSIDE_GATE = 1e12


def assign_detections(trackers: Mapping[str, TagTracker], stamp: float, boxes: Sequence[Box],
                      frame_id: str) -> list[tuple[str, Estimate]]:
    """Fuse one frame of camera `frame_id` into several tags' filters; returns the updates."""
    active = [(tag, t) for tag, t in trackers.items() if t.accepts_frame(stamp, boxes, frame_id)]
    if not active:
        return []
    cost = np.full((len(active), len(boxes)), OUTSIDE_GATE)
    observations = {}
    for row, (_, tracker) in enumerate(active):
        tracker.predict_to(stamp)
        for d2, column, observation in tracker.camera_candidates(boxes, frame_id):
            if ekf.passes_gate(d2, tracker.camera_gate(observation)):
                cost[row, column] = d2
                observations[row, column] = observation
    updates = []
    assigned = set()
    for row, column in zip(*linear_sum_assignment(cost)):
        if (row, column) in observations:
            tag, tracker = active[row]
            estimate = tracker.apply_camera(observations[row, column], cost[row, column])
            updates.append((tag, estimate))
            assigned.add(row)
    for row, (_, tracker) in enumerate(active):
        if row not in assigned:
            tracker.counts["rejected_detections.unassigned"] += 1
    return updates
