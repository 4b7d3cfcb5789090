"""Designing the resonance's rate damping (boom_slope.control.damping) for a plant, and checking it.

The damping loop closes inside the slope loop: the actuator target is u_o + u_d with
u_d = -g W(s) s θ, W(s) = s / (s + ω_w) · ω_l / (s + ω_l) the washout and the low-pass and θ the
boom's absolute roll (its gyro). What the slope loop then sees (`damped_plant`) is, with S(s) the servo and G = θ/u:

    θ/u_o = G S / (1 + g W s G S)                      (the servo kept as the Plant's own, so
    theta_u' = G / (1 + g W s G S)                      theta_u' S is the line above)
    θ/φ  = G_φ / (1 + g W s G S)                         (the rate is absolute: skyhook)

The gain is set for a target damping of the resonance (`damping.damping_gain`, the second-order
closed form), then checked, with the chosen feedback, over the plant set (boom_slope.control.robustness):
each variant of the physical plant damped by the same gain, the slope loop's margins and damping on it,
and the damping loop's own margins (its loop g W s G S e^(-sτ), τ the gyro's delay and the command's:
the Plant's delay). The highest target of `TARGETS` whose every gated variant holds the floors is taken.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from boom_slope.control.damping import DampingDesign, damping_gain
from boom_slope.control.plant import Plant, Rational

TARGETS = (0.4, 0.3, 0.2, 0.1)  # resonance damping ratios tried, highest first
WASHOUT = 0.1                   # x the resonance: the gyro's bias out, the resonance's rate in (5.7° lead there)
LOWPASS = 4.0                   # x the resonance: the gyro's noise out (14° lag at the resonance)


def _poly(*factors) -> np.ndarray:
    out = np.array([1.0])
    for f in factors:
        out = np.polymul(out, np.asarray(f, float))
    return out


def _add(a, b) -> np.ndarray:
    return np.polyadd(np.asarray(a, float), np.asarray(b, float))


def damped_plant(plant: Plant, damping: DampingDesign, washout: bool = True) -> Plant:
    """The plant the slope loop sees with the rate damping closed around it (module docstring). The
    force paths are kept (they are the actuator's load per its own position) and the delay is the
    slope loop's. The result remembers both (`Plant.damping_loop`): its plant-set variants
    (control.robustness.variant_plant) vary the physical plant and close the same damping around it."""
    if plant.damping_loop is not None:
        raise ValueError(f"plant '{plant.name}' already has a rate damping closed inside")
    g, ww, wl = damping.gain, damping.washout, damping.lowpass
    servo = plant.actuator.servo()
    n, d = plant.theta_u.num, plant.theta_u.den
    ns, ds = servo.num, servo.den
    # 1 + g W s G S = [(s + ww)(s + wl) d ds + g wl s^2 n ns] / [(s + ww)(s + wl) d ds]; without the
    # washout (`washout` false: a design model only, see design._damp) W = wl / (s + wl)
    filters = _poly([1.0, ww], [1.0, wl]) if washout else _poly([1.0, wl])
    rate = [1.0, 0.0, 0.0] if washout else [1.0, 0.0]
    char = _add(_poly(filters, d, ds), g * wl * _poly(rate, n, ns))
    theta_u = Rational(tuple(_poly(n, filters, ds)), tuple(char))
    theta_phi = plant.theta_phi
    if theta_phi is not None:
        # G_phi / (1 + g W s G S), G_phi = p / q
        p, q = theta_phi.num, theta_phi.den
        theta_phi = Rational(tuple(_poly(p, filters, d, ds)), tuple(_poly(q, char)))
    return replace(plant, theta_u=theta_u, theta_phi=theta_phi, theta_phi_with_dampers=None,
                   notes=(*plant.notes, f"rate damping g={g:.4g} closed inside (washout {ww:.3g} rad/s)"),
                   damping_loop=(plant, damping) if washout else None)


def running_plant(plant: Plant, damping: DampingDesign | None) -> Plant:
    """The plant as the runtime runs a design on it: with the design's rate damping closed inside.
    Itself without an active damping, or when it already has one inside (a design made on it)."""
    if damping is None or not damping.active or plant.damping_loop is not None:
        return plant
    return damped_plant(plant, damping)


@dataclass(frozen=True)
class InnerMargins:
    gain_margin_db: float
    phase_margin_deg: float


def inner_margins(plant: Plant, damping: DampingDesign, points: int = 4000) -> InnerMargins:
    """The damping loop's margins: L(jω) = g W(jω) jω G S e^(-jωτ) on a log grid (no crossing: inf)."""
    wn, zeta = plant.resonance()
    w = np.logspace(math.log10(wn / 100.0), math.log10(math.pi * plant.loop_rate), points)
    s = 1j * w
    if zeta < 0.01:
        # an undamped resonance (paper_pendulum's ζ = 0) turns the phase by 180° in a jump the grid cannot
        # place: evaluated 0.01 ω_n right of the axis (the poles 0.01 ω_n more damped) it turns smoothly
        s = s + 0.01 * wn
    L = (damping.gain * s * s / (s + damping.washout) * damping.lowpass / (s + damping.lowpass)
         * plant.theta_u(s) * plant.actuator.servo()(s) * np.exp(-s * plant.delay))
    mag = np.abs(L)
    # the phase unwrapped from the low end, where the loop is g k s^2 / ω_w: 180° (a small negative real)
    phase = np.degrees(np.unwrap(np.angle(L)))
    phase -= 360.0 * math.floor(phase[0] / 360.0)          # phase[0] in [0°, 360°)
    gm = math.inf
    for i in np.nonzero(np.diff(np.signbit(phase + 180.0)))[0]:  # falling through -180°: the critical point
        gm = min(gm, -20.0 * math.log10(max(float(mag[i]), 1e-300)))
    pm = math.inf
    for i in np.nonzero(np.diff(np.signbit(mag - 1.0)))[0]:
        pm = min(pm, 180.0 - abs(float(phase[i])))  # the angle from -1 (negative: past it)
    return InnerMargins(gm, pm)


@dataclass(frozen=True)
class DampingChoice:
    damping: DampingDesign | None
    target: float | None
    resonance_damping: float | None   # of θ/u' (the damped plant's slowest pair), nominal
    inner: InnerMargins | None
    worst: dict
    note: str


def check_damping(controller, plant: Plant, damping: DampingDesign, min_gain_margin_db: float,
                  min_phase_margin_deg: float, damping_floor) -> tuple[str | None, dict]:
    """(why not, worst figures) of the slope loop `controller` with `damping` over the plant set."""
    from boom_slope.control.robustness import PLANT_SET, loop_figures, variant_plant

    worst = {"gain_margin_db": math.inf, "phase_margin_deg": math.inf, "min_damping": math.inf,
             "inner_gain_margin_db": math.inf, "inner_phase_margin_deg": math.inf}
    why = None
    for v in (None, *PLANT_SET):
        q = plant if v is None else variant_plant(plant, v)
        name = "nominal plant" if v is None else v.name
        inner = inner_margins(q, damping)
        try:
            f = loop_figures(controller, damped_plant(q, damping))
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            return f"with the {name}: {exc}", worst
        worst["gain_margin_db"] = min(worst["gain_margin_db"], f.gain_margin_db)
        worst["phase_margin_deg"] = min(worst["phase_margin_deg"], f.phase_margin_deg)
        worst["min_damping"] = min(worst["min_damping"], f.min_damping)
        worst["inner_gain_margin_db"] = min(worst["inner_gain_margin_db"], inner.gain_margin_db)
        worst["inner_phase_margin_deg"] = min(worst["inner_phase_margin_deg"], inner.phase_margin_deg)
        if why is None and (v is None or v.gate):
            if not f.stable:
                why = f"with the {name}: the loop is unstable"
            elif f.gain_margin_db < min_gain_margin_db or inner.gain_margin_db < min_gain_margin_db:
                why = (f"with the {name}: gain margin {min(f.gain_margin_db, inner.gain_margin_db):.1f} dB "
                       f"< {min_gain_margin_db} dB")
            elif f.phase_margin_deg < min_phase_margin_deg or inner.phase_margin_deg < min_phase_margin_deg:
                why = (f"with the {name}: phase margin {min(f.phase_margin_deg, inner.phase_margin_deg):.1f}° "
                       f"< {min_phase_margin_deg}°")
            elif f.min_damping < damping_floor(q) - 1e-9:
                why = f"with the {name}: a closed-loop pole is damped {f.min_damping:.3f} < {damping_floor(q):.3f}"
    return why, worst


def choose_damping(controller, plant: Plant, min_gain_margin_db: float, min_phase_margin_deg: float,
                   damping_floor, targets=TARGETS) -> DampingChoice:
    """The highest target damping whose gain holds the floors over the plant set with this slope loop."""
    wn, zeta = plant.resonance()
    k = plant.theta_u.dc_gain()
    refusals = []
    for target in targets:
        if target <= zeta:
            continue
        design = DampingDesign(damping_gain(k, wn, zeta, target), WASHOUT * wn, plant.loop_rate, LOWPASS * wn)
        why, worst = check_damping(controller, plant, design, min_gain_margin_db, min_phase_margin_deg,
                                   damping_floor)
        if why is None:
            return DampingChoice(design, target, damped_plant(plant, design).resonance()[1],
                                 inner_margins(plant, design), worst,
                                 f"rate damping for ζ {target:g} (gain {design.gain:.4g} per rad/s)")
        refusals.append(f"ζ {target:g}: {why}")
    return DampingChoice(None, None, None, None, {}, "no rate damping: " + "; ".join(refusals))


__all__ = ["DampingChoice", "check_damping", "choose_damping", "damped_plant", "inner_margins"]
