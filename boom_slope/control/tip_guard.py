"""Tip protection: a boom tip that would come below `min_tip_height` has priority over following the
slope (DESIGN.md, Safety). Pure Python, time passed in.

`TipGuard.update(t, tip_height_left, tip_height_right) -> TipGuardState` looks at each tip's height
above the ground (the estimator's tip heights, NaN when unknown) and its rate (a first-order filtered
derivative, time constant `rate_time_constant`), and predicts the height `horizon` seconds ahead,
counting only a falling rate (a rising tip is not trusted to keep rising). The horizon `boom-slope
design` writes is `horizon_for(plant)`: a sixth of the roll resonance's period (0.5..5 s). A tip on a
slow boom (0.06-0.1 Hz) falls for seconds, and what the guard holds back acts on the tip only through
that resonance: a fixed 0.5 s saw it too late (measured as bench_slope_changes runs its `new`
variant: inuma_sprayer hill_drive 3 strikes at 0.5 s, none at its 1.93 s, RMS roll to ground 0.59x ->
0.42x passive, turn_on_slope 1 -> 0 at 2 s; paper_pendulum hill_drive 8 -> 5 at its 3.0 s, 4 at 2 s;
trailed_36m hill_drive 1 either way). A tip whose predicted
height is below `min_tip_height` is *low*; it stays low until its prediction is back above
`min_tip_height + release` (hysteresis, so the guard does not chatter on sensor noise).

What the controller does with it (`SlopeController.step`): while one tip is low, no increment of the
slope loop that would lower it further is applied (the ones that lift it are). An active lift of its
own (the actuator at `lift_fraction(deficit)` of its speed limit) was measured in the simulator and
rang the suspension's resonance (lab_cable: 17 deg RMS; again with the rate damping in, paper_pendulum
hill_drive: 48 strikes against 8), so it is not used; `lift_fraction` stays for a lift designed with
the loop. A lift through the loop (the slope loop's error shifted by the roll that lifts the low tip by
its deficit, deficit / half-width, times 1 or 5) was measured too and gave 8 and 32 strikes against 8:
the guard switches on the estimated tip heights, which carry the roll to ground's scatter times the
half-width (paper_pendulum: 0.12 m above 0.5 Hz), and each switch is a step into a lightly damped loop.
Both tips low means the whole boom is too low: rolling lifts one tip only by lowering the other, so
the guard says so and leaves the roll to the slope loop (the boom's height is the sprayer's height
control's to fix).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

# the actions are ControllerStatus.tip_guard's values: one definition, in the shared vocabulary
from boom_slope.core.types import GUARD_BOTH_LOW, GUARD_LIFT_LEFT, GUARD_LIFT_RIGHT, GUARD_NONE
from boom_slope.core.types import GUARD_NAMES as GUARD_NAMES


@dataclass(frozen=True)
class TipGuardSettings:
    min_tip_height: float            # m above the ground; a tip predicted below it is lifted
    horizon: float = 0.5             # s ahead the tip's height is predicted from its falling rate (horizon_for)
    release: float = 0.05            # m of hysteresis above min_tip_height before a low tip is released
    rate_time_constant: float = 0.1  # s, the tip-height rate's first-order filter

    def __post_init__(self):
        for name in ("min_tip_height", "horizon", "release", "rate_time_constant"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"tip guard: {name} must be finite, got {getattr(self, name)!r}")
        if self.horizon < 0:
            raise ValueError(f"tip guard: horizon must be >= 0 s, got {self.horizon!r}")
        if self.release <= 0:
            raise ValueError(f"tip guard: release must be > 0 m, got {self.release!r}")
        if self.rate_time_constant <= 0:
            raise ValueError(f"tip guard: rate_time_constant must be > 0 s, got {self.rate_time_constant!r}")


HORIZON_PERIOD_FRACTION = 1.0 / 6.0   # of the roll resonance's period (see the module's doc)
HORIZON_MIN = 0.5                     # s: the guard's horizon before it was tied to the plant
HORIZON_MAX = 5.0                     # s: the tip_horizon parameter's upper end


def horizon_for_frequency(natural_frequency: float) -> float:
    """The guard's horizon (s) for a roll resonance at `natural_frequency` (rad/s): a sixth of its
    period, within [HORIZON_MIN, HORIZON_MAX] (HORIZON_MIN when the frequency is not positive)."""
    if not (math.isfinite(natural_frequency) and natural_frequency > 0.0):
        return HORIZON_MIN
    return min(max(HORIZON_PERIOD_FRACTION * 2.0 * math.pi / natural_frequency, HORIZON_MIN), HORIZON_MAX)


def horizon_for(plant) -> float:
    """`horizon_for_frequency` of the plant's roll resonance (boom_slope.control.plant.Plant.resonance;
    HORIZON_MIN for a model without poles)."""
    try:
        natural_frequency = plant.resonance()[0]
    except ValueError:  # no poles at all: nothing to tie the horizon to
        return HORIZON_MIN
    return horizon_for_frequency(natural_frequency)


@dataclass(frozen=True)
class TipGuardState:
    action: int                 # GUARD_*
    height_left: float          # m, as received (NaN unknown)
    height_right: float
    predicted_left: float       # m, `horizon` ahead (NaN unknown)
    predicted_right: float
    deficit: float              # m, how far the lifted tip's prediction is below min + release (0 when none)
    reason: str                 # "" when action is GUARD_NONE

    @property
    def lift_direction(self) -> int:
        """+1: raise the roll to ground (lift the left tip), -1: lower it (lift the right), 0: none."""
        return {GUARD_LIFT_LEFT: 1, GUARD_LIFT_RIGHT: -1}.get(self.action, 0)


IDLE = TipGuardState(GUARD_NONE, math.nan, math.nan, math.nan, math.nan, 0.0, "")


class _TipTrack:
    """One tip: last height, filtered rate, low or not."""

    def __init__(self):
        self.reset()

    def reset(self):
        self.t = None
        self.height = math.nan
        self.rate = 0.0
        self.low = False

    def update(self, t: float, height: float, s: TipGuardSettings) -> float:
        """The predicted height (NaN when unknown); updates `low`."""
        if not math.isfinite(height):
            self.reset()
            return math.nan
        if self.t is not None and t > self.t:
            dt = t - self.t
            raw = (height - self.height) / dt
            a = dt / (s.rate_time_constant + dt)
            self.rate += a * (raw - self.rate)
        elif self.t is None:
            self.rate = 0.0
        if self.t is None or t >= self.t:
            self.t, self.height = t, height
        predicted = height + min(self.rate, 0.0) * s.horizon
        if predicted < s.min_tip_height:
            self.low = True
        elif predicted > s.min_tip_height + s.release:
            self.low = False
        return predicted


class TipGuard:
    def __init__(self, settings: TipGuardSettings):
        self.settings = settings
        self._left, self._right = _TipTrack(), _TipTrack()
        self.state = IDLE

    def snapshot(self) -> tuple:
        """The guard's whole state, for `restore` (SlopeController.preview changes nothing)."""
        return (self.state, *((k.t, k.height, k.rate, k.low) for k in (self._left, self._right)))

    def restore(self, snap: tuple) -> None:
        self.state = snap[0]
        for track, (t, height, rate, low) in zip((self._left, self._right), snap[1:]):
            track.t, track.height, track.rate, track.low = t, height, rate, low

    def update_settings(self, settings: TipGuardSettings) -> None:
        self.settings = settings

    def reset(self) -> None:
        self._left.reset()
        self._right.reset()
        self.state = IDLE

    def update(self, t: float, tip_height_left: float, tip_height_right: float) -> TipGuardState:
        s = self.settings
        left = float(tip_height_left)
        right = float(tip_height_right)
        p_left = self._left.update(t, left, s)
        p_right = self._right.update(t, right, s)
        low_left, low_right = self._left.low, self._right.low
        goal = s.min_tip_height + s.release
        if low_left and low_right:
            action, deficit = GUARD_BOTH_LOW, 0.0
            reason = (f"both tips low (predicted {p_left:.3f} m left, {p_right:.3f} m right, below "
                      f"min_tip_height {s.min_tip_height:.3f} m): rolling cannot lift both, the boom is too low")
        elif low_left:
            action, deficit = GUARD_LIFT_LEFT, max(goal - p_left, 0.0)
            reason = (f"lifting left tip: predicted {p_left:.3f} m in {s.horizon:.2f} s "
                      f"(now {left:.3f} m), min_tip_height {s.min_tip_height:.3f} m")
        elif low_right:
            action, deficit = GUARD_LIFT_RIGHT, max(goal - p_right, 0.0)
            reason = (f"lifting right tip: predicted {p_right:.3f} m in {s.horizon:.2f} s "
                      f"(now {right:.3f} m), min_tip_height {s.min_tip_height:.3f} m")
        else:
            action, deficit, reason = GUARD_NONE, 0.0, ""
        self.state = TipGuardState(action, left, right, p_left, p_right, deficit, reason)
        return self.state

    def lift_fraction(self, deficit: float) -> float:
        """Fraction of the actuator's speed limit for a lift: proportional to the predicted deficit,
        full speed from `release` on (a tip far below gets everything the actuator has)."""
        return min(max(deficit / self.settings.release, 0.0), 1.0)
