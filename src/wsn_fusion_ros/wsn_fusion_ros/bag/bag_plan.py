"""Pure logic of bag_play and bag_record (no rclpy): pacing, topic selection, QoS adaptation."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

from rosbags.interfaces import Qos, QosDurability, QosReliability

from .bagio import RELIABLE, BagInfo, qos

CLOCK_TOPIC = "/clock"
DEFAULT_DEPTH = 10
HOUSEKEEPING_TOPICS = frozenset({"/rosout", "/parameter_events"})


@dataclass(frozen=True)
class Pacer:
    """Maps bag log times to wall-clock (monotonic) seconds for playback at a rate."""

    bag_start_ns: int
    wall_start: float
    rate: float = 1.0

    def due(self, log_time_ns: int) -> float:
        """The wall-clock time at which a message logged at log_time_ns is published."""
        return self.wall_start + (log_time_ns - self.bag_start_ns) * 1e-9 / self.rate

    def bag_time_ns(self, wall: float) -> int:
        """The bag time (ns) that corresponds to a wall-clock time."""
        return self.bag_start_ns + round((wall - self.wall_start) * self.rate * 1e9)


def absolute_topic(name: str) -> str:
    """A topic name with its leading slash (`tags/tag_1/ranges` -> `/tags/tag_1/ranges`)."""
    return name if name.startswith("/") else "/" + name


def select_topics(recorded: Iterable[str], requested: Sequence[str] | None) -> list[str]:
    """The recorded topics to play: all when requested is None, else the requested ones.

    A requested topic that the bag does not have is an error naming it. A recorded /clock is
    never played: the player publishes its own from the log times.
    """
    recorded = sorted(recorded)
    wanted = recorded if requested is None else sorted({absolute_topic(t) for t in requested})
    missing = [t for t in wanted if t not in recorded]
    if missing:
        raise ValueError(f"--topics: not in the bag: {', '.join(missing)} "
                         f"(it has {', '.join(recorded) or 'no topics'})")
    played = [t for t in wanted if t != CLOCK_TOPIC]
    if not played:
        raise ValueError(f"nothing to play (a recorded {CLOCK_TOPIC} is replaced by the player's)")
    return played


def playback_start_ns(info: BagInfo, offset_s: float) -> int:
    """The bag time at which playback starts, `offset_s` seconds into the bag."""
    duration_s = (info.end_ns - info.start_ns) * 1e-9
    if not 0.0 <= offset_s <= duration_s:
        raise ValueError(f"--start-offset {offset_s:g}: outside the bag's 0..{duration_s:.3f} s")
    return info.start_ns + round(offset_s * 1e9)


def adapted_qos(offers: Sequence[Qos]) -> Qos:
    """One QoS compatible with all offered profiles, as rosbag2 adapts them.

    Reliable only if every publisher offered reliable, transient local only if every publisher
    offered it; the largest known depth (else DEFAULT_DEPTH). No offers: reliable, volatile.
    """
    if not offers:
        return RELIABLE
    depth = max(o.depth for o in offers)
    return qos(reliable=all(o.reliability == QosReliability.RELIABLE for o in offers),
               transient_local=all(o.durability == QosDurability.TRANSIENT_LOCAL for o in offers),
               depth=depth if depth > 0 else DEFAULT_DEPTH)


def is_recorded_by_all(topic: str) -> bool:
    """Whether `bag_record --all` records a topic: not hidden, not graph housekeeping."""
    return topic not in HOUSEKEEPING_TOPICS and not any(
        part.startswith("_") for part in topic.split("/"))
