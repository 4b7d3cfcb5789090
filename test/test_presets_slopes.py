"""Every machine preset follows real cross-slopes inside its actuator's stroke, on the nonlinear model.

On a cross-slope β the frame rolls with the ground (φ = β) and the boom must rest at θ = β. The
actuator position `boom_slope.models.slopes` finds for it is checked against the generic mechanism
(Lagrange with multipliers, not the fast kernels the search uses) and against the potential energy
(a minimum there); small slopes against the linear model; the static maps u -> θ_eq monotonic and
near the rest gain; the end stops leave the margin the capability claims (an independent
equilibrium solve). The curved profile's design rests on turning the profile about the rod's joint
being the same as rolling the suspension: checked with the profile's angle from the law of cosines.
"""
from __future__ import annotations

import copy
import functools
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from boom_slope.config import list_presets, load_param_file, preset_path
from boom_slope.models import Inputs, Suspension, load_suspension
from boom_slope.models.slopes import (
    DEFAULT_LOAD_LIMIT,
    DEFAULT_ROLL_MARGIN,
    slope_capability,
    slope_point,
    static_map,
    why_not_followable,
)

PRESETS = list_presets()
REQUIRED = math.radians(10.0)  # every preset follows at least ±10° of cross-slope


def sections(preset: str) -> dict:
    return copy.deepcopy(load_param_file(preset_path(preset))["/**"])


@functools.cache
def suspension(preset: str) -> Suspension:
    return load_suspension(preset)


@functools.cache
def capability(preset: str):
    return slope_capability(suspension(preset))


def test_every_machine_preset_is_looked_at():
    assert {"paper_pendulum", "lab_cable", "inuma_sprayer", "trapezium_example", "curved_profile_example"} \
        <= set(PRESETS)


@pytest.mark.parametrize("preset", PRESETS)
def test_preset_follows_ten_degree_slopes_with_margin_left(preset):
    susp, cap = suspension(preset), capability(preset)
    assert cap.slope_max >= REQUIRED, f"{preset}: follows only up to {math.degrees(cap.slope_max):.2f} deg " \
        f"({cap.limit_max})"
    assert cap.slope_min <= -REQUIRED, f"{preset}: follows only down to {math.degrees(cap.slope_min):.2f} deg " \
        f"({cap.limit_min})"
    lo, hi = susp.actuator_range
    stall = susp.actuator_capability.stall_force
    for beta in (-REQUIRED, REQUIRED):
        p = slope_point(susp, beta)
        assert p.monotonic and p.failure is None
        assert lo < p.u < hi and p.to_min > 0.0 and p.to_max > 0.0
        # the actuator still moves the boom both ways: at least the margin of roll towards each end stop,
        # in the sense it acts at rest, with a load it can overcome
        lin = susp.linearize()
        assert np.sign(p.roll_to_max) == np.sign(lin.dc_gain) == -np.sign(p.roll_to_min)
        assert p.roll_authority >= DEFAULT_ROLL_MARGIN
        assert abs(p.load) <= DEFAULT_LOAD_LIMIT * stall
        assert why_not_followable(p, DEFAULT_ROLL_MARGIN, DEFAULT_LOAD_LIMIT, stall) is None


@pytest.mark.parametrize("beta_deg", [-10.0, -4.0, 6.0, 10.0])
@pytest.mark.parametrize("preset", PRESETS)
def test_slope_position_rests_the_boom_parallel_to_the_slope(preset, beta_deg):
    """u_β is a rest position of θ = β on the frame rolled by β for the generic mechanism too, the
    potential energy is least there, and the actuator's load is the generic mechanism's."""
    susp = suspension(preset)
    beta = math.radians(beta_deg)
    p = slope_point(susp, beta)
    inputs = Inputs(p.u, roll=beta)
    lin = susp.linearize()
    _, thdd, force = susp.reference.derivatives(0.0, (beta, 0.0), inputs)
    # an angular acceleration worth 1e-8 rad of offset from the rest angle
    assert abs(thdd) <= 1e-8 * lin.stiffness / lin.mass
    assert force == pytest.approx(p.load, rel=1e-7, abs=1e-9 * susp.actuator_capability.stall_force)
    h = 1e-3
    e_minus, e_0, e_plus = (susp.energy((beta + k * h, 0.0), inputs) for k in (-1, 0, 1))
    curvature = (e_plus - 2.0 * e_0 + e_minus) / (h * h)
    slope_of_energy = (e_plus - e_minus) / (2.0 * h)
    assert curvature > 0.0  # a minimum: stable
    assert abs(slope_of_energy / curvature) < 1e-6  # rad: where the energy is least is θ = β


@pytest.mark.parametrize("preset", PRESETS)
def test_small_slopes_need_what_the_linear_model_says(preset):
    """u_β - u_rest = β (1 - G_φ)/G to first order (central difference: the second order cancels)."""
    susp = suspension(preset)
    lin = susp.linearize()
    beta = math.radians(0.2)
    rate = (slope_point(susp, beta).u - slope_point(susp, -beta).u) / (2.0 * beta)
    assert rate == pytest.approx((1.0 - lin.dc_gain_phi) / lin.dc_gain, rel=1e-4)
    assert slope_point(susp, 0.0).u == pytest.approx(susp.rest_u, abs=1e-9 * (1.0 + abs(susp.rest_u)))


@pytest.mark.parametrize("preset", PRESETS)
def test_static_maps_are_monotonic_and_near_the_rest_gain(preset):
    """On every slope the preset follows, u -> θ_eq is monotonic over the whole stroke and its local
    gain stays within a factor 2 of the rest gain: a controller tuned on the linear model stays tuned."""
    susp, cap = suspension(preset), capability(preset)
    rest_gain = susp.linearize().dc_gain
    for beta in np.linspace(cap.slope_min, cap.slope_max, 7):
        smap = static_map(susp, float(beta))
        assert smap.complete and smap.monotonic, (preset, math.degrees(beta), smap.failure)
        ratios = np.array(smap.gains()) / rest_gain
        assert len(ratios) == len(smap.u) - 1
        assert 0.5 <= ratios.min() and ratios.max() <= 2.0, (preset, math.degrees(beta), ratios.min(), ratios.max())


@pytest.mark.parametrize("preset", PRESETS)
def test_the_limit_is_where_an_end_stop_leaves_just_the_margin(preset):
    """Where the end stops limit the range, the boom's rest angle at the end stop on the steepest
    followable slope (an equilibrium solved here, from the slope) is the slope plus the margin."""
    susp, cap = suspension(preset), capability(preset)
    lo, hi = susp.actuator_range
    rest_gain = susp.linearize().dc_gain
    for beta, why in ((cap.slope_max, cap.limit_max), (cap.slope_min, cap.limit_min)):
        if "end stop" not in why:
            continue
        # towards a steeper slope the actuator runs to the end that turns the boom the slope's way
        end = hi if (beta > 0) == (rest_gain > 0) else lo
        theta = susp.equilibrium(end, beta, roll=beta)
        left = abs(theta - beta)
        # the bisection stops within 0.05° of the limit; the roll left changes by at most 1.4° per degree
        assert left == pytest.approx(cap.roll_margin, abs=math.radians(0.1)), (preset, math.degrees(left))
        assert left >= cap.roll_margin - 1e-9


def test_a_wider_margin_follows_less():
    susp = suspension("lab_cable")
    narrow = slope_capability(susp, roll_margin=math.radians(1.0))
    wide = slope_capability(susp, roll_margin=math.radians(4.0))
    assert wide.slope_max < capability("lab_cable").slope_max < narrow.slope_max
    assert narrow.slope_min < capability("lab_cable").slope_min < wide.slope_min


def profile_angle(machine: dict, u: float) -> float:
    """The profile's rotation from rest when the cylinder is u long: the triangle pivot B, cylinder's
    frame end F and its end H on the profile, by the law of cosines (signed as drawn)."""
    b, f, h = (np.asarray(machine[k], dtype=float) for k in ("profile_pivot", "cylinder_frame", "cylinder_profile"))
    arm, base = np.linalg.norm(h - b), np.linalg.norm(f - b)
    u0 = np.linalg.norm(h - f)
    side = math.copysign(1.0, (f - b)[0] * (h - b)[1] - (f - b)[1] * (h - b)[0])  # the arm's side of B-F

    def angle(length):
        return math.acos((arm * arm + base * base - length * length) / (2.0 * arm * base))

    return side * (angle(u) - angle(u0))


def test_turning_the_curved_profile_about_the_rods_joint_is_rolling_the_suspension():
    """The curved-profile example's design: its profile turns about the rod's frame joint, so the boom
    rests at θ_eq(u, φ) = θ_eq(u_rest, φ + a(u)), a the profile's angle, and G = G_φ da/du."""
    machine = sections("curved_profile_example")["machine"]
    assert machine["profile_pivot"] == machine["rod_frame"]
    susp = suspension("curved_profile_example")
    lo, hi = susp.actuator_range
    for u in np.linspace(lo, hi, 7):
        for phi in (0.0, math.radians(8.0)):
            turned = susp.equilibrium(float(u), phi, roll=phi)
            rolled = susp.equilibrium(susp.rest_u, phi, roll=phi + profile_angle(machine, float(u)))
            assert turned == pytest.approx(rolled, abs=1e-9)
    lin = susp.linearize()
    du = 1e-6
    da_du = (profile_angle(machine, susp.rest_u + du) - profile_angle(machine, susp.rest_u - du)) / (2 * du)
    assert lin.dc_gain == pytest.approx(lin.dc_gain_phi * da_du, rel=1e-6)
    # the identity is the design's, not the model's: with the profile's pivot off the rod's joint it fails
    moved = dict(machine, profile_pivot=[machine["profile_pivot"][0], machine["profile_pivot"][1] - 0.05])
    other = Suspension(moved, sections("curved_profile_example")["actuator"])
    u = float(hi)
    assert abs(other.equilibrium(u, 0.0) - other.equilibrium(other.rest_u, 0.0, roll=profile_angle(moved, u))) > 1e-3


# The first version of the curved-profile example: the rod crossed the roller's normal just above the
# roller (G_φ = -0.29), so turning the profile about B barely turned the boom.
FIRST_CURVED_PROFILE = {
    "suspension": "curved_profile", "boom_mass": 600.0, "boom_inertia": 33000.0, "boom_cg": [0.0, -0.7],
    "boom_half_width": 12.0, "frame_height": 1.5, "joint_damping": 1000.0,
    "profile_pivot": [-0.5, 0.3], "profile_centre": [0.0, 1.0], "roller": [0.0, -0.2], "rod_frame": [-0.5, 0.3],
    "rod_boom": [0.6, -0.4], "cylinder_frame": [0.0, 0.8], "cylinder_profile": [0.0, 0.3],
}
FIRST_CURVED_ACTUATOR = {"type": "hydraulic_cylinder", "stroke_min": 0.42, "stroke_max": 0.58, "max_speed": 0.05,
                         "max_force": 20000.0, "position_resolution": 0.0005}


def test_a_machine_that_cannot_follow_slopes_is_found_out():
    susp = Suspension(FIRST_CURVED_PROFILE, FIRST_CURVED_ACTUATOR, name="first_curved_profile")
    lin = susp.linearize()
    assert lin.dc_gain_phi < 0.0 and lin.has_paper_structure  # a plausible linear model ...
    cap = slope_capability(susp)
    assert cap.followable < math.radians(3.0)  # ... that follows no real slope
    # on a 10° slope no position in the stroke rests the boom parallel to it, and the map turns over
    p = slope_point(susp, math.radians(10.0))
    assert p.u is None and not p.monotonic
    why = why_not_followable(p, DEFAULT_ROLL_MARGIN, DEFAULT_LOAD_LIMIT, susp.actuator_capability.stall_force)
    assert why is not None and why[0] == "static map"
    smap = static_map(susp, math.radians(10.0))
    gains = smap.gains()
    assert min(gains) < 0.0 < max(gains)


def test_a_load_above_the_limit_is_what_stops_a_weak_actuator():
    data = sections("trapezium_example")
    data["actuator"]["max_force"] = 4000.0  # the static load on this machine is about 3 kN
    susp = Suspension(data["machine"], data["actuator"], data["sensors"])
    cap = slope_capability(susp)
    assert cap.limit_max.startswith("the static load") or cap.limit_min.startswith("the static load")
    assert cap.followable < capability("trapezium_example").followable


@pytest.mark.parametrize(("kwargs", "word"), [({"roll_margin": -0.01}, "roll_margin"),
                                               ({"roll_margin": math.nan}, "roll_margin"),
                                               ({"load_limit": 0.0}, "load_limit"),
                                               ({"table_step": 0.0}, "table_step")])
def test_bad_arguments_are_refused_by_name(kwargs, word):
    with pytest.raises(ValueError, match=word):
        slope_capability(suspension("lab_cable"), **kwargs)


def run_model(*args):
    return subprocess.run([sys.executable, "-m", "boom_slope.cli", "model", *args], capture_output=True, text=True,
                          timeout=300)


def test_model_command_prints_the_slope_table():
    out = run_model("curved_profile_example", "--slopes")
    assert out.returncode == 0, out.stderr
    susp, cap = suspension("curved_profile_example"), capability("curved_profile_example")
    assert f"follows cross-slopes from {math.degrees(cap.slope_min):+.2f} to {math.degrees(cap.slope_max):+.2f} deg" \
        in out.stdout
    rows = {}
    for line in out.stdout.splitlines():
        fields = line.split()
        if len(fields) >= 8 and fields[0].lstrip("+-").replace(".", "", 1).isdigit() and fields[1] != "-":
            rows[float(fields[0])] = fields
    # β = 0, ±2.5, ±5, ... out to one step beyond what the machine follows
    expected = [k * 2.5 for k in range(-7, 8)]
    assert sorted(rows) == expected
    for beta_deg, fields in rows.items():
        p = slope_point(susp, math.radians(beta_deg))
        assert float(fields[1]) == pytest.approx(p.u, abs=6e-5)
        assert float(fields[2]) == pytest.approx(p.to_min, abs=6e-5)
        assert float(fields[3]) == pytest.approx(p.to_max, abs=6e-5)
        status = " ".join(fields[9:])  # after slope, u, to u_min, to u_max, roll - / +, gain, load
        assert status == ("ok" if cap.slope_min <= math.radians(beta_deg) <= cap.slope_max else "end stop")
    assert float(rows[0.0][1]) == pytest.approx(susp.rest_u, abs=6e-5)


def test_model_command_slopes_as_json_and_figure(tmp_path):
    png = tmp_path / "slopes.png"
    out = run_model("lab_cable", "--slopes", "--json", "--slopes-plot", str(png))
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    cap = capability("lab_cable")
    assert data["slopes"]["slope_max"] == pytest.approx(cap.slope_max)
    assert data["slopes"]["slope_min"] == pytest.approx(cap.slope_min)
    assert data["slopes"]["roll_margin"] == pytest.approx(DEFAULT_ROLL_MARGIN)
    assert [p["slope"] for p in data["slopes"]["points"]] == pytest.approx([p.slope for p in cap.points])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20000


@pytest.mark.parametrize(("args", "word"), [(["--slopes", "--roll-margin", "-1"], "--roll-margin"),
                                            (["--slopes-plot", "slopes.pdf"], "--slopes-plot"),
                                            (["--slopes-plot", "no/such/dir/slopes.png"], "does not exist")])
def test_model_command_refuses_bad_slope_options(tmp_path, args, word):
    out = subprocess.run([sys.executable, "-m", "boom_slope.cli", "model", "lab_cable", *args], capture_output=True,
                         text=True, timeout=120, cwd=tmp_path)
    assert out.returncode == 2
    assert word in out.stderr
    assert not list(tmp_path.iterdir())  # nothing written
