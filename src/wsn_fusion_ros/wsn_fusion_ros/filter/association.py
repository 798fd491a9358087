"""Detections shared out among several tags: global nearest neighbour with gating.

Each tag's filter scores every usable box by the squared Mahalanobis distance of its camera
observation; scipy's linear_sum_assignment picks the assignment of least total distance, so a
box is used for at most one tag, and a pair outside the chi-square gate is never made. A tag whose
box has a rival in its gate that no other tag took, nearly as likely and not where its box is,
gets no update (ambiguous).
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from people_detector.detections import Box

from . import ekf, integrity
from .camera_measurement import prepare_boxes
from .image_tracks import FrameTracks
from .tracker import Estimate, TagTracker, feed_pose_check, observe_frame_of

OUTSIDE_GATE = 1e12


def assign_detections(trackers: Mapping[str, TagTracker], stamp: float, boxes: Sequence[Box],
                      frame_id: str, tracks: FrameTracks | None = None
                      ) -> list[tuple[str, Estimate]]:
    """Fuse one frame of camera `frame_id` into several tags' filters; returns the updates.

    Given the frame's image `tracks`, a tag bound to a track is offered only that track's box,
    and is updated only once bound (module image_tracks). With binding a tag takes only boxes
    inside the tight gate around its radio twin (gate_camera_radio_chi2), as a single tag does:
    the binding, not the assignment, decides whose a track's boxes are, frame after frame, and a
    neighbour's track it bound to must not drag the tag along (tram_stop seed 10)."""
    active = [(tag, t) for tag, t in trackers.items() if t.accepts_frame(stamp, boxes, frame_id)]
    if not active:
        return []
    first = active[0][1]  # the tags of one fusion share its camera models and settings
    frame = prepare_boxes(boxes, first.cameras[frame_id], first.config.camera)
    views = observe_frame_of([tracker for _, tracker in active], frame, frame_id, stamp)
    cost = np.full((len(active), len(boxes)), OUTSIDE_GATE)
    gated: list[set[int]] = []  # per row, the columns inside the tag's gate
    candidates = []
    bindings = [tracker.binding(frame_id, tracks) for _, tracker in active]
    feed_pose_check([tracker for _, tracker in active], [twin for _, twin in views], frame_id)
    for row, (_, tracker) in enumerate(active):
        if tracker.camera_stopped(frame_id, views[row][1]):
            candidates.append(None)  # the camera's pose check stopped it: outside every gate
            gated.append(set())
            continue
        allowed = bindings[row].allowed(tracks) if bindings[row] else None
        radio_gate = tracker.config.gate_camera_radio_chi2 if bindings[row] else 0.0
        candidates.append(tracker.camera_candidates(*views[row], allowed, radio_gate))
        distances, columns = candidates[row].distances, candidates[row].indices
        gate = tracker.camera_gate(views[row][0].seen.dof)
        inside = ekf.passes_gate(distances, gate)
        cost[row, columns[inside]] = distances[inside]
        gated.append(set(columns[inside].tolist()))
    pairs = dict((r, c) for r, c in zip(*linear_sum_assignment(cost)) if c in gated[r])
    taken = set(pairs.values())
    updates = []
    assigned = set()
    for row, (tag, tracker) in enumerate(active):
        column = pairs.get(row)
        if column is not None:
            assigned.add(row)
            spare = np.array(sorted(gated[row] - taken), dtype=int)  # rivals no tag took
            if integrity.ambiguous_rivals(views[row][0].seen, column, cost[row, column], spare,
                                          cost[row, spare], tracker.config.camera.ambiguity_chi2):
                tracker.counts["rejected_detections.ambiguous"] += 1
                column = None
        if bindings[row] is not None and not bindings[row].observe(
                tracks, None if column is None else tracks.ids[column],
                0.0 if column is None else candidates[row].radio_distance(column)):
            continue
        if column is not None:
            updates.append((tag, tracker.apply_camera(views[row][0], column, cost[row, column])))
    for row, (_, tracker) in enumerate(active):
        if row not in assigned:
            tracker.counts["rejected_detections.unassigned"] += 1
    return updates
