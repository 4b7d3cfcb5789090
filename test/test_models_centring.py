"""The centring element (a torsion spring and damper between frame and boom, on the boom's roll relative
to the frame): closed forms on the paper's pendulum, the fast path against the generic mechanism with
it, energy with its potential, and nothing changed to the bit where a preset has none."""
from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from model_checks import assert_fast_path_equals_mechanism, random_inputs
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from boom_slope.config import load_param_file, preset_path
from boom_slope.models import Inputs, ModelError, Suspension, load_suspension
from boom_slope.models.kernels import FastModel
from boom_slope.models.linear import linear_model_from_kinematics
from boom_slope.models.mechanism import GRAVITY

OLD_PRESETS = ["paper_pendulum", "lab_cable", "inuma_sprayer", "trapezium_example", "curved_profile_example"]


def sections(preset: str) -> dict:
    return copy.deepcopy(load_param_file(preset_path(preset))["/**"])


def with_centring(preset: str, stiffness: float, damping: float = 0.0, **machine) -> Suspension:
    data = sections(preset)
    data["machine"].update(centring_stiffness=stiffness, centring_damping=damping, **machine)
    return Suspension(data["machine"], data["actuator"], data["sensors"], name=f"{preset}+spring")


# ---- nothing changes where there is no centring element ------------------------------------------
@pytest.mark.parametrize("preset", OLD_PRESETS)
def test_no_centring_element_leaves_every_preset_unchanged_to_the_bit(preset):
    """The presets have none (0 by default): the fast path, the statics and the linear model give the
    same bits as a model assembled the way it was before the element existed (no stiffness argument,
    the joints' damping alone)."""
    susp = load_suspension(preset)
    assert susp.params["centring_stiffness"] == 0.0 and susp.params["centring_damping"] == 0.0
    P = susp.params
    plain = FastModel(susp.kernel, P["boom_mass"], P["boom_inertia"], P["joint_damping"], susp.fast.dampers,
                      susp.gravity)
    assert susp.fast.c_joint == P["joint_damping"]
    rng = np.random.default_rng(5)
    for _ in range(20):
        state, inputs = random_inputs(susp, rng)
        susp.reset()
        a = susp.evaluate(state, inputs)
        e = susp.energy(state, inputs)
        susp.reset()
        b = plain.evaluate(state, inputs)
        f = plain.energy(state, inputs[0], inputs[1], inputs[3], inputs[4])
        assert a == b and e == f  # exact, not approximate
    kin = susp.reference.boom_kinematics(susp.rest_theta, susp.rest_u)
    old = linear_model_from_kinematics(
        kin, mass=P["boom_mass"], inertia=P["boom_inertia"], gravity=susp.gravity, joint_damping=P["joint_damping"],
        dampers=[((f.real, f.imag), (d.real, d.imag), k) for f, d, k in susp.fast.dampers],
        actuator=susp.actuator_name, actuator_unit=susp.actuator_unit, force_unit=susp.force_unit,
        rest_u=susp.rest_u, rest_theta=susp.rest_theta)
    assert susp.linearize().to_dict() == old.to_dict()
    # a zero written out is the default
    explicit = with_centring(preset, 0.0, 0.0)
    assert explicit.rest_theta == susp.rest_theta
    assert explicit.linearize().to_dict() == susp.linearize().to_dict()


# ---- closed forms on the paper's pendulum ----------------------------------------------------------
PENDULUM = sections("paper_pendulum")["machine"]
M, INERTIA = PENDULUM["boom_mass"], PENDULUM["boom_inertia"]
R1 = math.hypot(*(np.subtract(PENDULUM["boom_joint"], PENDULUM["pivot"])))  # CG at the boom joint


@pytest.mark.parametrize("k", [5.0e3, 6.0e4, 3.0e5])
def test_pendulum_natural_frequency_with_a_torsion_spring(k):
    """Cylinder blocked, the rod, cylinder and boom are one rigid body turning about the pivot:
    ω² = (m g r1 + k) / (I + m r1²), ζ = c / (2 sqrt(K M)), and θ/φ at DC = k / (m g r1 + k)."""
    c = 800.0
    susp = with_centring("paper_pendulum", k, c)
    lin = susp.linearize()
    K, Mg = M * GRAVITY * R1 + k, INERTIA + M * R1 ** 2
    assert lin.natural_frequency == pytest.approx(math.sqrt(K / Mg), rel=1e-9)
    assert lin.damping_ratio == pytest.approx(c / (2.0 * math.sqrt(K * Mg)), rel=1e-9)
    assert lin.dc_gain_phi == pytest.approx(k / K, rel=1e-9)
    # the actuator's DC gain falls by the share of gravity in the stiffness
    plain = load_suspension("paper_pendulum").linearize()
    assert lin.dc_gain == pytest.approx(plain.dc_gain * M * GRAVITY * R1 / K, rel=1e-9)
    # the anti-resonance stays √(g / r1): the spring is not in the actuator's path
    assert lin.anti_resonance == pytest.approx(plain.anti_resonance, rel=1e-9)


def test_pendulum_free_swing_has_the_closed_form_period():
    """The nonlinear model (what the simulator integrates), undamped, small swing: the period from
    its zero crossings is 2π sqrt((I + m r1²) / (m g r1 + k))."""
    k = 6.0e4
    susp = with_centring("paper_pendulum", k)
    omega = math.sqrt((M * GRAVITY * R1 + k) / (INERTIA + M * R1 ** 2))
    still = susp.rest_inputs
    duration = 6.0 * 2.0 * math.pi / omega
    sol = solve_ivp(lambda t, x: susp.derivatives(t, x, still), (0.0, duration), [susp.rest_theta + 1e-4, 0.0],
                    method="DOP853", rtol=1e-11, atol=1e-15, dense_output=True)
    t = np.linspace(0.0, duration, 6000)
    y = sol.sol(t)[0] - susp.rest_theta
    ups = [brentq(lambda s: sol.sol(s)[0] - susp.rest_theta, t[i], t[i + 1])
           for i in range(len(t) - 1) if y[i] < 0.0 <= y[i + 1]]
    assert len(ups) >= 5
    period = (ups[-1] - ups[0]) / (len(ups) - 1)
    assert period == pytest.approx(2.0 * math.pi / omega, rel=1e-5)


@pytest.mark.parametrize("roll_deg", [-15.0, -4.0, 3.0, 12.0])
def test_pendulum_rests_where_the_spring_balances_gravity(roll_deg):
    """Frame rolled by φ, actuator at rest: m g r1 sin θ + k (θ - φ) = 0 (exact, not small-angle)."""
    k = 6.0e4
    phi = math.radians(roll_deg)
    susp = with_centring("paper_pendulum", k)
    theta = susp.equilibrium(susp.rest_u, 0.0, roll=phi)
    expected = brentq(lambda th: M * GRAVITY * R1 * math.sin(th) + k * (th - phi), -1.0, 1.0, xtol=1e-15)
    assert theta == pytest.approx(expected, abs=1e-11)
    # and a level frame leaves the balanced boom level: the spring is relaxed as drawn
    assert susp.rest_theta == pytest.approx(0.0, abs=1e-12)


# ---- the general case: fast path against the generic mechanism, energy, linearisation --------------
SPRUNG = [("paper_pendulum", 4.0e4), ("lab_cable", 30.0), ("inuma_sprayer", 2.0e3), ("trapezium_example", 5.0e4),
          ("curved_profile_example", 2.0e4)]


@pytest.mark.parametrize("preset,k", SPRUNG)
def test_fast_path_equals_generic_mechanism_with_a_centring_element(preset, k):
    susp = with_centring(preset, k, 0.05 * k)
    assert_fast_path_equals_mechanism(susp, np.random.default_rng(17), 6)
    # the spring changed the motion (the check above is not of two identical models)
    plain = load_suspension(preset)
    state, inputs = random_inputs(susp, np.random.default_rng(17))
    assert abs(susp.evaluate(state, inputs)[0] - plain.evaluate(state, inputs)[0]) > 1e-6


@pytest.mark.parametrize("preset,k", SPRUNG)
def test_linear_model_with_a_centring_element_equals_numerical_linearisation(preset, k):
    susp = with_centring(preset, k, 0.05 * k)
    lin = susp.linearize()
    m, c, stiff = lin.den
    theta0, u0 = susp.rest_theta, susp.rest_u

    def dd(i, h):
        vals = []
        for sign in (1.0, -1.0):
            x = [theta0, 0.0, u0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
            x[i] += sign * h
            vals.append(susp.evaluate((x[0], x[1]), Inputs(*x[2:]))[0])
        return (vals[0] - vals[1]) / (2.0 * h)

    scale = abs(stiff / m)
    assert dd(0, 1e-5) == pytest.approx(-stiff / m, rel=1e-6)
    assert dd(1, 1e-4) == pytest.approx(-c / m, rel=1e-6)
    assert abs(dd(5, 1e-5) - lin.num_phi[2] / m) <= 1e-6 * scale
    assert abs(dd(6, 1e-4) - lin.num_phi[1] / m) <= 1e-6 * abs(c / m)
    assert abs(dd(2, 1e-5 * max(1.0, abs(u0))) - lin.num_u[2] / m) <= 1e-6 * max(scale, abs(lin.num_u[2] / m))
    # the spring adds k to both constant terms, so their difference (what a slope needs of the actuator)
    # is the suspension's own
    plain = load_suspension(preset).linearize()
    assert stiff - lin.num_phi[2] == pytest.approx(plain.stiffness - plain.num_phi[2], rel=1e-6,
                                                   abs=1e-9 * plain.stiffness)


@pytest.mark.parametrize("preset,k", SPRUNG)
def test_undamped_sprung_model_conserves_energy(preset, k):
    data = sections(preset)
    data["machine"].update(joint_damping=0.0, damper_coefficient=0.0, centring_stiffness=k)
    susp = Suspension(data["machine"], data["actuator"], data["sensors"])
    still = Inputs(susp.rest_u, roll=0.03)  # a rolled frame: the spring is loaded
    theta_rest = susp.equilibrium(susp.rest_u, susp.rest_theta, roll=0.03)
    x0 = [theta_rest + 0.05, 0.0]
    period = 2.0 * math.pi / susp.linearize().natural_frequency
    sol = solve_ivp(lambda t, x: susp.derivatives(t, x, still), (0.0, 3.0 * period), x0, method="DOP853",
                    rtol=1e-12, atol=1e-14, dense_output=True)
    energies = [susp.energy(sol.sol(t), still) for t in np.linspace(0.0, 3.0 * period, 60)]
    swing = susp.energy(x0, still) - susp.energy((theta_rest, 0.0), still)
    assert swing > 0.0
    assert max(abs(e - energies[0]) for e in energies) <= 1e-8 * swing


def test_a_negative_centring_element_is_refused():
    for key in ("centring_stiffness", "centring_damping"):
        data = sections("paper_pendulum")
        data["machine"][key] = -1.0
        with pytest.raises(ModelError) as err:
            Suspension(data["machine"], data["actuator"])
        assert err.value.name == f"machine.{key}"


@pytest.mark.parametrize("preset", ["trapezium_example", "paper_pendulum", "lab_cable"])
def test_centring_spring_holds_no_load_at_rest(preset):
    """Set up relaxed at the suspension's own rest angle: with the centre of gravity off centre the boom
    rests where it rested without the spring, and the frame's vertical acceleration (which scales
    gravity, not the spring) does not move it there: the linear model's a_z-free form holds."""
    data = sections(preset)
    cg = data["machine"]["boom_cg"]
    offset = {"boom_cg": [cg[0] + 0.01, cg[1]]}
    if data["machine"]["suspension"] == "pendulum":
        offset["boom_joint"] = offset["boom_cg"]
    data["machine"].update(offset)
    plain = Suspension(data["machine"], data["actuator"], data["sensors"])
    sprung = with_centring(preset, 3.0 * plain.linearize().stiffness, **offset)
    assert abs(plain.rest_theta) > 1e-4  # the offset does tilt the boom
    assert sprung.rest_theta == pytest.approx(plain.rest_theta, abs=1e-12)
    h = 1e-3
    up = sprung.evaluate(sprung.rest_state, Inputs(sprung.rest_u, accel_z=h))[0]
    down = sprung.evaluate(sprung.rest_state, Inputs(sprung.rest_u, accel_z=-h))[0]
    assert abs(up) <= 1e-9 and abs(down) <= 1e-9
