"""Suspension mechanics: the fast kernels against the generic mechanism, the linear model against a
numerical linearisation and a small-amplitude simulation, energy, power, the paper's structure."""
from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from model_checks import assert_fast_path_equals_mechanism, random_inputs
from scipy.integrate import solve_ivp

from boom_slope.config import list_presets, load_param_file, preset_path
from boom_slope.models import Inputs, Suspension, load_suspension
from boom_slope.models.suspension import TYPE_SPECS

PRESETS = ["paper_pendulum", "lab_cable", "inuma_sprayer", "trapezium_example", "curved_profile_example", "trailed_24m",
           "trailed_36m"]
POINT_KEYS = {kind: [s.name for s in specs if isinstance(s.default, list)] for kind, specs in TYPE_SPECS.items()}


def sections(preset: str) -> dict:
    return copy.deepcopy(load_param_file(preset_path(preset))["/**"])


def perturbed(preset: str, rng: np.random.Generator, scale: float = 0.04) -> Suspension:
    """The preset with every geometry point moved by up to ±scale m, mass properties by ±20 %."""
    data = sections(preset)
    machine = data["machine"]
    for key in POINT_KEYS[machine["suspension"]] + ["boom_cg"]:
        if key == "pulley_centre":
            continue
        machine[key] = [float(x + rng.uniform(-scale, scale)) for x in machine[key]]
    if machine["suspension"] == "pendulum":
        machine["boom_cg"] = list(machine["boom_joint"])  # the paper's boom hangs at its centre of gravity
    machine["boom_mass"] *= float(rng.uniform(0.8, 1.2))
    machine["boom_inertia"] *= float(rng.uniform(0.8, 1.2))
    return Suspension(machine, data["actuator"], data["sensors"], name=f"{preset}~")


def sweep(n_per_preset: int = 4, seed: int = 7):
    rng = np.random.default_rng(seed)
    out = []
    for preset in PRESETS:
        out.append(load_suspension(preset))
        out += [perturbed(preset, rng) for _ in range(n_per_preset)]
    return out


SWEEP = sweep()


@pytest.mark.parametrize("susp", SWEEP, ids=lambda s: s.name)
def test_fast_path_equals_generic_mechanism(susp):
    assert_fast_path_equals_mechanism(susp, np.random.default_rng(11), 5)


def test_dampers_agree_between_fast_and_generic():
    data = sections("inuma_sprayer")
    data["machine"]["damper_coefficient"] = 800.0
    susp = Suspension(data["machine"], data["actuator"], data["sensors"])
    rng = np.random.default_rng(3)
    for _ in range(5):
        state, inputs = random_inputs(susp, rng)
        thdd, force = susp.evaluate(state, inputs)
        _, thdd_ref, force_ref = susp.reference.derivatives(0.0, state, inputs)
        assert abs(thdd - thdd_ref) <= 1e-9 * max(1.0, abs(thdd_ref))
        assert abs(force - force_ref) <= 1e-9 * max(1.0, abs(force_ref))
    # the dampers add damping to the linear model, as the paper's Fig. 11 shows
    plain = load_suspension("inuma_sprayer").linearize().damping_ratio
    assert susp.linearize().damping_ratio > 2.0 * plain


def numerical_linearisation(susp: Suspension) -> dict[str, float]:
    """∂θ''/∂x at rest by central differences of the nonlinear (fast) model."""
    theta0, u0 = susp.rest_theta, susp.rest_u
    base = [theta0, 0.0, u0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    names = ["theta", "theta_dot", "u", "u_dot", "u_ddot", "roll", "roll_rate", "roll_accel", "accel_y", "accel_z"]
    steps = [1e-5, 1e-4, 1e-5 * max(1.0, abs(u0)), 1e-4, 1e-3, 1e-5, 1e-4, 1e-3, 1e-3, 1e-3]
    out = {}
    for i, (name, h) in enumerate(zip(names, steps)):
        vals = []
        for sign in (1.0, -1.0):
            x = list(base)
            x[i] += sign * h
            vals.append(susp.evaluate((x[0], x[1]), Inputs(*x[2:]))[0])
        out[name] = (vals[0] - vals[1]) / (2.0 * h)
    return out


def _close(a, b, rel, scale):
    return abs(a - b) <= rel * scale


@pytest.mark.parametrize("susp", SWEEP, ids=lambda s: s.name)
def test_linear_model_equals_numerical_linearisation(susp):
    lin = susp.linearize()
    d = numerical_linearisation(susp)
    m, c, k = lin.den
    # θ'' = -(c θ' + k θ)/m + (num_u · u)/m + (num_phi · φ)/m + num_ay a_y / m
    expected = {"theta": -k / m, "theta_dot": -c / m,
                "u_ddot": lin.num_u[0] / m, "u_dot": lin.num_u[1] / m, "u": lin.num_u[2] / m,
                "roll_accel": lin.num_phi[0] / m, "roll_rate": lin.num_phi[1] / m, "roll": lin.num_phi[2] / m,
                "accel_y": lin.num_ay / m, "accel_z": 0.0}
    groups = [("theta", "theta_dot"), ("u", "u_dot", "u_ddot"), ("roll", "roll_rate", "roll_accel"),
              ("accel_y", "accel_z")]
    for group in groups:
        scale = max(abs(expected[n]) for n in group) + max(abs(expected["theta"]), 1e-12) * 1e-6
        for name in group:
            assert _close(d[name], expected[name], 1e-6, scale), (name, d[name], expected[name])


@pytest.mark.parametrize("preset", PRESETS)
def test_state_space_matches_transfer_functions(preset):
    lin = load_suspension(preset).linearize()
    sys = lin.state_space()
    w = np.array([0.3, 0.77, 3.1]) * lin.natural_frequency  # not on an undamped pole
    for j, num in enumerate((lin.num_u, lin.num_phi, (0.0, 0.0, lin.num_ay))):
        for wk in w:
            s = 1j * wk
            h_ss = (np.asarray(sys.C) @ np.linalg.solve(s * np.eye(2) - np.asarray(sys.A), np.asarray(sys.B)[:, j])
                    + np.asarray(sys.D)[0, j]).item()
            h_tf = np.polyval(num, s) / np.polyval(lin.den, s)
            assert abs(h_ss - h_tf) <= 1e-9 * (abs(h_tf) + 1e-12)
        # and python-control's transfer functions evaluate to the same
        tf = (lin.theta_u, lin.theta_phi, lin.theta_accel_y)[j]
        assert abs(complex(tf(1j * w[0])) - np.polyval(num, 1j * w[0]) / np.polyval(lin.den, 1j * w[0])) \
            <= 1e-12 * (abs(np.polyval(num, 1j * w[0]) / np.polyval(lin.den, 1j * w[0])) + 1e-12)


@pytest.mark.parametrize("preset", ["lab_cable", "trapezium_example", "curved_profile_example", "paper_pendulum"])
@pytest.mark.parametrize("channel", ["u", "roll"])
def test_small_amplitude_simulation_matches_linear_response(preset, channel):
    susp = load_suspension(preset)
    lin = susp.linearize()
    w = 0.8 * lin.natural_frequency
    amp = 1e-5
    duration = 3.0 * 2.0 * math.pi / lin.natural_frequency

    def inputs(t):
        v, vd, vdd = amp * (1.0 - math.cos(w * t)), amp * w * math.sin(w * t), amp * w * w * math.cos(w * t)
        if channel == "u":
            return Inputs(susp.rest_u + v, vd, vdd)
        return Inputs(susp.rest_u, 0.0, 0.0, v, vd, vdd)

    nonlinear = solve_ivp(lambda t, x: susp.derivatives(t, x, inputs(t)), (0.0, duration), list(susp.rest_state),
                          method="DOP853", rtol=1e-11, atol=1e-14, dense_output=True)
    A, B, C, D = (np.asarray(m) for m in (lin.state_space().A, lin.state_space().B, lin.state_space().C,
                                           lin.state_space().D))
    col = 0 if channel == "u" else 1

    def lin_rhs(t, x):
        return A @ x + B[:, col] * amp * (1.0 - math.cos(w * t))

    linear = solve_ivp(lin_rhs, (0.0, duration), [0.0, 0.0], method="DOP853", rtol=1e-11, atol=1e-16,
                       dense_output=True)
    t = np.linspace(0.0, duration, 400)
    y_lin = (C @ linear.sol(t))[0] + D[0, col] * amp * (1.0 - np.cos(w * t))
    y_nl = nonlinear.sol(t)[0] - susp.rest_theta
    peak = np.max(np.abs(y_lin))
    if preset == "paper_pendulum" and channel == "roll":
        # undamped, pivot at the reference point: the boom does not feel the frame's roll at all
        assert peak == 0.0 and np.max(np.abs(y_nl)) <= 1e-12
        return
    assert peak > 1e-3 * amp  # the channel does move the boom
    assert np.max(np.abs(y_nl - y_lin)) <= 2e-4 * peak  # what is left is the second-order term


@pytest.mark.parametrize("susp", SWEEP, ids=lambda s: s.name)
def test_every_suspension_has_the_papers_structure(susp):
    """Second order over second order: complex zeros (anti-resonance) and complex poles."""
    lin = susp.linearize()
    assert len(lin.poles) == 2 and np.all(np.abs(lin.poles.imag) > 0)
    assert len(lin.zeros) == 2 and np.all(np.abs(lin.zeros.imag) > 0)
    assert lin.has_paper_structure
    assert np.allclose(sorted(np.abs(lin.poles)), [lin.natural_frequency] * 2, rtol=1e-12)
    assert np.allclose(sorted(np.abs(lin.zeros)), [lin.anti_resonance] * 2, rtol=1e-12)
    assert lin.anti_resonance > lin.natural_frequency  # the actuator acts below the anti-resonance
    assert np.isclose(lin.dc_gain, (susp.equilibrium(susp.rest_u + 1e-6, susp.rest_theta)
                                    - susp.equilibrium(susp.rest_u - 1e-6, susp.rest_theta)) / 2e-6, rtol=1e-5)


def undamped(preset: str) -> Suspension:
    data = sections(preset)
    data["machine"]["joint_damping"] = 0.0
    data["machine"]["damper_coefficient"] = 0.0
    data["machine"]["centring_damping"] = 0.0
    return Suspension(data["machine"], data["actuator"], data["sensors"])


@pytest.mark.parametrize("preset", PRESETS)
def test_undamped_model_conserves_energy(preset):
    susp = undamped(preset)
    still = susp.rest_inputs
    x0 = [susp.rest_theta + 0.1, 0.0]
    period = 2.0 * math.pi / susp.linearize().natural_frequency
    sol = solve_ivp(lambda t, x: susp.derivatives(t, x, still), (0.0, 3.0 * period), x0, method="DOP853",
                    rtol=1e-12, atol=1e-14, dense_output=True)
    energies = [susp.energy(sol.sol(t), still) for t in np.linspace(0.0, 3.0 * period, 60)]
    swing = susp.energy(x0, still) - susp.energy(susp.rest_state, still)
    assert swing > 0.0
    assert max(abs(e - energies[0]) for e in energies) <= 1e-8 * swing
    assert np.ptp(sol.sol(np.linspace(0.0, 3.0 * period, 60))[0]) > 0.1  # it did swing


@pytest.mark.parametrize("preset", PRESETS)
def test_actuator_work_equals_energy_change(preset):
    """With the frame still and no damping, dE/dt = F u': the generalized force is the actuator's."""
    susp = undamped(preset)
    lo, hi = susp.actuator_range
    amp = 0.4 * min(hi - susp.rest_u, susp.rest_u - lo)
    w = 1.3 * susp.linearize().natural_frequency

    def inputs(t):
        return Inputs(susp.rest_u + amp * math.sin(w * t), amp * w * math.cos(w * t), -amp * w * w * math.sin(w * t))

    def rhs(t, x):
        inp = inputs(t)
        thdd, force = susp.evaluate(x[:2], inp)
        return [x[1], thdd, force * inp.u_dot]

    duration = 4.0 * math.pi / w
    sol = solve_ivp(rhs, (0.0, duration), [*susp.rest_state, 0.0], method="DOP853", rtol=1e-12, atol=1e-12,
                    dense_output=True)
    t = np.linspace(0.0, duration, 50)
    x = sol.sol(t)
    e0 = susp.energy(susp.rest_state, inputs(0.0))
    change = np.array([susp.energy(x[:2, i], inputs(ti)) - e0 for i, ti in enumerate(t)])
    assert np.max(np.abs(change)) > 1e-3 * susp.params["boom_mass"] * 9.8 * amp  # work was done
    assert np.max(np.abs(change - x[2])) <= 1e-7 * np.max(np.abs(change))


def test_frame_roll_reaches_a_pendulum_only_through_its_joints():
    """Pivot at the frame's reference point: θ/φ is the joint damping's term alone."""
    data = sections("paper_pendulum")
    assert not any(load_suspension("paper_pendulum").linearize().num_phi)
    data["machine"]["joint_damping"] = 500.0
    lin = Suspension(data["machine"], data["actuator"]).linearize()
    assert lin.num_phi[0] == 0.0 and lin.num_phi[2] == 0.0
    assert lin.num_phi[1] == pytest.approx(500.0)


def test_frame_roll_adds_to_the_pulley_angle():
    """Pulley centred at the frame's reference point: at DC, frame roll acts as the pulley's angle."""
    lin = load_suspension("lab_cable").linearize()
    assert lin.dc_gain_phi == pytest.approx(lin.dc_gain, rel=1e-9)
    # the crossed cable counteracts the frame: a frame rolled left-up tilts the boom left-down
    assert lin.dc_gain_phi < 0.0


def test_boom_pose_places_tips_and_sensors_on_the_boom():
    susp = load_suspension("lab_cable")
    theta, u, roll = 0.07, 0.1, -0.03
    theta = susp.equilibrium(u, 0.0) + 0.02
    pose = susp.boom_pose(theta, u, roll, origin=(0.3, 1.5))
    assert pose.theta == theta
    # tips and sensors lie on the boom's line through the centre of gravity, at their distances
    for name, (y, z) in susp.boom_points.items():
        py, pz = getattr(pose, name)
        expect = complex(*pose.cg_world) + complex(math.cos(theta), math.sin(theta)) * complex(y, z)
        assert abs(complex(py, pz) - expect) < 1e-12
    tl, tr = complex(*pose.tip_left), complex(*pose.tip_right)
    assert math.atan2((tl - tr).imag, (tl - tr).real) == pytest.approx(theta, abs=1e-12)
    # the centre of gravity agrees with the generic mechanism (world coordinates)
    q = susp.mechanism.solve_positions(theta, u, roll, origin=(0.3, 1.5))
    assert np.allclose(q[:2], pose.cg_world, atol=1e-12)
    rest = susp.boom_pose(susp.rest_theta, susp.rest_u, 0.0, origin=(0.0, susp.params["frame_height"]))
    assert rest.sensor_left[1] == pytest.approx(susp.params["frame_height"] + susp.params["boom_cg"][1]
                                                + susp.sensors["mount_z"], abs=1e-9)


@pytest.mark.parametrize("preset", PRESETS)
def test_preset_loads_and_uses_ros_parameter_types(preset):
    assert preset in list_presets()
    shared = load_param_file(preset_path(preset))["/**"]
    susp = load_suspension(preset)
    specs = {f"machine.{s.name}": s for s in susp.__class__.__init__.__globals__["COMMON_SPECS"]
             + TYPE_SPECS[susp.kind]}

    def check(name, value):
        assert value is not None, name
        if isinstance(value, dict):
            for k, v in value.items():
                check(f"{name}.{k}", v)
        elif isinstance(value, list):
            assert value and len({type(x) for x in value}) == 1, f"{name}: not a homogeneous list"
            assert not isinstance(value[0], (dict, list)), name
        else:
            assert isinstance(value, (bool, int, float, str)), name
        spec = specs.get(name)
        if spec is not None and spec.kind is float:
            assert isinstance(value, float), f"{name} must be written as a float (ROS types 1 as integer)"

    for section in ("machine", "actuator", "sensors"):
        check(section, shared[section])
    text = preset_path(preset).read_text()
    assert "ASSUMED" in text or preset == "paper_pendulum"
    lin = susp.linearize()
    assert all(math.isfinite(v) for v in (lin.natural_frequency, lin.damping_ratio, lin.dc_gain, lin.anti_resonance))


def test_a_user_file_works_like_a_preset(tmp_path):
    text = preset_path("lab_cable").read_text().replace("boom_mass: 25.0", "boom_mass: 30.0")
    path = tmp_path / "my_boom.yaml"
    path.write_text(text)
    mine = load_suspension(str(path))
    assert mine.params["boom_mass"] == 30.0 and mine.name == "my_boom"
    lab = load_suspension("lab_cable")
    assert mine.linearize().natural_frequency != lab.linearize().natural_frequency
    same = load_suspension(sections("lab_cable"))
    assert same.linearize().to_dict() == lab.linearize().to_dict()


def test_cable_model_is_deterministic_across_warm_starts():
    """The cable's Newton is warm-started: the result must not depend on the history."""
    susp = load_suspension("lab_cable")
    state, inp = (0.05, 0.1), Inputs(0.2, 0.1, 0.0, 0.02)
    first = susp.evaluate(state, inp)
    susp.evaluate((-0.1, 0.0), Inputs(-0.3))
    assert susp.evaluate(state, inp) == pytest.approx(first, rel=1e-13, abs=1e-13)
