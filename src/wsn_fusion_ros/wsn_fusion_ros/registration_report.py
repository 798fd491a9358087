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

from .filter.registration import INSIDE, OUTSIDE, RegistrationConfig, Transition, point_in_polygon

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


def score(transitions: Sequence[Transition], truth: dict[str, Sequence[tuple[float, float, float]]],
          config: RegistrationConfig) -> dict:
    """{fused: {...}, wsn: {...}}: false/missed registrations, double toggles, latencies (s)."""
    result = {}
    for name in FILTERS:
        counts = {"false_registrations": 0, "missed_registrations": 0, "double_toggles": 0}
        latencies: list[float] = []
        crossings = 0
        for tag, track in truth.items():
            regs = [r for r in transitions if r.tag_id == tag and r.filter == name]
            true = true_transitions(track, config)
            crossings += max(len(true) - 1, 0)
            _score_tag(true, regs, counts, latencies)
        result[name] = {**counts,
                        "median_latency_s": float(np.median(latencies)) if latencies else None,
                        "max_latency_s": float(np.max(latencies)) if latencies else None,
                        "true_crossings": crossings, "matched_crossings": len(latencies),
                        "events": sum(r.filter == name and r.event != "outside"
                                      for r in transitions)}
    return result


def _score_tag(true: list[tuple[float, str]], regs: list[Transition], counts: dict,
               latencies: list[float]) -> None:
    registered = None
    for k, (t_true, state) in enumerate(true):
        start = -np.inf if k == 0 else t_true - EARLY_S
        end = true[k + 1][0] - EARLY_S if k + 1 < len(true) else np.inf
        window = [r for r in regs if start <= r.stamp < end]
        matched = registered == state and k > 0
        for r in window:
            if r.state == state:
                if not matched:
                    matched = True
                    if k > 0:
                        latencies.append(r.stamp - t_true)
            elif r.state == INSIDE:
                counts["false_registrations"] += 1
            else:
                counts["double_toggles"] += 1
            registered = r.state
        if not matched:
            counts["missed_registrations"] += 1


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
        bars = [(true, end, 0.27, 0.26)]
        for offset, name in ((-0.0, "fused"), (-0.27, "wsn")):
            regs = [(r.stamp, r.state) for r in transitions if r.tag_id == tag and r.filter == name]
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
