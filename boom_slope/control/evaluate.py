"""Closed-loop evaluation of a design on the linear plant with the actuator's real limits.

The scenario of the paper's Fig. 11: the machine drives onto a slope, so the tractor frame and the
field under the boom both roll by the same angle (a cosine ramp of `ramp_time`, since a tractor does
not tip instantly); the boom should end parallel to the field. `LinearPlantEvaluator` runs the
runtime `SlopeController` itself at the loop rate against the linear suspension, with the actuator
a position servo limited in stroke, speed and force: a DC motor whose force falls linearly with speed
(stall force 4 P/v0), so that its mechanical power never exceeds the rated P. The measurement is
delayed by the plant's loop delay and carries its noise (seeded).

Any object with the same `slanted_step` method can stand in for it (the in-process simulator of the
`sim` package, when it lands): the benchmark takes the evaluator as an argument.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from scipy import linalg, signal

from boom_slope.control.plant import Plant, Rational
from boom_slope.control.runtime import (
    COMMAND_HOLD,
    MODE_AUTO,
    ControllerSettings,
    IncrementFilter,
    RollEstimate,
    SlopeController,
)


@dataclass(frozen=True)
class SlantedStep:
    """Frame roll and field slope both go from 0 to `amplitude` (rad) along a cosine ramp."""

    amplitude: float = math.radians(5.0)
    ramp_time: float = 1.0
    tolerance: float = math.radians(0.5)

    def angle(self, t):
        t = np.asarray(t, float)
        x = np.clip(t / self.ramp_time, 0.0, 1.0)
        return self.amplitude * 0.5 * (1.0 - np.cos(np.pi * x))

    def rate(self, t):
        t = np.asarray(t, float)
        inside = (t > 0) & (t < self.ramp_time)
        return np.where(inside, self.amplitude * 0.5 * np.pi / self.ramp_time * np.sin(np.pi * t / self.ramp_time),
                        0.0)

    def acceleration(self, t):
        t = np.asarray(t, float)
        inside = (t > 0) & (t < self.ramp_time)
        return np.where(inside, self.amplitude * 0.5 * (np.pi / self.ramp_time) ** 2
                        * np.cos(np.pi * t / self.ramp_time), 0.0)


def default_horizon(plant: Plant) -> float:
    """Long enough for a lightly damped suspension to show what it does: 12 resonance periods, >= 20 s."""
    wn, _ = plant.resonance()
    return max(20.0, 12.0 * 2.0 * math.pi / wn)


@dataclass(frozen=True)
class StepMetrics:
    settling_time: float     # s, to within the tolerance of the slope for good (inf: never)
    overshoot: float         # fraction of the step the boom swings past its final angle
    peak_power: float        # W, peak mechanical actuator power (nan: no force model)
    peak_velocity: float     # actuator units / s
    peak_excursion: float    # actuator units, largest |u|
    final_error: float       # rad, roll to ground at the end of the horizon

    def as_dict(self) -> dict[str, float]:
        return {k: float(getattr(self, k)) for k in self.__dataclass_fields__}


@dataclass
class StepResponse:
    t: np.ndarray
    theta: np.ndarray
    slope: np.ndarray
    roll_to_ground: np.ndarray
    actuator_position: np.ndarray
    actuator_velocity: np.ndarray
    power: np.ndarray | None
    metrics: StepMetrics
    label: str = ""
    extra: dict = field(default_factory=dict)


def step_metrics(t: np.ndarray, theta: np.ndarray, slope: np.ndarray, scenario: SlantedStep,
                 theta_final: float, actuator_position: np.ndarray, actuator_velocity: np.ndarray,
                 power: np.ndarray | None, peak_power: float | None = None) -> StepMetrics:
    error = theta - slope
    outside = np.flatnonzero(np.abs(error) > scenario.tolerance)
    if outside.size == 0:
        settling = 0.0
    elif outside[-1] == len(t) - 1:
        settling = math.inf
    else:
        settling = float(t[outside[-1] + 1])
    sign = 1.0 if scenario.amplitude >= 0 else -1.0
    overshoot = max(0.0, float(np.max(sign * theta) - sign * theta_final) / abs(scenario.amplitude))
    if peak_power is None:
        peak_power = float(np.max(np.abs(power))) if power is not None and power.size else math.nan
    return StepMetrics(settling_time=settling, overshoot=overshoot, peak_power=peak_power,
                       peak_velocity=float(np.max(np.abs(actuator_velocity))),
                       peak_excursion=float(np.max(np.abs(actuator_position))),
                       final_error=float(error[-1]))


class Evaluator(Protocol):
    name: str

    def slanted_step(self, plant: Plant, design: IncrementFilter | None, settings: ControllerSettings | None,
                     scenario: SlantedStep, horizon: float, *, dampers: bool = False) -> StepResponse: ...


def frame_roll_force(plant: Plant, scenario: SlantedStep, t: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """The actuator's force from the frame's roll φ(t) of `scenario` alone (F/φ · φ: its improper part
    from φ'', φ', φ, the rest simulated), zero without a force model."""
    if plant.force_phi is None:
        return np.zeros_like(t)
    poly, rest = split_improper(plant.force_phi)
    force = poly[0] * scenario.acceleration(t) + poly[1] * scenario.rate(t) + poly[2] * phi
    if rest is not None:
        force = force + _lsim(rest, t, phi)
    return force


def split_improper(tf: Rational) -> tuple[np.ndarray, Rational | None]:
    """tf = c2 s^2 + c1 s + c0 + R(s), R strictly proper: returns ([c2, c1, c0], R or None)."""
    quotient, remainder = np.polydiv(np.asarray(tf.num, float), np.asarray(tf.den, float))
    poly = np.zeros(3)
    q = np.atleast_1d(quotient)[-3:]
    poly[3 - len(q):] = q
    # the remainder's degree is below the denominator's: np.polydiv can leave rounding residue in the
    # leading places (e.g. -3e-8 against a 1.7e8 numerator), which would make R look improper
    remainder = np.atleast_1d(remainder)[-(len(tf.den) - 1):] if len(tf.den) > 1 else np.zeros(1)
    if np.all(np.abs(remainder) <= 1e-12 * max(1.0, float(np.max(np.abs(tf.num))))):
        return poly, None
    return poly, Rational(tuple(remainder), tf.den)


def _ss(tf: Rational):
    a, b, c, d = signal.tf2ss(np.asarray(tf.num, float), np.asarray(tf.den, float))
    return a, b, c, d


def _lsim(tf: Rational, t: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Response of a proper continuous system, from rest, to u sampled on the uniform grid t and taken
    linear in between (first-order hold: exact for such an input), at the grid points."""
    from boom_slope.control.lti import DiscreteSS

    a, b, c, d = _ss(tf)
    if a.shape[0] == 0:
        return d[0, 0] * np.asarray(u, float)
    h = float(t[1] - t[0])
    ad, bd, cd, dd, _ = signal.cont2discrete((a, b, c, d), h, method="foh")
    return DiscreteSS(ad, bd, cd, dd, h).simulate(np.asarray(u, float))[:, 0]


def passive_response(plant: Plant, scenario: SlantedStep, horizon: float, *, dampers: bool = False,
                     dt: float = 0.01) -> StepResponse:
    """The suspension alone (actuator held at 0): θ = θ/φ · φ."""
    tf = plant.theta_phi_with_dampers if dampers else plant.theta_phi
    if tf is None:
        raise ValueError(f"plant '{plant.name}' has no {'damped ' if dampers else ''}frame-roll model (theta_phi)")
    t = np.arange(0.0, horizon + dt / 2, dt)
    phi = scenario.angle(t)
    theta = _lsim(tf, t, phi)
    zeros = np.zeros_like(t)
    final = tf.dc_gain() * scenario.amplitude
    metrics = step_metrics(t, theta, phi, scenario, final, zeros, zeros, zeros, peak_power=0.0)
    return StepResponse(t, theta, phi, theta - phi, zeros, zeros, zeros, metrics,
                        label="passive with dampers" if dampers else "passive")


class LinearPlantEvaluator:
    """The runtime controller against the linear plant with stroke, speed and power limits.

    `limits=False` leaves the actuator an ideal linear servo (for checking against linear theory);
    `noise=False` drops the measurement noise."""

    name = "linear plant with actuator limits"

    def __init__(self, substeps: int = 4, seed: int = 0, noise: bool = True, limits: bool = True,
                 controller_factory=SlopeController):
        self.substeps = int(substeps)
        self.seed = seed
        self.noise = noise
        self.limits = limits
        self.controller_factory = controller_factory  # (design, settings, mode) -> an object with .step

    def slanted_step(self, plant: Plant, design: IncrementFilter | None, settings: ControllerSettings | None,
                     scenario: SlantedStep, horizon: float, *, dampers: bool = False) -> StepResponse:
        if design is None:
            return passive_response(plant, scenario, horizon, dampers=dampers)
        if abs(design.loop_rate - plant.loop_rate) > 1e-9:
            raise ValueError(f"design runs at {design.loop_rate} Hz, the plant's loop at {plant.loop_rate} Hz")
        act = plant.actuator
        if settings is None:
            settings = ControllerSettings(act.position_min, act.position_max, act.max_velocity)
        rng = np.random.default_rng(self.seed)
        T = plant.period
        h = T / self.substeps
        steps = round(horizon / T)
        t_fine = np.arange(steps * self.substeps + 1) * h
        phi = scenario.angle(t_fine)
        # What frame roll does with the actuator held (θ) and to the actuator's force, precomputed.
        # (without a frame-roll model, e.g. an identified θ/u alone, the boom is taken not to feel it)
        theta_phi = _lsim(plant.theta_phi, t_fine, phi) if plant.theta_phi is not None else np.zeros_like(t_fine)
        force_phi = frame_roll_force(plant, scenario, t_fine, phi)

        # Simulated state X = [u, u', x_P, x_R] driven by the actuator's acceleration a.
        ap, bp, cp, dp = _ss(plant.theta_u)
        has_force = plant.force_u is not None
        if has_force:
            fpoly, frest = split_improper(plant.force_u)
        else:
            fpoly, frest = np.zeros(3), None
        if frest is not None:
            ar, br, cr, dr = _ss(frest)
        else:
            ar, br, cr, dr = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.zeros((1, 1))
        npl, nr = ap.shape[0], ar.shape[0]
        n = 2 + npl + nr
        A = np.zeros((n, n))
        B = np.zeros((n, 1))
        A[0, 1] = 1.0
        B[1, 0] = 1.0
        A[2:2 + npl, 2:2 + npl] = ap
        A[2:2 + npl, 0] = bp[:, 0]
        A[2 + npl:, 2 + npl:] = ar
        A[2 + npl:, 0] = br[:, 0]
        M = np.zeros((n + 1, n + 1))
        M[:n, :n] = A * h
        M[:n, n:] = B * h
        E = linalg.expm(M)
        Phi, Gam = E[:n, :n], E[:n, n]
        c_theta = np.zeros(n)
        c_theta[0] = dp[0, 0]
        c_theta[2:2 + npl] = cp[0]
        c_force = np.zeros(n)
        c_force[0] = fpoly[2] + (dr[0, 0] if nr else 0.0)
        c_force[1] = fpoly[1]
        c_force[2 + npl:] = cr[0] if nr else []
        c2 = fpoly[0]
        # servo and motor envelope
        ws = act.servo_bandwidth if act.servo_bandwidth is not None else 2 * math.pi * plant.loop_rate / 4
        zs = act.servo_damping
        v0 = act.max_velocity
        stall = act.stall_force if (self.limits and has_force) else None

        controller = self.controller_factory(design, settings, mode=MODE_AUTO)
        delay = plant.delay_samples
        hold = plant.noise_hold
        noise = 0.0
        # the measurement reaches the controller `delay` periods late; before t = 0 all was at rest
        pending: deque[tuple[float, float]] = deque((-(delay - i) * T, 0.0) for i in range(delay))
        X = np.zeros(n)
        hold_target: float | None = None
        command = None
        rec_t = np.empty(steps + 1)
        rec_theta = np.empty(steps + 1)
        rec_u = np.empty(steps + 1)
        rec_v = np.empty(steps + 1)
        rec_p = np.empty(steps + 1)
        peak_power = 0.0
        worst_force = 0.0  # largest force / what the motor has at that speed
        k_fine = 0
        for k in range(steps + 1):
            t = k * T
            theta = float(c_theta @ X) + theta_phi[k_fine]
            r_true = theta - float(phi[k_fine])
            if k % hold == 0:  # a fresh measurement (the sensors ping slower than the loop runs)
                noise = rng.normal(0.0, plant.noise_std) if self.noise else 0.0
            pending.append((t, r_true + noise))
            stamp, measured = pending.popleft()
            estimate = RollEstimate(stamp=stamp, roll_to_ground=measured, valid=True)
            command = controller.step(t, estimate, float(X[0]))
            if command.mode == COMMAND_HOLD:
                if hold_target is None:
                    hold_target = float(X[0])
                target, vlim = hold_target, v0
            else:
                hold_target = None
                target = command.position
                vlim = min(v0, command.max_velocity) if self.limits else math.inf
            rec_t[k], rec_theta[k], rec_u[k], rec_v[k] = t, theta, X[0], X[1]
            rec_p[k] = 0.0
            if k == steps:
                break
            for _ in range(self.substeps):
                u, v = X[0], X[1]
                a = ws * ws * (target - u) - 2.0 * zs * ws * v
                lo, hi = -math.inf, math.inf
                if math.isfinite(vlim):
                    lo, hi = (-vlim - v) / h, (vlim - v) / h
                if stall is not None and c2 != 0.0:
                    f0 = float(c_force @ X) + force_phi[k_fine]
                    fmin, fmax = stall * (-1.0 - v / v0), stall * (1.0 - v / v0)
                    alo, ahi = sorted(((fmin - f0) / c2, (fmax - f0) / c2))
                    if alo > hi or ahi < lo:  # the motor cannot do what the speed limit asks: physics wins
                        lo, hi = alo, ahi
                    else:
                        lo, hi = max(lo, alo), min(hi, ahi)
                a = min(max(a, lo), hi)
                if has_force:
                    f = float(c_force @ X) + c2 * a + force_phi[k_fine]
                    peak_power = max(peak_power, abs(f * v))
                    rec_p[k] = f * v
                    if stall is not None:
                        available = stall * (1.0 - abs(v) / v0 if f * v >= 0 else 1.0 + abs(v) / v0)
                        worst_force = max(worst_force, abs(f) / available if available > 0 else math.inf)
                X = Phi @ X + Gam * a
                if self.limits and not act.position_min <= X[0] <= act.position_max:
                    X[0] = min(max(X[0], act.position_min), act.position_max)
                    X[1] = 0.0  # end stop
                k_fine += 1
        slope = scenario.angle(rec_t)
        power = rec_p if has_force else None
        metrics = step_metrics(rec_t, rec_theta, slope, scenario, scenario.amplitude, rec_u, rec_v, power,
                               peak_power=peak_power if has_force else math.nan)
        return StepResponse(rec_t, rec_theta, slope, rec_theta - slope, rec_u, rec_v, power, metrics,
                            label=design.name, extra={"force_envelope_ratio": worst_force if stall else math.nan})
