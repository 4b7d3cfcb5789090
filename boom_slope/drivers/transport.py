"""Byte transports for the drivers, and the reconnect policy they share.

`SerialTransport` is a real serial port (pyserial, imported only when a port is opened), read
without blocking from the node's timer. The `sim` transport is not here: it is two ByteFrame topics,
which only a node can own, carrying the very same bytes to the very same parsers.

`DeviceLink` is the pure bookkeeping of a device connection: when to try to (re)open it, with
exponential back-off, and what to say about it in diagnostics.
"""
from __future__ import annotations

import errno
import math
import os
from dataclasses import dataclass

from boom_slope.params import ParamSpec

# the device link's parameters, the same on every driver node (DeviceLink's back-off, lifecycle)
LINK_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("reconnect_min_delay", 0.5, "first retry delay after the device is lost", unit="s",
              minimum=0.01, maximum=60.0),
    ParamSpec("reconnect_max_delay", 8.0, "longest retry delay (back-off doubles up to this)", unit="s",
              minimum=0.01, maximum=600.0),
    ParamSpec("autostart", True, "configure and activate at start-up, without a lifecycle manager",
              read_only=True),
)


class TransportError(OSError):
    """The device could not be opened, read or written; the message says which device and why."""


def describe_open_error(path: str, exc: BaseException) -> str:
    """One line a user can act on, for a failed open of `path`."""
    cause = getattr(exc, "errno", None)
    text = str(exc)
    if cause is None:  # pyserial wraps OSErrors into SerialException(errno, message)
        args = getattr(exc, "args", ())
        cause = args[0] if args and isinstance(args[0], int) else None
    if cause == errno.ENOENT or (not os.path.exists(path) and "No such file" in text):
        return f"device '{path}' does not exist (unplugged? check the cable and the device name)"
    if cause in (errno.EACCES, errno.EPERM):
        return f"permission denied on '{path}' (add the user to the 'dialout' group)"
    if cause in (errno.EBUSY, errno.EAGAIN) or "exclusively lock" in text:
        return f"device '{path}' is busy: another process has it open"
    if cause == errno.ENOTTY or "Inappropriate ioctl" in text:
        return f"'{path}' is not a serial port"
    return f"cannot open '{path}': {text}"


class SerialTransport:
    """A serial port at `baudrate` 8N1, opened exclusively (a second driver on the same port is
    refused rather than stealing bytes), read without blocking."""

    def __init__(self, path: str, baudrate: int):
        if not path:
            raise TransportError("no device configured (parameter 'device' is empty)")
        self.path = path
        self.baudrate = int(baudrate)
        self._port = None

    @property
    def is_open(self) -> bool:
        return self._port is not None

    def open(self) -> None:
        import serial  # pyserial: only the serial backend needs it

        try:
            port = serial.Serial(self.path, self.baudrate, bytesize=serial.EIGHTBITS,
                                 parity=serial.PARITY_NONE, stopbits=serial.STOPBITS_ONE,
                                 timeout=0, write_timeout=0.5, exclusive=True)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise TransportError(describe_open_error(self.path, exc)) from exc
        try:
            port.reset_input_buffer()  # bytes from before we were listening are stale
        except (serial.SerialException, OSError):
            pass
        self._port = port

    def read(self) -> bytes:
        """Whatever has arrived (possibly b''); TransportError when the device went away."""
        import serial

        if self._port is None:
            raise TransportError(f"'{self.path}' is not open")
        try:
            waiting = self._port.in_waiting
            return self._port.read(waiting or 1)
        except (serial.SerialException, OSError) as exc:
            self.close()
            raise TransportError(f"lost '{self.path}': {exc}") from exc

    def write(self, data: bytes) -> None:
        import serial

        if self._port is None:
            raise TransportError(f"'{self.path}' is not open")
        try:
            self._port.write(data)
        except (serial.SerialException, OSError) as exc:
            self.close()
            raise TransportError(f"lost '{self.path}' while writing: {exc}") from exc

    def flush(self) -> None:
        if self._port is not None:
            try:
                self._port.flush()
            except Exception:  # the port may be gone; nothing more can be done
                pass

    def close(self) -> None:
        port, self._port = self._port, None
        if port is not None:
            try:
                port.close()
            except Exception:  # closing a vanished device can fail; it is closed either way
                pass


@dataclass
class DeviceLink:
    """Connection bookkeeping, pure (time is an argument): opened / failed / lost, and when to retry.

    Retries back off exponentially from `min_delay` to `max_delay`. Only a device that has answered
    (`alive`) resets the back-off: a port that opens but whose device stays silent is lost again and
    retried later each time, not every `min_delay`."""

    description: str
    min_delay: float = 0.5
    max_delay: float = 8.0
    connected: bool = False
    since: float = 0.0  # time of the last change of `connected`
    last_error: str = ""
    attempts: int = 0
    connects: int = 0  # successful opens (1 + reconnects)
    losses: int = 0
    _delay: float = 0.0
    _next_attempt: float = -math.inf

    def due(self, t: float) -> bool:
        return not self.connected and t >= self._next_attempt

    @property
    def retry_delay(self) -> float:
        return self._delay

    def opened(self, t: float) -> None:
        self.connected, self.since = True, t
        self.connects += 1
        self.last_error = ""

    def alive(self) -> None:
        """The device answered (a valid frame, a checked answer): the next loss retries quickly."""
        self._delay = 0.0

    def failed(self, t: float, reason: str) -> None:
        """An attempt to open failed: try again after the back-off delay."""
        self.attempts += 1
        self.last_error = reason
        self._delay = self.min_delay if self._delay == 0.0 else min(self.max_delay, 2.0 * self._delay)
        self._next_attempt = t + self._delay
        if self.connected:
            self.connected, self.since = False, t

    def lost(self, t: float, reason: str) -> None:
        """An open device went away (closed, errors, or stopped answering)."""
        self.losses += 1
        self.last_error = reason
        self.connected, self.since = False, t
        self._delay = self.min_delay if self._delay == 0.0 else min(self.max_delay, 2.0 * self._delay)
        self._next_attempt = t + self._delay

    def describe(self, t: float) -> str:
        if self.connected:
            return f"{self.description}: connected for {t - self.since:.1f} s"
        retry = max(0.0, self._next_attempt - t)
        return f"{self.description}: {self.last_error or 'not connected'}; retrying in {retry:.1f} s"
