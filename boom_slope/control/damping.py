"""Active damping of the boom's roll resonance from its gyro, in the runtime: pure Python, time-free
(one call a loop period).

The slope loop closes on roll to ground, whose lightly damped resonance (ζ ≈ 0.05) caps its gain: an
integrating loop's phase is -180° at the resonance, where |θ/u| peaks at 1/(2ζ). A rate feedback
moves that pole pair instead: with the actuator target u_d = -g · B(ω) (ω the boom's absolute roll
rate from its gyro, B a band-pass: a first-order washout and a first-order low-pass), the suspension's characteristic polynomial
s² + 2ζω_n s + ω_n² gains k ω_n² g s (k the static gain θ/u), so its damping becomes
ζ + k ω_n g / 2 (`damping_gain` inverts this). The washout (corner well below the resonance) takes
out the gyro's bias, so a biased gyro leaves a constant target offset that the slope loop's
integrator removes, never a drift. The low-pass (a few times the resonance) keeps the gyro's white
noise out of the actuator: unfiltered, each sample's noise is a target step, and on the hydraulic
presets (0.05 m/s) that alone asked more than the cylinder's speed (g σ √2 / T = 0.07 m/s on
curved_profile_example), which made the boom worse on hill_drive, not better.

The rate is the boom's absolute one ("skyhook" damping): it holds the boom still in space against
the tractor's roll, which the suspension passes through at its resonance. A rate relative to the
frame (boom gyro minus frame gyro) was tried and measured: on hill_drive it tied the boom to the
frame's bouncing (curved_profile_example RMS 0.81 -> 1.13x passive, 6 -> 27 tip strikes); following
a slope change is the slope loop's and the feedforward's job, the washout lets it through.
The absolute rate also resists the motion the frame-roll feedforward asks for. A rate relative to
that motion (boom rate minus d/dt L φ, L the feedforward's low-pass) was measured in the simulator
too: lab_cable follows the 8°-in-3 s ramp with 2.09° RMS instead of 2.69°, and its hill_drive peak
goes from 0.48x to 0.39x passive; but inuma_sprayer's hill_drive peak goes from 0.81x to 1.01x (0 -> 4
tip strikes) and paper_pendulum's RMS from 0.68x to 0.73x (5 -> 7 strikes). Where the frame's roll is
not the ground under a wide boom, that motion is the frame's, so the damping stays absolute. Like
the feedforward it runs in increments (u_d(k) - u_d(k-1)) added before the controller's speed,
stroke and lead limits. Without a boom rate (NaN) its increment is 0 and it starts again, bumpless,
from the next rate (the target keeps what it had put in; the slope loop's integrator takes it over).
"""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class DampingDesign:
    """gain: actuator target per rad/s of band-passed boom roll rate (its sign the plant's: a
    positive gain for a positive θ/u static gain); washout: the rate's high-pass corner, rad/s;
    loop_rate: the controller's, Hz; lowpass: the rate's low-pass corner, rad/s. gain 0: off."""

    gain: float
    washout: float
    loop_rate: float
    lowpass: float = 10.0

    def __post_init__(self):
        if not math.isfinite(self.gain):
            raise ValueError(f"damping gain must be finite, got {self.gain!r}")
        if not (math.isfinite(self.washout) and self.washout > 0.0):
            raise ValueError(f"damping washout must be > 0 rad/s, got {self.washout!r}")
        if not (math.isfinite(self.loop_rate) and self.loop_rate > 0.0):
            raise ValueError(f"damping loop_rate must be > 0 Hz, got {self.loop_rate!r}")
        if not (math.isfinite(self.lowpass) and self.lowpass > self.washout):
            raise ValueError(f"damping lowpass must be above the washout ({self.washout!r} rad/s), got {self.lowpass!r}")

    @property
    def active(self) -> bool:
        return self.gain != 0.0


def damping_gain(static_gain: float, natural_frequency: float, damping_ratio: float, target: float) -> float:
    """The gain that moves a resonance of damping `damping_ratio` to `target` (ζ + k ω_n g / 2)."""
    if static_gain == 0.0 or natural_frequency <= 0.0:
        raise ValueError("the plant needs a non-zero static gain and a resonance for rate damping")
    return 2.0 * (target - damping_ratio) / (static_gain * natural_frequency)


class RateDamping:
    """The damping's state in the controller: `increment(boom_rate)` once a period."""

    def __init__(self, design: DampingDesign | None):
        self.design = design if design is not None and design.active else None
        self._a = 1.0 / (1.0 + design.washout / design.loop_rate) if self.design is not None else 0.0
        lt = design.lowpass / design.loop_rate if self.design is not None else 0.0
        self._b = lt / (1.0 + lt)
        self.live = False
        self._low_passed = 0.0
        self._last_rate = 0.0
        self._high_passed = 0.0

    def increment(self, boom_rate: float, enabled: bool = True) -> float:
        """This period's target increment for this boom roll rate (rad/s); 0 without one."""
        if self.design is None or not enabled or not math.isfinite(boom_rate):
            self.live = False
            return 0.0
        if not self.live:  # bumpless start: the low-pass settled on this rate, the washout's output 0
            self.live, self._low_passed, self._last_rate, self._high_passed = True, boom_rate, boom_rate, 0.0
            return 0.0
        # backward Euler: low-pass l/(s + l): x_k = x_{k-1} + b (r_k - x_{k-1}); washout s/(s + w) of it:
        # y_k = a (y_{k-1} + x_k - x_{k-1})
        rate = self._low_passed + self._b * (boom_rate - self._low_passed)
        high_passed = self._a * (self._high_passed + rate - self._last_rate)
        step = -self.design.gain * (high_passed - self._high_passed)
        self._low_passed = self._last_rate = rate
        self._high_passed = high_passed
        return step

    def stop(self) -> None:
        self.live = False

    def snapshot(self):
        return self.live, self._low_passed, self._last_rate, self._high_passed

    def restore(self, snap) -> None:
        self.live, self._low_passed, self._last_rate, self._high_passed = snap


__all__ = ["DampingDesign", "RateDamping", "damping_gain"]
