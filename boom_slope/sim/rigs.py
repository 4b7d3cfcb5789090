"""Laboratory rigs: the six-degree-of-freedom shaker with plates under the sensors (the reference
paper's Fig. 10), the two-plate bench, and the machine put in a slanted position (Fig. 11).

Each gives, on a uniform time grid, the frame's roll (with exact derivatives) and the ground under
the sensors and tips, in the same form as a field drive (`boom_slope.sim.signals`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from boom_slope.params import ParameterError, ParamSpec
from boom_slope.sim.spec import build, float_list

MAX_RIG_ROLL = math.radians(15.0)


def taper(t: np.ndarray, start: float, end: float, ramp: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A raised-cosine window rising over [start, start + ramp] and falling over [end - ramp, end],
    and its first two derivatives (1 between, 0 outside)."""
    w = np.zeros_like(t)
    w1 = np.zeros_like(t)
    w2 = np.zeros_like(t)
    if ramp <= 0.0:
        inside = (t >= start) & (t <= end)
        w[inside] = 1.0
        return w, w1, w2
    k = math.pi / ramp
    rise = (t >= start) & (t < start + ramp)
    x = (t[rise] - start) * k
    w[rise], w1[rise], w2[rise] = 0.5 - 0.5 * np.cos(x), 0.5 * k * np.sin(x), 0.5 * k * k * np.cos(x)
    flat = (t >= start + ramp) & (t <= end - ramp)
    w[flat] = 1.0
    fall = (t > end - ramp) & (t <= end)
    x = (end - t[fall]) * k
    w[fall], w1[fall], w2[fall] = 0.5 - 0.5 * np.cos(x), -0.5 * k * np.sin(x), 0.5 * k * k * np.cos(x)
    return w, w1, w2


@dataclass(frozen=True)
class Shaker:
    """The frame rolled by a swept sine about an axis `roll_axis_height` above the floor, plates
    under the sensors fixed to the shaker's table (so the 'ground' rolls with the frame: the boom
    should follow below its resonance and filter above it, as in the paper's Fig. 10)."""

    roll_amplitude: float = math.radians(3.0)
    frequency_start: float = 0.02
    frequency_end: float = 2.0
    sweep: str = "logarithmic"
    ramp_time: float = 10.0
    roll_axis_height: float = 0.0

    SPECS = (
        ParamSpec("roll_amplitude", math.radians(3.0), "amplitude of the table's roll", "rad", 0.0, MAX_RIG_ROLL),
        ParamSpec("frequency_start", 0.02, "frequency at the start of the sweep", "Hz", 0.001, 20.0),
        ParamSpec("frequency_end", 2.0, "frequency at the end of the sweep", "Hz", 0.001, 20.0),
        ParamSpec("sweep", "logarithmic", "how the frequency moves", choices=("logarithmic", "linear")),
        ParamSpec("ramp_time", 10.0, "raised-cosine fade in and out of the amplitude", "s", 0.0, 600.0),
        ParamSpec("roll_axis_height", 0.0, "height of the table's roll axis above the floor", "m", -5.0, 5.0),
    )

    @classmethod
    def from_mapping(cls, values, path: str = "shaker") -> Shaker:
        return build(cls, cls.SPECS, values, path)

    def frequency(self, t: np.ndarray, duration: float) -> np.ndarray:
        f0, f1 = self.frequency_start, self.frequency_end
        if self.sweep == "linear" or f0 == f1:
            return f0 + (f1 - f0) * t / duration
        return f0 * (f1 / f0) ** (t / duration)

    def roll(self, t: np.ndarray, duration: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """φ, φ', φ'' of the table, in closed form."""
        f0, f1, T = self.frequency_start, self.frequency_end, duration
        if self.sweep == "linear" or f0 == f1:
            rate = (f1 - f0) / T
            psi = 2 * math.pi * (f0 * t + 0.5 * rate * t * t)
            psi1 = 2 * math.pi * (f0 + rate * t)
            psi2 = np.full_like(t, 2 * math.pi * rate)
        else:
            k = math.log(f1 / f0) / T
            psi = 2 * math.pi * f0 * (np.exp(k * t) - 1.0) / k
            psi1 = 2 * math.pi * f0 * np.exp(k * t)
            psi2 = k * psi1
        w, w1, w2 = taper(t, 0.0, T, min(self.ramp_time, 0.5 * T))
        s, c = np.sin(psi), np.cos(psi)
        a = self.roll_amplitude
        phi = a * w * s
        phi1 = a * (w1 * s + w * psi1 * c)
        phi2 = a * (w2 * s + 2 * w1 * psi1 * c + w * psi2 * c - w * psi1 * psi1 * s)
        return phi, phi1, phi2


@dataclass(frozen=True)
class PlateSegments:
    """The two-plate bench: the frame stands still and the plates under the sensors move, segment
    after segment, in phase (both up and down: a height change, no tilt) or in anti-phase (left up
    while right goes down: a tilt), each a sine of `amplitude` [m] at `frequency` [Hz] faded in and
    out over `ramp_time`."""

    mode: tuple[str, ...] = ("in_phase", "anti_phase")
    amplitude: tuple[float, ...] = (0.05, 0.05)
    frequency: tuple[float, ...] = (0.1, 0.1)
    duration: tuple[float, ...] = (60.0, 60.0)
    ramp_time: float = 5.0

    @classmethod
    def from_mapping(cls, values, path: str = "plates") -> PlateSegments:
        values = dict(values or {})
        known = {"mode", "amplitude", "frequency", "duration", "ramp_time"}
        unknown = set(values) - known
        if unknown:
            raise ParameterError(f"{path}.{sorted(unknown)[0]}", f"unknown key; known: {', '.join(sorted(known))}")
        mode = values.get("mode", list(cls.mode))
        if not isinstance(mode, list) or not mode or any(m not in ("in_phase", "anti_phase") for m in mode):
            raise ParameterError(f"{path}.mode", f"expected a list of 'in_phase' / 'anti_phase', got {mode!r}")
        n = len(mode)
        amplitude = float_list(f"{path}.amplitude", values.get("amplitude", [0.05] * n), 0.0, 0.5, length=n, unit="m")
        frequency = float_list(f"{path}.frequency", values.get("frequency", [0.1] * n), 0.001, 10.0, length=n, unit="Hz")
        duration = float_list(f"{path}.duration", values.get("duration", [60.0] * n), 0.1, 36000.0, length=n, unit="s")
        ramp = values.get("ramp_time", 5.0)
        if isinstance(ramp, bool) or not isinstance(ramp, (int, float)) or not 0.0 <= ramp <= 600.0:
            raise ParameterError(f"{path}.ramp_time", f"{ramp!r} is not in [0, 600] s")
        return cls(tuple(mode), amplitude, frequency, duration, float(ramp))

    @property
    def total_duration(self) -> float:
        return float(sum(self.duration))

    def heights(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Heights of the left and right plates above their rest level [m]."""
        left = np.zeros_like(t)
        right = np.zeros_like(t)
        start = 0.0
        for mode, amp, freq, dur in zip(self.mode, self.amplitude, self.frequency, self.duration):
            w, _, _ = taper(t, start, start + dur, min(self.ramp_time, 0.5 * dur))
            wave = amp * w * np.sin(2 * math.pi * freq * (t - start))
            left += wave
            right += wave if mode == "in_phase" else -wave
            start += dur
        return left, right


@dataclass(frozen=True)
class Slant:
    """The machine put in a slanted position: frame and ground both roll from level to `slope` [rad]
    along a cosine ramp of `ramp_time` (a wheel driven onto a ramp; the boom starts at rest, level).
    With `ramp_time` 0 the machine stands slanted from the start and the boom, held at
    `release_roll` relative to the ground (0: parallel to it, locked to the frame while the machine
    was tilted), is let go at t = 0."""

    slope: float = math.radians(5.0)
    ramp_time: float = 1.0
    release_roll: float = 0.0

    SPECS = (
        ParamSpec("slope", math.radians(5.0), "cross-slope the machine ends up on", "rad", -MAX_RIG_ROLL,
                  MAX_RIG_ROLL),
        ParamSpec("ramp_time", 1.0, "time to roll from level onto the slope (0: slanted from the start, the "
                  "boom released)", "s", 0.0, 60.0),
        ParamSpec("release_roll", 0.0, "with ramp_time 0: the boom's roll relative to the ground when released",
                  "rad", -MAX_RIG_ROLL, MAX_RIG_ROLL),
    )

    @classmethod
    def from_mapping(cls, values, path: str = "slant") -> Slant:
        rig = build(cls, cls.SPECS, values, path)
        if rig.ramp_time > 0.0 and rig.release_roll != 0.0:
            raise ParameterError(f"{path}.release_roll", "a boom that rolls onto the slope with the machine "
                                 "starts at rest: release_roll needs ramp_time 0")
        return rig

    def roll(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The cosine ramp's angle and its two derivatives."""
        if self.ramp_time <= 0.0:
            return np.full_like(t, self.slope), np.zeros_like(t), np.zeros_like(t)
        k = math.pi / self.ramp_time
        inside = (t > 0.0) & (t < self.ramp_time)
        x = np.clip(t, 0.0, self.ramp_time) * k
        a = 0.5 * self.slope
        return a * (1.0 - np.cos(x)), np.where(inside, a * k * np.sin(x), 0.0), np.where(inside, a * k * k * np.cos(x), 0.0)
