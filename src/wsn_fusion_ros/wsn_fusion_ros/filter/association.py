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
from .tracker import Estimate, TagTracker, feed_pose_check, frame_candidates, observe_frame_of

OUTSIDE_GATE = 1e12


def assign_detections(trackers: Mapping[str, TagTracker], stamp: float, boxes: Sequence[Box],
                      frame_id: str, tracks: FrameTracks | None = None
                      ) -> list[tuple[str, Estimate]]:
    """Fuse one frame of camera `frame_id` into several tags' filters; returns the updates.

    Given the frame's image `tracks`, a tag bound to a track is offered only that track's box,
    and is updated only once bound (module image_tracks). With binding a tag takes only boxes
    inside the tight gate around its radio twin (gate_camera_radio_chi2), as a single tag does:
    the binding, not the assignment, decides whose a track's boxes are, frame after frame, and a
    neighbour's track it bound to must not drag the tag along (tram_stop seed 10). Every tag's
    boxes are weighed in array operations; only the tags with a box or a binding take Python
    steps of their own."""
    active = [(tag, t) for tag, t in trackers.items() if t.accepts_frame(stamp, boxes, frame_id)]
    if not active:
        return []
    filters = [tracker for _, tracker in active]
    first = filters[0]  # the tags of one fusion share its camera models and settings
    frame = prepare_boxes(boxes, first.cameras[frame_id], first.config.camera)
    views = observe_frame_of(filters, frame, frame_id, stamp)
    bindings = [tracker.binding(frame_id, tracks) for tracker in filters]
    feed_pose_check(filters, views, frame_id)
    offered = np.full((len(filters), len(boxes)), True)
    check = first.camera_checks.get(frame_id)  # shared by the tags
    may_stop = check is not None and not check.in_use
    for row, tracker in enumerate(filters):
        if may_stop and tracker.camera_stopped(frame_id, views, row):
            offered[row] = False  # the camera's pose check stopped it: outside every gate
        elif ((binding := bindings[row]) is not None and not binding.idle
              and (allowed := binding.allowed(tracks)) is not None):
            offered[row] = allowed
    radio_gates = [tracker.config.gate_camera_radio_chi2 if binding else 0.0
                   for tracker, binding in zip(filters, bindings)]
    candidates = frame_candidates(filters, views, offered, radio_gates)
    inside = candidates.usable & ekf.passes_gate(candidates.distances,
                                                 first.camera_gate(views.fused.dof))
    cost = np.where(inside, candidates.distances, OUTSIDE_GATE)
    pairs = {int(r): int(c) for r, c in zip(*linear_sum_assignment(cost)) if inside[r, c]}
    spare = inside.copy()  # the rivals no tag took, per tag
    spare[:, list(pairs.values())] = False
    rivalled = spare.any(axis=1)
    updates = []
    for row, (tag, tracker) in enumerate(active):
        column, binding = pairs.get(row), bindings[row]
        if column is None:
            tracker.counts["rejected_detections.unassigned"] += 1
            if binding is None or binding.idle:  # nothing for the binding to record
                continue
        elif rivalled[row]:
            rivals = np.flatnonzero(spare[row])
            if integrity.ambiguous_rivals(views.fused.seen(row), column, cost[row, column],
                                          rivals, cost[row, rivals],
                                          tracker.config.camera.ambiguity_chi2):
                tracker.counts["rejected_detections.ambiguous"] += 1
                column = None
        if binding is not None and not binding.observe(
                tracks, None if column is None else tracks.ids[column],
                0.0 if column is None else float(candidates.radio[row, column])):
            continue
        if column is not None:
            own, twin = views.view(row)
            updates.append((tag, tracker.apply_camera(own, column, cost[row, column], twin)))
    return updates
