"""The host side of the Jrk G2 serial protocol (boom_slope.drivers.jrk): commands, reads matched to
their answers, timeouts, resynchronisation, and the checks of every answer.

Responses have no framing and (on a real Jrk G2) no CRC: the host knows what it asked and how many
bytes come back. `JrkHost` queues what it sent, matches the answers in order, times out missing ones
and then stays quiet until the line has been silent (a late answer must never be taken for the next
one), and refuses values the device cannot send (counts above 4095, undefined error bits).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

from boom_slope.drivers.jrk import (
    COUNTS_MAX,
    DUTY_MAX,
    ERROR_MASK,
    MAX_SEGMENT,
    Cmd,
    Framing,
    Var,
    check_counts,
    decode_variables,
)


@dataclass(frozen=True)
class Request:
    """A read sent to the device, waiting for `length` answer bytes."""

    name: str  # "variables", "errors_halting" / "errors_occurred" (read and clear), "eeprom"
    offset: int
    length: int
    sent_at: float  # when the device has the whole read command (it answers from that moment)


@dataclass(frozen=True)
class Response:
    request: Request
    # variable name -> value (int), for every variable wholly inside the read; an EEPROM read: "raw" -> its bytes
    values: dict[str, Any]
    received_at: float


@dataclass
class HostStats:
    requests: int = 0
    responses: int = 0
    timeouts: int = 0  # requests with no (complete) answer in time
    rejected: int = 0  # answers refused: values the device cannot send, or a failed check
    unexpected_bytes: int = 0  # bytes nobody asked for, discarded
    consecutive_timeouts: int = 0
    consecutive_failures: int = 0  # lost or refused answers since the last good one
    last_rejection: str = ""

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)



def implausible(values: dict[str, int]) -> str | None:
    """Why these decoded variables cannot have come from a Jrk, or None."""
    for name in ("target", "feedback", "scaled_feedback"):
        if name in values and values[name] > COUNTS_MAX:
            return f"{name} {values[name]} > {COUNTS_MAX}"
    for name in ("duty_cycle", "duty_cycle_target"):
        if name in values and abs(values[name]) > DUTY_MAX:
            return f"{name} {values[name]} outside +-{DUTY_MAX}"
    for name in ("error_flags_halting", "error_flags_occurred"):
        if name in values and values[name] & ~ERROR_MASK:
            return f"{name} 0x{values[name]:04x} has undefined bits"
    return None


class JrkHost:
    """Host side: encodes commands and matches the device's answers to the reads it sent.

    Pure: bytes and times in, bytes and `Response`s out; the transport is the caller's. Usage per
    cycle: when `ready(t)`, send `set_target(...)` and the reads (`read_variables`, `read_errors`);
    give every received chunk to `feed(data, t)`; call `expire(t)` to time out missing answers."""

    def __init__(self, device_number: int | None = None, crc: bool = False,
                 response_timeout: float = 0.1, quiet_time: float | None = None):
        if not response_timeout > 0:
            raise ValueError(f"response_timeout must be > 0 s, got {response_timeout!r}")
        self.framing = Framing(device_number, crc)
        self.response_timeout = response_timeout
        # After a timeout or a refused answer the line must be silent this long before new reads.
        self.quiet_time = response_timeout if quiet_time is None else quiet_time
        self.stats = HostStats()
        self._pending: deque[Request] = deque()
        self._buffer = bytearray()
        self._quiet_until = -math.inf

    # commands (no answer)
    def set_target(self, counts: int) -> bytes:
        counts = check_counts("target", counts)
        return self.framing.packet(Cmd.SET_TARGET | (counts & 0x1F), counts >> 5)

    def motor_off(self) -> bytes:
        return self.framing.packet(Cmd.MOTOR_OFF)

    # reads (queued, answered in order)
    def read_variables(self, offset: int, length: int, t: float) -> bytes:
        if not (0 <= offset <= 0x7F and 1 <= length <= MAX_SEGMENT):
            raise ValueError(f"get variables: offset 0x{offset:02x} length {length} is not a valid read "
                             f"(length 1..{MAX_SEGMENT})")
        self._queue(Request("variables", offset, length, t))
        return self.framing.packet(Cmd.GET_VARIABLES, offset, length)

    def read_errors_halting(self, t: float) -> bytes:
        """Error flags halting, clearing the latched ones (the 0xB3 one-byte read)."""
        self._queue(Request("errors_halting", Var.ERROR_FLAGS_HALTING, 2, t))
        return self.framing.packet(Cmd.GET_VARIABLE_16 + Var.ERROR_FLAGS_HALTING + 1)

    def read_errors_occurred(self, t: float) -> bytes:
        """Error flags occurred since the last such read, clearing them (0xB5)."""
        self._queue(Request("errors_occurred", Var.ERROR_FLAGS_OCCURRED, 2, t))
        return self.framing.packet(Cmd.GET_VARIABLE_16 + Var.ERROR_FLAGS_OCCURRED + 1)

    def read_eeprom(self, offset: int, length: int, t: float) -> bytes:
        """EEPROM settings (the serial timeout, feedback scaling, ...): `length` raw bytes."""
        if not (0 <= offset <= 0x7F and 1 <= length <= MAX_SEGMENT):
            raise ValueError(f"get EEPROM settings: offset 0x{offset:02x} length {length} is not a valid read "
                             f"(length 1..{MAX_SEGMENT})")
        self._queue(Request("eeprom", offset, length, t))
        return self.framing.packet(Cmd.GET_EEPROM_SETTINGS, offset, length)

    def _queue(self, request: Request) -> None:
        self._pending.append(request)
        self.stats.requests += 1

    @property
    def pending(self) -> int:
        return len(self._pending)

    def ready(self, t: float) -> bool:
        """No read outstanding and the line has been quiet long enough to trust the next answer."""
        return not self._pending and t >= self._quiet_until

    def feed(self, data: bytes | bytearray, t: float) -> list[Response]:
        out: list[Response] = []
        for byte in bytes(data):
            if not self._pending:
                self.stats.unexpected_bytes += 1
                self._quiet_until = max(self._quiet_until, t + self.quiet_time)
                continue
            self._buffer.append(byte)
            head = self._pending[0]
            if len(self._buffer) < head.length:
                continue
            self._pending.popleft()
            raw = bytes(self._buffer)
            self._buffer.clear()
            if head.name == "eeprom":
                values: dict[str, Any] = {"raw": raw}
            else:
                values = decode_variables(head.offset, raw)
                reason = implausible(values)
                if reason is not None:
                    self.reject(t, reason)
                    continue
            self.stats.responses += 1
            self.stats.consecutive_timeouts = 0
            out.append(Response(head, values, t))
        return out

    def expire(self, t: float) -> int:
        """Time out the oldest read if unanswered for `response_timeout`; returns how many reads were
        dropped (all outstanding ones: after a lost answer their alignment is unknown)."""
        if not self._pending or t - self._pending[0].sent_at < self.response_timeout:
            return 0
        dropped = len(self._pending)
        self.stats.timeouts += 1
        self.stats.consecutive_timeouts += 1
        self.stats.consecutive_failures += 1
        self._resync(t)
        return dropped

    def reject(self, t: float, reason: str) -> None:
        """An answer failed a check (here or the caller's): count it, forget what is outstanding (its
        alignment is doubtful) and wait for a quiet line before reading again."""
        self.stats.rejected += 1
        self.stats.consecutive_failures += 1
        self.stats.last_rejection = reason
        self._resync(t)

    def accepted(self) -> None:
        """The caller's checks passed on an answer: the line is trustworthy again."""
        self.stats.consecutive_failures = 0

    def _resync(self, t: float) -> None:
        self._pending.clear()
        self._buffer.clear()
        self._quiet_until = t + self.quiet_time

    def reset(self) -> None:
        """Forget everything outstanding (a reconnected line)."""
        self._pending.clear()
        self._buffer.clear()
        self._quiet_until = -math.inf
        self.stats.consecutive_timeouts = 0
        self.stats.consecutive_failures = 0
