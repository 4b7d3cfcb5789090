"""An ultrasonic range sensor on the boom (MaxBotix HRXL-style): what it reports for a given pose over
soil or canopy, with noise, dropouts and false echoes at seeded rates, its update rate and latency,
and the speed of sound's dependence on the air temperature.

Geometry. The sensor looks down along the boom's -z axis, tilted by the boom's roll θ. Over a
surface of local slope β (the plane z = z0 + y tan β), at vertical height h above it, the
perpendicular distance is d = h cos β and the angle between the sensor's axis and the surface's
normal is δ = |θ - β|. The sensor reports its first echo: the nearest point of the surface inside its
beam, a cone of half-angle α (`field_of_view` / 2, REP 117's full angle). So

    range = d                   if δ <= α   (the normal is inside the beam)
    range = d / cos(δ - α)      otherwise   (the nearest point is on the cone's edge)

The narrow-beam limit α -> 0 is the distance along the axis, d / cos δ. Along the direction of travel
the beam's footprint covers about 2 h tan α of ground; the first echo comes from its highest point,
so the ground line under a sensor is a running maximum over that footprint (`footprint_filter`).

Errors, per ping, from one uniform draw each (so the rates are exact in expectation): a dropout
(probability `dropout_probability`: no echo, the device's no-target code), else a false echo
(`false_echo_probability`: clutter such as weeds, spray or the boom itself, at a distance uniform
between the minimum range and the true range), else the true range plus Gaussian noise
(`noise_std`). Canopy: with `Canopy.echo_probability` the ping returns from the canopy top.

Speed of sound. The device turns the echo's time of flight into a distance with the speed of sound
at `assumed_temperature_c` (the HRXL-WR's own temperature sensor, or 20 °C for a sensor without
compensation); in air at `air_temperature_c` it therefore reports true range · c(assumed) / c(air).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import maximum_filter1d

from boom_slope.drivers.maxbotix import encode_frame, speed_of_sound  # the sensor's own physics, once
from boom_slope.params import ParameterError, ParamSpec
from boom_slope.sim.spec import build

# ping outcomes
ECHO = 0
DROPOUT = 1
FALSE_ECHO = 2


def first_echo_range(perpendicular: float, tilt: float, half_angle: float) -> float:
    """Distance to the nearest point of a plane `perpendicular` away, seen by a cone of half-angle
    `half_angle` whose axis is `tilt` away from the plane's normal (all scalars, radians)."""
    excess = abs(tilt) - half_angle
    if excess <= 0.0:
        return perpendicular
    if excess >= 0.5 * math.pi:
        return math.inf  # the surface is outside the beam
    return perpendicular / math.cos(excess)


@dataclass(frozen=True)
class UltrasonicSensor:
    rate: float = 7.5
    latency: float = 0.02
    field_of_view: float = 0.35
    noise_std: float = 0.003
    dropout_probability: float = 0.01
    false_echo_probability: float = 0.005
    min_range: float = 0.3
    max_range: float = 4.999
    air_temperature_c: float = 20.0
    assumed_temperature_c: float = 20.0

    SPECS = (
        ParamSpec("rate", 7.5, "ping rate of the free-running sensor (HRXL-MaxSonar: 7.5 Hz)", "Hz", 0.5, 100.0),
        ParamSpec("latency", 0.02, "time from the ping to its frame leaving the sensor (processing and 6 "
                  "bytes at 9600 baud)", "s", 0.0, 0.5),
        ParamSpec("field_of_view", 0.35, "full angle of the beam cone (REP 117 field_of_view)", "rad", 0.0, 1.5),
        ParamSpec("noise_std", 0.003, "standard deviation of the range noise", "m", 0.0, 0.5),
        ParamSpec("dropout_probability", 0.01, "probability that a ping gets no echo", "", 0.0, 1.0),
        ParamSpec("false_echo_probability", 0.005, "probability that a ping returns from clutter nearer "
                  "than the ground", "", 0.0, 1.0),
        ParamSpec("min_range", 0.3, "smallest range the sensor reports (its too-close code)", "m", 0.0, 5.0),
        ParamSpec("max_range", 4.999, "largest range the sensor reports (beyond: no echo)", "m", 0.1, 20.0),
        ParamSpec("air_temperature_c", 20.0, "air temperature", "degC", -40.0, 60.0),
        ParamSpec("assumed_temperature_c", 20.0, "temperature the sensor's time-of-flight conversion "
                  "assumes", "degC", -40.0, 60.0),
    )

    @classmethod
    def from_mapping(cls, values, path: str = "sensor") -> UltrasonicSensor:
        sensor = build(cls, cls.SPECS, values, path)
        if sensor.dropout_probability + sensor.false_echo_probability > 1.0:
            raise ParameterError(f"{path}.false_echo_probability",
                                 "dropout_probability + false_echo_probability exceeds 1")
        if sensor.min_range >= sensor.max_range:
            raise ParameterError(f"{path}.min_range", f"{sensor.min_range!r} m must be below max_range "
                                 f"{sensor.max_range!r} m")
        return sensor

    @property
    def codes_mm(self) -> tuple[int, int]:
        """The device's too-close and no-echo codes in millimetres (min range, max range + 1 mm)."""
        return round(self.min_range * 1000.0), round(self.max_range * 1000.0) + 1

    def frame(self, reported: float) -> bytes:
        """The bytes the device sends for a reported range."""
        return encode_range(reported, *self.codes_mm)

    @property
    def half_angle(self) -> float:
        return 0.5 * self.field_of_view

    @property
    def period(self) -> float:
        return 1.0 / self.rate

    @property
    def range_factor(self) -> float:
        """Reported / true range from the speed of sound: c(assumed) / c(air)."""
        return speed_of_sound(self.assumed_temperature_c) / speed_of_sound(self.air_temperature_c)

    def footprint(self, height: float) -> float:
        """Length of the beam's footprint along the travel direction at `height` [m]."""
        return 2.0 * height * math.tan(self.half_angle)

    def footprint_filter(self, z: np.ndarray, spacing: float, height: float) -> np.ndarray:
        """Highest ground within the footprint around each point of a line (first echo)."""
        width = round(self.footprint(height) / spacing)
        if width <= 1:
            return z
        return maximum_filter1d(z, size=width, axis=-1, mode="nearest")

    def draw_errors(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per ping: outcome (ECHO, DROPOUT, FALSE_ECHO), range noise [m] and the false echo's place as
        a fraction between the minimum range and the true range."""
        draw = rng.random(n)
        outcome = np.full(n, ECHO, dtype=np.int8)
        outcome[draw < self.dropout_probability] = DROPOUT
        false = (draw >= self.dropout_probability) & (draw < self.dropout_probability + self.false_echo_probability)
        outcome[false] = FALSE_ECHO
        noise = rng.standard_normal(n) * self.noise_std
        fraction = rng.random(n)
        return outcome, noise, fraction

    def reported(self, true_range: float, outcome: int, noise: float, fraction: float) -> float:
        """What the device reports for a ping [m], or ±inf: +inf no echo, -inf too close (REP 117)."""
        if outcome == DROPOUT or true_range == math.inf:
            return math.inf
        if outcome == FALSE_ECHO:
            near = self.min_range + fraction * max(true_range - self.min_range, 0.0)
            measured = near * self.range_factor
        else:
            measured = true_range * self.range_factor + noise
        if measured <= self.min_range:
            return -math.inf
        if measured > self.max_range:
            return math.inf
        return measured


def encode_range(range_m: float, min_mm: int = 300, no_target_mm: int = 5000) -> bytes:
    """The frame a MaxSonar sends for a reported range: whole millimetres, its no-echo code for +inf
    (or NaN) and its too-close code (the minimum) for -inf."""
    if range_m == math.inf or math.isnan(range_m):
        mm = no_target_mm
    elif range_m == -math.inf:
        mm = min_mm
    else:
        mm = max(min_mm, min(no_target_mm, round(range_m * 1000.0)))
    return encode_frame(mm)
