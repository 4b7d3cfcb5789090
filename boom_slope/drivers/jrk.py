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

The two sides of the line live in their own modules: `jrk_host.JrkHost` (the driver's side) and
`jrk_device.JrkDevice` (the device, for emulators and the simulator); `servo_motor.ServoMotorModel`
is a small motor for the emulators' physics.
"""
from __future__ import annotations

import struct
from enum import IntEnum

BITS_PER_BYTE = 10  # 8N1: start bit, 8 data bits, stop bit
COUNTS_MAX = 4095
DUTY_MAX = 600
MAX_SEGMENT = 15  # longest "get variables" / "get settings" read
POLOLU_START = 0xAA
DEFAULT_DEVICE_NUMBER = 11  # the Jrk G2's factory device number
SERIAL_TIMEOUT_UNIT = 0.010  # s: the EEPROM stores the serial timeout in units of 10 ms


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


class Setting(IntEnum):
    """Offsets of the EEPROM settings the driver reads back ("Get EEPROM settings", 0xE3; Jrk G2
    user's guide section 9, pololu-jrk-g2-software jrk_protocol.h). Set with Pololu's Jrk G2
    Configuration Utility over USB: the serial interface cannot write them."""

    OPTIONS_BYTE1 = 0x01  # bit 1: serial CRC enabled
    OPTIONS_BYTE2 = 0x02  # bit 2: feedback inverted
    FEEDBACK_ERROR_MINIMUM = 0x19  # u16
    FEEDBACK_ERROR_MAXIMUM = 0x1B  # u16
    FEEDBACK_MINIMUM = 0x1D  # u16
    FEEDBACK_MAXIMUM = 0x1F  # u16
    SERIAL_TIMEOUT = 0x26  # u16, units of 10 ms; 0: off
    SERIAL_DEVICE_NUMBER = 0x28  # u16
    ERROR_ENABLE = 0x2A  # u16, one bit per JrkError: the error stops the motor
    ERROR_LATCH = 0x2C  # u16, one bit per JrkError: it stays until cleared


OPTIONS1_SERIAL_ENABLE_CRC = 1  # bit numbers
OPTIONS2_FEEDBACK_INVERT = 2
SETTINGS_SIZE = 0x76


def scale_feedback(feedback: int, minimum: int, maximum: int, invert: bool = False) -> int:
    """The Jrk's scaled feedback (0..4095) for a raw `feedback`, with its feedback minimum/maximum
    settings: the device computes it, the host checks the device's answer against it."""
    span = maximum - minimum
    if span == 0:
        return 0
    scaled = round((feedback - minimum) * COUNTS_MAX / span)
    scaled = 0 if scaled < 0 else COUNTS_MAX if scaled > COUNTS_MAX else scaled
    return COUNTS_MAX - scaled if invert else scaled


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


def check_counts(name: str, value: int) -> int:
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



def decode_variables(offset: int, data: bytes) -> dict[str, int]:
    values = {}
    end = offset + len(data)
    for name, var_offset, fmt in VARIABLES:
        size = struct.calcsize(fmt)
        if offset <= var_offset and var_offset + size <= end:
            values[name] = struct.unpack_from(fmt, data, var_offset - offset)[0]
    return values

