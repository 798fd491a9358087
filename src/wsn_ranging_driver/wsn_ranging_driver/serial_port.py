"""A serial port (device path or pyserial URL) that reconnects with bounded backoff (no rclpy)."""
from __future__ import annotations

import threading
from collections.abc import Callable

import serial

CONNECTED = "connected"
DISCONNECTED = "disconnected"
_FIRST_BACKOFF_S = 0.05


class ReconnectingPort:
    """Reads whatever bytes arrive; reopens the port after it vanished, waiting at most ``backoff_max_s``.

    ``on_change(state, detail)`` is called once per state change (connected / disconnected), so a
    missing device is reported once, not on every retry.
    """

    def __init__(self, url: str, baud: int, backoff_max_s: float,
                 on_change: Callable[[str, str], None], read_timeout_s: float = 0.1) -> None:
        self.url = url
        self.baud = baud
        self.backoff_max_s = backoff_max_s
        self.read_timeout_s = read_timeout_s
        self.state = DISCONNECTED
        self.reconnects = 0
        self._on_change = on_change
        self._serial: serial.SerialBase | None = None
        self._backoff_s = _FIRST_BACKOFF_S
        self._announced_failure = False
        self._was_connected = False

    def read(self, stop: threading.Event) -> bytes:
        """Bytes received now (blocks up to the read timeout); ``b""`` when none or while unavailable."""
        if self._serial is None and not self._open(stop):
            return b""
        try:
            return self._serial.read(self._serial.in_waiting or 1)
        except (serial.SerialException, OSError) as exc:
            self._lost(str(exc))
            return b""

    def close(self) -> None:
        """Close the port (the state becomes disconnected without a report)."""
        if self._serial is not None:
            self._serial.close()
            self._serial = None
        self.state = DISCONNECTED

    def _open(self, stop: threading.Event) -> bool:
        try:
            self._serial = serial.serial_for_url(self.url, baudrate=self.baud, timeout=self.read_timeout_s)
        except (serial.SerialException, OSError, ValueError) as exc:
            if not self._announced_failure:
                self._announced_failure = True
                self._on_change(DISCONNECTED, f"cannot open {self.url}: {exc}; retrying every <= {self.backoff_max_s:g} s")
            stop.wait(self._backoff_s)
            self._backoff_s = min(2.0 * self._backoff_s, self.backoff_max_s)
            return False
        if self._was_connected:
            self.reconnects += 1
        self._was_connected = True
        self._announced_failure = False
        self._backoff_s = _FIRST_BACKOFF_S
        self.state = CONNECTED
        self._on_change(CONNECTED, f"opened {self.url} at {self.baud} baud")
        return True

    def _lost(self, detail: str) -> None:
        self.close()
        self._announced_failure = True
        self._on_change(DISCONNECTED, f"lost {self.url}: {detail}; retrying every <= {self.backoff_max_s:g} s")
