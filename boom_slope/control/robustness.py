"""A design checked over a set of plants around the one it was made for.

The paper reports about 15 % error in its analytic natural frequency, and a suspension's damping and
the loop's delay are known less well still. So every design is checked on (`PLANT_SET`):
- the resonance 15 % and 30 % lower and higher: every frequency of θ/u and θ/φ scaled (s -> s / k),
  static gains kept;
- the resonance's damping halved and doubled (the slowest oscillatory pole pair of the common
  denominator moved along its circle);
- the delay 50 % longer.
Each variant gives stability, gain margins (up and down), phase margin and the least damped
closed-loop pole's damping; the worst of each is reported, and the variants marked `gate` (the
±15 % resonance, the damping halved and doubled and the longer delay) must hold the design's floors
or the design is refused (`check` returns the reason). The operator's sensitivity range (1..10, gain
x0.50..x2.37) is checked on the nominal plant against the node's own floors: the supported range is
reported, and what lies outside it is refused by the node with the reason.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from boom_slope.control.lti import closed_loop, damping, margins, sample_plant, z_to_s
from boom_slope.control.plant import Plant, Rational


@dataclass(frozen=True)
class Variant:
    name: str
    resonance_scale: float = 1.0
    damping_scale: float = 1.0
    delay_scale: float = 1.0
    gate: bool = False


MARGIN_POINTS = 800  # frequency grid of the variants' margins (crossings refined): 150 a decade

PLANT_SET = (
    Variant("resonance -15%", resonance_scale=0.85, gate=True),
    Variant("resonance +15%", resonance_scale=1.15, gate=True),
    Variant("resonance -30%", resonance_scale=0.70),
    Variant("resonance +30%", resonance_scale=1.30),
    Variant("damping x0.5", damping_scale=0.5, gate=True),
    Variant("damping x2", damping_scale=2.0, gate=True),
    Variant("delay +50%", delay_scale=1.5, gate=True),
)


def _scale_frequency(tf: Rational | None, k: float) -> Rational | None:
    """tf(s / k): every pole and zero k times faster, the static gain kept."""
    if tf is None:
        return None

    def scaled(coeffs):
        n = len(coeffs) - 1
        return tuple(c / k ** (n - i) for i, c in enumerate(coeffs))

    return Rational(scaled(tf.num), scaled(tf.den))


def _scale_damping(tf: Rational | None, den_old: np.ndarray, den_new: np.ndarray) -> Rational | None:
    if tf is None:
        return None
    if len(tf.den) == len(den_old) and np.allclose(np.asarray(tf.den) / tf.den[0], den_old / den_old[0]):
        # keep the static gain: num scaled by den_new(0) / den_old(0)
        g = den_new[-1] / den_old[-1] if den_old[-1] != 0 else 1.0
        return Rational(tuple(np.asarray(tf.num) * g), tuple(den_new * tf.den[0] / den_new[0]))
    return tf


def variant_plant(plant: Plant, v: Variant) -> Plant:
    if plant.damping_loop is not None:
        # a plant with the boom gyro's damping closed inside: the physical plant varies, the damping stays
        from boom_slope.control.damping_design import damped_plant

        physical, rate_damping = plant.damping_loop
        return damped_plant(variant_plant(physical, v), rate_damping)
    out = plant
    if v.resonance_scale != 1.0:
        k = v.resonance_scale
        out = replace(out, theta_u=_scale_frequency(out.theta_u, k), theta_phi=_scale_frequency(out.theta_phi, k),
                      theta_phi_with_dampers=_scale_frequency(out.theta_phi_with_dampers, k),
                      force_u=None, force_phi=None)
    if v.damping_scale != 1.0:
        den = np.asarray(out.theta_u.den, float)
        poles = np.roots(den)
        osc = [p for p in poles if p.imag > 1e-9]
        if osc:
            p = min(osc, key=abs)
            wn, z = abs(p), -p.real / abs(p)
            z2 = min(v.damping_scale * z, 0.99)
            new_p = complex(-z2 * wn, wn * math.sqrt(1 - z2 * z2))
            others = [q for q in poles if abs(q - p) > 1e-9 * abs(p) and abs(q - np.conj(p)) > 1e-9 * abs(p)]
            new_den = np.real(np.poly([*others, new_p, np.conj(new_p)])) * den[0]
            out = replace(out, theta_u=_scale_damping(out.theta_u, den, new_den),
                          theta_phi=_scale_damping(out.theta_phi, den, new_den),
                          force_u=None, force_phi=None)
    if v.delay_scale != 1.0:
        out = replace(out, delay=out.delay * v.delay_scale)
    return out


@dataclass(frozen=True)
class LoopFigures:
    stable: bool
    gain_margin_db: float
    gain_margin_low_db: float
    phase_margin_deg: float
    min_damping: float

    def as_dict(self) -> dict:
        return {"stable": self.stable, "gain_margin_db": self.gain_margin_db,
                "gain_margin_low_db": self.gain_margin_low_db, "phase_margin_deg": self.phase_margin_deg,
                "min_damping": self.min_damping}


@lru_cache(maxsize=64)
def _sampled(plant: Plant, v: Variant):
    """The variant plant and its sampled loop: the same for every candidate of one design."""
    q = variant_plant(plant, v)
    return q, sample_plant(q)


def loop_figures(controller, plant: Plant, sampled=None) -> LoopFigures:
    sampled = sampled if sampled is not None else sample_plant(plant)
    pz = closed_loop(controller, sampled).poles()
    pz = pz[np.abs(pz) > 1e-7]
    stable = bool(np.all(np.abs(pz) < 1.0 - 1e-12))
    if not stable:
        return LoopFigures(False, -math.inf, math.inf, -math.inf, -math.inf)
    zeta = damping(z_to_s(pz, plant.period))
    m = margins(controller, sampled, points=MARGIN_POINTS)
    return LoopFigures(True, m.gain_margin_db, m.gain_margin_low_db, m.phase_margin_deg,
                       float(np.min(zeta)) if zeta.size else 1.0)


@dataclass(frozen=True)
class Robustness:
    variants: dict[str, LoopFigures]
    worst: dict[str, float]
    worst_of: dict[str, str]
    refusal: str | None

    def as_dict(self) -> dict:
        return {"variants": {k: v.as_dict() for k, v in self.variants.items()}, "worst": self.worst,
                "worst_of": self.worst_of, "refusal": self.refusal}


def check(controller, plant: Plant, min_gain_margin_db: float, min_phase_margin_deg: float,
          damping_floor=None, plant_set=PLANT_SET, stop_at_refusal: bool = False) -> Robustness:
    """The loop of `controller` (D(z): error -> target) over the plant set; `refusal` names the first
    gated variant that fails a floor (None: all hold). `damping_floor(plant)` gives each variant's
    floor (default: its own passive damping, at most 0.3: the loop must damp no worse than the
    suspension it runs on). `stop_at_refusal`: the gated variants first, and stop at the first that
    fails (the figures are then partial)."""
    floor_of = damping_floor or (lambda q: min(q.physical.resonance()[1], 0.3))
    figures: dict[str, LoopFigures] = {}
    refusal = None
    ordered = sorted(plant_set, key=lambda v: not v.gate) if stop_at_refusal else plant_set
    for v in ordered:
        if stop_at_refusal and refusal is not None:
            break
        q, sampled = _sampled(plant, v)
        f = loop_figures(controller, q, sampled)
        figures[v.name] = f
        damping_floor = floor_of(q)
        if refusal is None and v.gate:
            why = None
            if not f.stable:
                why = "the loop is unstable"
            elif f.gain_margin_db < min_gain_margin_db:
                why = f"gain margin {f.gain_margin_db:.1f} dB < {min_gain_margin_db} dB"
            elif f.gain_margin_low_db > -min_gain_margin_db:
                why = f"lower gain margin {f.gain_margin_low_db:.1f} dB > -{min_gain_margin_db} dB"
            elif f.phase_margin_deg < min_phase_margin_deg:
                why = f"phase margin {f.phase_margin_deg:.1f}° < {min_phase_margin_deg}°"
            elif f.min_damping < damping_floor - 1e-9:
                why = f"a closed-loop pole is damped {f.min_damping:.3f} < {damping_floor:.3f}"
            if why:
                refusal = f"with the {v.name}: {why}"
    worst, worst_of = {}, {}
    for key, pick in (("gain_margin_db", min), ("phase_margin_deg", min), ("min_damping", min),
                      ("gain_margin_low_db", max)):
        name = pick(figures, key=lambda n: getattr(figures[n], key))
        worst[key] = getattr(figures[name], key)
        worst_of[key] = name
    return Robustness(figures, worst, worst_of, refusal)


SENSITIVITY_STEPS = tuple(x / 2 for x in range(2, 21))  # 1, 1.5, ..., 10


def supported_sensitivity(filt, plant: Plant, min_gain_margin_db: float,
                          min_phase_margin_deg: float) -> tuple[float, float, dict[float, str]]:
    """(lowest, highest) operator sensitivity in 1..10 (0.5 steps) whose loop the node accepts (its own
    `loop_check` with its floors), contiguous around 5, and why each one outside is refused."""
    from boom_slope.control.params import loop_check
    from boom_slope.control.runtime import SENSITIVITY_NOMINAL, sensitivity_gain

    def why(s: float) -> str | None:
        return loop_check(filt, plant, sensitivity_gain(s), min_gain_margin_db, min_phase_margin_deg)

    ends = {s: why(s) for s in (SENSITIVITY_STEPS[0], SENSITIVITY_STEPS[-1])}
    if all(r is None for r in ends.values()):  # the margins are monotone enough in between to skip it
        scan = ends
    else:
        scan = {s: why(s) for s in SENSITIVITY_STEPS}
    refused = {s: r for s, r in scan.items() if r is not None}
    lo = hi = SENSITIVITY_NOMINAL
    while lo - 0.5 >= 1.0 and (lo - 0.5) not in refused:
        lo -= 0.5
    while hi + 0.5 <= 10.0 and (hi + 0.5) not in refused:
        hi += 0.5
    return lo, hi, refused
