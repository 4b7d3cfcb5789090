"""The actuator that sets the suspension's rest angle: the lab's 12 V, 70 W DC motor on the pulley
through a gearbox, or a flow-limited hydraulic cylinder; the potentiometer on its output; and the
position loop of the motor controller (a Pololu Jrk G2 in the lab) that drives it.

DC motor (all quantities at the gearbox output, the actuator coordinate u). At duty d (-1..1) of the
supply voltage a DC motor gives T_m = T_s (d - ω/ω0): a straight torque-speed line through the stall
torque T_s and the no-load speed ω0. Its mechanical power T_m ω can never exceed T_s ω0 / 4 (at half
stall torque and half speed): the motor's maximum power, e.g. 0.9 N m · 314 rad/s / 4 = 70 W for the
lab's motor, times the gearbox's efficiency at the output. The rotor's inertia reflected through the
gearbox, J, and the suspension's own inertia at u, m_u = ∂F/∂ü, are accelerated together by the motor
against the rest of the generalized force F that the plant needs:

    (J + m_u) ü = T_m(d, ω) - (F - m_u ü)

The speed therefore follows the duty with a first-order lag of time constant J ω0 / T_s (the
mechanical time constant) and the load torque slows it, down to a stall. F is the plant's at the end
of the previous step (an explicit coupling, stable because its inertial part m_u ü is implicit).
A worm gearbox (`back_drivable: false`; assumed for such tilt drives, which hold their position
unpowered) cannot be driven by its load: a load that would push the output along is carried by the
gear's friction, the output holds when the motor stops, and its speed never exceeds ω0. End stops: the
output stops dead at `position_min` / `position_max` (an inelastic impact).

Hydraulic cylinder. A proportional valve (first-order lag `time_constant`) meters the pump's flow: the
piston's speed follows d · v_max (v_max = pump flow / piston area), against any load up to the relief
pressure's force F_max; a larger load stalls the piston (load-holding valves: it is not pushed back).
Its power F v therefore stays below F_max · v_max.

Time stepping. The acceleration is continuous and linear over each step (a first-order hold of the
motor's current, which its winding's inductance would smooth anyway), the lag equation is solved with
the trapezoidal rule, and u is the exact cubic in between (`ActuatorState.at`). The plant integrator
can then reuse its last stage (FSAL). A stop, a lock or a speed clip is an event: that step has a
constant acceleration and `continuous` is false, so the integrator re-evaluates its first stage.

Potentiometer and position loop. The potentiometer maps the output's travel onto the Jrk G2's 0..4095
feedback counts (a converter of fewer bits gives coarser steps); the controller's PID loop runs every
plant step: duty = clip(P e - D r, ±max_duty) with e the error in counts and r the feedback's rate in
counts/s, zero inside a dead zone of counts.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from boom_slope.params import ParameterError, ParamSpec
from boom_slope.sim.spec import build

FEEDBACK_MAX = 4095  # Jrk G2 12-bit feedback and target range

# Assumed when the preset does not say: the reflected rotor inertia of a 70 W, 3000 rpm motor.
DEFAULT_MOTOR_ROTOR_INERTIA = 5e-5  # kg m²  (at the motor shaft)


@dataclass(frozen=True)
class Potentiometer:
    """Actuator coordinate -> feedback counts 0..4095 over [position_at_0, position_at_4095], in steps
    of `step_counts` (4 for a 10-bit converter), with Gaussian noise of `noise_counts`."""

    position_at_0: float = -2.618
    position_at_4095: float = 2.618
    step_counts: int = 1
    noise_counts: float = 0.3

    def __post_init__(self):
        if not self.position_at_4095 != self.position_at_0:
            raise ParameterError("potentiometer", "its two ends are at the same position")

    def counts(self, u: float, noise: float = 0.0) -> int:
        """Feedback counts for position u; `noise` is a standard normal draw."""
        q = self.step_counts
        x = ((u - self.position_at_0) * FEEDBACK_MAX / (self.position_at_4095 - self.position_at_0)
             + noise * self.noise_counts) / q
        if x <= 0.0:
            return 0
        c = int(x + 0.5) * q  # round half up, as an ADC's comparator would
        return c if c < FEEDBACK_MAX else FEEDBACK_MAX

    def position(self, counts: float) -> float:
        return self.position_at_0 + counts / FEEDBACK_MAX * (self.position_at_4095 - self.position_at_0)

    @property
    def counts_per_unit(self) -> float:
        return FEEDBACK_MAX / (self.position_at_4095 - self.position_at_0)

    @property
    def resolution(self) -> float:
        """Actuator coordinate per feedback step."""
        return abs(self.position_at_4095 - self.position_at_0) / FEEDBACK_MAX * self.step_counts


class ActuatorState:
    """The actuator's position, velocity and acceleration at the end of the last step, the cubic it
    followed during that step, and what the motor did. `continuous` says whether the last step
    started exactly where the one before ended (u, u', u'' all continuous), so that the plant
    integrator may reuse its last stage."""

    __slots__ = ("_jump", "_start_ok", "a0", "a1", "acceleration", "continuous", "drive", "h",
                 "motor_power", "motor_torque", "position", "stalled", "u0", "velocity", "w0")

    def __init__(self, position: float):
        self.position = position
        self.velocity = 0.0
        self.acceleration = 0.0
        self.u0 = position
        self.w0 = 0.0
        self.a0 = 0.0
        self.a1 = 0.0
        self.h = 1.0
        self.continuous = True
        self.drive = 0.0
        self.motor_torque = 0.0
        self.motor_power = 0.0
        self.stalled = False
        self._jump = False
        self._start_ok = True

    def at(self, tau: float) -> tuple[float, float, float]:
        """(u, u', u'') at local time τ in the last step."""
        a0, da, h = self.a0, self.a1 - self.a0, self.h
        return (self.u0 + tau * (self.w0 + tau * (0.5 * a0 + tau * da / (6.0 * h))),
                self.w0 + tau * (a0 + 0.5 * tau * da / h),
                a0 + da * tau / h)

    def _begin(self, h: float) -> None:
        self.u0, self.w0, self.a0, self.h = self.position, self.velocity, self.acceleration, h
        self._start_ok = not self._jump
        self._jump = False

    def _finish(self, a1: float, actuator) -> None:
        """End the step with acceleration a1 (linear from a0) unless an event makes it constant."""
        h, u0, w0, a0 = self.h, self.u0, self.w0, self.a0
        self.a1 = a1
        self.continuous = self._start_ok
        self.position = u0 + h * w0 + h * h * (2.0 * a0 + a1) / 6.0
        self.velocity = w0 + 0.5 * h * (a0 + a1)
        self.acceleration = a1
        if not actuator.position_min < self.position < actuator.position_max:
            self._stops(actuator)
        elif w0 * self.velocity < 0.0:  # it turned round within the step: beyond a stop there?
            self._stops(actuator, self._turning_position())

    def _constant(self, w1: float, actuator) -> None:
        """An event: the step reaches velocity w1 with a constant acceleration."""
        h = self.h
        a = (w1 - self.w0) / h
        self.continuous = self._start_ok and a == self.a0  # e.g. holding still: nothing changed
        self.a0 = self.a1 = a
        self.position = self.u0 + h * self.w0 + 0.5 * h * h * a
        self.velocity = w1
        self.acceleration = a
        if not actuator.position_min < self.position < actuator.position_max:
            self._stops(actuator)
        elif self.w0 * w1 < 0.0:
            self._stops(actuator, self._turning_position())

    def _turning_position(self) -> float:
        """Where the step's velocity, w0 + a0 τ + (a1 - a0) τ² / 2h, passes through zero (its sign
        changed over the step, so once): the trajectory's extreme."""
        h, w0, a0 = self.h, self.w0, self.a0
        c = 0.5 * (self.a1 - a0) / h
        if c == 0.0:
            tau = -w0 / a0
        else:
            r = math.sqrt(max(a0 * a0 - 4.0 * c * w0, 0.0))
            roots = ((-a0 + r) / (2.0 * c), (-a0 - r) / (2.0 * c))
            tau = min(roots, key=lambda t: abs(t - 0.5 * h))  # the one within the step
        return self.at(min(max(tau, 0.0), h))[0]

    def _stops(self, actuator, turning: float | None = None) -> None:
        """At an end stop: the step ended beyond it, or (`turning`) turned round beyond it."""
        h = self.h
        for limit, side in ((actuator.position_max, 1.0), (actuator.position_min, -1.0)):
            beyond = ((self.position if turning is None else turning) - limit) * side
            if beyond > 0.0 or (beyond == 0.0 and turning is None and self.velocity * side > 0.0):
                a = 2.0 * (limit - self.u0 - self.w0 * h) / (h * h)
                resting = a == 0.0 and self.w0 == 0.0
                if (self.w0 + a * h) * side < 0.0:
                    # that parabola would turn round beyond the stop within the step: arrive at the
                    # stop at constant speed instead (the impact's jump in speed put at the step's start)
                    self.w0, a = (limit - self.u0) / h, 0.0
                # resting against the stop changes nothing; arriving at it is an impact: the velocity
                # drops to zero at the step's end, so the next step starts elsewhere than this ended
                self.continuous = self.continuous and resting and self.a0 == 0.0
                self._jump = not resting
                self.a0 = self.a1 = a
                self.position, self.velocity, self.acceleration = limit, 0.0, 0.0
                return


@dataclass(frozen=True)
class DcMotorActuator:
    supply_voltage: float = 12.0
    no_load_speed: float = 3.14
    stall_torque: float = 63.0
    rotor_inertia: float = 0.5
    back_drivable: bool = False
    position_min: float = -0.35
    position_max: float = 0.35
    unit: str = "rad"

    kind = "dc_motor_pulley"
    SPECS = (
        ParamSpec("supply_voltage", 12.0, "motor supply voltage (duty 1 = this voltage)", "V", 1.0, 1000.0),
        ParamSpec("no_load_speed", 3.14, "speed of the gearbox output at full voltage and no load",
                  "rad/s or m/s", 1e-4, 100.0),
        ParamSpec("stall_torque", 63.0, "torque (or force) at the gearbox output at full voltage and "
                  "standstill, after the gear's losses", "N m or N", 1e-3, 1e6),
        ParamSpec("rotor_inertia", 0.5, "the motor's rotor inertia reflected to the output (N² J_m)",
                  "kg m^2 or kg", 1e-6, 1e5),
        ParamSpec("back_drivable", False, "whether the load can drive the gearbox (false: self-locking worm)"),
        ParamSpec("position_min", -0.35, "end stop at the low end of the stroke", "rad or m", -100.0, 100.0),
        ParamSpec("position_max", 0.35, "end stop at the high end of the stroke", "rad or m", -100.0, 100.0),
        ParamSpec("unit", "rad", "unit of the actuator coordinate", choices=("rad", "m")),
    )

    @classmethod
    def from_mapping(cls, values, path: str = "actuator") -> DcMotorActuator:
        return _check_stroke(build(cls, cls.SPECS, values, path), path)

    @property
    def max_power(self) -> float:
        """The largest mechanical power at the output, T_s ω0 / 4 [W]."""
        return 0.25 * self.stall_torque * self.no_load_speed

    @property
    def max_speed(self) -> float:
        return self.no_load_speed

    @property
    def time_constant(self) -> float:
        """Mechanical time constant J ω0 / T_s with no load inertia [s]."""
        return self.rotor_inertia * self.no_load_speed / self.stall_torque

    def torque(self, drive: float, velocity: float) -> float:
        return self.stall_torque * (drive - velocity / self.no_load_speed)

    def step(self, state: ActuatorState, drive: float, h: float, load: float, load_inertia: float) -> None:
        """Advance `state` by h at duty `drive` against the generalized force `load` that the plant
        needed at the end of the last step; `load_inertia` = m_u = ∂F/∂ü."""
        state._begin(h)
        w0, a0 = state.w0, state.a0
        ts, w_nl = self.stall_torque, self.no_load_speed
        other = load - load_inertia * a0
        state.stalled = False
        locking = not self.back_drivable
        if locking and other * (w0 if w0 != 0.0 else drive) < 0.0:
            other = 0.0  # the worm's friction carries a load that would push the output along
        a1 = (ts * drive - ts / w_nl * (w0 + 0.5 * h * a0) - other) / (
            self.rotor_inertia + load_inertia + 0.5 * h * ts / w_nl)
        w1 = w0 + 0.5 * h * (a0 + a1)
        if locking and (w1 * w0 < 0.0 or (w0 == 0.0 and w1 * drive <= 0.0) or abs(w1) > w_nl):
            if w1 * w0 < 0.0:
                state._constant(0.0, self)  # reversing passes through a standstill, where the worm locks
            elif w0 == 0.0 and w1 * drive <= 0.0:
                state.stalled = drive != 0.0  # cannot overcome the load, or not driven: locked
                state._constant(0.0, self)
            else:
                state._constant(math.copysign(w_nl, w1), self)
        else:
            state._finish(a1, self)
        w = state.velocity
        state.drive = drive
        torque = ts * (drive - w / w_nl)
        state.motor_torque = torque
        state.motor_power = torque * w


@dataclass(frozen=True)
class HydraulicCylinder:
    max_speed: float = 0.05
    max_force: float = 20000.0
    time_constant: float = 0.05
    position_min: float = 0.62
    position_max: float = 0.8
    unit: str = "m"

    kind = "hydraulic_cylinder"
    SPECS = (
        ParamSpec("max_speed", 0.05, "piston speed at full valve opening: pump flow / piston area", "m/s",
                  1e-4, 2.0),
        ParamSpec("max_force", 20000.0, "force at the relief pressure: p_relief · piston area", "N", 1.0, 1e7),
        ParamSpec("time_constant", 0.05, "first-order lag of the valve", "s", 1e-3, 5.0),
        ParamSpec("position_min", 0.62, "cylinder length fully retracted", "m", 0.0, 10.0),
        ParamSpec("position_max", 0.8, "cylinder length fully extended", "m", 0.0, 10.0),
        ParamSpec("unit", "m", "unit of the actuator coordinate", choices=("m", "rad")),
    )

    @classmethod
    def from_mapping(cls, values, path: str = "actuator") -> HydraulicCylinder:
        return _check_stroke(build(cls, cls.SPECS, values, path), path)

    @property
    def max_power(self) -> float:
        return self.max_force * self.max_speed

    def step(self, state: ActuatorState, drive: float, h: float, load: float, load_inertia: float) -> None:
        state._begin(h)
        w0, a0 = state.w0, state.a0
        tau = self.time_constant
        a1 = (drive * self.max_speed - w0 - 0.5 * h * a0) / (tau + 0.5 * h)
        w1 = w0 + 0.5 * h * (a0 + a1)
        state.stalled = False
        if load * w1 > 0.0 and abs(load) > self.max_force:
            state.stalled = True  # beyond the relief pressure the pump cannot push; the valves hold
            state._constant(0.0, self)
        elif abs(w1) > self.max_speed:
            state._constant(math.copysign(self.max_speed, w1), self)
        else:
            state._finish(a1, self)
        state.drive = drive
        state.motor_torque = max(min(load, self.max_force), -self.max_force)
        state.motor_power = state.motor_torque * state.velocity


# How the motor controller's feedback loop is tuned for its actuator (assumed: a well-damped 2 Hz
# position servo, as one sets a Jrk up with its configuration utility; boom_slope.control's actuator
# model assumes the same bandwidth and damping).
SERVO_BANDWIDTH = 2.0 * math.pi * 2.0  # rad/s
SERVO_DAMPING = 0.8


def servo_gains(actuator, load_inertia: float, counts_per_unit: float, bandwidth: float = SERVO_BANDWIDTH,
                damping: float = SERVO_DAMPING) -> tuple[float, float]:
    """Proportional (duty per count) and derivative (duty per count/s) gains that make the position
    loop a second-order servo of `bandwidth` and `damping` for small errors.

    DC motor: (J + m_u) ü = T_s (d - u'/ω0) with d = -kp c e - kd c e' gives
    ω² = T_s kp c / (J + m_u) and 2 ζ ω = T_s (1/ω0 + kd c) / (J + m_u). Cylinder: u' = v_max d, a
    first-order loop of bandwidth v_max kp c (no derivative)."""
    c = counts_per_unit
    if isinstance(actuator, HydraulicCylinder):
        return bandwidth / (actuator.max_speed * c), 0.0
    inertia = actuator.rotor_inertia + load_inertia
    kp = inertia * bandwidth ** 2 / (actuator.stall_torque * c)
    kd = max(0.0, (2.0 * damping * bandwidth * inertia / actuator.stall_torque - 1.0 / actuator.no_load_speed) / c)
    return kp, kd


def _check_stroke(actuator, path: str):
    if actuator.position_min >= actuator.position_max:
        raise ParameterError(f"{path}.position_min", f"{actuator.position_min!r} must be below position_max "
                             f"{actuator.position_max!r}")
    return actuator


def actuator_from_mapping(values, path: str = "actuator"):
    """A DcMotorActuator or HydraulicCylinder from a mapping with a `type` key."""
    values = dict(values or {})
    kind = values.pop("type", DcMotorActuator.kind)
    if kind == DcMotorActuator.kind:
        return DcMotorActuator.from_mapping(values, path)
    if kind == HydraulicCylinder.kind:
        return HydraulicCylinder.from_mapping(values, path)
    raise ParameterError(f"{path}.type", f"{kind!r} is not one of {DcMotorActuator.kind!r}, "
                         f"{HydraulicCylinder.kind!r}")


def actuator_from_preset(section: dict, stroke: tuple[float, float] | None = None, path: str = "actuator"):
    """The actuator physics from a machine preset's `actuator:` section (boom_slope.models' keys:
    motor_no_load_speed, motor_stall_torque, gear_ratio, gear_efficiency, angle_min/max for a motor
    on the pulley; max_speed, max_force, stroke_min/max for a cylinder). Keys of this module's own
    specs (e.g. rotor_inertia, time_constant, back_drivable) may be given there too."""
    section = dict(section or {})
    kind = section.get("type", DcMotorActuator.kind)
    if kind == DcMotorActuator.kind:
        ratio = float(section.get("gear_ratio", 1.0))
        values = {
            "supply_voltage": float(section.get("supply_voltage", 12.0)),
            "no_load_speed": float(section["motor_no_load_speed"]) / ratio if "motor_no_load_speed" in section
            else section.get("no_load_speed", DcMotorActuator.no_load_speed),
            "stall_torque": float(section["motor_stall_torque"]) * ratio * float(section.get("gear_efficiency", 1.0))
            if "motor_stall_torque" in section else section.get("stall_torque", DcMotorActuator.stall_torque),
            "rotor_inertia": float(section.get("rotor_inertia", ratio * ratio * float(
                section.get("motor_rotor_inertia", DEFAULT_MOTOR_ROTOR_INERTIA)))),
            "back_drivable": bool(section.get("back_drivable", False)),
        }
        lo, hi = stroke if stroke is not None else (section.get("angle_min", -0.35), section.get("angle_max", 0.35))
        values.update(position_min=float(lo), position_max=float(hi), unit="rad")
        return DcMotorActuator.from_mapping(values, path)
    if kind == HydraulicCylinder.kind:
        lo, hi = stroke if stroke is not None else (section.get("stroke_min"), section.get("stroke_max"))
        values = {k: section[k] for k in ("max_speed", "max_force", "time_constant") if k in section}
        values.update(position_min=float(lo), position_max=float(hi), unit="m")
        return HydraulicCylinder.from_mapping(values, path)
    raise ParameterError(f"{path}.type", f"{kind!r} is not one of {DcMotorActuator.kind!r}, "
                         f"{HydraulicCylinder.kind!r}")


def potentiometer_from_preset(section: dict, rest_u: float, stroke: tuple[float, float]) -> Potentiometer:
    """A potentiometer centred on the rest position: `potentiometer_range` [rad] and
    `potentiometer_bits` for a pulley; for a cylinder a linear sensor over the stroke with
    `position_resolution` [m]."""
    section = dict(section or {})
    if section.get("type", DcMotorActuator.kind) == DcMotorActuator.kind:
        span = float(section.get("potentiometer_range", 5.236))
        bits = int(section.get("potentiometer_bits", 12))
        step = max(1, 2 ** max(12 - bits, 0))
        return Potentiometer(rest_u - 0.5 * span, rest_u + 0.5 * span, step)
    lo, hi = stroke
    span = hi - lo
    resolution = float(section.get("position_resolution", span / FEEDBACK_MAX))
    step = max(1, round(resolution / span * FEEDBACK_MAX))
    return Potentiometer(lo, hi, step)
