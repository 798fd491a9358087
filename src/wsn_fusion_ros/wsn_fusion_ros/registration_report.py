"""Registration against the truth: `evaluate`'s events CSV, scores and per-tag timeline plot.

The true state of a tag is whether its true position (ground truth) lies in an interior polygon;
its true transitions are its state at the first truth sample and every change after. Each true
transition k (to state s_k at T_k) owns the window [T_k - EARLY_S, T_k+1 - EARLY_S) of event
times. In its window the first registered transition to s_k is its match (latency: event time
minus T_k, not counted for the first truth sample); none (and the registered state not already
s_k) is a missed registration; a registered transition to the other state is a false
registration when it goes inside (a person registered aboard who is not), a double toggle when
it goes outside (registered off while aboard, e.g. toggling at the door).
"""
from __future__ import annotations

import csv
from pathlib import Path
from typing import Sequence

import numpy as np

from .filter.registration import (ALIGHTED, BOARDED, INSIDE, OUTSIDE, RegistrationConfig,
                                  Transition, point_in_polygon)

EARLY_S = 1.0  # s an event may precede the true crossing and still match it
CSV_HEADER = ("filter", "tag_id", "event", "previous", "state", "crossing_stamp", "probability",
              "stamp")
FILTERS = ("fused", "wsn")


def true_transitions(truth: Sequence[tuple[float, float, float]], config: RegistrationConfig
                     ) -> list[tuple[float, str]]:
    """[(stamp, state)] of a tag: its true state at the first sample and at every change."""
    polygons = config.interior_polygons
    result: list[tuple[float, str]] = []
    for t, x, y in sorted(truth):
        state = INSIDE if any(point_in_polygon((x, y), p) for p in polygons) else OUTSIDE
        if not result or result[-1][1] != state:
            result.append((t, state))
    return result


MATCH, FALSE_REGISTRATION, DOUBLE_TOGGLE, REPEAT = ("match", "false_registration",
                                                   "double_toggle", "repeat")


def score(transitions: Sequence[Transition], truth: dict[str, Sequence[tuple[float, float, float]]],
          config: RegistrationConfig) -> dict:
    """{fused: {...}, wsn: {...}}: false/missed registrations, double toggles, latencies (s)."""
    result = {}
    for name in FILTERS:
        counts = {"false_registrations": 0, "missed_registrations": 0, "double_toggles": 0}
        latencies: list[float] = []
        crossings = 0
        for tag, track in truth.items():
            true = true_transitions(track, config)
            crossings += max(len(true) - 1, 0)
            judged, missed = judge_tag(true, _of(transitions, tag, name))
            counts["missed_registrations"] += missed
            for r, label, k in judged:
                if label in (FALSE_REGISTRATION, DOUBLE_TOGGLE):
                    counts[label + "s"] += 1
                elif label == MATCH and k > 0:
                    latencies.append(r.stamp - true[k][0])
        result[name] = {**counts,
                        "median_latency_s": float(np.median(latencies)) if latencies else None,
                        "max_latency_s": float(np.max(latencies)) if latencies else None,
                        "true_crossings": crossings, "matched_crossings": len(latencies),
                        "events": sum(r.filter == name and r.event != "outside"
                                      for r in transitions)}
    return result


def judge_tag(true: list[tuple[float, str]], regs: Sequence[Transition]
              ) -> tuple[list[tuple[Transition, str, int]], int]:
    """Each registered transition of one tag and filter as (transition, label, k: the true
    transition whose window it falls in; a MATCH with k > 0 has latency stamp - true[k] stamp),
    and the number of true transitions missed."""
    judged: list[tuple[Transition, str, int]] = []
    missed, registered = 0, None
    for k, (t_true, state) in enumerate(true):
        start = -np.inf if k == 0 else t_true - EARLY_S
        end = true[k + 1][0] - EARLY_S if k + 1 < len(true) else np.inf
        matched = registered == state and k > 0
        for r in (r for r in regs if start <= r.stamp < end):
            if r.state == state:
                judged.append((r, REPEAT if matched else MATCH, k))
                matched = True
            else:
                judged.append((r, FALSE_REGISTRATION if r.state == INSIDE else DOUBLE_TOGGLE, k))
            registered = r.state
        missed += not matched
    return judged, missed


def event_rows(transitions: Sequence[Transition],
               truth: dict[str, Sequence[tuple[float, float, float]]], config: RegistrationConfig
               ) -> list[tuple[float, str, str, dict[str, float | None]]]:
    """In time order, (stamp s, tag, what, {filter: latency s or None}): each true boarding or
    alighting with each filter's latency (None: missed), and each false registration or double
    toggle (what = the label and the filter, latencies empty)."""
    rows = []
    for tag, track in truth.items():
        true = true_transitions(track, config)
        judged = {name: judge_tag(true, _of(transitions, tag, name))[0] for name in FILTERS}
        for k, (t_true, state) in enumerate(true[1:], 1):
            latency = {name: next((r.stamp - t_true for r, label, j in judged[name]
                                   if label == MATCH and j == k), None) for name in FILTERS}
            rows.append((t_true, tag, BOARDED if state == INSIDE else ALIGHTED, latency))
        rows += [(r.stamp, tag, f"{label} ({name})", {}) for name in FILTERS
                 for r, label, _ in judged[name] if label in (FALSE_REGISTRATION, DOUBLE_TOGGLE)]
    return sorted(rows, key=lambda row: (row[0], row[1]))


def _of(transitions: Sequence[Transition], tag: str, name: str) -> list[Transition]:
    """The transitions of one tag and filter, in order."""
    return [r for r in transitions if r.tag_id == tag and r.filter == name]


def write_events(path: Path, transitions: Sequence[Transition]) -> None:
    """registration_events.csv: every registered transition, fused and WSN-only, in time order."""
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(CSV_HEADER)
        for r in sorted(transitions, key=lambda r: (r.stamp, r.filter, r.tag_id)):
            writer.writerow([r.filter, r.tag_id, r.event, r.previous, r.state,
                             f"{r.crossing_stamp:.9f}", f"{r.probability:.4f}", f"{r.stamp:.9f}"])


def timeline_plot(path: Path, transitions: Sequence[Transition],
                  truth: dict[str, Sequence[tuple[float, float, float]]],
                  config: RegistrationConfig, title: str) -> None:
    """Per tag, three bars over time: the true state, fused and WSN-only registered states
    (green inside, grey outside, white unknown / not present)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tags = list(truth)
    spans = [t for track in truth.values() for t, _, _ in track]
    if not spans:
        return
    t0, t1 = min(spans), max(spans)
    fig, ax = plt.subplots(figsize=(10, 0.32 * len(tags) + 1.5))
    colours = {INSIDE: "tab:green", OUTSIDE: "0.75"}
    for row, tag in enumerate(tags):
        true = true_transitions(truth[tag], config)
        end = max(t for t, _, _ in truth[tag])
        bars = [(true, end, -0.27, 0.26)]  # the y axis is inverted: truth on top
        for offset, name in ((0.0, "fused"), (0.27, "wsn")):
            regs = [(r.stamp, r.state) for r in _of(transitions, tag, name)]
            bars.append((regs, t1, offset, 0.24))
        for changes, stop, offset, height in bars:
            for (start, state), following in zip(changes, [*changes[1:], (stop, None)]):
                ax.broken_barh([(start - t0, following[0] - start)], (row + offset - height / 2,
                                                                     height),
                               color=colours[state])
    ax.set_yticks(range(len(tags)), tags, fontsize=6)
    ax.set(xlim=(0, t1 - t0), ylim=(-0.6, len(tags) - 0.4), xlabel="time [s]",
           title=f"{title}\nper tag: truth (top), fused (middle), WSN only (bottom); green inside")
    ax.invert_yaxis()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
