"""What the controller design needs to know about a machine: its plant description.

A `Plant` holds the linear suspension seen from the actuator (θ/u; u is the actuator coordinate, a
pulley angle in rad or a cylinder length in m), what frame roll does to the boom (θ/φ), the
actuator's generalized force (for power estimates), the actuator's limits and servo, and the loop it
will run in (rate, measurement delay, measurement noise). Transfer functions are plain polynomial
pairs (`Rational`), so that a plant is data: it goes into the controller's parameter file and the
node can check a parameter change against it without python-control.

Constructors: `Plant.from_coefficients` and `plant_from_suspension` (the suspension models, issue 3).
A preset's plant in the simulator's loop (`plant_from_preset`) and an identified model file's
(`plant_from_model_file`, issue 5) are `boom_slope.tuning.plant`'s: they compose the simulator's
machine. Reference plants of known structure live in `boom_slope.control.reference`.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np


class PlantError(ValueError):
    """A plant description is malformed or physically impossible; the message names what and why."""


def _clean_poly(coeffs: Sequence[float], what: str) -> tuple[float, ...]:
    try:
        arr = np.atleast_1d(np.asarray(coeffs, dtype=float))
    except (TypeError, ValueError) as exc:
        raise PlantError(f"{what}: expected a list of numbers, got {coeffs!r}") from exc
    if arr.ndim != 1 or arr.size == 0:
        raise PlantError(f"{what}: expected a non-empty list of numbers, got {coeffs!r}")
    if not np.all(np.isfinite(arr)):
        raise PlantError(f"{what}: coefficients must be finite, got {arr.tolist()}")
    nonzero = np.flatnonzero(arr)
    if nonzero.size == 0:
        raise PlantError(f"{what}: all coefficients are zero")
    return tuple(float(c) for c in arr[nonzero[0]:])


@dataclass(frozen=True)
class Rational:
    """num(s)/den(s), coefficients in descending powers (numpy.polyval order)."""

    num: tuple[float, ...]
    den: tuple[float, ...]

    def __post_init__(self):
        object.__setattr__(self, "num", _clean_poly(self.num, "numerator"))
        object.__setattr__(self, "den", _clean_poly(self.den, "denominator"))

    @classmethod
    def from_tf(cls, tf) -> Rational:
        """From a SISO python-control TransferFunction (continuous)."""
        if getattr(tf, "ninputs", 1) != 1 or getattr(tf, "noutputs", 1) != 1:
            raise PlantError(f"expected a SISO transfer function, got {tf.noutputs}x{tf.ninputs}")
        if tf.dt not in (None, 0):
            raise PlantError(f"expected a continuous-time transfer function, got dt={tf.dt}")
        return cls(tuple(np.asarray(tf.num_list[0][0], float)), tuple(np.asarray(tf.den_list[0][0], float)))

    def tf(self):
        import control

        return control.tf(list(self.num), list(self.den))

    def __call__(self, s):
        s = np.asarray(s, dtype=complex)
        return np.polyval(self.num, s) / np.polyval(self.den, s)

    @property
    def relative_degree(self) -> int:
        return (len(self.den) - 1) - (len(self.num) - 1)

    def poles(self) -> np.ndarray:
        return np.roots(self.den)

    def zeros(self) -> np.ndarray:
        return np.roots(self.num) if len(self.num) > 1 else np.array([], dtype=complex)

    def dc_gain(self) -> float:
        if self.den[-1] == 0.0:
            return math.inf
        return self.num[-1] / self.den[-1]

    def __mul__(self, other: Rational) -> Rational:
        return Rational(tuple(np.polymul(self.num, other.num)), tuple(np.polymul(self.den, other.den)))

    def as_dict(self) -> dict[str, list[float]]:
        return {"num": list(self.num), "den": list(self.den)}


@dataclass(frozen=True)
class ActuatorLimits:
    """Stroke, speed and power of the actuator, in its own coordinate (rad or m), and its servo.

    The actuator is a position servo (a Jrk-style motor controller with a potentiometer, or a
    valve-controlled cylinder): it follows the commanded target like a second-order system of
    `servo_bandwidth` (rad/s) and `servo_damping`, never faster than `max_velocity`. A DC motor's
    force falls linearly with speed, so its mechanical power peaks at half the no-load speed:
    taking `max_velocity` as the no-load speed and `max_power` as that peak, the stall force is
    4 * max_power / max_velocity (used by the evaluator; None means no power limit). A flow-limited
    cylinder has instead a flat `max_force` (its relief pressure's) up to its speed limit."""

    position_min: float
    position_max: float
    max_velocity: float
    max_power: float | None = None
    unit: str = "rad"
    servo_bandwidth: float | None = 2 * math.pi * 2.0
    servo_damping: float = 0.8
    max_force: float | None = None

    def __post_init__(self):
        for name in ("position_min", "position_max", "max_velocity"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise PlantError(f"actuator {name}: expected a finite number, got {value!r}")
        if not self.position_min < self.position_max:
            raise PlantError(f"actuator stroke: position_min {self.position_min} must be below "
                             f"position_max {self.position_max}")
        if not self.position_min <= 0.0 <= self.position_max:
            raise PlantError(f"actuator stroke [{self.position_min}, {self.position_max}] must contain 0, "
                             "the actuator position the linear model is taken about")
        if self.max_velocity <= 0:
            raise PlantError(f"actuator max_velocity must be > 0, got {self.max_velocity}")
        if self.max_power is not None and not (math.isfinite(self.max_power) and self.max_power > 0):
            raise PlantError(f"actuator max_power must be > 0 W (or absent), got {self.max_power}")
        if self.max_force is not None and not (math.isfinite(self.max_force) and self.max_force > 0):
            raise PlantError(f"actuator max_force must be > 0 (or absent), got {self.max_force}")
        if self.unit not in ("rad", "m"):
            raise PlantError(f"actuator unit must be 'rad' or 'm', got {self.unit!r}")
        if self.servo_bandwidth is not None and not (math.isfinite(self.servo_bandwidth)
                                                     and self.servo_bandwidth > 0):
            raise PlantError(f"actuator servo_bandwidth must be > 0 rad/s (or absent), got {self.servo_bandwidth}")
        if not 0 < self.servo_damping < 5:
            raise PlantError(f"actuator servo_damping must be in (0, 5), got {self.servo_damping}")

    @property
    def stall_force(self) -> float | None:
        if self.max_power is None:
            return None
        return 4.0 * self.max_power / self.max_velocity

    def servo(self) -> Rational:
        """Actuator position / commanded target."""
        if self.servo_bandwidth is None:
            return Rational((1.0,), (1.0,))
        w, z = self.servo_bandwidth, self.servo_damping
        return Rational((w * w,), (1.0, 2 * z * w, w * w))


@dataclass(frozen=True)
class Plant:
    """A suspension seen by the slope controller (see the module docstring).

    theta_u:   boom roll / actuator position (biproper or strictly proper, stable)
    theta_phi: boom roll / tractor frame roll, actuator held (None: unknown)
    force_u, force_phi: actuator generalized force (N or N m) / actuator position and / frame roll;
               these are usually improper (inertia: s^2 terms), relative degree at least -2
    theta_phi_with_dampers: the same machine with its passive dampers fitted, actuator held
    loop_rate: controller rate (Hz); delay: measurement + compute + transport delay (s);
    noise_std: standard deviation of the roll-to-ground measurement noise (rad), a fresh draw every
               1/measurement_rate s and held in between (the sensors ping slower than the loop runs;
               measurement_rate None: a fresh draw every loop period)
    damping_loop: (physical plant, DampingDesign) when this is the plant the slope loop sees with the
               rate damping closed inside (its plant-set variants vary the physical plant, then close it)
    rest_position: the actuator position (its own coordinate, as its driver reports it) about which
               the linear model is taken; the stroke limits above are deviations from it
    roll_range: the largest roll to ground (rad) the height sensors measure, at rest over flat ground:
               beyond it fewer than two answer a range (sim.compose.measured_roll_range; None: not
               limited)
    """

    name: str
    theta_u: Rational
    actuator: ActuatorLimits
    theta_phi: Rational | None = None
    force_u: Rational | None = None
    force_phi: Rational | None = None
    theta_phi_with_dampers: Rational | None = None
    loop_rate: float = 50.0
    delay: float = 0.05
    noise_std: float = 2e-3
    measurement_rate: float | None = None
    rest_position: float = 0.0
    roll_range: float | None = None
    source: str = ""
    notes: tuple[str, ...] = field(default=(), compare=False)
    # (the plant without it, the control.damping.DampingDesign): this plant is that one with the boom
    # gyro's rate damping closed inside (control.damping_design.damped_plant); None: the physical plant
    damping_loop: tuple[Any, Any] | None = None

    def __post_init__(self):
        if not self.name or not isinstance(self.name, str):
            raise PlantError(f"plant name must be a non-empty string, got {self.name!r}")
        if self.theta_u.relative_degree < 0:
            raise PlantError(f"plant '{self.name}': theta_u must be proper, its relative degree is "
                             f"{self.theta_u.relative_degree}")
        if len(self.theta_u.den) < 2:
            raise PlantError(f"plant '{self.name}': theta_u has no dynamics (denominator {self.theta_u.den})")
        _check_stable(self.theta_u, f"plant '{self.name}': theta_u")
        dc = self.theta_u.dc_gain()
        if not math.isfinite(dc) or dc == 0.0:
            raise PlantError(f"plant '{self.name}': theta_u must have a finite, non-zero static gain (got {dc}): "
                             "a slow active suspension sets the boom's rest angle")
        for name in ("theta_phi", "theta_phi_with_dampers"):
            tf = getattr(self, name)
            if tf is not None:
                if tf.relative_degree < 0:
                    raise PlantError(f"plant '{self.name}': {name} must be proper")
                _check_stable(tf, f"plant '{self.name}': {name}")
        for name in ("force_u", "force_phi"):
            tf = getattr(self, name)
            if tf is not None and tf.relative_degree < -2:
                raise PlantError(f"plant '{self.name}': {name} has relative degree {tf.relative_degree}; "
                                 "at least -2 expected (inertia forces)")
        if not 1.0 <= self.loop_rate <= 1000.0:
            raise PlantError(f"plant '{self.name}': loop_rate {self.loop_rate} Hz outside [1, 1000]")
        if not (math.isfinite(self.delay) and 0.0 <= self.delay <= 2.0):
            raise PlantError(f"plant '{self.name}': delay {self.delay} s outside [0, 2]")
        if not (math.isfinite(self.noise_std) and self.noise_std > 0.0):
            raise PlantError(f"plant '{self.name}': noise_std must be > 0 rad, got {self.noise_std}")
        if self.measurement_rate is not None and not (math.isfinite(self.measurement_rate)
                                                      and 0.0 < self.measurement_rate <= self.loop_rate):
            raise PlantError(f"plant '{self.name}': measurement_rate {self.measurement_rate} Hz must be in "
                             f"(0, loop_rate = {self.loop_rate}] Hz")
        if self.roll_range is not None and not (math.isfinite(self.roll_range) and self.roll_range > 0.0):
            raise PlantError(f"plant '{self.name}': roll_range must be > 0 rad (or absent), got {self.roll_range}")
        if not math.isfinite(self.rest_position):
            raise PlantError(f"plant '{self.name}': rest_position must be finite, got {self.rest_position}")

    @classmethod
    def from_coefficients(cls, name: str, num: Sequence[float], den: Sequence[float],
                          actuator: ActuatorLimits, **kwargs) -> Plant:
        """θ/u from its coefficients, e.g. eq. (18) of the paper: num=[a2, a1, a0], den=[1, b1, b0]."""
        return cls(name=name, theta_u=Rational(tuple(num), tuple(den)), actuator=actuator, **kwargs)

    @property
    def period(self) -> float:
        return 1.0 / self.loop_rate

    @property
    def delay_samples(self) -> int:
        """Loop delay in whole samples, rounded up, and at least one (the command computed from an
        estimate cannot act before the next tick's transport)."""
        return max(1, math.ceil(self.delay * self.loop_rate - 1e-9))

    @property
    def noise_hold(self) -> int:
        """Loop periods over which one measurement's noise is held (1: fresh every period)."""
        if self.measurement_rate is None:
            return 1
        return max(1, round(self.loop_rate / self.measurement_rate))

    def with_loop(self, loop_rate: float | None = None, delay: float | None = None,
                  noise_std: float | None = None) -> Plant:
        changes: dict[str, Any] = {}
        if loop_rate is not None:
            changes["loop_rate"] = float(loop_rate)
            if self.measurement_rate is not None and self.measurement_rate > float(loop_rate):
                changes["measurement_rate"] = float(loop_rate)
        if delay is not None:
            changes["delay"] = float(delay)
        if noise_std is not None:
            changes["noise_std"] = float(noise_std)
        return replace(self, **changes)

    def resonance(self) -> tuple[float, float]:
        """(natural frequency rad/s, damping ratio) of the slowest oscillatory pole pair of θ/u."""
        poles = self.theta_u.poles()
        oscillatory = [p for p in poles if p.imag > 1e-9]
        if not oscillatory:
            p = min(poles, key=abs)
            return float(abs(p)), 1.0
        p = min(oscillatory, key=abs)
        return float(abs(p)), float(-p.real / abs(p))

    @property
    def physical(self) -> Plant:
        """The plant without the rate damping closed inside (itself when there is none)."""
        return self.damping_loop[0] if self.damping_loop is not None else self

    def actuated(self) -> Rational:
        """Boom roll / commanded actuator target: θ/u times the servo."""
        return self.theta_u * self.actuator.servo()

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "name": self.name,
            "theta_u": self.theta_u.as_dict(),
            "actuator": {
                "position_min": self.actuator.position_min, "position_max": self.actuator.position_max,
                "max_velocity": self.actuator.max_velocity, "max_power": self.actuator.max_power,
                "unit": self.actuator.unit, "servo_bandwidth": self.actuator.servo_bandwidth,
                "servo_damping": self.actuator.servo_damping, "max_force": self.actuator.max_force,
            },
            "loop_rate": self.loop_rate, "delay": self.delay, "noise_std": self.noise_std,
            "measurement_rate": self.measurement_rate, "rest_position": self.rest_position,
            "roll_range": self.roll_range,
            "source": self.source,
        }
        for name in ("theta_phi", "force_u", "force_phi", "theta_phi_with_dampers"):
            tf = getattr(self, name)
            if tf is not None:
                out[name] = tf.as_dict()
        return out


def _check_stable(tf: Rational, what: str) -> None:
    poles = tf.poles()
    scale = max(1.0, float(np.max(np.abs(poles)))) if poles.size else 1.0
    if poles.size and np.max(poles.real) > 1e-9 * scale:
        raise PlantError(f"{what} has unstable poles {np.round(poles, 6).tolist()}; a passive suspension "
                         "is stable: check the model's signs")


# ---------------------------------------------------------------------------------------------
# From a preset through the suspension models: `boom_slope.models.Suspension`'s linearisation and
# its actuator capability, in the actuator's deviation from rest (the linear model's coordinate).

def _rational_or_none(tf) -> Rational | None:
    """None for a transfer function that is absent or identically zero (e.g. an undamped θ/φ)."""
    if tf is None or not any(float(c) != 0.0 for c in np.ravel(tf.num[0][0])):
        return None
    return Rational.from_tf(tf)


def actuator_limits_from_capability(capability, rest: float = 0.0) -> ActuatorLimits:
    """`boom_slope.models.ActuatorCapability` -> ActuatorLimits about `rest`. A DC motor's limit is
    its torque-speed line (max_velocity its no-load speed, max_power its peak); a flow-limited
    cylinder has only its speed limit."""
    motor = capability.kind == "dc_motor_pulley"
    return ActuatorLimits(position_min=capability.position_min - rest, position_max=capability.position_max - rest,
                          max_velocity=capability.no_load_speed, max_power=capability.peak_power if motor else None,
                          unit=capability.unit, max_force=None if motor else capability.stall_force)


def frame_roll_paths(linear, roll_axis_depth: float) -> tuple[Rational | None, Rational | None]:
    """θ/φ and (F - F0)/φ of a `boom_slope.models.LinearModel` for a frame that rolls about an axis
    `roll_axis_depth` below its reference point (a tractor on its tyres rolls about the ground: the
    frame's height). The reference point then moves sideways, y = -h φ, so a_y = -h φ'' and

        θ/φ|ground = θ/φ - h s² θ/a_y,     F/φ|ground = F/φ - h s² F/a_y,

    with F/a_y = (F's θ polynomial · θ/a_y's numerator + m p_u,y · den) / den. This is what the
    simulator's frame does in every scenario (field, shaker table, slant); the boom on a frame rolling
    about its own reference point (h = 0) sees θ/φ alone."""
    h = float(roll_axis_depth)
    den = np.asarray(linear.den, float)
    num_phi = np.asarray(linear.num_phi, float)
    ay = float(linear.num_ay)
    num_theta = np.polysub(num_phi, h * np.array([ay, 0.0, 0.0]))
    force_theta = np.asarray(linear.force_theta, float)
    force_phi = np.polyadd(np.polymul(force_theta, num_phi),
                           np.polymul(np.asarray(linear.force_phi_direct, float), den))
    force_ay = np.polyadd(force_theta * ay, float(linear.force_accel[0]) * den)
    force_num = np.polysub(force_phi, h * np.polymul([1.0, 0.0, 0.0], force_ay))

    def rational(num) -> Rational | None:  # None: identically zero (a pendulum on its pivot, h = 0)
        num = np.asarray(num, float)
        return Rational(tuple(num), tuple(den)) if np.any(num != 0.0) else None

    return rational(num_theta), rational(force_num)


def plant_from_suspension(suspension, roll_axis_depth: float | None = None, **kwargs) -> Plant:
    """A `boom_slope.models.Suspension` as a Plant (deviation coordinates about its rest). The frame
    rolls about the ground (`roll_axis_depth` below the frame's reference point; default the frame's
    height, see `frame_roll_paths`). Other Plant fields (loop_rate, delay, noise_std, ...) as keywords."""
    try:
        linear = suspension.linearize()
        actuator = actuator_limits_from_capability(suspension.actuator_capability, suspension.rest_u)
        depth = float(suspension.params["frame_height"] if roll_axis_depth is None else roll_axis_depth)
        theta_phi, force_phi = frame_roll_paths(linear, depth)
    except PlantError:
        raise
    except Exception as exc:
        raise PlantError(f"{suspension.name}: the suspension model failed: {exc}") from exc
    servo = {k: kwargs.pop(k) for k in ("servo_bandwidth", "servo_damping") if k in kwargs}
    if servo:
        actuator = replace(actuator, **servo)
    kwargs.setdefault("name", suspension.name)
    kwargs.setdefault("source", f"suspension model {suspension.name}")
    kwargs.setdefault("rest_position", float(suspension.rest_u))
    return Plant(theta_u=Rational.from_tf(linear.theta_u), actuator=actuator, theta_phi=theta_phi,
                 force_u=_rational_or_none(linear.force_u), force_phi=force_phi, **kwargs)
