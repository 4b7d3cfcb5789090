"""The LQG slope-loop design.

A discrete LQ regulator with a steady-state Kalman filter (current-estimator form) on the sampled
plant (servo included) in incremental form, augmented with the loop delay, so the delay is designed
for rather than approximated, and with a second-order roll-off on its output inside the design model,
so that the controller stops acting above the resonance and its lag is designed for. The weights,
decay rates and roll-off are searched; the candidates that meet the requirements and settle the
linear design step soonest are run with the actuator's limits and the quickest is chosen.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace

import numpy as np
from scipy import linalg

from boom_slope.control.analyzer import (
    Analyzer,
    DesignResult,
    LoopAnalysis,
    dominant_poles,
    robust_backoff,
    robustness,
    tally,
)
from boom_slope.control.controller_design import ControllerDesign, design_from_increment
from boom_slope.control.lti import (
    OUT_THETA,
    DiscreteSS,
    SampledPlant,
    sample_plant,
    series,
    ss_from_zinv,
)
from boom_slope.control.plant import Plant
from boom_slope.control.requirements import DesignError, DesignOptions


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
    return design_from_increment(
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
            tally(refused, f"riccati failed {exc}")
            continue
        _, ps, zeta = analyzer.poles(design.controller())
        if dominant_poles(ps, zeta, analyzer.bandwidth)[0] < options.target_damping:
            tally(refused, "dominant damping low")
            continue
        reason = analyzer.quick_refusal(design) or analyzer.screen(design, options.small_signal_amplitude)
        if reason is not None:
            tally(refused, reason)
            continue
        cheap = analyzer.analyse(design, with_margins=False)
        reason = analyzer.refusal(cheap, options.small_signal_amplitude)
        if reason is not None:
            tally(refused, reason)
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
            tally(refused, reason)
            continue
        measured = evaluator.slanted_step(plant, design.increment_filter(), None, analyzer.step,
                                          analyzer.horizon).metrics
        finalists.append((measured.settling_time, measured.overshoot, design, full))
    if not finalists:
        raise DesignError(f"LQG design for '{plant.name}': no weights meet the requirements "
                          f"(considered {considered}; refused: {refused})")
    best = min(finalists, key=lambda x: (x[0], x[1]))
    return DesignResult(best[2], best[3], considered, refused, robustness(analyzer, best[2]))
