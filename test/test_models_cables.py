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
from boom_slope.models.kernels import Inputs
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


@pytest.mark.parametrize("preset", ["lab_cable", "inuma_sprayer"])
def test_tensions_in_motion_are_the_multipliers_at_rest_and_scale_with_vertical_acceleration(preset):
    """Newton for the centre of gravity split along the free cables (tensions_in_motion) against the
    Lagrange multipliers at rest; a frame accelerating vertically by a_z scales both by 1 + a_z / g
    (the boom stays at rest: only the apparent gravity changes), so from a_z = -g on both are slack."""
    susp = suspension_from_dict(_shared(preset), preset)
    u, roll = susp.rest_u + 0.5 * (susp.actuator_range[0] - susp.rest_u), -CHECK_SLOPE
    theta = susp.equilibrium(u, susp.rest_theta + roll, roll)
    static = static_tensions(susp, theta, u, roll)
    moving = susp.cable_tensions((theta, 0.0), Inputs(u, roll=roll))
    assert moving == pytest.approx(static, rel=1e-9)
    for a_z in (-4.0, -9.80665, -12.0, 3.0):
        got = susp.cable_tensions((theta, 0.0), Inputs(u, roll=roll, accel_y=0.0, accel_z=a_z))
        want = tuple(t * (1.0 + a_z / 9.80665) for t in static)
        assert got == pytest.approx(want, rel=1e-9, abs=1e-9 * max(static))
    assert max(susp.cable_tensions((theta, 0.0), Inputs(u, roll=roll, accel_z=-12.0))) < 0.0


def test_the_simulator_reports_a_cable_going_slack_in_motion():
    """A lab_cable copy with the centre of gravity 15 cm off centre (still inside the clamps, so
    accepted: both halves taut at rest) released from 15° off its rest: in the swing the left half
    would have to push. At rest again the recorded tensions are the statics'."""
    from boom_slope.sim.compose import load_machine, run_variant
    from boom_slope.sim.scenario import load_scenario, scenario_from_mapping

    shared = _shared("lab_cable", boom_cg=[0.15, -0.55])
    machine = load_machine(shared | {"name": "lab_cable_cg_off_centre", "source": str(preset_path("lab_cable"))})
    base = load_scenario("slanted_step")
    raw = dict(base.raw) | {"duration": 30.0, "slant": {"slope": 0.0, "ramp_time": 0.0, "release_roll": 0.26}}
    result = run_variant(scenario_from_mapping(raw, "release"), machine, "passive")
    s, m = result.series, result.metrics()
    assert m["cable_slack_events"] >= 1 and m["cable_slack_time"] > 0.0 and m["cable_tension_min"] < 0.0
    slack = np.minimum(s["cable_tension_left"], s["cable_tension_right"]) <= 0.0
    assert m["cable_tension_min"] == pytest.approx(float(np.min(s["cable_tension_left"])))
    assert not slack[-1]
    susp = machine.plant.model
    final = static_tensions(susp, float(s["boom_roll"][-1]), float(s["actuator_position"][-1]),
                            float(s["frame_roll"][-1]))
    # the swing has nearly died out after 30 s: within 1 % of the weight
    weight = susp.params["boom_mass"] * 9.80665
    assert s["cable_tension_left"][-1] == pytest.approx(final[0], abs=0.01 * weight)
    assert s["cable_tension_right"][-1] == pytest.approx(final[1], abs=0.01 * weight)
    from boom_slope.commands.simulate import report

    assert "cable slack" in report([result]) and "no cables" not in report([result])
