"""Frame hand-off between the subscriber and the detector thread, and rate counting. No ROS imports."""
from __future__ import annotations

import threading
import time
from typing import Callable, Generic, Optional, TypeVar

T = TypeVar("T")


class LatestSlot(Generic[T]):
    """Holds only the newest item: a put over an item not yet taken drops (and counts) the old one."""

    def __init__(self) -> None:
        self._item: Optional[T] = None
        self._full = False
        self._ready = threading.Condition()
        self.received = 0
        self.dropped = 0

    def put(self, item: T) -> None:
        """Offer the newest item; a waiting, unprocessed older item is dropped."""
        with self._ready:
            self.received += 1
            self.dropped += self._full
            self._item, self._full = item, True
            self._ready.notify()

    def take(self, timeout_s: float) -> Optional[T]:
        """The newest item, waiting up to `timeout_s`; None if none came."""
        with self._ready:
            if not self._ready.wait_for(lambda: self._full, timeout_s):
                return None
            item, self._item, self._full = self._item, None, False
            return item


class RateMeter:
    """Counts events and reports their rate per second since the last report."""

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self._clock = clock
        self._since = clock()
        self._count = 0
        self._lock = threading.Lock()

    def tick(self) -> None:
        """One event."""
        with self._lock:
            self._count += 1

    def rate_hz(self) -> float:
        """Events per second since the previous call (or creation); restarts the count."""
        with self._lock:
            now = self._clock()
            rate = self._count / max(now - self._since, 1e-9)
            self._since, self._count = now, 0
            return rate
