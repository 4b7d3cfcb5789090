"""Cables cannot push: the cable halves' tensions from the mechanism's multipliers equal the boom's
statics done by hand (weight against two tensions along the free cables, the tangents to the pulley),
and a geometry that would need a cable to push (the centre of gravity 5 cm outside a clamp) is refused
naming the key, while the presets are accepted."""
from __future__ import annotations

import cmath
import math

import numpy as np
import pytest

from boom_slope.config import load_param_file, preset_path
from boom_slope.models import suspension as suspension_module
from boom_slope.models import suspension_from_dict
from boom_slope.models.cables import CHECK_SLOPE, static_tensions
from boom_slope.params import ParameterError


def _shared(preset: str, **machine) -> dict:
    shared = {k: (dict(v) if isinstance(v, dict) else v) for k, v in load_param_file(preset_path(preset))["/**"].items()}
    shared["machine"].update(machine)
    return shared


def hand_statics(susp, theta: float, u: float, roll: float = 0.0):
    """Tensions (left, right) and the residual moment (N m) by hand: the attachments where the closure
    puts the boom, each free cable along the tangent from its attachment to the pulley (crossed: the
    left half leaves on the pulley's right side), and the boom's weight held by the two tensions."""
    p = susp.params
    Q, R = complex(*p["pulley_centre"]), p["pulley_radius"]
    cg_drawn = complex(*p["boom_cg"])
    c = susp.kernel.closure(theta - roll, u)          # centre of gravity in frame coordinates
    rot = cmath.exp(1j * roll)
    c_world = rot * c
    pts = []
    for key, side in (("left_attachment", 1), ("right_attachment", -1)):
        a = complex(*p[key]) - cg_drawn
        A = c_world + cmath.exp(1j * theta) * a
        v = A - rot * Q
        half = math.acos(R / abs(v))
        tangents = [rot * Q + R * cmath.exp(1j * (cmath.phase(v) + s * half)) for s in (1, -1)]
        # crossed: the left half leaves on the right of the pulley's centre (in the frame), the right on the left
        pick = min(tangents, key=lambda t: side * ((t - rot * Q) / rot).real) if p["cable_crossed"] else \
            max(tangents, key=lambda t: side * ((t - rot * Q) / rot).real)
        d = (pick - A) / abs(pick - A)
        pts.append((A, d))
    (_, d1), (_, d2) = pts
    weight = p["boom_mass"] * 9.80665
    tensions = np.linalg.solve(np.array([[d1.real, d2.real], [d1.imag, d2.imag]]), np.array([0.0, weight]))
    moment = sum(((A - c_world).conjugate() * (t * d)).imag for (A, d), t in zip(pts, tensions))
    return (float(tensions[0]), float(tensions[1])), moment


@pytest.mark.parametrize("preset", ["lab_cable", "inuma_sprayer"])
@pytest.mark.parametrize("where", ["rest", "stroke_end_on_slope"])
def test_multipliers_are_the_hand_statics(preset, where):
    susp = suspension_from_dict(_shared(preset), preset)
    if where == "rest":
        theta, u, roll = susp.rest_theta, susp.rest_u, 0.0
    else:
        roll = CHECK_SLOPE
        u = susp.rest_u + 0.8 * (susp.actuator_range[1] - susp.rest_u)
        theta = susp.equilibrium(u, susp.rest_theta + roll, roll)
    got = static_tensions(susp, theta, u, roll)
    want, moment = hand_statics(susp, theta, u, roll)
    weight = susp.params["boom_mass"] * 9.80665
    assert abs(moment) < 1e-6 * weight  # the rest angle is an equilibrium: the hand statics close
    assert got == pytest.approx(want, rel=1e-6)
    assert min(got) > 0.0


def test_a_centre_of_gravity_outside_a_clamp_is_refused_naming_the_key(monkeypatch):
    shared = _shared("lab_cable", boom_cg=[0.30, -0.55])  # 5 cm outside the left clamp (y = 0.25)
    with pytest.raises(ParameterError, match=r"machine\.right_attachment.*push.*at rest") as refused:
        suspension_from_dict(shared, "lab_cg_out")
    # the same geometry without the check: at its rest angle (-43.7°) the hand statics need the right
    # half to push, by the tension the refusal names
    monkeypatch.setattr(suspension_module.Suspension, "_check_cables", lambda self: None)
    susp = suspension_from_dict(shared, "lab_cg_out")
    assert math.degrees(susp.rest_theta) == pytest.approx(-43.7, abs=0.05)
    (left, right), moment = hand_statics(susp, susp.rest_theta, susp.rest_u)
    assert abs(moment) < 1e-6 * 25.0 * 9.80665
    assert right < 0.0 < left
    assert f"tension {right:.3g} N" in str(refused.value)
    assert static_tensions(susp, susp.rest_theta, susp.rest_u) == pytest.approx((left, right), rel=1e-6, abs=1e-9)
