"""A device session: one device on one transport, as both driver nodes run it. Pure (time is an
argument, the transport is anything with open/read/write/flush/close, or None for the simulator's
topics): open when due, read, write, lose it, reconnect with back-off, and what the console and
/diagnostics should say about the line.

The nodes keep only their parameters and messages: they call `poll(t)` from their timer and give
the bytes to their protocol core, `lost(t, why)` when the core says the device went silent,
`alive()` when it answered, and log `take_notices()`. Console lines are throttled per kind (the
first at once, repeats at most every `log_interval` s, with how many were held back), so a missing
device or a silent sensor is said on the console without flooding it.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from boom_slope.drivers.transport import DeviceLink, SerialTransport, TransportError

OK, WARN, ERROR = 0, 1, 2  # diagnostic levels (diagnostic_msgs/DiagnosticStatus values)
INFO = -1  # a console line only, never a diagnostic level


@dataclass(frozen=True)
class Notice:
    level: int  # INFO, WARN or ERROR
    text: str


class ConsoleThrottle:
    """The first line of a kind at once; the same kind again at most every `interval` seconds."""

    def __init__(self, interval: float = 10.0):
        self.interval = interval
        self._last: dict[str, float] = {}
        self._held: dict[str, int] = {}

    def say(self, key: str, level: int, text: str, t: float) -> Notice | None:
        last = self._last.get(key)
        if last is not None and t - last < self.interval:
            self._held[key] = self._held.get(key, 0) + 1
            return None
        held = self._held.pop(key, 0)
        self._last[key] = t
        return Notice(level, text + (f" ({held} more like this since)" if held else ""))

    def reset(self) -> None:
        self._last.clear()
        self._held.clear()


class DeviceSession:
    """Open / poll / lost / reconnect with back-off for one device, and what to say about it.

    `transport` None: the simulator's topics, always connected. `on_open(t)` runs after every
    successful (re)open, before the first byte is read: the protocol core starts afresh there (a
    parser's half frame, a motor controller's session)."""

    def __init__(self, description: str, transport=None, min_delay: float = 0.5, max_delay: float = 8.0,
                 on_open: Callable[[float], None] | None = None, log_interval: float = 10.0):
        self.transport = transport
        self.link = DeviceLink(description, min_delay, max_delay)
        self.on_open = on_open
        self.console = ConsoleThrottle(log_interval)
        self._notices: list[Notice] = []

    @property
    def connected(self) -> bool:
        return self.link.connected

    def set_delays(self, min_delay: float, max_delay: float) -> None:
        self.link.min_delay, self.link.max_delay = min_delay, max_delay

    def start(self, t: float) -> None:
        """Begin: the simulator's topics are there at once; a serial port is opened now."""
        if self.transport is None:
            self.link.opened(t)
            if self.on_open is not None:
                self.on_open(t)
        else:
            self.poll(t)

    def unavailable(self, t: float, reason: str) -> None:
        """The device cannot even be tried (no path configured): ERROR, said on the console."""
        self.link.failed(t, reason)
        self._say("unavailable", ERROR, f"{reason}; the driver stays up and publishes nothing", t)

    def poll(self, t: float) -> bytes | None:
        """Open the device when it is due, then read: the bytes that arrived (maybe b''), or None
        when nothing is connected."""
        transport = self.transport
        if transport is None:
            return None
        if not self.link.connected:
            if not self.link.due(t):
                return None
            try:
                transport.open()
            except TransportError as exc:
                self.link.failed(t, str(exc))
                self._say("open_failed", ERROR, f"{exc}; retrying in {self.link.retry_delay:.1f} s", t)
                return None
            self.link.opened(t)
            self._say("opened", INFO, f"opened {transport.path} at {transport.baudrate} baud", t)
            if self.on_open is not None:
                self.on_open(t)
        try:
            return transport.read()
        except TransportError as exc:
            self.lost(t, str(exc))
            return None

    def write(self, data: bytes, t: float) -> bool:
        if not data:
            return True
        if self.transport is None or not self.link.connected:
            return False
        try:
            self.transport.write(data)
        except TransportError as exc:
            self.lost(t, str(exc))
            return False
        return True

    def flush(self) -> None:
        if self.transport is not None:
            self.transport.flush()

    def lost(self, t: float, reason: str) -> None:
        """The device went away or went silent: close the port, retry with back-off."""
        if self.transport is not None:
            self.transport.close()
        if self.link.connected or self.transport is None:
            self.link.lost(t, reason)
            self._say("lost", ERROR, f"{self.link.description} lost: {reason}; retrying in "
                      f"{self.link.retry_delay:.1f} s", t)

    def alive(self) -> None:
        """The device answered: back-off reset, and the next problem is said at once."""
        if self.link.retry_delay != 0.0:
            self.link.alive()
            self.console.reset()

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()

    def say(self, key: str, level: int, text: str, t: float) -> None:
        """A protocol core's own console line (throttled like the session's)."""
        self._say(key, level, text, t)

    def _say(self, key: str, level: int, text: str, t: float) -> None:
        notice = self.console.say(key, level, text, t)
        if notice is not None:
            self._notices.append(notice)

    def take_notices(self) -> list[Notice]:
        notices, self._notices = self._notices, []
        return notices

    def health(self, t: float) -> tuple[int, str] | None:
        """(ERROR, why) while the device is not connected; None when the line is up (the protocol
        core judges the device)."""
        if not self.link.connected:
            return ERROR, self.link.describe(t)
        return None

    def values(self) -> dict[str, Any]:
        link = self.link
        return {"connects": link.connects, "losses": link.losses, "open_attempts_failed": link.attempts,
                "retry_delay": f"{link.retry_delay:.2f}"}


def serial_session(description: str, values: dict[str, Any], t: float,
                   on_open: Callable[[float], Any] | None = None) -> DeviceSession:
    """A session on the serial device a driver's parameters name (`device`, `baudrate`,
    `reconnect_min_delay`, `reconnect_max_delay`). One whose port cannot even be made (no path given,
    no pyserial) is `unavailable` (said, as ERROR) and has no transport."""
    try:
        transport = SerialTransport(values["device"], values["baudrate"])
    except TransportError as exc:
        session = DeviceSession(description, None, values["reconnect_min_delay"], values["reconnect_max_delay"])
        session.unavailable(t, str(exc))
        return session
    return DeviceSession(description, transport, values["reconnect_min_delay"], values["reconnect_max_delay"],
                         on_open=on_open)
