"""The paper's root-locus lead design (section 4, eq. 18).

C(s) = k (s² + 2ζc ωc s + ωc²) / (s (s + p)) · ωf / (s + ωf): eq. (18)'s second-order structure with
one pole at the origin (the integrator) and the other a lead pole, plus the first-order low-pass
against sensor noise. The integrator alone pushes the lightly damped suspension poles into the right
half-plane (their departure angle is 90° + the controller's phase at resonance, so the controller must
lead there by more than 90°); the zero pair below the resonance and the pole above it attract the
locus into the left half-plane. Poles, zeros and gain are chosen by search for the best damping of the
dominant closed-loop poles that meets the requirements; among the nearly best damped, the quickest.
Discretised by Tustin prewarped at the resonance.
"""
from __future__ import annotations

import itertools
import math

import numpy as np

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
    DiscreteSS,
    ss_from_zinv,
    trim_zinv,
    tustin,
    tustin_factor,
)
from boom_slope.control.plant import Plant, Rational
from boom_slope.control.requirements import DesignError, DesignOptions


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
    return design_from_increment(
        name or f"paper_lead_{plant.name}", "paper_lead", plant, ss_from_zinv(b, a, plant.period),
        continuous=cont, prewarp=wp,
        parameters={"gain": gain, "zero_frequency": zero_frequency, "zero_damping": zero_damping,
                    "lead_pole": lead_pole, "filter_frequency": filter_frequency})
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
    loci: list[tuple[float, float, float, float, float, float, float]] = []  # (dominant, g, placement, slowest)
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
            dominant, minimum, slowest = dominant_poles(ps, zeta, analyzer.bandwidth)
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
            tally(cut, analyzer.frequency_refusal(DiscreteSS(base.A, base.B, g * base.C, g * base.D, base.period))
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
            tally(refused, f"design step not settled within {analyzer.horizon:.0f} s (a closed-loop pole too slow)")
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
            tally(refused, reason)
            continue
        accepted.append((dominant, analysis.linear_step.settling_time, design, analysis))
    if not accepted:
        raise DesignError(f"paper-style design for '{plant.name}': no placement meets the requirements "
                          f"({len(loci)} admissible root-locus points; refused: {refused})")
    best = min(accepted, key=lambda x: (x[1], -x[0]))
    return DesignResult(best[2], best[3], len(loci), refused, robustness(analyzer, best[2]))
