"""The ultrasonic driver's core: bytes from a MaxSonar-style sensor -> REP 117 range samples, with
stamps, speed-of-sound compensation, statistics and a diagnosis of what is wrong with the line.

Pure (no rclpy, no pyserial, no clock): the `ultrasonic_driver` node feeds it the bytes of either
transport with the time they arrived, and publishes what comes out.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from boom_slope.drivers.maxbotix import (
    BITS_PER_BYTE,
    FRAME_LENGTH,
    MaxSonarParser,
    MaxSonarSpec,
    ReadingKind,
    speed_of_sound_factor,
)
from boom_slope.drivers.session import ERROR, OK, WARN
from boom_slope.drivers.transport import LINK_PARAMS
from boom_slope.params import ParamSpec


def _side(value: str) -> str | None:
    return None if value in ("left", "right") else f"side must be 'left' or 'right', got {value!r}"


def sensor_id_problem(value: str) -> str | None:
    if value == "" or (value.isascii() and value.replace("_", "a").isalnum() and value[0].isalpha()
                       and value == value.lower()):
        return None
    return (f"sensor_id must be a lower-case name token (letters, digits, '_', starting with a letter), "
            f"got {value!r}")


PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("side", "left", "which boom side this sensor is on; names the node and topics when sensor_id "
              "is empty", choices=("left", "right"), read_only=True, constraint=_side),
    ParamSpec("sensor_id", "", "the sensor's id (one of the preset's 2 to 6 height sensors, e.g. 'centre'): "
              "names the node ultrasonic_<id>, its topics ultrasonic/<id>/range and sim/ultrasonic/<id>/raw and "
              "its frame sonar_<id>; empty: the side", read_only=True, constraint=sensor_id_problem),
    ParamSpec("lateral_position", 0.0, "the sensor's lateral position y in boom_link (REP 103: y left), "
              "as in the preset's sensors: section; reported on /diagnostics (the estimator takes the "
              "positions from the preset)", unit="m", minimum=-30.0, maximum=30.0),
    ParamSpec("backend", "serial", "where the bytes come from: a serial port or the simulator's "
              "ByteFrame topic", choices=("serial", "sim")),
    ParamSpec("device", "", "serial device path (e.g. /dev/serial/by-id/...); empty: none configured"),
    ParamSpec("baudrate", 9600, "serial baud rate (MaxSonar: 9600 8N1)", unit="baud", minimum=1200,
              maximum=4_000_000),
    ParamSpec("frame_id", "", "frame of the Range messages; empty: sonar_<side>"),
    ParamSpec("min_code_mm", 300, "smallest value the sensor sends; it also means 'closer than this' "
              "(REP 117 -Inf)", unit="mm", minimum=1, maximum=9998),
    ParamSpec("no_target_code_mm", 5000, "value the sensor sends when there is no echo (REP 117 +Inf): "
              "5000 on 5 m models, 9999 on 10 m models", unit="mm", minimum=2, maximum=9999),
    # Assumed: the HRXL-WR beam narrows with range; ~0.35 rad covers a large flat target at 0.5-1 m.
    ParamSpec("field_of_view", 0.35, "full cone angle of the beam, reported in sensor_msgs/Range",
              unit="rad", minimum=0.01, maximum=3.0),
    ParamSpec("temperature_compensation", False, "correct ranges for the speed of sound at "
              "air_temperature (off: the sensor compensates internally, as the HRXL-WR does)"),
    ParamSpec("air_temperature", 20.0, "air temperature for the speed-of-sound correction",
              unit="degC", minimum=-40.0, maximum=70.0),
    ParamSpec("assumed_temperature", 20.0, "temperature whose speed of sound the sensor assumes",
              unit="degC", minimum=-40.0, maximum=70.0),
    ParamSpec("frame_timeout", 0.5, "no valid frame for this long: the sensor is not answering "
              "(reported; the serial port is reopened)", unit="s", minimum=0.05, maximum=60.0),
    ParamSpec("poll_rate", 100.0, "how often the serial port is read", unit="Hz", minimum=1.0,
              maximum=1000.0),
    *LINK_PARAMS,
)


def validate(values: dict[str, Any]) -> str | None:
    """Cross-parameter checks (returns the reason to refuse, or None)."""
    if values["min_code_mm"] >= values["no_target_code_mm"]:
        return (f"min_code_mm ({values['min_code_mm']}) must be below no_target_code_mm "
                f"({values['no_target_code_mm']})")
    if values["reconnect_min_delay"] > values["reconnect_max_delay"]:
        return "reconnect_min_delay must not exceed reconnect_max_delay"
    return None


@dataclass(frozen=True)
class UltrasonicConfig:
    spec: MaxSonarSpec = field(default_factory=MaxSonarSpec)
    baudrate: int = 9600
    field_of_view: float = 0.35
    temperature_compensation: bool = False
    air_temperature: float = 20.0
    assumed_temperature: float = 20.0
    frame_timeout: float = 0.5

    @classmethod
    def from_params(cls, values: dict[str, Any]) -> UltrasonicConfig:
        return cls(
            spec=MaxSonarSpec(values["min_code_mm"], values["no_target_code_mm"], values["baudrate"]),
            baudrate=values["baudrate"], field_of_view=values["field_of_view"],
            temperature_compensation=values["temperature_compensation"],
            air_temperature=values["air_temperature"], assumed_temperature=values["assumed_temperature"],
            frame_timeout=values["frame_timeout"],
        )

    @property
    def factor(self) -> float:
        if not self.temperature_compensation:
            return 1.0
        return speed_of_sound_factor(self.air_temperature, self.assumed_temperature)

    @property
    def byte_time(self) -> float:
        return BITS_PER_BYTE / self.baudrate

    @property
    def min_range(self) -> float:
        return self.spec.min_range * self.factor

    @property
    def max_range(self) -> float:
        return self.spec.max_range * self.factor


@dataclass(frozen=True)
class RangeSample:
    stamp: float  # s, when the frame started to arrive (the sensor measured just before)
    range: float  # m, or REP 117 -Inf / +Inf / NaN
    kind: ReadingKind


class UltrasonicCore:
    """Parser + stamps + compensation + counters for one sensor."""

    def __init__(self, config: UltrasonicConfig | None = None):
        self.config = config or UltrasonicConfig()
        self.parser = MaxSonarParser(self.config.spec)
        self.kinds = {kind: 0 for kind in ReadingKind}
        self.timeouts = 0  # times the sensor fell silent for frame_timeout
        self.last_sample: RangeSample | None = None
        self._last_frame_t: float | None = None  # time of the last well-formed frame
        self._silent = False
        self._bytes_since_frame = 0  # bytes received after the last well-formed frame
        self._window_start: float | None = None  # for recent rates in diagnostics
        self._window_counts = (0, 0, 0)

    def reconfigure(self, config: UltrasonicConfig) -> None:
        """New settings; the parser state is kept if the sensor codes did not change."""
        if config.spec != self.config.spec:
            self.parser = MaxSonarParser(config.spec)
        self.config = config

    def reopened(self) -> None:
        """The port was (re)opened: a half frame from before it means nothing now, and the silence
        is counted afresh."""
        self.parser.reset()
        self._bytes_since_frame = 0

    def feed(self, data: bytes, t_first_byte: float) -> list[RangeSample]:
        """Bytes whose first one arrived at `t_first_byte` (back to back at the line rate)."""
        readings = self.parser.feed(data)
        if not readings:
            self._bytes_since_frame += len(data)
            return []
        self._bytes_since_frame = self.parser.pending
        byte_time = self.config.byte_time
        factor = self.config.factor
        out = []
        # The parser does not say where in the chunk each frame ended; frames are back to back at
        # the end of the chunk in the common case (a chunk holds the frames that arrived since the
        # last read), so the k-th last frame ended k frames before the chunk's last byte.
        chunk_end = t_first_byte + len(data) * byte_time
        for i, reading in enumerate(readings):
            frames_after = len(readings) - 1 - i
            stamp = chunk_end - (frames_after + 1) * FRAME_LENGTH * byte_time
            sample = RangeSample(stamp, reading.range_m(factor), reading.kind)
            self.kinds[reading.kind] += 1
            out.append(sample)
        self.last_sample = out[-1]
        self._last_frame_t = chunk_end
        self._silent = False
        return out

    def check_silence(self, t: float, since: float) -> bool:
        """True while no well-formed frame arrived for frame_timeout, counted from the later of the
        last frame and `since` (when the port was opened). Each silent spell counts one timeout."""
        reference = since if self._last_frame_t is None else max(self._last_frame_t, since)
        silent = t - reference > self.config.frame_timeout
        if silent and not self._silent:
            self.timeouts += 1
            self._silent = True
        return silent

    def status_hint(self) -> str:
        """What to check on a silent line: bytes without frames point at the baud rate."""
        if self._bytes_since_frame > 0:
            return f"bytes arrive but no valid frame: check the baud rate ({self.config.baudrate} 8N1)"
        return "no data: check the sensor's power and wiring"

    def counters(self) -> dict[str, Any]:
        s = self.parser.stats
        return {
            "frames_good": s.frames_good, "frames_garbled": s.frames_garbled,
            "frames_out_of_range": s.frames_out_of_range, "bytes_discarded": s.bytes_discarded,
            "bytes_in": s.bytes_in, "timeouts": self.timeouts,
            "no_echo": self.kinds[ReadingKind.NO_ECHO], "too_close": self.kinds[ReadingKind.TOO_CLOSE],
        }

    def status(self, t: float) -> tuple[int, str, dict[str, Any]]:
        """Level, message and values for /diagnostics, judged on what happened since the last call."""
        s = self.parser.stats
        good, bad, nbytes = s.frames_good, s.frames_garbled + s.frames_out_of_range, s.bytes_in
        if self._window_start is None:
            self._window_start, self._window_counts = t, (0, 0, 0)
        dt = t - self._window_start
        d_good = good - self._window_counts[0]
        d_bad = bad - self._window_counts[1]
        d_bytes = nbytes - self._window_counts[2]
        self._window_start, self._window_counts = t, (good, bad, nbytes)
        values = dict(self.counters())
        rate = d_good / dt if dt > 0.05 else math.nan  # no rate from a window too short to count in
        values["frame_rate"] = f"{rate:.2f}"
        last = self.last_sample
        values["last_range"] = "none" if last is None else f"{last.range:.3f}"
        values["speed_of_sound_factor"] = f"{self.config.factor:.5f}"
        age = None if self._last_frame_t is None else t - self._last_frame_t
        if self._silent or (age is not None and age > self.config.frame_timeout):
            if self._bytes_since_frame > 0 and d_bytes > 0:
                return ERROR, (f"bytes arrive but no valid frame for {age or 0.0:.1f} s: check the baud "
                               f"rate ({self.config.baudrate} 8N1) and the sensor's serial mode"), values
            return ERROR, "sensor not answering: no data (check power and wiring)", values
        if self._last_frame_t is None:
            if d_bytes > 0:
                return ERROR, (f"bytes arrive but no valid frame yet: check the baud rate "
                               f"({self.config.baudrate} 8N1)"), values
            return WARN, "waiting for the first frame", values
        if d_bad > 0 and d_bad >= 0.2 * max(d_good, 1):
            return WARN, (f"{d_bad} garbled frames against {d_good} good in {dt:.1f} s: noisy line or wrong "
                          f"baud rate"), values
        if last is not None and last.kind is not ReadingKind.RANGE:
            return OK, f"{last.kind.value} ({rate:.1f} Hz)", values
        return OK, f"{last.range:.3f} m at {rate:.1f} Hz", values



def diagnose_sensor(core: UltrasonicCore, session, t: float, active: bool,
                    sim_topic: str | None = None) -> tuple[int, str, dict[str, Any]]:
    """/diagnostics for one sensor: the session's line first (not connected: ERROR, with the core's
    own diagnosis when it has one), then the core's. `sim_topic`: the simulator's topic on the sim
    backend (named when nothing ever arrived on it)."""
    level, message, values = core.status(t)
    values = dict(values, **session.values(), active=active)
    line = session.health(t)
    if line is not None:
        return ERROR, line[1] + (f"; {message}" if level == ERROR else ""), values
    if sim_topic is not None and level == ERROR and core.last_sample is None:
        return ERROR, f"no bytes on {sim_topic}: is the simulator (suspension_sim) running in this namespace?", values
    if not active:
        return WARN, f"inactive (lifecycle), not publishing; {message}", values
    return level, message, values
