"""Commissioning's pure core: the run's plan (checks, then the excitation), its limits and its abort
decisions, and the checks' verdicts. No rclpy, no clock: every call takes the time `t` (s) and what
the machine's nodes publish (the roll estimate, the actuator's position).

The `Sequencer` stands where the slope controller stands (the controller is OFF meanwhile): each
tick it is given the latest estimate and actuator position and answers the actuator command, so the
same object drives the in-process simulator (boom_slope.commission.simlink) and could drive a graph
link that publishes actuator/command. Its phases:

  rest       hold still `rest_time`: the sensors alive and plausible for the preset's geometry
  move_plus  ramp to rest + a, hold; move_minus: to rest - a, hold; back to rest: the actuator moves
             both ways, at about the speed asked, and the boom's roll follows with the model's sign
  lead_in    to the excitation's first value, slowly
  excite     the multisine, with the watch on (roll to ground, tip heights, the estimate's age)
  done       back to rest, held
  aborted    a check failed or a limit was crossed: back to rest at `safe_speed`, then held; the
             reason is kept for the report and nothing is loaded afterwards
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from boom_slope.core.types import COMMAND_HOLD, COMMAND_POSITION
from boom_slope.core.types import ActuatorCommand as Command


@dataclass(frozen=True)
class Limits:
    """Where the run stops and returns the actuator to rest (stated in the report)."""

    max_roll: float = math.radians(6.0)     # rad of roll to ground from its rest value: twice the excitation's
                                            # predicted 3 deg, so a boom damped half as much as the model still runs
    min_tip_height: float = 0.15            # m: a tip this low is near the crop or the soil
    max_estimate_age: float = 1.0           # s without a valid estimate: the sensors are lost
    actuator_tolerance: float = 0.25        # share of a test move the actuator may miss by

    def as_dict(self) -> dict:
        return {"max_roll_deg": math.degrees(self.max_roll), "min_tip_height_m": self.min_tip_height,
                "max_estimate_age_s": self.max_estimate_age, "actuator_tolerance": self.actuator_tolerance}


@dataclass(frozen=True)
class Geometry:
    """What the preset says the checks should see at rest."""

    rest_position: float          # actuator at rest
    stroke: tuple[float, float]   # actuator's end stops
    max_speed: float              # the actuator's speed limit (preset)
    sensor_height: float          # each sensor's height over level ground with the boom at rest, m
    min_range: float              # the sensors' own range limits, m
    max_range: float
    dc_gain: float                # θ/u at DC from the preset's linear model (its sign is what is checked)
    resonance_hz: float           # the preset's resonance (a test move's settling is averaged over its period)


@dataclass
class Check:
    name: str
    ok: bool
    detail: str
    values: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {"name": self.name, "ok": self.ok, "detail": self.detail, "values": self.values}


def check_sensors(samples: list[tuple[float, Any]], geometry: Geometry, rest_time: float,
                  height_tolerance: float = 0.25, max_roll: float = math.radians(3.0)) -> Check:
    """The sensors alive (valid estimates through the rest period) and plausible for the preset's
    geometry: every height sensor's height within `height_tolerance` (share) of the rest height the
    geometry gives, inside the sensors' range, the boom near level. With more than two sensors
    (BoomRoll's sensor_ids) each one must be in the ground line in most estimates: the line of the
    others would hide a silent centre sensor from the estimate's validity."""
    valid = [e for _, e in samples if e is not None and e.valid]
    values: dict[str, Any] = {"estimates": len(samples), "valid": len(valid),
                              "expected_height_m": geometry.sensor_height}
    if len(valid) < max(5, 0.5 * len(samples)) or not samples:
        return Check("sensors", False, f"only {len(valid)} valid roll estimates of {len(samples)} in "
                     f"{rest_time:g} s at rest: a sensor is silent or its echoes are refused", values)
    heights = {"left": _median_of(e.height_left for e in valid), "right": _median_of(e.height_right for e in valid)}
    ids = tuple(getattr(valid[-1], "sensor_ids", ()) or ())
    for k, sensor_id in enumerate(ids):
        if sensor_id in heights:
            continue
        used = [e for e in valid if len(e.sensor_used) > k and e.sensor_used[k]]
        if len(used) < 0.5 * len(valid):
            values["used_" + sensor_id] = len(used)
            return Check("sensors", False, f"the {sensor_id} sensor is in the ground line in only {len(used)} "
                         f"of {len(valid)} valid estimates at rest: it is silent or its echoes are refused", values)
        heights[sensor_id] = _median_of(e.sensor_heights[k] for e in used)
    roll = _median_of(e.roll_to_ground for e in valid)
    values.update({f"height_{i}_m": h for i, h in heights.items()}, roll_deg=math.degrees(roll))
    order = [i for i in ids if i in heights] or ["left", "right"]
    for side in order:
        h = heights[side]
        if not (geometry.min_range <= h <= geometry.max_range):
            return Check("sensors", False, f"the {side} sensor reads {h:.3f} m at rest, outside its range "
                         f"{geometry.min_range:g}..{geometry.max_range:g} m", values)
        if abs(h - geometry.sensor_height) > height_tolerance * geometry.sensor_height:
            return Check("sensors", False, f"the {side} sensor reads {h:.3f} m at rest; the preset's geometry "
                         f"puts it {geometry.sensor_height:.3f} m over level ground (±{100 * height_tolerance:g} %): "
                         "a wrong preset, mount or sensor", values)
    if abs(roll) > max_roll:
        return Check("sensors", False, f"the boom rests {math.degrees(roll):.2f}° to the ground (more than "
                     f"{math.degrees(max_roll):g}°): commissioning needs level, still ground", values)
    alive = "both" if len(order) == 2 else f"all {len(order)}"
    read = ", ".join(f"{i} {heights[i]:.3f} m" for i in order)
    return Check("sensors", True, f"{alive} alive ({len(valid)}/{len(samples)} valid), {read} (preset "
                 f"{geometry.sensor_height:.3f} m), roll {math.degrees(roll):.2f}°", values)


def _median_of(values) -> float:
    ordered = sorted(values)
    return ordered[len(ordered) // 2]


def check_stroke(geometry: Geometry, amplitude: float, excitation_range: tuple[float, float] | None) -> Check:
    """The test moves and the excitation inside the preset's end stops (not driven to: they are the
    driver's and the motor controller's limits)."""
    lo, hi = geometry.stroke
    values = {"stroke": [lo, hi], "rest": geometry.rest_position, "test_amplitude": amplitude}
    spans = [("the test moves", geometry.rest_position - amplitude, geometry.rest_position + amplitude)]
    if excitation_range is not None:
        spans.append(("the excitation", *excitation_range))
        values["excitation_range"] = list(excitation_range)
    for what, a, b in spans:
        if a < lo or b > hi:
            return Check("end stops", False, f"{what} span {a:.4g}..{b:.4g}, beyond the preset's stroke "
                         f"{lo:g}..{hi:g}", values)
    return Check("end stops", True, f"rest {geometry.rest_position:.4g} and every move inside the stroke "
                 f"{lo:g}..{hi:g} (end stops not driven to)", values)


def check_driver_limits(geometry: Geometry, driver: dict, amplitude: float,
                        excitation_range: tuple[float, float]) -> Check:
    """The actuator driver's own stroke and speed limits (what the running driver reports: its
    position_min, position_max, max_velocity parameters) hold every move of the run: the test moves
    and the excitation inside its stroke, the excitation's designed speed within its limit. End stops
    are checked this way, never driven to."""
    lo, hi, vmax = float(driver["position_min"]), float(driver["position_max"]), float(driver["max_velocity"])
    values = {"driver_stroke": [lo, hi], "driver_max_velocity": vmax, "preset_stroke": list(geometry.stroke),
              "preset_max_speed": geometry.max_speed}
    spans = [("the test moves", geometry.rest_position - amplitude, geometry.rest_position + amplitude),
             ("the excitation", *excitation_range)]
    for what, a, b in spans:
        if a < lo or b > hi:
            return Check("driver limits", False, f"{what} span {a:.4g}..{b:.4g}, beyond the actuator driver's stroke "
                         f"{lo:g}..{hi:g} (the preset says {geometry.stroke[0]:g}..{geometry.stroke[1]:g}): a wrong "
                         "preset or driver calibration", values)
    notes = []
    if (lo, hi) != tuple(geometry.stroke):
        notes.append(f"the preset's stroke {geometry.stroke[0]:g}..{geometry.stroke[1]:g} differs")
    return Check("driver limits", True, f"every move inside the driver's stroke {lo:g}..{hi:g}, its speed limit "
                 f"{vmax:g}/s" + (f" ({'; '.join(notes)})" if notes else ""), values)


@dataclass
class Move:
    """One test move: where it went, and the boom's roll before and after."""

    target: float
    start_position: float = math.nan
    reached: float = math.nan
    peak_speed: float = 0.0
    roll_before: float = math.nan
    roll_after: float = math.nan


def check_moves(moves: list[Move], geometry: Geometry, tolerance: float) -> Check:
    """The actuator went both ways, as far as asked (within `tolerance` of the move), never faster than
    the preset says; the roll followed with the sign of the model's θ/u (within 0.2..5x its DC gain:
    a reversed actuator, a reversed roll or a boom that does not follow fail)."""
    values = {"moves": [{"target": m.target, "reached": m.reached, "peak_speed": m.peak_speed,
                         "roll_change_deg": math.degrees(m.roll_after - m.roll_before)} for m in moves],
              "preset_max_speed": geometry.max_speed}
    if len(moves) < 2:
        return Check("actuator", False, "the test moves did not complete", values)
    for m in moves:
        step = m.target - m.start_position
        if not all(math.isfinite(x) for x in (m.reached, m.start_position)):
            return Check("actuator", False, "no actuator feedback during a test move", values)
        if abs(m.reached - m.target) > tolerance * abs(step):
            return Check("actuator", False, f"asked to move to {m.target:.4g}, it reached {m.reached:.4g} "
                         f"(from {m.start_position:.4g}): the actuator does not follow its commands", values)
        if m.peak_speed > 1.2 * geometry.max_speed:
            return Check("actuator", False, f"it moved at {m.peak_speed:.3g}/s, above the preset's speed "
                         f"{geometry.max_speed:.3g}/s: a wrong preset or calibration", values)
        change = m.roll_after - m.roll_before
        expected = geometry.dc_gain * step
        if not math.isfinite(change) or change * expected <= 0.0 or not 0.2 <= change / expected <= 5.0:
            return Check("actuator", False, f"a move of {step:+.4g} changed the roll by {math.degrees(change):+.3f}°, "
                         f"the preset's model expects {math.degrees(expected):+.3f}°: the actuator's sign or "
                         "the roll's is reversed, or the boom does not follow", values)
    ratio = [(m.roll_after - m.roll_before) / (geometry.dc_gain * (m.target - m.start_position)) for m in moves]
    values["roll_over_model"] = ratio
    return Check("actuator", True, f"both ways, to within {max(abs(m.reached - m.target) for m in moves):.3g} of each "
                 f"target; the roll followed with the model's sign ({min(ratio):.2f}..{max(ratio):.2f}x its DC gain)",
                 values)


def check_tracking(peak_speed: float, designed_speed: float, tracking_rms: float, excitation_rms: float,
                   geometry: Geometry) -> Check:
    """During the excitation the actuator reached the speed it was designed for (half the motor's,
    as the preset says it can), never above the preset's, and followed the multisine."""
    values = {"peak_speed": peak_speed, "designed_peak_speed": designed_speed, "preset_max_speed": geometry.max_speed,
              "tracking_rms": tracking_rms, "excitation_rms": excitation_rms}
    if peak_speed < 0.7 * designed_speed:
        return Check("actuator speed", False, f"it moved at up to {peak_speed:.3g}/s when the excitation asked "
                     f"{designed_speed:.3g}/s: slower than the preset says (load, supply, the motor controller's "
                     "limits)", values)
    if peak_speed > 1.2 * geometry.max_speed:
        return Check("actuator speed", False, f"it moved at {peak_speed:.3g}/s, above the preset's "
                     f"{geometry.max_speed:.3g}/s", values)
    if tracking_rms > 0.3 * excitation_rms:
        return Check("actuator speed", False, f"it followed the excitation to {tracking_rms:.3g} RMS of its "
                     f"{excitation_rms:.3g}: the motor controller does not track", values)
    return Check("actuator speed", True, f"up to {peak_speed:.3g}/s (asked {designed_speed:.3g}/s, preset "
                 f"{geometry.max_speed:.3g}/s), following the multisine to {tracking_rms:.2g} RMS of its "
                 f"{excitation_rms:.2g}", values)


def watch(t: float, estimate, last_valid: float, rest_roll: float, limits: Limits) -> str | None:
    """Why the run must stop now, or None: roll to ground beyond its limit, a tip too low, the
    sensors lost."""
    if estimate is None or not estimate.valid:
        if t - last_valid > limits.max_estimate_age:
            return f"no valid roll estimate for {t - last_valid:.2f} s (limit {limits.max_estimate_age:g} s): " \
                   "the sensors are lost"
        return None
    deviation = estimate.roll_to_ground - rest_roll
    if abs(deviation) > limits.max_roll:
        return f"roll to ground {math.degrees(deviation):+.2f}° from rest at t = {t:.2f} s, beyond the limit " \
               f"±{math.degrees(limits.max_roll):g}°"
    for side in ("left", "right"):
        h = getattr(estimate, f"tip_height_{side}", math.nan)
        if math.isfinite(h) and h < limits.min_tip_height:
            return f"{side} tip {h:.3f} m over the ground at t = {t:.2f} s, below the limit {limits.min_tip_height:g} m"
    return None


@dataclass(frozen=True)
class Plan:
    """How long each phase lasts, how far the test moves go."""

    rest_time: float = 10.0
    move_amplitude: float = 0.1          # actuator units: a small share of the stroke
    move_time: float = 0.0               # s of each raised-cosine move (0: two periods of the preset's
                                         # resonance, so that the move hardly rings the boom)
    move_hold: float = 0.0               # s held after each move (0: three periods), the last two averaged
    lead_in_speed: float = 0.2           # units/s to the excitation's first value
    safe_speed: float = 0.2              # units/s back to rest after an abort
    speed_window: float = 0.2            # s over which the actuator's speed is measured (the potentiometer's
                                         # steps would dominate a per-tick difference)
    feedback_delay: float = 0.0          # s the measurements are older than the sequencer's time (a link
                                         # that sends its commands ahead: the graph's)


class Sequencer:
    """The commissioning run (module docstring). `step(t, estimate, actuator_position)` -> Command.
    `multisine` has `value(tau)`, `values(taus)` (arrays) and `rate(tau)` (position and velocity at
    tau from its start),
    `duration`, `offset` and `peak(derivative)`; `geometry`, `limits` and `plan` say the rest."""

    def __init__(self, geometry: Geometry, multisine, limits: Limits = Limits(), plan: Plan = Plan()):
        self.geometry, self.multisine, self.limits, self.plan = geometry, multisine, limits, plan
        self.phase = "rest"
        self.t_phase: float | None = None  # start of the current phase
        self.checks: list[Check] = []
        self.abort_reason: str | None = None
        self.abort_time: float | None = None
        self.rest_samples: list[tuple[float, Any]] = []
        self.rest_roll = math.nan
        self.last_valid = -math.inf
        self.moves: list[Move] = []
        self.excitation_start: float | None = None
        self.excitation_end: float | None = None
        self.events: list[tuple[float, str]] = []
        period = 1.0 / geometry.resonance_hz if geometry.resonance_hz > 0 else 4.0
        self.move_time = plan.move_time or 2.0 * period
        self.move_hold = plan.move_hold or 3.0 * period
        self.settle_window = min(2.0 * period, self.move_hold)
        self._target = geometry.rest_position
        self._from = geometry.rest_position
        self._to = geometry.rest_position
        self._positions: list[tuple[float, float]] = []
        self._last_position = math.nan
        self._window: list[float] = []
        self._lead = geometry.rest_position
        self._rest_sent = False
        self._rest_sent_time = math.inf
        self._held = False
        self._peak_speed = 0.0
        self._track: list[tuple[float, float]] = []   # (tau, actuator position) during the excitation
        self.name = "commissioning"

    # -- what the report reads ----------------------------------------------------------------
    @property
    def finished(self) -> bool:
        """Back at rest and held: decided on what was measured (`_phase_done`)."""
        return self.phase in ("done", "aborted") and self._held

    @property
    def ok(self) -> bool:
        return self.phase == "done"

    def _at_rest(self) -> bool:
        """Within 0.2 % of the stroke of rest (a count or so of a potentiometer's)."""
        lo, hi = self.geometry.stroke
        return math.isfinite(self._last_position) and \
            abs(self._last_position - self.geometry.rest_position) <= 2e-3 * (hi - lo)

    def duration(self) -> float:
        """Simulated seconds the whole plan takes when nothing stops it (and a margin to come to rest)."""
        p = self.plan
        lead = abs(self.multisine.value(0.0) - self.geometry.rest_position) / p.lead_in_speed
        back = (abs(self.multisine.value(self.multisine.duration) - self.geometry.rest_position)) / p.safe_speed
        return p.rest_time + 3 * (self.move_time + self.move_hold) + lead + 1.0 + self.multisine.duration + back + 5.0

    # -- the tick -----------------------------------------------------------------------------
    def step(self, t: float, estimate, actuator_position):
        if self.t_phase is None:
            self.t_phase = t
        position = float(actuator_position) if actuator_position is not None else math.nan
        speed = 0.0
        if math.isfinite(position):
            self._positions.append((t, position))
            while len(self._positions) > 2 and self._positions[1][0] <= t - self.plan.speed_window:
                self._positions.pop(0)
            t0, x0 = self._positions[0]
            if t - t0 >= 0.5 * self.plan.speed_window:
                speed = abs(position - x0) / (t - t0)
        self._last_position = position
        if estimate is not None and estimate.valid:
            self.last_valid = t
        if self.phase not in ("aborted", "done", "rest"):
            reason = watch(t, estimate, self.last_valid, self.rest_roll, self.limits)
            if reason is not None:
                self._abort(t, reason)
        handler = getattr(self, f"_phase_{self.phase}")
        return handler(t, estimate, position, speed)

    def _enter(self, phase: str, t: float, note: str = "") -> None:
        self.phase, self.t_phase = phase, t
        self.events.append((t, phase + (f": {note}" if note else "")))

    def _abort(self, t: float, reason: str) -> None:
        if self.abort_reason is None:
            self.abort_reason, self.abort_time = reason, t
            if self.phase == "excite":
                self.excitation_end = t
            # the way back starts where the actuator is. On a link whose measurements are older than
            # its commands (the graph's, a lead behind), that is where it was last sent, not where it
            # was last seen: mid-excitation the two differ by the path of a whole lead
            measured = self._last_position if math.isfinite(self._last_position) else self._target
            self._from = self._target if self.plan.feedback_delay > 0 else measured
            self._enter("aborted", t, reason)

    def _hold(self, t: float, position: float):
        return Command(stamp=t, mode=COMMAND_HOLD,
                       position=position if math.isfinite(position) else self.geometry.rest_position,
                       velocity=0.0, max_velocity=self.plan.safe_speed)

    def _ramp(self, t: float, start: float, end: float, speed: float):
        """A position ramp at `speed` from start to end begun at the phase's start."""
        distance = end - start
        tau = (t - self.t_phase) * speed
        x = end if tau >= abs(distance) else start + math.copysign(tau, distance)
        self._target = x
        return Command(stamp=t, mode=COMMAND_POSITION, position=x,
                       velocity=0.0 if x == end else math.copysign(speed, distance),
                       max_velocity=1.5 * speed), x == end

    def _smooth(self, t: float):
        """A raised-cosine move from `_from` to `_to` over `move_time` begun at the phase's start."""
        a = min(max((t - self.t_phase) / self.move_time, 0.0), 1.0)
        d = self._to - self._from
        x = self._from + d * 0.5 * (1.0 - math.cos(math.pi * a))
        v = d * 0.5 * math.pi / self.move_time * math.sin(math.pi * a) if a < 1.0 else 0.0
        self._target = x
        return Command(stamp=t, mode=COMMAND_POSITION, position=x, velocity=v,
                       max_velocity=max(2.0 * abs(d) / self.move_time, 0.05 * self.geometry.max_speed))

    def _phase_rest(self, t, estimate, position, speed):
        self.rest_samples.append((t, estimate))
        if t - self.t_phase < self.plan.rest_time:
            return self._hold(t, position)
        check = check_sensors(self.rest_samples, self.geometry, self.plan.rest_time)
        self.checks.append(check)
        valid = [e.roll_to_ground for _, e in self.rest_samples if e is not None and e.valid]
        self.rest_roll = sorted(valid)[len(valid) // 2] if valid else math.nan
        if not check.ok:
            self._abort(t, f"check '{check.name}' failed: {check.detail}")
            return self._hold(t, position)
        ms = self.multisine
        stroke = check_stroke(self.geometry, self.plan.move_amplitude, (ms.offset - ms.peak(0), ms.offset + ms.peak(0)))
        self.checks.append(stroke)
        if not stroke.ok:
            self._abort(t, f"check '{stroke.name}' failed: {stroke.detail}")
            return self._hold(t, position)
        self._start_move(t, position, self.geometry.rest_position + self.plan.move_amplitude, "move_plus")
        return self._hold(t, position)

    def _start_move(self, t, position, target, phase):
        self._from = position if math.isfinite(position) else self._target
        self._to = target
        move = Move(target=target, start_position=self._from)
        move.roll_before = self._settled_roll()
        self._window = []
        self.moves.append(move)
        self._enter(phase, t, f"to {target:.4g}")

    def _settled_roll(self) -> float:
        """The roll averaged over the last settling window (a swinging boom averages out over periods)."""
        w = self._window if self._window else [e.roll_to_ground for tt, e in self.rest_samples
                                                 if e is not None and e.valid
                                                 and tt >= self.rest_samples[-1][0] - self.settle_window]
        return sum(w) / len(w) if w else math.nan

    def _phase_move_plus(self, t, estimate, position, speed):
        return self._moving(t, estimate, position, speed, self.geometry.rest_position - self.plan.move_amplitude,
                            "move_minus")

    def _phase_move_minus(self, t, estimate, position, speed):
        return self._moving(t, estimate, position, speed, self.geometry.rest_position, "move_back")

    def _phase_move_back(self, t, estimate, position, speed):
        return self._moving(t, estimate, position, speed, None, "lead_in")

    def _moving(self, t, estimate, position, speed, next_target, next_phase):
        move = self.moves[-1]
        move.peak_speed = max(move.peak_speed, speed)
        command = self._smooth(t)
        elapsed = t - self.t_phase - self.move_time
        if elapsed >= self.move_hold - self.settle_window and estimate is not None and estimate.valid:
            self._window.append(estimate.roll_to_ground)
        if elapsed < self.move_hold:
            return command
        move.reached = position
        move.roll_after = self._settled_roll()
        if next_target is not None:
            self._start_move(t, position, next_target, next_phase)
            return command
        # back at rest: judge the three moves
        check = check_moves(self.moves, self.geometry, self.limits.actuator_tolerance)
        self.checks.append(check)
        if not check.ok:
            self._abort(t, f"check '{check.name}' failed: {check.detail}")
            return self._hold(t, position)
        self._from = position
        self._lead = self.multisine.value(0.0)
        self._enter("lead_in", t, f"to the excitation's first value {self._lead:.4g}")
        return command

    def _phase_lead_in(self, t, estimate, position, speed):
        command, arrived = self._ramp(t, self._from, self._lead, self.plan.lead_in_speed)
        if arrived and t - self.t_phase >= abs(self._lead - self._from) / self.plan.lead_in_speed + 1.0:
            self.excitation_start = t
            self._enter("excite", t, f"{self.multisine.duration:g} s")
            return self._phase_excite(t, estimate, position, speed)
        return command

    def _phase_excite(self, t, estimate, position, speed):
        tau = t - self.excitation_start
        ms = self.multisine
        if tau >= ms.duration:
            self.excitation_end = t
            err, dev, lag = self._tracking()
            check = check_tracking(self._peak_speed, ms.peak(1), err, dev, self.geometry)
            check.values["lag_s"] = lag
            self.checks.append(check)
            self._from = position if math.isfinite(position) else self._target
            if not check.ok:
                self._abort(t, f"check '{check.name}' failed: {check.detail}")
                return self._phase_aborted(t, estimate, position, speed)
            self._enter("done", t, "excitation complete; back to rest")
            return self._phase_done(t, estimate, position, speed)
        if tau > self.plan.speed_window:
            self._peak_speed = max(self._peak_speed, speed)
        if math.isfinite(position) and tau > 1.0:
            self._track.append((tau, position))
        x, v = ms.value(tau), ms.rate(tau)
        self._target = x
        return Command(stamp=t, mode=COMMAND_POSITION, position=x, velocity=v,
                       max_velocity=2.0 * self.geometry.max_speed)

    def _tracking(self) -> tuple[float, float, float]:
        """RMS of the actuator's departure from the multisine at the lag (0..0.3 s: the servo's and the
        state's, after the plan's feedback_delay) that fits best, the multisine's RMS, that lag."""
        if not self._track:
            return math.inf, 0.0, math.nan
        import numpy as np

        ms = self.multisine
        taus = np.array([tau for tau, _ in self._track])
        x = np.array([p for _, p in self._track])
        # the multisine once on a 5 ms grid, interpolated at each lag (to 0.05 % of its amplitude at
        # 2 Hz): evaluated at every sample for each of the 31 lags it cost seconds of CPU at the end of
        # a 4-period excitation, and a graph link on a loaded machine sent no command meanwhile
        lags = self.plan.feedback_delay + 0.01 * np.arange(31)
        grid = np.arange(max(float(taus.min()) - float(lags[-1]), 0.0) - 0.01, float(taus.max()) + 0.01, 0.005)
        reference = ms.values(np.maximum(grid, 0.0))
        dev = float(np.sqrt(np.mean((np.interp(taus, grid, reference) - ms.offset) ** 2)))
        best = (math.inf, 0.0)
        for lag in lags:
            err = float(np.sqrt(np.mean((x - np.interp(np.maximum(taus - lag, 0.0), grid, reference)) ** 2)))
            best = min(best, (err, float(lag)))
        return best[0], dev, best[1]

    def _phase_done(self, t, estimate, position, speed):
        # rest commanded on an earlier tick, and the actuator measured there and still: held there (a
        # HOLD holds where it is). Measured still, and over the link's feedback delay after rest was
        # commanded: a moving actuator passing through rest, or a measurement older than the way
        # back, is not "at rest"
        if not self._held and self._rest_sent and self._at_rest() and speed <= self._still_speed() \
                and t - self._rest_sent_time >= self.plan.feedback_delay + self.plan.speed_window:
            self._held = True  # and stays held: the potentiometer's noise must not restart the move
        if self._held:
            return self._hold(t, self.geometry.rest_position)
        command, arrived = self._ramp(t, self._from, self.geometry.rest_position, self.plan.safe_speed)
        if arrived and not self._rest_sent:
            self._rest_sent, self._rest_sent_time = True, t
        return command

    def _still_speed(self) -> float:
        """Units/s below which the actuator counts as still: the at-rest band over the speed window."""
        lo, hi = self.geometry.stroke
        return 2e-3 * (hi - lo) / self.plan.speed_window

    def _phase_aborted(self, t, estimate, position, speed):
        return self._phase_done(t, estimate, position, speed)

    def summary(self) -> dict:
        return {"phase": self.phase, "ok": self.ok, "abort_reason": self.abort_reason, "abort_time": self.abort_time,
                "checks": [c.as_dict() for c in self.checks], "limits": self.limits.as_dict(),
                "excitation_start": self.excitation_start, "excitation_end": self.excitation_end,
                "rest_roll_deg": math.degrees(self.rest_roll) if math.isfinite(self.rest_roll) else None,
                "final_position": self._last_position,
                "events": [{"t": t, "event": e} for t, e in self.events]}


def repeatability(t, x, start: float, period: float, first: int, count: int, step: float = 0.02) -> float:
    """How far the measured path x(t) departs from periodic: the RMS of the difference between each
    averaged period and the next (periods `first` .. `first + count - 1` of `period` s from `start`)
    over the RMS of x about its mean, both on a grid of `step` s; NaN when fewer than two periods are
    there. A periodic FRF takes the actuator's motion as periodic: what departs from it (relayed
    commands late or dropped on a loaded machine, the potentiometer's noise) is input noise to it."""
    import numpy as np

    t, x = np.asarray(t, dtype=float), np.asarray(x, dtype=float)
    keep = np.isfinite(t) & np.isfinite(x)
    t, x = t[keep], x[keep]
    grid = np.arange(0.0, period, step)
    paths = [np.interp(start + k * period + grid, t, x) for k in range(first, first + count)
             if t.size and t[0] <= start + k * period and start + (k + 1) * period <= t[-1]]
    if len(paths) < 2:
        return math.nan
    scale = float(np.std(np.concatenate(paths)))
    if scale == 0.0:
        return math.nan
    diffs = np.diff(np.array(paths), axis=0)
    return float(np.sqrt(np.mean(diffs ** 2))) / scale
