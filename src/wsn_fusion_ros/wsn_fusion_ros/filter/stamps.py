"""No stamp is trusted blindly (DESIGN.md §6): measurement stamps judged against the node's clock.

Each source (a tag's ranges, a camera's detections) keeps the offset between the node's clock
and its stamps: the median of `now - stamp` over its latest messages, so a steady offset (a
device clock, a bag replayed on wall time, a bag played faster than real time) is learned and
reported, not punished, and a minority of mis-stamped messages cannot move it. A message whose
stamp is more than `max_future_s` ahead of, or `max_age_s` behind, what that offset predicts is
rejected, and so are a new source's first SETTLE_MESSAGES - 1 messages (a first message stamped
an hour ahead must not set the offset). When the offset itself moves by more than `max_age_s`
(most messages agree that the source's clock stepped: a looped bag, a device reset) the source
has jumped: its offset is learned anew and a tag's filters start again (module live); all
filters start again when the node's clock goes back.
"""
from __future__ import annotations

from collections import deque

ACCEPTED, FUTURE, STALE, JUMPED = "accepted", "stamp_future", "stamp_stale", "source_jumped"
UNSETTLED = "stamp_unsettled"
SETTLE_MESSAGES = 5  # a source's first messages only teach its offset: one cannot set it alone


class SourceClock:
    """The offset (s) of one source's stamps behind the node's clock."""

    def __init__(self, window: int) -> None:
        self.offsets: deque[float] = deque(maxlen=window)
        self.settled: float | None = None  # the offset when its last message was accepted

    @property
    def offset(self) -> float:
        """Median of `now - stamp` over the latest messages, accepted or not (as
        statistics.median: the mean of the middle two of an even count; inline, as every
        message asks)."""
        ordered = sorted(self.offsets)
        middle = len(ordered) // 2
        return ordered[middle] if len(ordered) % 2 else (ordered[middle - 1] + ordered[middle]) / 2


class StampPolicy:
    """Judges stamps per source; `offsets()` is what diagnostics report."""

    def __init__(self, max_future_s: float, max_age_s: float, window: int = 15) -> None:
        self.max_future_s = max_future_s
        self.max_age_s = max_age_s
        self.window = window
        self.sources: dict[str, SourceClock] = {}

    def judge(self, source: str, stamp: float, now: float) -> str:
        """ACCEPTED, FUTURE or STALE for a message stamped `stamp` arriving at `now` (node clock,
        s), or JUMPED when it is consistent with a source clock that has stepped (then accepted
        by the caller after its reset)."""
        clock = self.sources.get(source)
        if clock is None:
            clock = self.sources[source] = SourceClock(self.window)
        clock.offsets.append(now - stamp)
        if len(clock.offsets) < SETTLE_MESSAGES and clock.settled is None:
            return UNSETTLED
        offset = clock.offset
        expected = now - offset
        if stamp - expected > self.max_future_s:
            return FUTURE
        if expected - stamp > self.max_age_s:
            return STALE
        jumped = clock.settled is not None and abs(offset - clock.settled) > self.max_age_s
        clock.settled = offset
        return JUMPED if jumped else ACCEPTED

    def restart(self, source: str, stamp: float, now: float) -> None:
        """Learn a source's clock anew from a message consistent with its stepped offset."""
        clock = self.sources[source] = SourceClock(self.window)
        clock.offsets.append(now - stamp)
        clock.settled = clock.offset

    def offsets(self) -> dict[str, float]:
        """{source: offset of its stamps behind the node's clock, s}."""
        return {source: clock.offset for source, clock in self.sources.items()}

    def reset(self) -> None:
        """Forget every source (after the node's clock went back)."""
        self.sources.clear()
