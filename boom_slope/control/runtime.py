"""The slope controller's runtime core: pure Python, time passed in, plain inputs.

`SlopeController.step(t, estimate, actuator_position) -> ActuatorCommand` runs once per loop period;
`SlopeController.status` is then that step's ControllerStatus. The node
(boom_slope.nodes.slope_controller) and the in-process simulator call exactly this object.

The designed controller D(z) always has its integrator at z = 1 (zero steady-state slope error), so
it runs in incremental ("velocity") form: an increment filter K(z) = (1 - z^-1) D(z), as second-order
sections, turns the error into a position increment per period, and an accumulator adds the
increments to the actuator target. That form is what makes the limits and the transfers clean:

- anti-windup: an increment is clipped to max_velocity * dt before it is accumulated and the
  target to the stroke, and the target never leads the measured actuator position by more than
  max_velocity * max_lead_time (a power-limited actuator that cannot keep up stops the command
  running away); nothing is integrated that the actuator did not get;
- bumpless mode changes: on entering AUTO or MANUAL the target starts at the measured actuator
  position, the filter starts in the steady state of zero error and the setpoint starts at the
  measured roll and moves to its goal (0 in AUTO, the tilt in MANUAL) at setpoint_rate;
- bumpless parameter changes: the sensitivity scales the increments, not the position; a new
  filter starts in the steady state of the present error;
- the frame-roll feedforward (boom_slope.control.feedforward), when the design has one, the setting
  allows it and the estimate carries a frame roll, adds its own increment to the feedback's before
  the limits; without a frame roll the controller runs feedback-only, and switching between the two
  is bumpless;
- the boom gyro's rate damping (boom_slope.control.damping), when the design has one, adds its
  increment too. A design made with that damping closed inside may be poor or unstable without it,
  so it comes with a feedback-only `fallback` filter: while the estimate carries no boom rate (NaN:
  BoomRoll.sources without SOURCE_BOOM_IMU) the fallback runs, and the design again when the rate
  returns; each switch starts the filter taking over in the steady state of the present error and
  keeps the target, so the command does not jump (`status.design` names the filter running).

`SlopeController.preview(t, estimate, actuator_position)` is the command the next period's step
will give with this estimate, computed now and changing nothing: the node publishes it as soon as
an estimate arrives, so a measurement's effect does not wait up to a period for the loop's tick
(compute the output as soon as the measurement is in, update the state at the tick). The tick
then sends the same command again, and the loop's dynamics are the sampled design's.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from boom_slope.control.tip_guard import IDLE, TipGuard, TipGuardSettings

# the controller's inputs, outputs and modes are the package's one vocabulary (boom_slope.core.types);
# the names stay importable from here, where much of the control code and its tests look for them
from boom_slope.core.types import (
    COMMAND_HOLD,
    COMMAND_POSITION,
    MODE_AUTO,
    MODE_HOLD,
    MODE_MANUAL,
    MODE_NAMES,
    MODE_OFF,
    ActuatorCommand,
    ControllerStatus,
    RollEstimate,
)
from boom_slope.core.types import MODES_BY_NAME as MODES_BY_NAME

SENSITIVITY_NOMINAL = 5.0
SENSITIVITY_DB_PER_STEP = 1.5


def sensitivity_gain(sensitivity: float) -> float:
    """Operator sensitivity (1 gentle .. 10 sharp; 5 = the design) -> loop gain factor:
    1.5 dB a step, so 1 is 0.50x and 10 is 2.37x the designed gain."""
    return 10.0 ** (SENSITIVITY_DB_PER_STEP * (sensitivity - SENSITIVITY_NOMINAL) / 20.0)


def sections_from_rows(rows: Iterable[Sequence[float]]) -> tuple[tuple[float, float, float, float, float, float], ...]:
    """Second-order sections (b0 b1 b2 a0 a1 a2 each) as plain floats, from any rows of six numbers."""
    out = []
    for row in rows:
        b0, b1, b2, a0, a1, a2 = (float(c) for c in row)
        out.append((b0, b1, b2, a0, a1, a2))
    return tuple(out)


@dataclass(frozen=True)
class IncrementFilter:
    """The design as the runtime needs it: second-order sections of K(z) = (1 - z^-1) D(z), the
    actuator-target increment per period from the error (rad -> actuator units), at `loop_rate`."""

    name: str
    loop_rate: float
    sos: tuple[tuple[float, float, float, float, float, float], ...]

    def __post_init__(self):
        if not self.sos:
            raise ValueError("increment filter: no sections")
        cleaned = []
        for i, section in enumerate(self.sos):
            section = tuple(float(c) for c in section)
            if len(section) != 6:
                raise ValueError(f"increment filter section {i}: expected 6 coefficients, got {len(section)}")
            if not all(math.isfinite(c) for c in section):
                raise ValueError(f"increment filter section {i}: coefficients must be finite")
            if section[3] == 0.0:
                raise ValueError(f"increment filter section {i}: a0 must not be 0")
            a0 = section[3]
            cleaned.append(tuple(c / a0 for c in section))
        object.__setattr__(self, "sos", tuple(cleaned))
        if not 1.0 <= self.loop_rate <= 1000.0:
            raise ValueError(f"increment filter: loop_rate {self.loop_rate} Hz outside [1, 1000]")
        for i, (_, _, _, _, a1, a2) in enumerate(self.sos):
            # Schur-Cohn for z^2 + a1 z + a2: both roots strictly inside the unit circle
            if not (abs(a2) < 1.0 and abs(a1) < 1.0 + a2):
                raise ValueError(f"increment filter section {i} is not stable (a1={a1:.6g}, a2={a2:.6g}): "
                                 "anti-windup needs a stable increment filter")

    @classmethod
    def from_flat(cls, name: str, loop_rate: float, flat: Sequence[float]) -> IncrementFilter:
        flat = [float(c) for c in flat]
        if len(flat) == 0 or len(flat) % 6:
            raise ValueError(f"increment filter: {len(flat)} coefficients is not a multiple of 6 "
                             "(b0 b1 b2 a0 a1 a2 per section)")
        return cls(name, loop_rate, sections_from_rows(flat[i:i + 6] for i in range(0, len(flat), 6)))

    def flat(self) -> list[float]:
        return [c for section in self.sos for c in section]

    def dc_gain(self) -> float:
        g = 1.0
        for b0, b1, b2, _, a1, a2 in self.sos:
            g *= (b0 + b1 + b2) / (1.0 + a1 + a2)
        return g


class SosState:
    """Direct form II transposed second-order sections with their state, stepped one sample at a time."""

    def __init__(self, filt: IncrementFilter):
        self.filter = filt
        self.state = [[0.0, 0.0] for _ in filt.sos]

    def step(self, x: float) -> float:
        for (b0, b1, b2, _, a1, a2), st in zip(self.filter.sos, self.state):
            y = b0 * x + st[0]
            st[0] = b1 * x - a1 * y + st[1]
            st[1] = b2 * x - a2 * y
            x = y
        return x

    def settle(self, x: float) -> float:
        """Put every section in its steady state for a constant input x; returns the output."""
        for (b0, b1, b2, _, a1, a2), st in zip(self.filter.sos, self.state):
            y = x * (b0 + b1 + b2) / (1.0 + a1 + a2)
            st[1] = b2 * x - a2 * y
            st[0] = b1 * x - a1 * y + st[1]
            x = y
        return x


@dataclass(frozen=True)
class ControllerSettings:
    """Operator and safety settings (the node's parameters of the same names). Positions are the
    actuator's own coordinate as its driver reports it (the filter only ever adds increments)."""

    position_min: float
    position_max: float
    max_velocity: float
    sensitivity: float = SENSITIVITY_NOMINAL
    deadband: float = 0.0           # rad: errors smaller than this are not corrected
    manual_tilt: float = 0.0        # rad: roll to ground held in MANUAL
    setpoint_rate: float = 0.1      # rad/s: how fast the setpoint moves to a new goal
    estimate_timeout: float = 0.25  # s: an older estimate puts the controller in HOLD
    max_lead_time: float = 0.5      # s: the target leads the actuator by at most max_velocity * this
    min_tip_height: float = 0.2     # m: a tip predicted below this is lifted first (tip_guard)
    tip_horizon: float = 0.5        # s: how far ahead a falling tip's height is predicted
    feedforward: bool = True        # run the frame-roll feedforward when the design has one

    def __post_init__(self):
        checks = [
            (self.position_min < self.position_max, "position_min must be below position_max"),
            (self.max_velocity > 0, "max_velocity must be > 0"),
            (1.0 <= self.sensitivity <= 10.0, "sensitivity must be within 1..10"),
            (self.deadband >= 0, "deadband must be >= 0"),
            (self.setpoint_rate > 0, "setpoint_rate must be > 0"),
            (self.estimate_timeout > 0, "estimate_timeout must be > 0"),
            (self.max_lead_time > 0, "max_lead_time must be > 0"),
            (self.tip_horizon >= 0, "tip_horizon must be >= 0"),
        ]
        for value in (self.position_min, self.position_max, self.max_velocity, self.sensitivity,
                      self.deadband, self.manual_tilt, self.setpoint_rate, self.estimate_timeout,
                      self.max_lead_time, self.min_tip_height, self.tip_horizon):
            if not math.isfinite(value):
                raise ValueError(f"controller settings must be finite, got {value!r}")
        for ok, why in checks:
            if not ok:
                raise ValueError(f"controller settings: {why}")


def _guard_settings(settings: ControllerSettings) -> TipGuardSettings:
    return TipGuardSettings(min_tip_height=settings.min_tip_height, horizon=settings.tip_horizon)


class SlopeController:
    """Modes OFF, AUTO, MANUAL, HOLD; HOLD whenever the estimate is stale or invalid (see module doc)."""

    def __init__(self, design: IncrementFilter | None, settings: ControllerSettings, mode: int = MODE_OFF,
                 feedforward: IncrementFilter | None = None, damping=None,
                 fallback: IncrementFilter | None = None):
        from boom_slope.control.damping import RateDamping
        from boom_slope.control.feedforward import FrameRollFeedforward

        self._feedforward = FrameRollFeedforward(feedforward)
        self._damping = RateDamping(damping)
        self._design = design
        self._main = SosState(design) if design is not None else None
        self._fallback = SosState(fallback) if fallback is not None and design is not None else None
        self._filter = self._main        # the one running: _main, or _fallback without a boom rate
        self._settings = settings
        self._gain = sensitivity_gain(settings.sensitivity)
        self._requested = MODE_OFF
        ok, message = self.request_mode(mode)
        if not ok:
            raise ValueError(message)
        self._mode = MODE_OFF if mode == MODE_OFF else MODE_HOLD
        self._running = False          # the filter and target are live (AUTO/MANUAL in effect)
        self._target = math.nan        # actuator target (accumulator)
        self._setpoint = 0.0
        self._error = 0.0
        self._last_t: float | None = None
        self._reason = ""
        self._tip_guard = TipGuard(_guard_settings(settings))
        self.status: ControllerStatus | None = None  # of the last step

    # -- configuration ------------------------------------------------------------------------
    @property
    def design(self) -> IncrementFilter | None:
        return self._design

    @property
    def fallback(self) -> IncrementFilter | None:
        """The feedback-only filter run without a boom rate (None: the design runs there too)."""
        return self._fallback.filter if self._fallback is not None else None

    @property
    def on_fallback(self) -> bool:
        """The last step ran the fallback filter (no boom rate)."""
        return self._fallback is not None and self._filter is self._fallback

    @property
    def running_filter(self) -> IncrementFilter | None:
        return self._filter.filter if self._filter is not None else None

    @property
    def feedforward(self) -> IncrementFilter | None:
        return self._feedforward.design

    @property
    def feedforward_active(self) -> bool:
        """The last step added the frame-roll feedforward."""
        return self._running and self._feedforward.live

    @property
    def damping(self):
        """The rate damping's design (boom_slope.control.damping.DampingDesign), None when off."""
        return self._damping.design

    @property
    def settings(self) -> ControllerSettings:
        return self._settings

    @property
    def requested_mode(self) -> int:
        return self._requested

    @property
    def mode(self) -> int:
        return self._mode

    @property
    def period(self) -> float:
        return 1.0 / self._design.loop_rate if self._design is not None else math.nan

    def request_mode(self, mode: int) -> tuple[bool, str]:
        """Ask for a mode; refused (nothing changes) with the reason when it cannot be had."""
        if mode not in MODE_NAMES:
            return False, f"unknown mode {mode}; known: " + ", ".join(f"{m} {n}" for m, n in MODE_NAMES.items())
        if mode in (MODE_AUTO, MODE_MANUAL) and self._design is None:
            return False, (f"{MODE_NAMES[mode]} needs a controller design: load the parameter file "
                           "that `boom-slope design` writes")
        self._requested = mode
        return True, f"mode {MODE_NAMES[mode]} requested"

    def update_settings(self, settings: ControllerSettings) -> None:
        """Apply new settings without a bump: the target stays, increments are scaled from now on."""
        self._settings = settings
        self._gain = sensitivity_gain(settings.sensitivity)
        self._tip_guard.update_settings(_guard_settings(settings))
        if self._running:
            self._target = min(max(self._target, settings.position_min), settings.position_max)

    def update_design(self, design: IncrementFilter | None) -> None:
        """Swap the filter without a bump: the new one starts in the steady state of the present error."""
        if design is None and self._requested in (MODE_AUTO, MODE_MANUAL):
            self._requested = MODE_HOLD
        on_fallback = self.on_fallback
        self._design = design
        self._main = SosState(design) if design is not None else None
        if design is None:
            self._fallback = None
        self._filter = self._fallback if on_fallback and self._fallback is not None else self._main
        if self._filter is not None and self._running:
            self._filter.settle(self._error)

    def update_fallback(self, fallback: IncrementFilter | None) -> None:
        """Swap the fallback filter without a bump (as `update_design`)."""
        on_fallback = self.on_fallback
        self._fallback = SosState(fallback) if fallback is not None and self._design is not None else None
        if on_fallback:
            self._filter = self._fallback if self._fallback is not None else self._main
            if self._filter is not None and self._running:
                self._filter.settle(self._error)

    def update_feedforward(self, feedforward: IncrementFilter | None) -> None:
        """Swap the frame-roll feedforward without a bump: the new one starts in the steady state of
        the next frame roll (its increment then is 0)."""
        from boom_slope.control.feedforward import FrameRollFeedforward

        self._feedforward = FrameRollFeedforward(feedforward)

    def update_damping(self, damping) -> None:
        """Swap the rate damping (a DampingDesign, None: off) without a bump: it starts from the next rate."""
        from boom_slope.control.damping import RateDamping

        self._damping = RateDamping(damping)

    # -- the loop -----------------------------------------------------------------------------
    def hold_reason(self, t: float, estimate: RollEstimate | None, actuator_position: float | None) -> str:
        if self._design is None:
            return "no controller design"
        if estimate is None:
            return "no roll estimate yet"
        if not estimate.valid:
            return "roll estimate invalid"
        if not math.isfinite(estimate.roll_to_ground):
            return "roll estimate not finite"
        age = t - estimate.stamp
        if age > self._settings.estimate_timeout:
            return f"roll estimate stale ({age:.3f} s > {self._settings.estimate_timeout:.3f} s)"
        if age < -self._settings.estimate_timeout:
            return f"roll estimate stamped {-age:.3f} s in the future"
        if actuator_position is None or not math.isfinite(actuator_position):
            return "no actuator position"
        return ""

    def preview(self, t: float, estimate: RollEstimate | None,
                actuator_position: float | None) -> ActuatorCommand | None:
        """The command the next step (one period after the last) will give with this estimate and
        actuator position; None unless the loop is running (AUTO/MANUAL in effect) and would go on
        running. Changes nothing: the state is the same before and after."""
        if not self._running or self._last_t is None or self._requested not in (MODE_AUTO, MODE_MANUAL):
            return None
        t_next = max(t, self._last_t + self.period)
        if self.hold_reason(t_next, estimate, actuator_position):
            return None
        filters = [f for f in (self._main, self._fallback) if f is not None]
        saved = (self._target, self._setpoint, self._error, self._last_t, self._mode, self._reason,
                 self.status, self._filter, [[list(section) for section in f.state] for f in filters],
                 self._tip_guard.snapshot())
        saved_ff = self._feedforward.snapshot()
        saved_damping = self._damping.snapshot()
        try:
            return self.step(t_next, estimate, actuator_position)
        finally:
            self._damping.restore(saved_damping)
            (self._target, self._setpoint, self._error, self._last_t, self._mode, self._reason,
             self.status, self._filter, states, guard) = saved
            for f, state in zip(filters, states):
                f.state = state
            self._tip_guard.restore(guard)
            self._feedforward.restore(saved_ff)

    def step(self, t: float, estimate: RollEstimate | None, actuator_position: float | None) -> ActuatorCommand:
        """One loop period at time t (s) with the newest estimate (None: none yet) and the actuator's
        last reported position (None: unknown). Returns the command; `status` describes the step."""
        s = self._settings
        dt = (t - self._last_t) if self._last_t is not None else self.period
        if not (math.isfinite(dt) and dt > 0):
            dt = self.period if math.isfinite(self.period) else 0.0
        self._last_t = t
        requested = self._requested
        reason = ""
        if requested in (MODE_AUTO, MODE_MANUAL):
            reason = self.hold_reason(t, estimate, actuator_position)
        roll = estimate.roll_to_ground if estimate is not None else math.nan
        age = (t - estimate.stamp) if estimate is not None else math.nan
        stamp = estimate.stamp if estimate is not None else t
        actuator = actuator_position if actuator_position is not None else math.nan
        sat_pos = sat_vel = False
        velocity = 0.0

        if requested in (MODE_AUTO, MODE_MANUAL) and not reason:
            goal = 0.0 if requested == MODE_AUTO else s.manual_tilt
            boom_rate = getattr(estimate, "boom_roll_rate", math.nan)
            wanted = self._fallback if self._fallback is not None and not math.isfinite(boom_rate) else self._main
            if wanted is not self._filter:
                # the boom rate lost or back: the other loop takes over from the present error, the target
                # kept (bumpless; the damping stops or starts again from the next rate on its own)
                self._filter = wanted
                if self._running:
                    self._filter.settle(self._error)
            if not self._running:
                # bumpless entry: from where the actuator and the boom are now
                self._running = True
                self._target = min(max(actuator, s.position_min), s.position_max)
                self._setpoint = roll
                self._error = 0.0
                self._filter.settle(0.0)
            step_max = s.setpoint_rate * dt
            self._setpoint += min(max(goal - self._setpoint, -step_max), step_max)
            error = self._setpoint - roll
            if abs(error) <= s.deadband:
                error = 0.0
            else:
                error -= math.copysign(s.deadband, error)
            self._error = error
            increment = self._gain * self._filter.step(error)
            # the frame-roll feedforward (boom_slope.control.feedforward): not scaled by the sensitivity
            increment += self._feedforward.increment(estimate.frame_roll, s.feedforward)
            # the resonance's rate damping (boom_slope.control.damping): part of the design, not scaled either
            increment += self._damping.increment(boom_rate)
            limit = s.max_velocity * dt
            increment, guard = self._guard_tips(estimate, increment, limit)
            if abs(increment) > limit:
                increment = math.copysign(limit, increment)
                sat_vel = True
            target = self._target + increment
            if target > s.position_max or target < s.position_min:
                target = min(max(target, s.position_min), s.position_max)
                sat_pos = True
            lead = s.max_velocity * s.max_lead_time
            if abs(target - actuator) > lead:
                target = min(max(target, actuator - lead), actuator + lead)
                sat_vel = True
            velocity = (target - self._target) / dt if dt > 0 else 0.0
            self._target = target
            self._mode = requested
            command = ActuatorCommand(stamp=stamp, mode=COMMAND_POSITION, position=target, velocity=velocity,
                                      max_velocity=s.max_velocity)
        else:
            self._running = False
            self._tip_guard.reset()
            guard = IDLE
            self._feedforward.stop()
            self._damping.stop()
            self._mode = MODE_OFF if requested == MODE_OFF else MODE_HOLD
            self._target = actuator
            self._setpoint = 0.0 if requested != MODE_MANUAL else s.manual_tilt
            self._error = 0.0
            command = ActuatorCommand(stamp=stamp, mode=COMMAND_HOLD, position=actuator, velocity=0.0,
                                      max_velocity=s.max_velocity)
        self._reason = reason
        self.status = ControllerStatus(
            stamp=t, mode=self._mode, requested_mode=requested, reason=reason,
            design=self._filter.filter.name if self._filter is not None else "",
            setpoint=self._setpoint, roll_to_ground=roll, error=self._error,
            command_position=command.position, command_velocity=velocity, actuator_position=actuator,
            saturated_position=sat_pos, saturated_velocity=sat_vel, sensitivity=s.sensitivity,
            loop_period=dt, estimate_age=age,
            tip_guard=guard.action, tip_guard_reason=guard.reason, min_tip_height=s.min_tip_height,
            tip_height_left=guard.height_left, tip_height_right=guard.height_right,
            tip_predicted_left=guard.predicted_left, tip_predicted_right=guard.predicted_right,
        )
        return command

    def _guard_tips(self, estimate, increment: float, limit: float):
        """Tip protection's hook (boom_slope.control.tip_guard): the increment, never lowering a low
        tip (an increment towards it is dropped; one that lifts it passes), and the guard's state."""
        guard = self._tip_guard.update(estimate.stamp, getattr(estimate, "tip_height_left", math.nan),
                                       getattr(estimate, "tip_height_right", math.nan))
        # the design's sign: a positive error (more roll wanted, left tip up) gives increments of this sign
        sign = math.copysign(1.0, self._design.dc_gain()) if self._design.dc_gain() != 0.0 else 0.0
        direction = guard.lift_direction * sign
        if direction and increment * direction < 0.0:
            # A push of its own (the actuator at its speed limit towards the lift) was tried and
            # measured: on lab_cable it rang the lightly damped resonance up to 17 deg RMS and struck
            # tips 49 times where the slope loop alone struck none. Holding back the slope loop's
            # lowering never does worse than the passive boom; the lift is the loop's own.
            increment = 0.0
        return increment, guard
