"""MaxBotix-style ultrasonic range sensor: the serial protocol, both sides of it.

Protocol (HRXL-MaxSonar-WR family, 5 m models, free-running serial output; MaxBotix datasheet
PD11500 "Serial Output Format"):

* Line: 9600 baud, 8 data bits, no parity, 1 stop bit (8N1), TTL or inverted RS232 levels.
  One byte takes 10 bit times on the wire, so a frame of 6 bytes takes 6.25 ms.
* Frame: ``R`` + four ASCII digits + carriage return (``\\r``, 13), e.g. ``R0480\\r``.
  The digits are the range to the first detectable target in millimetres (1 mm resolution).
* Codes: the sensor never reports less than 300 mm: a target closer than that reads ``R0300``,
  so 300 means "at or closer than 0.30 m" (REP 117: -Inf, too close). When no target is detected
  within range the 5 m models send ``R5000`` (10 m models ``R9999``): REP 117 +Inf, no echo.
  Any other value outside 300..5000 cannot come from the device: a corrupted frame (NaN, invalid).
* Rate: about 7.5 frames/s in free run (MB7360); the emulators make this a parameter.

Host side: `MaxSonarParser` takes bytes as they arrive (any chunking) and returns `RangeReading`s;
it resynchronises on the next ``R`` after garbage and accounts for every byte it was given.
Device side: `MaxSonarDevice.frame(range_m)` gives the exact bytes the sensor would send for a
target at that range: quantised to whole millimetres and clipped to the device's codes.

Speed of sound: the sensor converts echo time to distance with an assumed speed of sound. The
HRXL-WR compensates internally for its own temperature; for a sensor without compensation (or one
whose housing is at another temperature than the air), `speed_of_sound_factor` corrects a range
measured assuming `assumed_temperature` to the real air temperature.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

BAUDRATE = 9600
BITS_PER_BYTE = 10  # start + 8 data + stop (8N1)
FRAME_START = 0x52  # 'R'
FRAME_END = 0x0D  # '\r'
FRAME_LENGTH = 6  # R + 4 digits + CR
_DIGIT_0 = 0x30
_DIGIT_9 = 0x39


def speed_of_sound(temperature_c: float) -> float:
    """Speed of sound in dry air [m/s] at `temperature_c` [degC] (ideal gas: c = 331.3 sqrt(T/273.15 K))."""
    kelvin = temperature_c + 273.15
    if not kelvin > 0.0:
        raise ValueError(f"air temperature {temperature_c!r} degC is below absolute zero")
    return 331.3 * math.sqrt(kelvin / 273.15)


def speed_of_sound_factor(air_temperature: float, assumed_temperature: float) -> float:
    """Factor from a range computed with the speed of sound at `assumed_temperature` to the true range
    at `air_temperature` (both degC): true = reported * c(air) / c(assumed)."""
    return speed_of_sound(air_temperature) / speed_of_sound(assumed_temperature)


def frame_duration(length: int = FRAME_LENGTH, baudrate: int = BAUDRATE) -> float:
    """Time [s] `length` bytes take on an 8N1 line at `baudrate`."""
    return length * BITS_PER_BYTE / baudrate


@dataclass(frozen=True)
class MaxSonarSpec:
    """What a MaxSonar model reports: its code range in millimetres."""

    min_mm: int = 300  # minimum reported distance; also the code for "closer than this"
    no_target_mm: int = 5000  # sent when nothing is detected (5 m models; 9999 on 10 m models)
    baudrate: int = BAUDRATE

    def __post_init__(self):
        if not 0 < self.min_mm < self.no_target_mm <= 9999:
            raise ValueError(f"MaxSonarSpec: need 0 < min_mm < no_target_mm <= 9999, got "
                             f"min_mm={self.min_mm}, no_target_mm={self.no_target_mm}")

    @property
    def min_range(self) -> float:
        """Smallest range [m] the sensor reports as a measurement (the min code itself means too close)."""
        return self.min_mm / 1000.0

    @property
    def max_range(self) -> float:
        """Largest range [m] the sensor reports as a measurement (the next code means no echo)."""
        return (self.no_target_mm - 1) / 1000.0


class ReadingKind(Enum):
    RANGE = "range"  # a measurement, min_range < range <= max_range
    TOO_CLOSE = "too_close"  # REP 117 -Inf
    NO_ECHO = "no_echo"  # REP 117 +Inf
    INVALID = "invalid"  # well-formed frame whose value the device never sends: REP 117 NaN


@dataclass(frozen=True)
class RangeReading:
    kind: ReadingKind
    millimetres: int  # the digits of the frame, as sent

    def range_m(self, factor: float = 1.0) -> float:
        """The REP 117 value: metres (times the speed-of-sound `factor`), -Inf, +Inf or NaN."""
        if self.kind is ReadingKind.RANGE:
            return self.millimetres * factor / 1000.0
        if self.kind is ReadingKind.TOO_CLOSE:
            return -math.inf
        if self.kind is ReadingKind.NO_ECHO:
            return math.inf
        return math.nan


def classify(millimetres: int, spec: MaxSonarSpec) -> ReadingKind:
    if millimetres == spec.min_mm:
        return ReadingKind.TOO_CLOSE
    if millimetres == spec.no_target_mm:
        return ReadingKind.NO_ECHO
    if spec.min_mm < millimetres < spec.no_target_mm:
        return ReadingKind.RANGE
    return ReadingKind.INVALID


@dataclass
class ParserStats:
    """Every byte given to the parser ends up in exactly one of: a well-formed frame (6 bytes each,
    `frames_good` + `frames_out_of_range`), `bytes_discarded`, or the partial frame still pending."""

    bytes_in: int = 0
    frames_good: int = 0  # well-formed frames with a value the device can send (incl. the codes)
    frames_out_of_range: int = 0  # well-formed frames with an impossible value (reported as NaN)
    frames_garbled: int = 0  # frames that started with 'R' but broke before a valid end
    bytes_discarded: int = 0  # garbage between frames and the bytes of garbled frames

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


class MaxSonarParser:
    """Incremental host-side parser: bytes in (any chunking), `RangeReading`s out.

    Hunts for 'R'; then expects exactly four digits and '\\r'. Anything else garbles the frame: its
    bytes are discarded and hunting resumes (at this byte if it is an 'R', so a truncated frame
    followed by a good one loses only the truncated one). Never raises on any input."""

    def __init__(self, spec: MaxSonarSpec | None = None):
        self.spec = spec or MaxSonarSpec()
        self.stats = ParserStats()
        self._frame: bytearray | None = None  # bytes of the frame being read, from 'R'

    @property
    def pending(self) -> int:
        """Bytes of an unfinished frame held back, waiting for more input."""
        return 0 if self._frame is None else len(self._frame)

    def reset(self) -> None:
        """Forget an unfinished frame (the line was closed and reopened): its bytes are counted as
        discarded, never joined to what comes after."""
        if self._frame is not None:
            self.stats.bytes_discarded += len(self._frame)
            self._frame = None

    def _garble(self) -> None:
        self.stats.frames_garbled += 1
        self.stats.bytes_discarded += len(self._frame)
        self._frame = None

    def feed(self, data: bytes | bytearray | memoryview) -> list[RangeReading]:
        out: list[RangeReading] = []
        stats = self.stats
        stats.bytes_in += len(data)
        for byte in bytes(data):
            frame = self._frame
            if frame is None:
                if byte == FRAME_START:
                    self._frame = bytearray((byte,))
                else:
                    stats.bytes_discarded += 1
                continue
            if _DIGIT_0 <= byte <= _DIGIT_9 and len(frame) < FRAME_LENGTH - 1:
                frame.append(byte)
            elif byte == FRAME_END and len(frame) == FRAME_LENGTH - 1:
                value = int(frame[1:].decode("ascii"))
                kind = classify(value, self.spec)
                if kind is ReadingKind.INVALID:
                    stats.frames_out_of_range += 1
                else:
                    stats.frames_good += 1
                self._frame = None
                out.append(RangeReading(kind, value))
            else:
                self._garble()
                if byte == FRAME_START:
                    self._frame = bytearray((byte,))
                else:
                    stats.bytes_discarded += 1
        return out


class MaxSonarDevice:
    """Device side: the bytes a MaxSonar sends for a target at a given range.

    `internal_compensation=False` models a sensor that converts with the speed of sound at
    `assumed_temperature`, so at another air temperature its reading is off by c(assumed)/c(air)."""

    def __init__(self, spec: MaxSonarSpec | None = None, internal_compensation: bool = True,
                 assumed_temperature: float = 20.0):
        self.spec = spec or MaxSonarSpec()
        self.internal_compensation = internal_compensation
        self.assumed_temperature = assumed_temperature

    def reported_mm(self, range_m: float | None, air_temperature: float = 20.0) -> int:
        """The millimetre value the device sends for a target at `range_m` (None, NaN or +Inf: no target)."""
        spec = self.spec
        if range_m is None or math.isnan(range_m) or range_m == math.inf:
            return spec.no_target_mm
        if not self.internal_compensation:
            range_m = range_m / speed_of_sound_factor(air_temperature, self.assumed_temperature)
        if range_m * 1000.0 >= spec.no_target_mm - 0.5:
            return spec.no_target_mm
        return max(spec.min_mm, round(range_m * 1000.0))

    def frame(self, range_m: float | None, air_temperature: float = 20.0) -> bytes:
        return encode_frame(self.reported_mm(range_m, air_temperature))


def encode_frame(millimetres: int) -> bytes:
    """`R####\\r` for a millimetre value 0..9999."""
    if not 0 <= millimetres <= 9999:
        raise ValueError(f"a MaxSonar frame holds 0..9999 mm, got {millimetres!r}")
    return b"R%04d\r" % millimetres
