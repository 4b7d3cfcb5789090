"""A candidate slope loop analysed for one plant (`Analyzer`): closed-loop poles and their damping,
margins of the sampled loop with its delay, the design step through the linear loop against the
actuator's envelope, sensor noise at the actuator, the above-resonance requirements; the robustness
check and back-off over the plant set; what bound a design; transmissibility; the feedforward's
effect.

Dominant closed-loop poles: those below the noise bandwidth (what is faster is filtering, not boom
motion). Margins are those of the sampled loop with its delay.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from scipy import linalg

from boom_slope.control.controller_design import ControllerDesign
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
    ss_from_zinv,
    z_to_s,
)
from boom_slope.control.plant import Plant
from boom_slope.control.requirements import DesignOptions, step_actuator_change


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


def dominant_poles(poles_s: np.ndarray, zeta: np.ndarray, bandwidth: float) -> tuple[float, float, float]:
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
    from boom_slope.control.evaluate import _lsim, frame_roll_force

    T = plant.period
    t = np.arange(round(horizon / T) + 1) * T
    phi = scenario.angle(t)
    theta_phi = _lsim(plant.theta_phi, t, phi) if plant.theta_phi is not None else np.zeros_like(t)
    return _Scenario(t, phi, theta_phi - phi, frame_roll_force(plant, scenario, t, phi))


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
        dominant, minimum, slowest = dominant_poles(ps, zeta, self.bandwidth)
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


def tally(refused: dict[str, int], reason: str) -> None:
    """Count refusals by kind: the reason with its numbers taken out."""
    key = re.sub(r"-?\d+(\.\d+)?(e-?\d+)?", "N", reason)
    refused[key] = refused.get(key, 0) + 1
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
