"""Pololu Jrk G2-style position-feedback motor controller: its serial protocol, host and device side.

Protocol (Jrk G2 user's guide, section 12 "Serial command encoding", and Pololu's jrk-g2-arduino
reference library):

* Line: UART 8N1 at the Jrk's configured baud rate (factory default 9600; a driver parameter here).
* Every command starts with a *command byte* (MSB set, 0x80..0xFF); its *data bytes* have the MSB
  clear (0x00..0x7F), so a receiver can always find the next command.
* Compact protocol: ``command, data...``. Pololu protocol (several devices on one line):
  ``0xAA, device number (0..127), command & 0x7F, data...``; a device ignores packets for others.
* Optional CRC (a device setting): one more byte after every command packet, the CRC-7 of the whole
  packet (polynomial 0x91, computed LSB first; 0x83 0x01 -> 0x17). Responses carry no CRC.
* Commands used here (compact encodings):

  ==========================  ==========================  ===================================
  Set target (0..4095)        0xC0 + (t & 0x1F), t >> 5    no answer; clears "awaiting command"
  Set target low res rev/fwd  0xE0 / 0xE1, v (0..127)      target 2048 -/+ 16 v (analog feedback)
  Force duty cycle (target)   0xF4 (0xF2), 14-bit signed   -600..600, low 7 bits then high 7
  Motor off                   0xFF                         sets "awaiting command": motor stops
  Get variable (8 / 16 bit)   0x80 / 0xA0 + offset + 1     1 / 2 bytes, little-endian
  Get variables               0xE5, offset, length         `length` (1..15) bytes
  Get / set RAM settings      0xEA / 0xE6, offset, length  (set: data bytes + a byte of MSBs)
  Get EEPROM settings         0xE3, offset, length         `length` bytes
  ==========================  ==========================  ===================================

  Reading "error flags halting" with its one-byte command (0xB3) also clears the latched errors;
  reading "error flags occurred" with 0xB5 clears it. "Get variables" reads without clearing.
* Variables (offset, type): input 0x00 u16, target 0x02 u16, feedback 0x04 u16, scaled feedback
  0x06 u16, integral 0x08 s16, duty cycle target 0x0A s16, duty cycle 0x0C s16, current (high
  byte) 0x0E u8, PID period exceeded 0x0F u8, PID period count 0x10 u16, error flags halting 0x12
  u16, error flags occurred 0x14 u16, flags 0x16 u8, VIN 0x17 u16 mV, current 0x19 u16 mA,
  device reset 0x1F u8, up time 0x20 u32 ms.
* Units and counts: target, feedback and scaled feedback are 12-bit counts (0..4095). In analog
  feedback mode the feedback is the potentiometer voltage (4092 ~ the Jrk's 5 V); the Jrk scales
  it to "scaled feedback" with its feedback min/max settings and drives scaled feedback to the
  target with its PID. Duty cycle: -600..600 = full reverse..full forward.

Responses have no framing: the host knows what it asked and how many bytes come back.
`JrkHost` queues what it sent, matches the answers in order, times out missing ones and then stays
quiet until the line has been silent (a late answer must never be taken for the next one), and
refuses values the device cannot send (counts above 4095, undefined error bits).

`JrkDevice` is the device side for emulators and the simulator: it decodes the host's bytes,
holds the target (counts), answers reads, keeps the error flags (serial errors latch, as on the
Jrk) and runs a PID to a duty cycle; whatever physics drives it reports the feedback counts
(`set_feedback`) and conditions such as lost power (`set_condition`).
"""
from __future__ import annotations

import math
import struct
from collections import deque
from dataclasses import dataclass, field
from enum import IntEnum

BITS_PER_BYTE = 10  # 8N1: start bit, 8 data bits, stop bit
COUNTS_MAX = 4095
DUTY_MAX = 600
MAX_SEGMENT = 15  # longest "get variables" / "get settings" read
POLOLU_START = 0xAA
DEFAULT_DEVICE_NUMBER = 11  # the Jrk G2's factory device number


class Cmd(IntEnum):
    SET_TARGET = 0xC0  # low 5 bits of the target in the command byte
    SET_TARGET_LOW_RES_REV = 0xE0
    SET_TARGET_LOW_RES_FWD = 0xE1
    FORCE_DUTY_CYCLE_TARGET = 0xF2
    FORCE_DUTY_CYCLE = 0xF4
    MOTOR_OFF = 0xFF
    GET_VARIABLE_8 = 0x80  # + offset + 1
    GET_VARIABLE_16 = 0xA0  # + offset + 1
    GET_EEPROM_SETTINGS = 0xE3
    GET_VARIABLES = 0xE5
    SET_RAM_SETTINGS = 0xE6
    GET_RAM_SETTINGS = 0xEA
    GET_CURRENT_CHOPPING_COUNT = 0xEC


class Var(IntEnum):
    INPUT = 0x00
    TARGET = 0x02
    FEEDBACK = 0x04
    SCALED_FEEDBACK = 0x06
    INTEGRAL = 0x08
    DUTY_CYCLE_TARGET = 0x0A
    DUTY_CYCLE = 0x0C
    CURRENT_LOW_RES = 0x0E
    PID_PERIOD_EXCEEDED = 0x0F
    PID_PERIOD_COUNT = 0x10
    ERROR_FLAGS_HALTING = 0x12
    ERROR_FLAGS_OCCURRED = 0x14
    FLAG_BYTE_1 = 0x16
    VIN_VOLTAGE = 0x17
    CURRENT = 0x19
    DEVICE_RESET = 0x1F
    UP_TIME = 0x20


# name, offset, struct format (little-endian)
VARIABLES: tuple[tuple[str, int, str], ...] = (
    ("input", Var.INPUT, "<H"),
    ("target", Var.TARGET, "<H"),
    ("feedback", Var.FEEDBACK, "<H"),
    ("scaled_feedback", Var.SCALED_FEEDBACK, "<H"),
    ("integral", Var.INTEGRAL, "<h"),
    ("duty_cycle_target", Var.DUTY_CYCLE_TARGET, "<h"),
    ("duty_cycle", Var.DUTY_CYCLE, "<h"),
    ("current_low_res", Var.CURRENT_LOW_RES, "<B"),
    ("pid_period_exceeded", Var.PID_PERIOD_EXCEEDED, "<B"),
    ("pid_period_count", Var.PID_PERIOD_COUNT, "<H"),
    ("error_flags_halting", Var.ERROR_FLAGS_HALTING, "<H"),
    ("error_flags_occurred", Var.ERROR_FLAGS_OCCURRED, "<H"),
    ("flag_byte_1", Var.FLAG_BYTE_1, "<B"),
    ("vin_voltage", Var.VIN_VOLTAGE, "<H"),
    ("current", Var.CURRENT, "<H"),
    ("device_reset", Var.DEVICE_RESET, "<B"),
    ("up_time", Var.UP_TIME, "<I"),
)
VARIABLES_SIZE = 0x24


class JrkError(IntEnum):
    """Bit numbers of the error flag registers."""

    AWAITING_COMMAND = 0
    NO_POWER = 1
    MOTOR_DRIVER = 2
    INPUT_INVALID = 3
    INPUT_DISCONNECT = 4
    FEEDBACK_DISCONNECT = 5
    SOFT_OVERCURRENT = 6
    SERIAL_SIGNAL = 7
    SERIAL_OVERRUN = 8
    SERIAL_BUFFER_FULL = 9
    SERIAL_CRC = 10
    SERIAL_PROTOCOL = 11
    SERIAL_TIMEOUT = 12
    HARD_OVERCURRENT = 13


ERROR_MASK = (1 << (max(JrkError) + 1)) - 1
SERIAL_ERRORS = sum(1 << e for e in JrkError if JrkError.SERIAL_SIGNAL <= e <= JrkError.SERIAL_TIMEOUT)


def error_names(flags: int) -> list[str]:
    """['no_power', 'feedback_disconnect', ...] for the bits set in `flags`."""
    names = [e.name.lower() for e in JrkError if flags & (1 << e)]
    unknown = flags & ~ERROR_MASK
    if unknown:
        names.append(f"unknown_bits_0x{unknown:04x}")
    return names


def crc7(data: bytes | bytearray) -> int:
    """The Jrk's CRC-7 (polynomial 0x91, LSB first) of a command packet."""
    crc = 0
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc ^ 0x91) >> 1 if crc & 1 else crc >> 1
    return crc


def _check_counts(name: str, value: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= COUNTS_MAX:
        raise ValueError(f"{name} must be an integer 0..{COUNTS_MAX} counts, got {value!r}")
    return value


class Framing:
    """Wraps compact-protocol commands for the line: compact or Pololu protocol, optional CRC."""

    def __init__(self, device_number: int | None = None, crc: bool = False):
        if device_number is not None and not 0 <= device_number <= 127:
            raise ValueError(f"Jrk device number must be 0..127 (or None for the compact protocol), "
                             f"got {device_number!r}")
        self.device_number = device_number
        self.crc = crc

    def packet(self, command: int, *data: int) -> bytes:
        for d in data:
            if not 0 <= d <= 0x7F:
                raise ValueError(f"data byte 0x{d:02x} has its MSB set")
        if self.device_number is None:
            raw = bytes((command, *data))
        else:
            raw = bytes((POLOLU_START, self.device_number, command & 0x7F, *data))
        return raw + bytes((crc7(raw),)) if self.crc else raw

    def packet_length(self, data_bytes: int) -> int:
        return 1 + data_bytes + (2 if self.device_number is not None else 0) + (1 if self.crc else 0)


# ---------------------------------------------------------------------------------------------
# Host side
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Request:
    """A read sent to the device, waiting for `length` answer bytes."""

    name: str  # "variables", "errors_halting" (read and clear), "errors_occurred" (read and clear)
    offset: int
    length: int
    sent_at: float  # when the device has the whole read command (it answers from that moment)


@dataclass(frozen=True)
class Response:
    request: Request
    values: dict[str, int]  # variable name -> value, for every variable wholly inside the read
    received_at: float


@dataclass
class HostStats:
    requests: int = 0
    responses: int = 0
    timeouts: int = 0  # requests with no (complete) answer in time
    rejected: int = 0  # answers with values the device cannot send (misaligned or corrupted)
    unexpected_bytes: int = 0  # bytes nobody asked for, discarded
    consecutive_timeouts: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


def decode_variables(offset: int, data: bytes) -> dict[str, int]:
    values = {}
    end = offset + len(data)
    for name, var_offset, fmt in VARIABLES:
        size = struct.calcsize(fmt)
        if offset <= var_offset and var_offset + size <= end:
            values[name] = struct.unpack_from(fmt, data, var_offset - offset)[0]
    return values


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
        counts = _check_counts("target", counts)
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
            values = decode_variables(head.offset, bytes(self._buffer))
            self._buffer.clear()
            reason = implausible(values)
            if reason is not None:
                self.stats.rejected += 1
                self._resync(t)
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
        self._resync(t)
        return dropped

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


# ---------------------------------------------------------------------------------------------
# Device side
# ---------------------------------------------------------------------------------------------

@dataclass
class JrkSettings:
    """What the emulated device's behaviour depends on, set from Python (the simulator, the tests).
    The 128-byte settings space behind "get/set RAM settings" is plain storage, not wired to these."""

    feedback_minimum: int = 0  # raw feedback that scales to 0
    feedback_maximum: int = COUNTS_MAX  # raw feedback that scales to 4095
    feedback_error_minimum: int = 0  # raw feedback below this: feedback disconnect
    feedback_error_maximum: int = COUNTS_MAX
    proportional: tuple[int, int] = (6, 0)  # multiplier, exponent: coefficient m / 2**e
    integral: tuple[int, int] = (0, 0)
    derivative: tuple[int, int] = (0, 0)
    pid_period: float = 0.010  # s
    integral_limit: int = 1000
    max_duty_cycle: int = DUTY_MAX
    serial_timeout: float = 0.0  # s; 0 disables the serial timeout error

    def coefficient(self, which: tuple[int, int]) -> float:
        multiplier, exponent = which
        return multiplier / float(1 << exponent)


# Command byte -> number of data bytes that follow (compact protocol), for the device's decoder.
def _data_length(command: int) -> int | None:
    if command & 0xE0 == Cmd.SET_TARGET:
        return 1
    if Cmd.GET_VARIABLE_8 < command < Cmd.GET_VARIABLE_16 or Cmd.GET_VARIABLE_16 < command < 0xC0:
        return 0
    return {
        Cmd.SET_TARGET_LOW_RES_REV: 1, Cmd.SET_TARGET_LOW_RES_FWD: 1,
        Cmd.FORCE_DUTY_CYCLE_TARGET: 2, Cmd.FORCE_DUTY_CYCLE: 2, Cmd.MOTOR_OFF: 0,
        Cmd.GET_EEPROM_SETTINGS: 2, Cmd.GET_VARIABLES: 2, Cmd.GET_RAM_SETTINGS: 2,
        Cmd.GET_CURRENT_CHOPPING_COUNT: 0,
    }.get(command)


@dataclass
class DeviceStats:
    commands: int = 0
    ignored_other_device: int = 0
    protocol_errors: int = 0
    crc_errors: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


class JrkDevice:
    """The motor controller as seen from its serial line, for emulators and the simulator.

    `receive(data, t)` decodes the host's bytes (compact and Pololu protocol, optional CRC) and
    returns the answer bytes; `update(t)` runs the serial timeout and the PID (duty cycle). The
    physics reports `set_feedback(raw_counts)` and `set_condition(JrkError.NO_POWER, True)` etc.
    The motor may run only while `error_flags_halting == 0` (`motor_enabled`); `duty_cycle` (what
    `update` returns) is then -600..600, positive driving the feedback up, so a motor model applies
    duty_cycle / 600 of the supply voltage (0 when halted: the Jrk brakes)."""

    def __init__(self, device_number: int = DEFAULT_DEVICE_NUMBER, crc: bool = False,
                 settings: JrkSettings | None = None, feedback: int = 2048, vin_mv: int = 12000):
        if not 0 <= device_number <= 127:
            raise ValueError(f"Jrk device number must be 0..127, got {device_number!r}")
        self.device_number = device_number
        self.crc = crc
        self.settings = settings or JrkSettings()
        self.ram = bytearray(128)  # settings storage for get/set RAM settings
        self.stats = DeviceStats()
        self.target = 2048
        self.feedback = _check_counts("feedback", feedback)
        self.vin_mv = vin_mv
        self.current_ma = 0
        self.integral = 0
        self.duty_cycle_target = 0
        self.duty_cycle = 0
        self.force_mode = 0  # 0 none, 1 duty cycle target forced, 2 duty cycle forced
        self._forced_duty = 0
        self.pid_period_count = 0
        self._awaiting = True  # "awaiting command": from power-up or motor off until a target is set
        self._latched = 0  # latched serial errors, cleared by reading error flags halting (0xB3)
        self._conditions = 0  # active (non-latched) conditions reported by the physics
        self.error_flags_occurred = 1 << JrkError.AWAITING_COMMAND
        self._packet = bytearray()  # bytes of the packet being received, as sent (for the CRC)
        self._phase = self._IDLE
        self._command = 0  # compact command byte of the packet being received
        self._need = 0  # data bytes the command takes
        self._data: list[int] = []
        self._for_me = True
        self._last_valid_command = 0.0
        self._last_pid = None
        self._last_error = None
        self.time = 0.0

    # -- physics side ---------------------------------------------------------------------
    def set_feedback(self, raw_counts: int) -> None:
        self.feedback = max(0, min(COUNTS_MAX, int(raw_counts)))

    def set_condition(self, error: JrkError, active: bool) -> None:
        """A condition the physics sees (no power, motor driver fault, overcurrent, feedback
        disconnect): it stops the motor while active."""
        if active:
            self._conditions |= 1 << error
            self.error_flags_occurred |= 1 << error
        else:
            self._conditions &= ~(1 << error)

    @property
    def scaled_feedback(self) -> int:
        s = self.settings
        span = s.feedback_maximum - s.feedback_minimum
        if span == 0:
            return 0
        scaled = round((self.feedback - s.feedback_minimum) * COUNTS_MAX / span)
        return max(0, min(COUNTS_MAX, scaled))

    @property
    def error_flags_halting(self) -> int:
        flags = self._latched | self._conditions | (self._awaiting << JrkError.AWAITING_COMMAND)
        s = self.settings
        if not s.feedback_error_minimum <= self.feedback <= s.feedback_error_maximum:
            flags |= 1 << JrkError.FEEDBACK_DISCONNECT
        return flags

    @property
    def motor_enabled(self) -> bool:
        return self.error_flags_halting == 0

    def _raise(self, error: JrkError) -> None:
        self._latched |= 1 << error
        self.error_flags_occurred |= 1 << error

    def update(self, t: float) -> int:
        """Advance to time `t`: serial timeout, then the PID at its period. Returns the duty cycle."""
        self.time = t
        s = self.settings
        if s.serial_timeout > 0 and t - self._last_valid_command > s.serial_timeout:
            self._raise(JrkError.SERIAL_TIMEOUT)
        period = s.pid_period
        last = self._last_pid
        if last is None or t - last > 100 * period:
            last = self._last_pid = t - period  # first call, or a jump in time: no long catch-up
        while t - last >= period:
            last = self._last_pid = last + period
            self._pid_step()
        return self.duty_cycle

    def _pid_step(self) -> None:
        # scaled_feedback, coefficient() and motor_enabled written out: this runs every PID period
        s = self.settings
        self.pid_period_count = (self.pid_period_count + 1) & 0xFFFF
        feedback = self.feedback
        span = s.feedback_maximum - s.feedback_minimum
        if span == 0:
            scaled = 0
        else:
            scaled = round((feedback - s.feedback_minimum) * COUNTS_MAX / span)
            scaled = 0 if scaled < 0 else COUNTS_MAX if scaled > COUNTS_MAX else scaled
        error = scaled - self.target
        force_mode = self.force_mode
        if force_mode == 0:
            limit = s.integral_limit
            self.integral = integral = max(-limit, min(limit, self.integral + error))
            derivative = 0 if self._last_error is None else error - self._last_error
            (pm, pe), (im, ie), (dm, de) = s.proportional, s.integral, s.derivative
            pid = (pm / float(1 << pe) * error + im / float(1 << ie) * integral + dm / float(1 << de) * derivative)
            # Positive duty drives the feedback up, so a feedback above the target needs negative duty.
            self.duty_cycle_target = int(max(-DUTY_MAX, min(DUTY_MAX, round(-pid))))
        elif force_mode == 1:
            self.integral = 0
            self.duty_cycle_target = self._forced_duty
        self._last_error = error
        halting = self._latched | self._conditions | (self._awaiting << JrkError.AWAITING_COMMAND)
        if halting or not s.feedback_error_minimum <= feedback <= s.feedback_error_maximum:
            self.duty_cycle = 0  # the motor may run only while error_flags_halting == 0
        elif force_mode == 2:
            self.duty_cycle = self._forced_duty
        else:
            limit = s.max_duty_cycle
            self.duty_cycle = max(-limit, min(limit, self.duty_cycle_target))

    def variables(self) -> bytes:
        table = bytearray(VARIABLES_SIZE)
        values = {
            "input": self.target, "target": self.target, "feedback": self.feedback,
            "scaled_feedback": self.scaled_feedback, "integral": self.integral,
            "duty_cycle_target": self.duty_cycle_target, "duty_cycle": self.duty_cycle,
            "current_low_res": min(255, self.current_ma >> 8), "pid_period_exceeded": 0,
            "pid_period_count": self.pid_period_count, "error_flags_halting": self.error_flags_halting,
            "error_flags_occurred": self.error_flags_occurred, "flag_byte_1": self.force_mode & 0x03,
            "vin_voltage": self.vin_mv, "current": self.current_ma, "device_reset": 0,
            "up_time": int(self.time * 1000) & 0xFFFFFFFF,
        }
        for name, offset, fmt in VARIABLES:
            struct.pack_into(fmt, table, offset, values[name])
        return bytes(table)

    # -- line side --------------------------------------------------------------------------
    # Decoder phases: between packets; Pololu protocol device number, then command; data bytes;
    # the CRC byte; swallowing the data of a packet for another device with an unknown command.
    _IDLE, _DEVICE_NUMBER, _POLOLU_COMMAND, _DATA, _CRC, _IGNORE = range(6)

    def receive(self, data: bytes | bytearray, t: float) -> bytes:
        """Decode the host's bytes; returns what the device answers (possibly nothing)."""
        self.time = t
        out = bytearray()
        for byte in bytes(data):
            if byte & 0x80:  # a command byte always starts a new packet
                if self._phase not in (self._IDLE, self._IGNORE):
                    self._protocol_error()  # the previous packet was incomplete
                self._packet = bytearray((byte,))
                if byte == POLOLU_START:
                    self._phase = self._DEVICE_NUMBER
                else:
                    self._begin(byte, for_me=True, out=out)
                continue
            phase = self._phase
            if phase == self._IGNORE:
                continue
            self._packet.append(byte)
            if phase == self._DEVICE_NUMBER:
                self._for_me = byte == self.device_number
                self._phase = self._POLOLU_COMMAND
            elif phase == self._POLOLU_COMMAND:
                self._begin(byte | 0x80, for_me=self._for_me, out=out)
            elif phase == self._DATA:
                self._data.append(byte)
                if self._command == Cmd.SET_RAM_SETTINGS and len(self._data) == 2:
                    length = self._data[1]
                    if not 1 <= length <= 7:
                        if self._for_me:
                            self._protocol_error()
                        self._phase = self._IGNORE
                        continue
                    self._need = 2 + length + 1  # offset, length, data bytes, their MSBs
                if len(self._data) == self._need:
                    self._complete(out)
            elif phase == self._CRC:
                self._phase = self._IDLE
                if crc7(self._packet[:-1]) != byte:
                    if self._for_me:
                        self._raise(JrkError.SERIAL_CRC)
                        self.stats.crc_errors += 1
                    continue
                self._dispatch(out)
            else:  # a data byte outside any packet
                self._protocol_error()
        return bytes(out)

    def _begin(self, command: int, for_me: bool, out: bytearray) -> None:
        need = 2 if command == Cmd.SET_RAM_SETTINGS else _data_length(command)
        self._for_me = for_me
        if need is None:
            if for_me:
                self._protocol_error()
            self._phase = self._IGNORE
            return
        self._command, self._need, self._data = command, need, []
        self._phase = self._DATA
        if need == 0:
            self._complete(out)

    def _complete(self, out: bytearray) -> None:
        if self.crc:
            self._phase = self._CRC
        else:
            self._phase = self._IDLE
            self._dispatch(out)

    def _dispatch(self, out: bytearray) -> None:
        if not self._for_me:
            self.stats.ignored_other_device += 1
            return
        self._execute(self._command, self._data, out)

    def _protocol_error(self) -> None:
        self._raise(JrkError.SERIAL_PROTOCOL)
        self.stats.protocol_errors += 1
        self._phase = self._IDLE

    def _execute(self, command: int, data: list[int], out: bytearray) -> None:
        self.stats.commands += 1
        self._last_valid_command = self.time
        if command & 0xE0 == Cmd.SET_TARGET:
            self._set_target((command & 0x1F) | (data[0] << 5))
        elif command in (Cmd.SET_TARGET_LOW_RES_REV, Cmd.SET_TARGET_LOW_RES_FWD):
            value = data[0]
            if command == Cmd.SET_TARGET_LOW_RES_REV and value == 0:
                self._motor_off()
            else:
                sign = -1 if command == Cmd.SET_TARGET_LOW_RES_REV else 1
                self._set_target(max(0, min(COUNTS_MAX, 2048 + sign * 16 * value)))
        elif command in (Cmd.FORCE_DUTY_CYCLE_TARGET, Cmd.FORCE_DUTY_CYCLE):
            raw = data[0] | (data[1] << 7)
            value = raw - 0x4000 if raw & 0x2000 else raw
            self._forced_duty = max(-DUTY_MAX, min(DUTY_MAX, value))
            self.force_mode = 1 if command == Cmd.FORCE_DUTY_CYCLE_TARGET else 2
            self._awaiting = False
        elif command == Cmd.MOTOR_OFF:
            self._motor_off()
        elif Cmd.GET_VARIABLE_8 < command < 0xC0:
            size = 1 if command < Cmd.GET_VARIABLE_16 else 2
            offset = (command & 0x1F) - 1
            table = self.variables()
            out += table[offset:offset + size]
            if size == 2 and offset == Var.ERROR_FLAGS_HALTING:
                self._latched = 0  # reading halting errors clears the latched ones
            elif size == 2 and offset == Var.ERROR_FLAGS_OCCURRED:
                self.error_flags_occurred = 0
        elif command == Cmd.GET_VARIABLES:
            offset, length = data
            if not 1 <= length <= MAX_SEGMENT:
                self._protocol_error()
                return
            table = self.variables() + bytes(0x40)
            out += table[offset:offset + length]
        elif command in (Cmd.GET_RAM_SETTINGS, Cmd.GET_EEPROM_SETTINGS):
            offset, length = data
            if not 1 <= length <= MAX_SEGMENT:
                self._protocol_error()
                return
            out += (self.ram + bytes(MAX_SEGMENT))[offset:offset + length]
        elif command == Cmd.SET_RAM_SETTINGS:
            offset, length, *body = data
            msbs = body[-1]
            values = [b | (((msbs >> i) & 1) << 7) for i, b in enumerate(body[:-1])]
            self.ram[offset:offset + length] = bytes(values)[: max(0, 128 - offset)]
        elif command == Cmd.GET_CURRENT_CHOPPING_COUNT:
            out.append(0)

    def _set_target(self, counts: int) -> None:
        self.target = counts
        self.force_mode = 0
        self._awaiting = False

    def _motor_off(self) -> None:
        self.force_mode = 0
        self._awaiting = True
        self.error_flags_occurred |= 1 << JrkError.AWAITING_COMMAND
        self.integral = 0


@dataclass
class ServoMotorModel:
    """A small geared DC motor with a potentiometer, for the emulators' and tests' own physics (the
    simulator has the real 70 W model): speed follows duty/600 * `max_speed` with time constant
    `time_constant`; the potentiometer reads `counts` (raw feedback, clipped at 0..4095)."""

    max_speed: float = 1500.0  # counts/s at full duty
    time_constant: float = 0.05  # s
    counts: float = 2048.0
    speed: float = 0.0
    history: list = field(default_factory=list, repr=False)

    def step(self, dt: float, duty_cycle: int) -> int:
        if dt > 0:
            wanted = self.max_speed * duty_cycle / DUTY_MAX
            self.speed += (wanted - self.speed) * (1.0 - math.exp(-dt / self.time_constant))
            self.counts = min(float(COUNTS_MAX), max(0.0, self.counts + self.speed * dt))
        return round(self.counts)
