"""Controller design for a slow active suspension: the paper's root-locus lead design and an LQG
design beside it, both under the same actuator limits and requirements, analysed the same way, and
measured (on the machine's simulator when there is one) to pick the default.

Structure (both designs). The loop must have zero steady-state slope error, so it needs an
integrator. The paper's velocity-commanded DC motor had one of its own; our actuator driver takes
position targets (a Jrk-style position servo), so the integrator is in the controller, at the very
end: the controller computes a position increment per period and accumulates it into the target.
That is the same loop the paper had, and it makes anti-windup exact (clip the increment to the
speed, the target to the stroke; see boom_slope.control.runtime). D(z) = K(z) / (1 - z^-1).

Requirements (`DesignOptions`, checked by `Analyzer.refusal`; a refused candidate is tallied by the
requirement that bound it, and a design that none meets says so):
- stable loop and a stable increment filter (anti-windup), every closed-loop pole at least as damped
  as the passive suspension, gain and phase margins of the sampled loop with its delay;
- the design step (frame and field roll together, `DesignOptions.scenario`, at most `stroke_use` of
  what the stroke can reach) inside the actuator's stroke, speed and force-speed line;
- sensor noise (the plant's noise_std, held between the sensors' pings) moves the actuator by at most
  `noise_travel_per_minute` times the design step's actuator change per minute: no chatter;
- from `above_resonance` times the resonance up the passive suspension filters: a ground tilt there
  moves the actuator at most `tilt_follow` times what following it at standstill would, and the
  loop's sensitivity |S| stays within `sensitivity_allowance`: the tractor-roll transmissibility on a
  flat field (S θ/φ) and the roll to ground on the shaker (S (θ/φ - 1)) no worse than the passive
  suspension's.

Paper-style design (section 4, eq. 18). C(s) = k (s² + 2ζc ωc s + ωc²) / (s (s + p)) · ωf / (s + ωf):
eq. (18)'s second-order structure with one pole at the origin (the integrator) and the other a lead
pole, plus the first-order low-pass against sensor noise. The integrator alone pushes the lightly
damped suspension poles into the right half-plane (their departure angle is 90° + the controller's
phase at resonance, so the controller must lead there by more than 90°); the zero pair below the
resonance and the pole above it attract the locus into the left half-plane. Poles, zeros and gain are
chosen by search for the best damping of the dominant closed-loop poles that meets the requirements;
among the nearly best damped, the quickest. Discretised by Tustin prewarped at the resonance.

LQG design. A discrete LQ regulator with a steady-state Kalman filter (current-estimator form) on the
sampled plant (servo included) in incremental form, augmented with the loop delay, so the delay is
designed for rather than approximated, and with a second-order roll-off on its output inside the
design model, so that the controller stops acting above the resonance and its lag is designed for.
The weights, decay rates and roll-off are searched; the candidates that meet the requirements and
settle the linear design step soonest are run with the actuator's limits and the quickest is chosen.

Dominant closed-loop poles: those below the noise bandwidth (what is faster is filtering, not boom
motion). Margins are those of the sampled loop with its delay.
"""
from __future__ import annotations

import itertools
import math
import re
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy import linalg

from boom_slope.control.evaluate import SlantedStep, StepMetrics, default_horizon, step_metrics
from boom_slope.control.lti import (
    LOOP_FORCE,
    LOOP_POSITION,
    LOOP_ROLL,
    LOOP_TARGET,
    LOOP_VELOCITY,
    OUT_THETA,
    DiscreteSS,
    Margins,
    SampledPlant,
    closed_loop,
    damping,
    loop_response,
    margins,
    sample_plant,
    series,
    sos_from_ss,
    ss_from_zinv,
    trim_zinv,
    tustin,
    tustin_factor,
    with_accumulator,
    z_to_s,
)
from boom_slope.control.plant import Plant, Rational
from boom_slope.control.runtime import IncrementFilter


class DesignError(ValueError):
    """No design meets the requirements; the message says which requirement bound."""


@dataclass(frozen=True)
class DesignOptions:
    scenario: SlantedStep = field(default_factory=SlantedStep)  # the design step (and the benchmark's)
    small_signal_amplitude: float = math.radians(1.0)  # the LQG stays inside the envelope up to this step
    paper_envelope_amplitude: float | None = None      # the paper-style design does up to this; None: the step
    stroke_use: float = 0.9                   # the design step needs at most this share of the stroke
    noise_bandwidth: float | None = None      # rad/s; None: 4x the suspension's resonance
    noise_travel_per_minute: float = 1.0      # sensor noise moves the actuator <= this x the step's change a minute
    above_resonance: float = 2.0              # from this x the resonance up, the passive suspension filters:
    tilt_follow: float = 1.0                  # actuator motion per ground tilt <= this x following it at rest
    sensitivity_allowance: float = 1.1        # |S|: transmissibility <= this x the passive suspension's
    min_gain_margin_db: float = 6.0
    min_phase_margin_deg: float = 30.0
    min_damping_all: float | None = None      # no closed-loop pole worse damped; None: the suspension's own
    target_damping: float = 0.42              # dominant damping the LQG design must reach
    finalists: int = 4                        # LQG candidates measured on the design step with limits
    horizon: float | None = None              # s; None: default_horizon(plant)
    feedforward: bool = True                  # design the frame-roll feedforward (needs theta_phi)
    # floors every gated variant of the plant set (resonance +-15 %, damping x0.5/x2, delay +50 %) must
    # hold: by default the node's own refusal floors (min_gain_margin_db, min_phase_margin_deg), so a
    # running node never refuses its design on a plant 15 % off; the nominal plant holds the ones above.
    # 6 dB over +-15 % costs the LQG its target damping (the lab plant's candidates keep 4.9-5.8 dB at -15 %)
    robust: bool = True                       # refuse (or back off) what fails a gated variant's floors
    robust_gain_margin_db: float = 3.0
    robust_phase_margin_deg: float = 20.0

    def bandwidth(self, plant: Plant) -> float:
        if self.noise_bandwidth is not None:
            return float(self.noise_bandwidth)
        return 4.0 * plant.resonance()[0]

    def damping_floor(self, plant: Plant) -> float:
        if self.min_damping_all is not None:
            return float(self.min_damping_all)
        return min(plant.resonance()[1], 0.3)

    def design_step(self, plant: Plant) -> tuple[SlantedStep, str]:
        """The design step: `scenario`, made smaller where the stroke cannot reach it or the sensors
        cannot see it (`stroke_use` of the slope the stroke reaches, of the roll to ground the sensors
        measure: right after the ramp the boom is that far from the ground), and why (empty when it is
        as asked)."""
        step = self.scenario
        asked = abs(step.amplitude)
        limits = []
        change = step_actuator_change(plant, step.amplitude)
        act = plant.actuator
        end = act.position_max if change > 0 else act.position_min
        if change != 0.0 and end != 0.0:
            limits.append((abs(end / change) * asked, "the stroke reaches a {:.2f}° slope"))
        if plant.roll_range is not None:
            # before the loop can act the boom is as far from the ground as the passive one
            swing = passive_swing(plant, step)
            limits.append((plant.roll_range / swing, "the sensors measure {:.2f}° of slope (the "
                           f"passive boom swings {swing:.2f}x the step from the ground before the loop acts; "
                           "beyond, one sensor is inside its minimum range)"))
        if not limits:
            return step, ""
        reach, why = min(limits)
        if self.stroke_use * reach >= asked:
            return step, ""
        smaller = replace(step, amplitude=math.copysign(self.stroke_use * reach, step.amplitude))
        return smaller, (why.format(math.degrees(reach)) + f": the design step is "
                         f"{math.degrees(abs(smaller.amplitude)):.2f}° instead of {math.degrees(asked):.2f}°")


def passive_swing(plant: Plant, step: SlantedStep) -> float:
    """Largest roll to ground of the passive suspension over the step's amplitude, within the ramp and
    a quarter of the resonance's period after it (the time the loop needs to act)."""
    from boom_slope.control.evaluate import _lsim

    wp, _ = plant.resonance()
    t = np.linspace(0.0, step.ramp_time + 0.5 * math.pi / wp, 400)
    phi = step.angle(t) / step.amplitude
    theta = _lsim(plant.theta_phi, t, phi) if plant.theta_phi is not None else np.zeros_like(t)
    return max(1.0, float(np.max(np.abs(theta - phi))))


def passive_settling_time(plant: Plant, step: SlantedStep) -> float:
    """The time the passive suspension's resonance takes to decay from the design step to its
    tolerance, ln(|amplitude| / tolerance) / (ζ ω) of θ/u's slowest oscillatory pole pair (inf when it is
    undamped): a controller that brings the boom to the ground slower than that does nothing useful."""
    wp, zp = plant.resonance()
    ratio = abs(step.amplitude) / step.tolerance
    if ratio <= 1.0:
        return 0.0
    return math.log(ratio) / (zp * wp) if zp * wp > 0 else math.inf


def step_actuator_change(plant: Plant, amplitude: float) -> float:
    """The actuator change (deviation from rest) that puts the boom parallel to a slope of `amplitude`
    on which the frame stands: θ/u(0) u = (1 - θ/φ(0)) amplitude."""
    phi0 = plant.theta_phi.dc_gain() if plant.theta_phi is not None else 0.0
    return (1.0 - phi0) * amplitude / plant.theta_u.dc_gain()


@dataclass(frozen=True)
class ControllerDesign:
    """A designed controller: the increment filter K(z) (error in rad -> target increment per period)
    as state space (for analysis) and as second-order sections (what the runtime runs)."""

    name: str
    kind: str                                  # "paper_lead" or "lqg"
    plant: Plant
    increment: DiscreteSS = field(compare=False)
    sos: np.ndarray | None = field(default=None, compare=False)   # None: from `increment` when first needed
    continuous: Rational | None = None         # C(s), the integrator included (paper_lead)
    prewarp: float | None = None
    parameters: dict[str, Any] = field(default_factory=dict, compare=False)
    feedforward: Any = field(default=None, compare=False)  # FeedforwardDesign (frame roll), None: feedback only

    @property
    def loop_rate(self) -> float:
        return self.plant.loop_rate

    def controller(self, gain: float = 1.0) -> DiscreteSS:
        """D(z) = gain K(z) / (1 - z^-1): error -> actuator target."""
        d = with_accumulator(self.increment)
        return DiscreteSS(d.A, d.B, gain * d.C, gain * d.D, d.period)

    def sections(self) -> np.ndarray:
        if self.sos is None:
            object.__setattr__(self, "sos", sos_from_ss(self.increment))
        return self.sos

    def increment_filter(self) -> IncrementFilter:
        return IncrementFilter(self.name, self.loop_rate, tuple(tuple(float(c) for c in row) for row in self.sections()))

    def scaled(self, gain: float, name: str | None = None) -> ControllerDesign:
        inc = self.increment
        cont = None
        if self.continuous is not None:
            cont = Rational(tuple(gain * np.asarray(self.continuous.num)), self.continuous.den)
        sos = np.array(self.sections(), float)
        sos[0, :3] *= gain
        return replace(self, name=name or self.name, continuous=cont, sos=sos,
                       increment=DiscreteSS(inc.A, inc.B, gain * inc.C, gain * inc.D, inc.period))


def _design_from_increment(name: str, kind: str, plant: Plant, increment: DiscreteSS, **kwargs) -> ControllerDesign:
    return ControllerDesign(name=name, kind=kind, plant=plant, increment=increment, **kwargs)


def integral_gain(design: ControllerDesign) -> float:
    """K(1)/T: the integral gain (actuator units per second per rad of error)."""
    return float(np.real(design.increment.freqresp(np.array([0.0]))[0])) / design.plant.period


# ---------------------------------------------------------------------------------------------
# Analysis

@dataclass(frozen=True)
class LoopAnalysis:
    poles_z: np.ndarray
    poles_s: np.ndarray
    damping: np.ndarray
    dominant_damping: float
    min_damping: float
    slowest_decay: float           # 1/s, smallest -Re(s) of the closed-loop poles
    stable: bool
    increment_stable: bool
    margins: Margins | None
    noise_velocity_rms: float      # actuator units/s from the measurement noise alone
    linear_step: StepMetrics | None
    speed_ratio: float             # peak |u'| / max_velocity on the design step (linear)
    stroke_ratio: float            # peak excursion / stroke on the design step
    envelope_ratio: float          # peak force / what the motor gives at that speed (nan: no model)
    noise_travel_ratio: float = math.nan   # noise-driven travel a minute / the design step's actuator change
    tilt_follow_ratio: float = math.nan    # above resonance: actuator motion per ground tilt / following at rest
    sensitivity_above: float = math.nan    # above resonance: max |S|, transmissibility / the passive one

    def as_dict(self) -> dict[str, Any]:
        m = self.margins
        out = {
            "stable": self.stable,
            "dominant_damping": self.dominant_damping,
            "min_damping": self.min_damping,
            "slowest_decay_per_s": self.slowest_decay,
            "closed_loop_poles": [
                {"re": float(p.real), "im": float(p.imag), "damping": float(z),
                 "natural_frequency_hz": float(abs(p) / (2 * math.pi))}
                for p, z in sorted(zip(self.poles_s, self.damping), key=lambda x: abs(x[0]))
                if np.isfinite(p.real) and p.imag >= 0
            ],
            "noise_velocity_rms": self.noise_velocity_rms,
            "noise_travel_per_minute_over_step_change": self.noise_travel_ratio,
            "speed_ratio": self.speed_ratio, "stroke_ratio": self.stroke_ratio,
            "envelope_ratio": self.envelope_ratio,
            "above_resonance_tilt_follow_ratio": self.tilt_follow_ratio,
            "above_resonance_sensitivity": self.sensitivity_above,
        }
        if m is not None:
            out.update({
                "gain_margin_db": m.gain_margin_db, "gain_margin_low_db": m.gain_margin_low_db,
                "phase_margin_deg": m.phase_margin_deg, "crossover_hz": m.crossover / (2 * math.pi),
                "delay_margin_s": m.delay_margin, "sensitivity_peak_db": m.sensitivity_peak_db,
                "sensitivity_peak_hz": m.sensitivity_peak_frequency / (2 * math.pi),
            })
        if self.linear_step is not None:
            out["linear_step"] = self.linear_step.as_dict()
        return out


def _dominant(poles_s: np.ndarray, zeta: np.ndarray, bandwidth: float) -> tuple[float, float, float]:
    finite = np.isfinite(poles_s.real)
    if not np.any(finite):
        return 1.0, 1.0, math.inf
    ps, zs = poles_s[finite], zeta[finite]
    slow = np.abs(ps) <= bandwidth
    dominant = float(np.min(zs[slow])) if np.any(slow) else float(np.min(zs))
    return dominant, float(np.min(zs)), float(np.min(-ps.real))


@dataclass(frozen=True)
class _Scenario:
    """The design step sampled at the loop rate: the output disturbance and frame-roll force."""

    t: np.ndarray
    slope: np.ndarray
    disturbance: np.ndarray      # (θ/φ · φ - σ)(t_k): roll to ground with the actuator held
    force: np.ndarray            # F/φ · φ (t_k)


def _sample_scenario(plant: Plant, scenario: SlantedStep, horizon: float) -> _Scenario:
    from boom_slope.control.evaluate import _lsim, split_improper

    T = plant.period
    t = np.arange(round(horizon / T) + 1) * T
    phi = scenario.angle(t)
    theta_phi = _lsim(plant.theta_phi, t, phi) if plant.theta_phi is not None else np.zeros_like(t)
    force = np.zeros_like(t)
    if plant.force_phi is not None:
        poly, rest = split_improper(plant.force_phi)
        force = poly[0] * scenario.acceleration(t) + poly[1] * scenario.rate(t) + poly[2] * phi
        if rest is not None:
            force = force + _lsim(rest, t, phi)
    return _Scenario(t, phi, theta_phi - phi, force)


MINUTE = 60.0
MEAN_ABS_OVER_RMS = math.sqrt(2.0 / math.pi)  # E|x| / RMS of a zero-mean Gaussian


class Analyzer:
    """Analyses candidate controllers for one plant (the sampled plant, the design step and the
    frequency grids computed once)."""

    def __init__(self, plant: Plant, options: DesignOptions):
        self.plant = plant
        self.options = options
        self.sampled: SampledPlant = sample_plant(plant)
        self.bandwidth = options.bandwidth(plant)
        self.horizon = options.horizon or default_horizon(plant)
        self.step, self.step_bound = options.design_step(plant)
        self.scenario = _sample_scenario(plant, self.step, self.horizon)
        self.step_change = abs(step_actuator_change(plant, self.step.amplitude))
        # sensor noise may move the actuator by this much RMS speed (the travel budget as a speed)
        self.noise_budget = (options.noise_travel_per_minute * self.step_change / MINUTE / MEAN_ABS_OVER_RMS)
        wp, _ = plant.resonance()
        top = 0.5 * math.pi / plant.period
        lo = options.above_resonance * wp
        self.omega_above = np.geomspace(lo, top, 160) if lo < top else np.array([])
        self.servo_above = np.abs(plant.actuator.servo()(1j * self.omega_above))
        self.static_gain = abs(plant.theta_u.dc_gain())

    @property
    def design_step_amplitude(self) -> float:
        return self.step.amplitude

    def poles(self, controller: DiscreteSS, gain: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        pz = closed_loop(controller, self.sampled, gain).poles()
        pz = pz[np.abs(pz) > 1e-7]  # pure delays (z = 0) are no dynamics
        ps = z_to_s(pz, self.plant.period)
        return pz, ps, damping(ps)

    def linear_signals(self, controller: DiscreteSS, samples: int | None = None) -> dict[str, np.ndarray]:
        """The design step through the linear sampled loop: roll to ground, target, actuator (the first
        `samples` periods, default all)."""
        w = self.scenario.disturbance[:samples]
        y = closed_loop(controller, self.sampled, full=self.sampled.has_force).simulate(w)
        out = {"roll_to_ground": y[:, LOOP_ROLL], "target": y[:, LOOP_TARGET],
               "position": y[:, LOOP_POSITION], "velocity": y[:, LOOP_VELOCITY]}
        if self.sampled.has_force:
            out["force"] = y[:, LOOP_FORCE] + self.scenario.force[:len(w)]
        return out

    def _envelope(self, sig: dict[str, np.ndarray]) -> tuple[float, float, float]:
        act = self.plant.actuator
        speed_ratio = float(np.max(np.abs(sig["velocity"]))) / act.max_velocity
        pos = sig["position"]
        stroke_ratio = max(float(np.max(pos)) / act.position_max if act.position_max > 0 else 0.0,
                           float(np.min(pos)) / act.position_min if act.position_min < 0 else 0.0)
        envelope = math.nan
        if "force" in sig and act.stall_force is not None:
            v, f = sig["velocity"], sig["force"]
            driving = f * v >= 0
            available = act.stall_force * np.where(driving, 1.0 - np.abs(v) / act.max_velocity,
                                                   1.0 + np.abs(v) / act.max_velocity)
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.where(available > 0, np.abs(f) / np.where(available > 0, available, 1.0), np.inf)
            envelope = float(np.max(ratio))
        elif "force" in sig and act.max_force is not None:  # a cylinder: its relief pressure's force
            envelope = float(np.max(np.abs(sig["force"]))) / act.max_force
        return speed_ratio, stroke_ratio, envelope

    def screen(self, design: ControllerDesign, envelope_amplitude: float | None = None,
               fraction: float = 0.15) -> str | None:
        """A quick refusal: the envelope on the first part of the design step (where a slanted step asks
        the most of the actuator). None means: worth the full analysis."""
        n = max(10, int(fraction * len(self.scenario.t)))
        sig = self.linear_signals(design.controller(), n)
        scale = 1.0 if envelope_amplitude is None else abs(envelope_amplitude / self.step.amplitude)
        speed, stroke, envelope = self._envelope(sig)
        if not np.all(np.isfinite(sig["roll_to_ground"])) or max(speed, stroke) * scale > 1.0:
            return f"design step needs {max(speed, stroke) * scale:.2f}x the actuator's speed or stroke"
        if math.isfinite(envelope) and envelope * scale > 1.0:
            return f"design step needs {envelope * scale:.2f}x the force the motor has at that speed"
        return None

    def noise_rms(self, controller: DiscreteSS) -> float:
        """RMS actuator speed from the measurement noise: noise_std held over `noise_hold` loop periods
        (a sensor that pings slower than the loop). Its spectrum is that of a moving sum of N = hold
        samples of white noise of variance σ²/N, so this is the H2 norm of that filter followed by the
        noise-to-speed loop, from its discrete Lyapunov equation."""
        cl = closed_loop(controller, self.sampled)
        velocity = DiscreteSS(cl.A, cl.B, cl.C[LOOP_VELOCITY:LOOP_VELOCITY + 1], cl.D[LOOP_VELOCITY:LOOP_VELOCITY + 1],
                              cl.period)
        hold = self.plant.noise_hold
        if hold > 1:
            velocity = series(ss_from_zinv(np.ones(hold), [1.0], cl.period), velocity)
        X = linalg.solve_discrete_lyapunov(velocity.A, velocity.B @ velocity.B.T)
        var = float((velocity.C @ X @ velocity.C.T)[0, 0] + velocity.D[0, 0] ** 2)
        return float(self.plant.noise_std * math.sqrt(max(var, 0.0) / hold))

    def above_resonance(self, controller: DiscreteSS) -> tuple[float, float]:
        """(tilt follow ratio, sensitivity), the worst over the band from `above_resonance` times the
        resonance to half the Nyquist frequency: a ground tilt σ moves the actuator by |servo D S| σ,
        against σ / |θ/u(0)| to follow it at standstill; |S| is the closed loop's tractor-roll
        transmissibility on a flat field over the passive suspension's, and its roll to ground on the
        shaker (the ground rolling with the frame) over the passive one."""
        w = self.omega_above
        if w.size == 0:
            return 0.0, 0.0
        D = controller.freqresp(w)
        L = D * self.sampled.loop.freqresp(w, output=OUT_THETA)
        S = 1.0 / (1.0 + L)
        follow = float(np.max(self.servo_above * np.abs(D * S))) * self.static_gain
        return follow, float(np.max(np.abs(S)))

    def analyse(self, design: ControllerDesign, gain: float = 1.0, with_margins: bool = True) -> LoopAnalysis:
        controller = design.controller(gain)
        pz, ps, zeta = self.poles(controller)
        stable = bool(np.all(np.abs(pz) < 1.0 - 1e-12))
        increment_stable = design.increment.is_stable()
        dominant, minimum, slowest = _dominant(ps, zeta, self.bandwidth)
        if not stable:
            return LoopAnalysis(pz, ps, zeta, dominant, minimum, slowest, False, increment_stable, None,
                                math.inf, None, math.inf, math.inf, math.inf)
        noise = self.noise_rms(controller)
        follow, trans = self.above_resonance(controller)
        sig = self.linear_signals(controller)
        theta = sig["roll_to_ground"] + self.scenario.slope
        power = sig["velocity"] * sig["force"] if "force" in sig else None
        metrics = step_metrics(self.scenario.t, theta, self.scenario.slope, self.step, self.step.amplitude,
                               sig["position"], sig["velocity"], power)
        speed_ratio, stroke_ratio, envelope = self._envelope(sig)
        travel = noise * MEAN_ABS_OVER_RMS * MINUTE / self.step_change if self.step_change > 0 else math.inf
        return LoopAnalysis(
            pz, ps, zeta, dominant, minimum, slowest, True, increment_stable,
            margins(controller, self.sampled) if with_margins else None,
            noise, metrics, speed_ratio, stroke_ratio, envelope, travel, follow, trans)

    def refusal(self, analysis: LoopAnalysis, envelope_amplitude: float | None = None) -> str | None:
        """Why this loop is not acceptable (None: acceptable). The actuator's envelope must hold on a
        step of `envelope_amplitude` (default: the design step); the loop is linear, so the ratios
        found on the design step scale."""
        o = self.options
        scale = 1.0 if envelope_amplitude is None else min(1.0, abs(envelope_amplitude / self.step.amplitude))
        floor = o.damping_floor(self.plant)
        if not analysis.stable:
            return "closed loop unstable"
        if not analysis.increment_stable:
            return "increment filter unstable (no anti-windup)"
        if analysis.min_damping < floor - 1e-9:
            return f"a closed-loop pole is damped {analysis.min_damping:.3f} < {floor:.3f}"
        if analysis.noise_velocity_rms > self.noise_budget:
            return (f"sensor noise moves the actuator {analysis.noise_travel_ratio:.2f}x the design step's change "
                    f"a minute > {o.noise_travel_per_minute}x")
        if analysis.tilt_follow_ratio > o.tilt_follow:
            return (f"above {o.above_resonance:g}x the resonance a ground tilt moves the actuator "
                    f"{analysis.tilt_follow_ratio:.2f}x as much as following it at rest > {o.tilt_follow}x")
        if analysis.sensitivity_above > o.sensitivity_allowance:
            return (f"above {o.above_resonance:g}x the resonance the loop amplifies by {analysis.sensitivity_above:.2f} "
                    f"(transmissibility over the passive suspension's) > {o.sensitivity_allowance}")
        if analysis.speed_ratio * scale > 1.0:
            return f"design step needs {analysis.speed_ratio * scale:.2f}x the actuator's speed"
        if analysis.stroke_ratio * scale > 1.0:
            return f"design step needs {analysis.stroke_ratio * scale:.2f}x the actuator's stroke"
        if math.isfinite(analysis.envelope_ratio) and analysis.envelope_ratio * scale > 1.0:
            return (f"design step needs {analysis.envelope_ratio * scale:.2f}x the force the motor has "
                    "at that speed")
        if analysis.linear_step is not None and not math.isfinite(analysis.linear_step.settling_time):
            return f"design step not settled within {self.horizon:.0f} s"
        m = analysis.margins
        if m is not None:
            if m.gain_margin_db < o.min_gain_margin_db:
                return f"gain margin {m.gain_margin_db:.1f} dB < {o.min_gain_margin_db} dB"
            if m.gain_margin_low_db > -o.min_gain_margin_db:
                return f"lower gain margin {m.gain_margin_low_db:.1f} dB > -{o.min_gain_margin_db} dB"
            if m.phase_margin_deg < o.min_phase_margin_deg:
                return f"phase margin {m.phase_margin_deg:.1f}° < {o.min_phase_margin_deg}°"
        return None

    def with_margins(self, design: ControllerDesign, analysis: LoopAnalysis, gain: float = 1.0) -> LoopAnalysis:
        """An analysis made without margins, with them."""
        return replace(analysis, margins=margins(design.controller(gain), self.sampled))

    def frequency_refusal(self, controller: DiscreteSS) -> str | None:
        """The noise and above-resonance requirements of a stable loop (cheap: no step simulation)."""
        o = self.options
        noise = self.noise_rms(controller)
        if noise > self.noise_budget:
            ratio = noise * MEAN_ABS_OVER_RMS * MINUTE / self.step_change
            return (f"sensor noise moves the actuator {ratio:.2f}x the design step's change a minute > "
                    f"{o.noise_travel_per_minute}x")
        follow, sensitivity = self.above_resonance(controller)
        if follow > o.tilt_follow:
            return (f"above {o.above_resonance:g}x the resonance a ground tilt moves the actuator "
                    f"{follow:.2f}x as much as following it at rest > {o.tilt_follow}x")
        if sensitivity > o.sensitivity_allowance:
            return (f"above {o.above_resonance:g}x the resonance the loop amplifies by {sensitivity:.2f} "
                    f"(transmissibility over the passive suspension's) > {o.sensitivity_allowance}")
        return None

    def quick_refusal(self, design: ControllerDesign) -> str | None:
        """Stability, noise and the above-resonance requirements alone (cheap: no step simulation)."""
        controller = design.controller()
        pz = self.poles(controller)[0]
        if not np.all(np.abs(pz) < 1.0 - 1e-12):
            return "closed loop unstable"
        return self.frequency_refusal(controller)


# ---------------------------------------------------------------------------------------------
# Paper-style root-locus lead design

def paper_lead_tf(gain: float, zero_frequency: float, zero_damping: float, lead_pole: float,
                  filter_frequency: float) -> Rational:
    wc, zc, p, wf = zero_frequency, zero_damping, lead_pole, filter_frequency
    num = gain * wf * np.array([1.0, 2.0 * zc * wc, wc * wc])
    den = np.polymul([1.0, p, 0.0], [1.0, wf])
    return Rational(tuple(num), tuple(den))


def _paper_increment(cont: Rational, period: float, prewarp: float) -> tuple[np.ndarray, np.ndarray]:
    """K(z) = (1 - z^-1) Tustin(C), exactly and with no cancellation: Tustin(s C) times
    (1 - z^-1) Tustin(1/s) = (1 + z^-1) / c."""
    if cont.den[-1] != 0.0:
        raise ValueError("the paper-style controller must have its pole at s = 0")
    velocity = Rational(cont.num, cont.den[:-1])  # s C(s)
    b, a = tustin(velocity, period, prewarp)
    c = tustin_factor(period, prewarp)
    return trim_zinv(np.convolve(b, [1.0, 1.0]) / c, a)


def paper_lead_design(plant: Plant, gain: float, zero_frequency: float, zero_damping: float,
                      lead_pole: float, filter_frequency: float, name: str | None = None) -> ControllerDesign:
    wp, _ = plant.resonance()
    cont = paper_lead_tf(gain, zero_frequency, zero_damping, lead_pole, filter_frequency)
    b, a = _paper_increment(cont, plant.period, wp)
    return _design_from_increment(
        name or f"paper_lead_{plant.name}", "paper_lead", plant, ss_from_zinv(b, a, plant.period),
        continuous=cont, prewarp=wp,
        parameters={"gain": gain, "zero_frequency": zero_frequency, "zero_damping": zero_damping,
                    "lead_pole": lead_pole, "filter_frequency": filter_frequency})


@dataclass
class DesignResult:
    design: ControllerDesign
    analysis: LoopAnalysis
    considered: int
    refused: dict[str, int]
    robustness: Any = None      # boom_slope.control.robustness.Robustness of the design


def robust_refusal(analyzer: Analyzer, design: ControllerDesign) -> str | None:
    """Why the design's loop fails a floor on one of the plant set's gated variants (None: it holds
    them; boom_slope.control.robustness)."""
    from boom_slope.control.robustness import check

    o = analyzer.options
    if not o.robust:
        return None
    floor = (lambda q: o.damping_floor(q)) if o.min_damping_all is None else (lambda q: float(o.min_damping_all))
    rob = check(design.controller(), analyzer.plant, o.robust_gain_margin_db, o.robust_phase_margin_deg, floor,
                stop_at_refusal=True)
    return None if rob.refusal is None else f"not robust: {rob.refusal}"


BACKOFF_DB = (0.5, 1.0, 1.5, 2.0, 3.0, 4.5, 6.0)  # gain reductions tried to make a design robust


def robust_backoff(analyzer: Analyzer, design: ControllerDesign, analysis: LoopAnalysis,
                   envelope_amplitude: float | None, min_dominant_damping: float = 0.0):
    """(design, analysis, None) when the design holds the floors over the plant set's gated variants;
    else the design with its gain backed off by the least of BACKOFF_DB that makes it hold them and
    still meets every requirement (and `min_dominant_damping`); else (design, analysis, why not)."""
    reason = robust_refusal(analyzer, design)
    if reason is None:
        return design, analysis, None
    for db in BACKOFF_DB:
        softer = design.scaled(10 ** (-db / 20.0))
        a = analyzer.analyse(softer)
        if analyzer.refusal(a, envelope_amplitude) is not None or a.dominant_damping < min_dominant_damping:
            continue
        if robust_refusal(analyzer, softer) is None:
            return replace(softer, parameters={**softer.parameters, "robust_backoff_db": db}), a, None
    return design, analysis, reason


def robustness(analyzer: Analyzer, design: ControllerDesign):
    """The design's loop over the whole plant set (boom_slope.control.robustness.Robustness)."""
    from boom_slope.control.robustness import check

    o = analyzer.options
    floor = (lambda q: o.damping_floor(q)) if o.min_damping_all is None else (lambda q: float(o.min_damping_all))
    return check(design.controller(), analyzer.plant, o.robust_gain_margin_db, o.robust_phase_margin_deg, floor)


def _tally(refused: dict[str, int], reason: str) -> None:
    """Count refusals by kind: the reason with its numbers taken out."""
    key = re.sub(r"-?\d+(\.\d+)?(e-?\d+)?", "N", reason)
    refused[key] = refused.get(key, 0) + 1


PAPER_GRID = {  # x the resonance, but the zero pair's damping
    "zero_frequency": (0.2, 0.35, 0.6, 0.9),
    "zero_damping": (0.3, 0.6),
    "lead_pole": (2.0, 4.0, 8.0, 16.0),
    "filter_frequency": (1.5, 2.0, 3.0, 4.0),   # up to the noise bandwidth
}


def design_paper_lead(plant: Plant, options: DesignOptions | None = None,
                      analyzer: Analyzer | None = None) -> DesignResult:
    """Root-locus lead design (see the module docstring): over a grid of zero pairs, lead poles and
    low-pass corners (above the resonance, up to the noise bandwidth), the gain along each root locus;
    the placement and gain with the best dominant damping among those that meet the requirements
    (the envelope on the whole design step, as the paper designed within its actuator's limits);
    among the nearly best damped (within 0.02), the quickest."""
    options = options or DesignOptions()
    analyzer = analyzer or Analyzer(plant, options)
    wp, _ = plant.resonance()
    floor = options.damping_floor(plant)
    sign = 1.0 if plant.theta_u.dc_gain() > 0 else -1.0
    gain0 = sign * wp / abs(plant.theta_u.dc_gain())  # integral gain putting crossover near the resonance
    gains = gain0 * np.geomspace(1e-2, 30.0, 40)
    loci = []
    cut: dict[str, int] = {}
    corners = sorted({min(r * wp, analyzer.bandwidth) for r in PAPER_GRID["filter_frequency"]})
    for wc_r, zc, p_r, wf in itertools.product(PAPER_GRID["zero_frequency"], PAPER_GRID["zero_damping"],
                                               PAPER_GRID["lead_pole"], corners):
        if wf <= wp:
            continue
        base = paper_lead_design(plant, 1.0, wc_r * wp, zc, p_r * wp, wf).controller()
        points = []
        for g in gains:
            pz, ps, zeta = analyzer.poles(base, g)
            if not np.all(np.abs(pz) < 1.0 - 1e-12):
                continue
            dominant, minimum, slowest = _dominant(ps, zeta, analyzer.bandwidth)
            if minimum >= floor - 1e-9:
                points.append((dominant, g, slowest))
        # noise, ground-tilt following and |S| above the resonance grow with the gain: the admissible
        # part of the locus ends at the largest gain that meets them (bisection)
        lo, hi = 0, len(points)
        while lo < hi:
            mid = (lo + hi) // 2
            g = points[mid][1]
            if analyzer.frequency_refusal(DiscreteSS(base.A, base.B, g * base.C, g * base.D, base.period)) is None:
                lo = mid + 1
            else:
                hi = mid
        loci.extend((dominant, g, wc_r, zc, p_r, wf, slowest) for dominant, g, slowest in points[:lo])
        if lo < len(points):  # what ends this locus (counted once per placement)
            g = points[lo][1]
            _tally(cut, analyzer.frequency_refusal(DiscreteSS(base.A, base.B, g * base.C, g * base.D, base.period))
                   or "")
    loci.sort(key=lambda x: -x[0])
    refused: dict[str, int] = {f"locus ends: {k}": v for k, v in cut.items()}
    accepted: list[tuple[float, float, ControllerDesign, LoopAnalysis]] = []
    env = options.paper_envelope_amplitude
    # a closed-loop pole that decays by less than tolerance / step over most of the horizon cannot let
    # the design step settle (checked before simulating it)
    settle_rate = math.log(abs(analyzer.step.amplitude) / analyzer.step.tolerance) / (0.8 * analyzer.horizon) \
        if abs(analyzer.step.amplitude) > analyzer.step.tolerance else 0.0
    for checked, (dominant, g, wc_r, zc, p_r, wf, slowest) in enumerate(loci):
        if (accepted and dominant < accepted[0][0] - 0.02) or len(accepted) >= 12 or checked >= 3000:
            break
        if slowest < settle_rate:
            _tally(refused, f"design step not settled within {analyzer.horizon:.0f} s (a closed-loop pole too slow)")
            continue
        design = paper_lead_design(plant, g, wc_r * wp, zc, p_r * wp, wf)
        reason = analyzer.screen(design, env)
        if reason is None:
            analysis = analyzer.analyse(design, with_margins=False)
            reason = analyzer.refusal(analysis, env)
        if reason is None:
            analysis = analyzer.with_margins(design, analysis)
            reason = analyzer.refusal(analysis, env)
        if reason is None:
            design, analysis, reason = robust_backoff(analyzer, design, analysis, env)
        if reason is not None:
            _tally(refused, reason)
            continue
        accepted.append((dominant, analysis.linear_step.settling_time, design, analysis))
    if not accepted:
        raise DesignError(f"paper-style design for '{plant.name}': no placement meets the requirements "
                          f"({len(loci)} admissible root-locus points; refused: {refused})")
    best = min(accepted, key=lambda x: (x[1], -x[0]))
    return DesignResult(best[2], best[3], len(loci), refused, robustness(analyzer, best[2]))


# ---------------------------------------------------------------------------------------------
# LQG design

@dataclass(frozen=True)
class _Incremental:
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Bd: np.ndarray        # where an input disturbance enters (through the plant's input)
    Cr: np.ndarray        # the roll rate (per second) from the state


def _incremental(sampled: SampledPlant) -> _Incremental:
    """The sampled plant (delay chain included) in incremental form, input the target increment w:
    X = [Δx, y], Δx+ = A Δx + B w, y+ = y + C Δx+. A constant slope is only an initial value of y, so
    regulating y to zero is integral action with nothing for the estimator to cancel, and the
    controller never carries its own copy of the accumulator (a copy it could not observe)."""
    P = sampled.loop
    Ap, Bp = P.A, P.B
    ct = P.C[OUT_THETA:OUT_THETA + 1]
    n = Ap.shape[0]
    A = np.zeros((n + 1, n + 1))
    A[:n, :n] = Ap
    A[n, :n] = (ct @ Ap)[0]
    A[n, n] = 1.0
    B = np.vstack([Bp, ct @ Bp])
    C = np.zeros((1, n + 1))
    C[0, n] = 1.0
    Cr = np.hstack([ct @ Ap, [[0.0]]]) / sampled.period
    return _Incremental(A, B, C, B.copy(), Cr)


def rolloff_filter(frequency: float, period: float) -> DiscreteSS:
    """F(z) = ((1 - a) / (1 - a z^-1))², a = e^(-ω T): two real poles at ω (matched), unit static gain."""
    a = math.exp(-frequency * period)
    return ss_from_zinv([(1.0 - a) ** 2], [1.0, -2.0 * a, a * a], period)


def lqg_design(plant: Plant, error_weight: float, rate_weight: float, regulator_decay: float,
               observer_decay: float, noise_ratio: float = 10.0, name: str | None = None,
               sampled: SampledPlant | None = None, amplitude: float = math.radians(5.0),
               rolloff: float | None = None) -> ControllerDesign:
    """The LQG increment filter for given weights, on the incremental model (see `_incremental`).

    Regulator: LQ with weights normalised (the roll error by the step amplitude, its rate by amplitude x
    resonance, the increment by max_velocity x period) and a prescribed degree of stability: every
    regulator pole decays at least at `regulator_decay` (1/s; the Riccati equation of e^(αT) A).
    Estimator: a steady-state Kalman filter in current-estimator form in which the roll to ground walks
    (slope changes) at noise_ratio x the measurement noise per period and the plant's input is disturbed
    as much (in its static gain), every estimator pole decaying at least at `observer_decay` (1/s): the
    Kalman filter alone would leave the lightly damped suspension mode nearly where it is. The
    measurement noise is the plant's noise_std held over its noise_hold periods, taken as white noise
    of the same low-frequency spectrum (σ² x hold per period).
    Roll-off: with `rolloff` (rad/s) the increments pass a second-order low-pass (`rolloff_filter`)
    that is part of the design model, so the regulator and estimator account for its lag."""
    sampled = sampled or sample_plant(plant)
    T = plant.period
    F = rolloff_filter(rolloff, T) if rolloff is not None else None
    if F is not None:
        sampled = replace(sampled, loop=series(F, sampled.loop))
    inc = _incremental(sampled)
    A, B, C = inc.A, inc.B, inc.C
    n = A.shape[0]
    wp, _ = plant.resonance()
    Q = error_weight * (C.T @ C) / amplitude ** 2 + rate_weight * (inc.Cr.T @ inc.Cr) / (amplitude * wp) ** 2
    R = np.array([[1.0 / (plant.actuator.max_velocity * T) ** 2]])
    Ar = math.exp(regulator_decay * T) * A
    P = linalg.solve_discrete_are(Ar, B, Q, R)
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ Ar)
    # A_r - B K_r stable with K_r = e^(αT) K... K above is for A_r; the law for A is K / e^(αT) * e^(αT):
    K = K / math.exp(regulator_decay * T)
    sigma_v = plant.noise_std * math.sqrt(plant.noise_hold)
    sigma_d = noise_ratio * sigma_v
    sigma_w = sigma_d / abs(plant.theta_u.dc_gain())
    W = sigma_w ** 2 * (inc.Bd @ inc.Bd.T) + 1e-14 * np.eye(n)
    W[n - 1, n - 1] += sigma_d ** 2
    V = np.array([[sigma_v ** 2]])
    Ao = math.exp(observer_decay * T) * A
    S = linalg.solve_discrete_are(Ao.T, C.T, W, V)   # prior covariance of the shifted system
    M = S @ C.T @ np.linalg.inv(C @ S @ C.T + V)      # current-estimator gain: eig A (I - M C) inside e^(-αT)
    IMC = np.eye(n) - M @ C
    # w = -K x_hat(k|k); the runtime's input is e = -y, so the increment filter takes -y.
    Ac = (A - B @ K) @ IMC
    Bc = (A - B @ K) @ M
    Cc = -K @ IMC
    Dc = -K @ M
    increment = DiscreteSS(Ac, -Bc, Cc, -Dc, T)
    if F is not None:
        increment = series(increment, F)
    return _design_from_increment(
        name or f"lqg_{plant.name}", "lqg", plant, increment,
        parameters={"error_weight": error_weight, "rate_weight": rate_weight,
                    "regulator_decay": regulator_decay, "observer_decay": observer_decay,
                    "noise_ratio": noise_ratio, "rolloff": rolloff})


LQG_GRID = {
    "rolloff": (1.0, 1.5, 2.0),              # x the resonance
    "regulator_decay": (0.25, 0.5, 1.0),     # x the resonance
    "observer_decay": (0.25, 0.5, 1.0),      # x the resonance
    "error_weight": (0.003, 0.01, 0.03),     # against the increment's weight (speed x period)
}
LQG_NOISE_RATIO = 0.03  # the slope walks at this x the measurement noise per period


def design_lqg(plant: Plant, options: DesignOptions | None = None, analyzer: Analyzer | None = None,
               evaluator=None) -> DesignResult:
    """LQG over a grid of roll-off, regulator and estimator weights and decay rates (`LQG_GRID`):
    those with dominant damping >= target that keep a small-signal step (options.small_signal_amplitude)
    inside the actuator's envelope and meet the other requirements; the `finalists` that settle the
    linear design step soonest are then run on the design step with the actuator's real limits
    (`evaluator`, by default LinearPlantEvaluator) and the one that settles soonest there is chosen: it
    may saturate the actuator on the large step, which the runtime's anti-windup is for."""
    from boom_slope.control.evaluate import LinearPlantEvaluator

    options = options or DesignOptions()
    analyzer = analyzer or Analyzer(plant, options)
    evaluator = evaluator or LinearPlantEvaluator()
    amplitude = abs(analyzer.step.amplitude)
    wp, _ = plant.resonance()
    refused: dict[str, int] = {}
    passed: list[tuple[float, float, ControllerDesign, LoopAnalysis]] = []
    considered = 0
    g = LQG_GRID
    for wr, ar, ao, qe in itertools.product(g["rolloff"], g["regulator_decay"], g["observer_decay"],
                                            g["error_weight"]):
        considered += 1
        try:
            design = lqg_design(plant, float(qe), 0.0, ar * wp, ao * wp, noise_ratio=LQG_NOISE_RATIO,
                                sampled=analyzer.sampled, amplitude=amplitude, rolloff=wr * wp)
        except (np.linalg.LinAlgError, ValueError) as exc:
            _tally(refused, f"riccati failed {exc}")
            continue
        _, ps, zeta = analyzer.poles(design.controller())
        if _dominant(ps, zeta, analyzer.bandwidth)[0] < options.target_damping:
            _tally(refused, "dominant damping low")
            continue
        reason = analyzer.quick_refusal(design) or analyzer.screen(design, options.small_signal_amplitude)
        if reason is not None:
            _tally(refused, reason)
            continue
        cheap = analyzer.analyse(design, with_margins=False)
        reason = analyzer.refusal(cheap, options.small_signal_amplitude)
        if reason is not None:
            _tally(refused, reason)
            continue
        itae = float(np.sum(analyzer.scenario.t * np.abs(analyzer.linear_signals(design.controller())
                                                          ["roll_to_ground"])))
        passed.append((cheap.linear_step.settling_time, itae, design, cheap))
    passed.sort(key=lambda x: (x[0], x[1]))
    finalists: list[tuple[float, float, ControllerDesign, LoopAnalysis]] = []
    for _, _, design, cheap in passed:
        if len(finalists) >= options.finalists:
            break
        full = analyzer.with_margins(design, cheap)
        reason = analyzer.refusal(full, options.small_signal_amplitude)
        if reason is None:
            design, full, reason = robust_backoff(analyzer, design, full, options.small_signal_amplitude,
                                                  options.target_damping)
        if reason is not None:
            _tally(refused, reason)
            continue
        measured = evaluator.slanted_step(plant, design.increment_filter(), None, analyzer.step,
                                          analyzer.horizon).metrics
        finalists.append((measured.settling_time, measured.overshoot, design, full))
    if not finalists:
        raise DesignError(f"LQG design for '{plant.name}': no weights meet the requirements "
                          f"(considered {considered}; refused: {refused})")
    best = min(finalists, key=lambda x: (x[0], x[1]))
    return DesignResult(best[2], best[3], considered, refused, robustness(analyzer, best[2]))


# ---------------------------------------------------------------------------------------------
# What bound a design

MORE_GAIN_DB = 1.5  # one step of the operator's sensitivity


def envelope_amplitude(kind: str, options: DesignOptions) -> float | None:
    """The step up to which a design of this kind must stay inside the actuator's envelope."""
    return options.small_signal_amplitude if kind == "lqg" else options.paper_envelope_amplitude


def bounds(analyzer: Analyzer, result: DesignResult) -> dict[str, Any]:
    """How much of each requirement the design uses (value / limit: 1 is the limit) and why a loop
    MORE_GAIN_DB more aggressive would be refused (None: it would not)."""
    o = analyzer.options
    a = result.analysis
    kind = result.design.kind
    amp = envelope_amplitude(kind, o)
    scale = 1.0 if amp is None else min(1.0, abs(amp / analyzer.step.amplitude))
    used = {
        "sensor_noise_travel": a.noise_travel_ratio / o.noise_travel_per_minute,
        "above_resonance_tilt_follow": a.tilt_follow_ratio / o.tilt_follow,
        "above_resonance_sensitivity": a.sensitivity_above / o.sensitivity_allowance,
        "actuator_speed": a.speed_ratio * scale,
        "actuator_stroke": a.stroke_ratio * scale,
    }
    if math.isfinite(a.envelope_ratio):
        used["actuator_force_speed_line"] = a.envelope_ratio * scale
    if a.margins is not None:
        used["gain_margin"] = 10 ** ((o.min_gain_margin_db - a.margins.gain_margin_db) / 20.0)
        used["phase_margin"] = o.min_phase_margin_deg / a.margins.phase_margin_deg if a.margins.phase_margin_deg > 0 \
            else math.inf
    more = result.design.scaled(10 ** (MORE_GAIN_DB / 20.0))
    reason = analyzer.refusal(analyzer.analyse(more), amp)
    return {"used": used, "binding": max(used, key=lambda k: used[k]),
            f"refused_at_plus_{MORE_GAIN_DB:g}_db": reason}


# ---------------------------------------------------------------------------------------------
# Frequency-domain figures of merit

def transmissibility(design: ControllerDesign | None, plant: Plant, omega: np.ndarray,
                     dampers: bool = False, ground_follows_frame: bool = False) -> np.ndarray:
    """|θ/φ| of the tractor's roll to the boom's (the frame rolling about the ground): passive (design
    None) or in closed loop (the loop gain of the sampled loop; good below Nyquist). On a flat field
    the closed loop gives S θ/φ; with `ground_follows_frame` (the shaker, whose plates roll with it)
    S θ/φ + T, the boom following the ground as far as the loop does."""
    tf = plant.theta_phi_with_dampers if dampers else plant.theta_phi
    if tf is None:
        raise ValueError(f"plant '{plant.name}' has no frame-roll model")
    open_ = tf(1j * omega)
    if design is None:
        return np.abs(open_)
    L = loop_response(design.controller(), sample_plant(plant), omega)
    S = 1.0 / (1.0 + L)
    return np.abs(S * open_ + (1.0 - S)) if ground_follows_frame else np.abs(S * open_)


# ---------------------------------------------------------------------------------------------
# Both designs, measured, and the default

DESIGN_KINDS = ("paper_lead", "lqg")
DAMPING_GOAL = 0.4
TRAVEL_GOAL = 3.0  # a design step may take at most this x the actuator change it needs (no chatter)


@dataclass
class DesignSet:
    """The paper-style and the LQG design for one plant, each analysed and measured on the design step
    with the actuator's limits (by `evaluator`: the simulator of the machine when there is one), and
    which one is the default (the better one, measured: see `score` and `better`)."""

    plant: Plant
    options: DesignOptions
    horizon: float
    results: dict[str, DesignResult]
    failures: dict[str, str]
    measured: dict[str, Any]           # kind or "passive"/"passive_with_dampers" -> StepResponse
    default: str
    evaluator: str = ""
    step: SlantedStep | None = None    # the design step as measured
    step_bound: str = ""               # why it is smaller than asked ("" when it is not)
    choice: str = ""                   # why the default is the default
    feedforward_note: str = ""         # why there is no feedforward ("" when there is, or none was asked)

    def design(self, kind: str | None = None) -> ControllerDesign:
        kind = kind or self.default
        if kind not in self.results:
            raise DesignError(f"no {kind} design for '{self.plant.name}': {self.failures.get(kind, 'not made')}")
        return self.results[kind].design


@dataclass(frozen=True)
class Score:
    """A design's measured figures that choose the default: settled on the design step, without
    chatter (the commanded travel within TRAVEL_GOAL x the actuator change the step needs), meeting
    the damping goal, and how soon."""

    settled: bool
    travel_ratio: float
    dominant_damping: float
    settling_time: float

    def key(self) -> tuple:
        return (not self.settled, self.travel_ratio > TRAVEL_GOAL, self.dominant_damping < DAMPING_GOAL,
                self.settling_time)

    def describe(self) -> str:
        parts = ["settles" if self.settled else "does not settle"]
        if math.isfinite(self.travel_ratio):
            parts.append(f"travel {self.travel_ratio:.1f}x what the step needs")
        parts.append(f"dominant damping {self.dominant_damping:.2f}")
        if math.isfinite(self.settling_time):
            parts.append(f"settling {self.settling_time:.1f} s")
        return ", ".join(parts)


def score(result: DesignResult, response, tolerance: float) -> Score:
    m = response.metrics
    extra = getattr(response, "extra", {}) or {}
    travel = extra.get("travel")
    need = extra.get("travel_needed")
    ratio = travel / need if travel is not None and need else math.nan
    settled = math.isfinite(m.settling_time) and abs(m.final_error) <= tolerance
    return Score(settled, ratio, result.analysis.dominant_damping, m.settling_time)


def better(a, b) -> bool:
    """Score a is better than b (Score.key order). Kept for (dominant damping, settling time) pairs:
    meeting the damping goal first, then the shorter settling time."""
    if isinstance(a, tuple):
        ok_a, ok_b = a[0] >= DAMPING_GOAL, b[0] >= DAMPING_GOAL
        if ok_a != ok_b:
            return ok_a
        return a[1] < b[1]
    return a.key() < b.key()


def _measure(plant: Plant, results: dict[str, DesignResult], evaluator, step: SlantedStep, horizon: float,
             measure_passive: bool) -> dict[str, Any]:
    from boom_slope.control.evaluate import LinearPlantEvaluator

    measured: dict[str, Any] = {}
    linear = isinstance(evaluator, LinearPlantEvaluator)
    if measure_passive and (plant.theta_phi is not None or not linear):
        measured["passive"] = evaluator.slanted_step(plant, None, None, step, horizon)
        if plant.theta_phi_with_dampers is not None or not linear:
            measured["passive_with_dampers"] = evaluator.slanted_step(plant, None, None, step, horizon, dampers=True)
    for kind, result in results.items():
        measured[kind] = evaluator.slanted_step(plant, result.design.increment_filter(), None, step, horizon)
    return measured


def design_all(plant: Plant, options: DesignOptions | None = None, evaluator=None,
               kinds: tuple[str, ...] = DESIGN_KINDS, measure_passive: bool = True) -> DesignSet:
    """Both designs for a plant, each measured on the design step by `evaluator` (default
    LinearPlantEvaluator; `boom_slope.tuning.simulated.SimulatorEvaluator` for a simulated machine),
    and the better one, measured (`score`), as the default; the passive suspension (and with dampers)
    measured beside them unless `measure_passive` is false."""
    from boom_slope.control.evaluate import LinearPlantEvaluator

    options = options or DesignOptions()
    evaluator = evaluator or LinearPlantEvaluator()
    analyzer = Analyzer(plant, options)
    results: dict[str, DesignResult] = {}
    failures: dict[str, str] = {}
    makers = {"paper_lead": lambda: design_paper_lead(plant, options, analyzer),
              "lqg": lambda: design_lqg(plant, options, analyzer)}
    for kind in kinds:
        try:
            results[kind] = makers[kind]()
        except DesignError as exc:
            failures[kind] = str(exc)
    if not results:
        raise DesignError("; ".join(failures.values()))
    ff_note = ""
    if options.feedforward:
        ff, ff_note = _feedforward(plant)
        if ff is not None:
            # the feedforward goes with a design only where, in the linear model, it makes that design's
            # design step better (peak and RMS roll to ground) than the feedback alone
            kept = {}
            for k, r in results.items():
                with_ff = replace(r.design, feedforward=ff)
                effect = feedforward_effect(analyzer, with_ff)["design_step"]
                fb, both = effect["feedback"], effect["feedback_and_feedforward"]
                if both["peak_deg"] < fb["peak_deg"] and both["rms_deg"] < fb["rms_deg"]:
                    kept[k] = replace(r, design=with_ff)
                else:
                    kept[k] = r
                    ff_note += (f"{'; ' if ff_note else ''}no feedforward with the {k} design: on the design step it "
                                f"gives {both['peak_deg']:.2f}° peak, {both['rms_deg']:.2f}° RMS against the feedback's "
                                f"{fb['peak_deg']:.2f}°, {fb['rms_deg']:.2f}° alone (linear model)")
            results = kept
    step = analyzer.step
    name = getattr(evaluator, "name", type(evaluator).__name__)
    try:
        measured = _measure(plant, results, evaluator, step, analyzer.horizon, measure_passive)
        note = ""
    except (ArithmeticError, ValueError) as exc:
        if isinstance(evaluator, LinearPlantEvaluator):
            raise
        # the simulator failed on one of them: all measured again on the linear plant, and said so
        note = f" (the {name} failed: {type(exc).__name__}: {exc}; measured on the linear plant instead)"
        evaluator = LinearPlantEvaluator()
        name = evaluator.name
        measured = _measure(plant, results, evaluator, step, analyzer.horizon, measure_passive)
    # a design that does nothing useful is a refusal: settling the design step slower than the passive
    # suspension's own resonance decays
    passive_settling = passive_settling_time(plant, step)
    for kind in list(results):
        settling = measured[kind].metrics.settling_time
        if math.isfinite(passive_settling) and not settling <= passive_settling:
            failures[kind] = (f"{kind} design for '{plant.name}' does nothing useful: it settles the design step in "
                              f"{settling:.1f} s, slower than the passive suspension's resonance decays ({passive_settling:.1f} s)")
            del results[kind]
    if not results:
        raise DesignError("; ".join(failures.values()))
    scores = {kind: score(r, measured[kind], step.tolerance) for kind, r in results.items()}
    default = min(results, key=lambda kind: scores[kind].key())
    choice = "; ".join(f"{kind}: {scores[kind].describe()}" for kind in results) + note
    return DesignSet(plant, options, analyzer.horizon, results, failures, measured, default, evaluator=name,
                     step=step, step_bound=analyzer.step_bound, choice=f"measured by the {name}: {choice}",
                     feedforward_note=ff_note)


# ---------------------------------------------------------------------------------------------
# Frame-roll feedforward (boom_slope.control.feedforward_design), added to every design

def _feedforward(plant: Plant):
    from boom_slope.control.feedforward_design import FeedforwardError, design_feedforward

    if plant.theta_phi is None:
        return None, "the plant has no frame-roll model (theta_phi): feedback only"
    try:
        return design_feedforward(plant), ""
    except (FeedforwardError, np.linalg.LinAlgError) as exc:
        return None, f"no feedforward: {exc}"


def feedforward_effect(analyzer: Analyzer, design: ControllerDesign) -> dict[str, Any]:
    """What the design's feedforward does, in the linear model: the design step's roll to ground with
    the feedback alone, the feedforward alone (its target clipped to the actuator's speed and stroke),
    and both (the feedback acting on what the clipped feedforward leaves); the flat-field
    transmissibility of the tractor's roll at 1 and 2 Hz without and with it; its peak speed."""
    from boom_slope.control.feedforward_design import flat_field_transmissibility, slope_response

    ff = design.feedforward
    plant = analyzer.plant
    sc = analyzer.scenario
    if ff is None:
        return {}
    loop = closed_loop(design.controller(), analyzer.sampled)
    fb = loop.simulate(sc.disturbance)[:, LOOP_ROLL]
    alone, target = slope_response(plant, ff, sc.t, sc.slope)
    both = loop.simulate(alone)[:, LOOP_ROLL]
    passive = sc.disturbance

    def figures(r):
        return {"peak_deg": math.degrees(float(np.max(np.abs(r)))),
                "rms_deg": math.degrees(float(np.sqrt(np.mean(np.square(r)))))}

    w = 2 * math.pi * np.array([1.0, 2.0])
    return {**ff.as_dict(),
            "design_step": {"passive": figures(passive), "feedback": figures(fb), "feedforward_alone": figures(alone),
                            "feedback_and_feedforward": figures(both)},
            "flat_field_transmissibility_1hz_2hz": {
                "without": flat_field_transmissibility(plant, None, w).tolist(),
                "with": flat_field_transmissibility(plant, ff, w).tolist()},
            "peak_speed_over_max": float(np.max(np.abs(np.diff(target)))) / (plant.period * plant.actuator.max_velocity)}
