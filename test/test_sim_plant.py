"""The plant and its integrator: the RK4(3) pair's order conditions and convergence, error control,
small-amplitude response equal to the linear model, and energy conservation of the undamped plant."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from boom_slope.config import load_param_file, preset_path
from boom_slope.sim import integrate
from boom_slope.sim.integrate import StepStats, Tolerance, integrate_inputs
from boom_slope.sim.plant import RotaryPendulum, SimPlant
from boom_slope.sim.rigs import taper

PRESETS = ["paper_pendulum", "lab_cable", "inuma_sprayer", "trapezium_example", "curved_profile_example"]
ENERGY_DRIFT_BOUND = 1e-6  # largest drift relative to the oscillation's energy, over 600 s at 100 Hz


def _suspension(preset: str, damping: float | None = None):
    from boom_slope.models import suspension_from_dict

    shared = {k: (dict(v) if isinstance(v, dict) else v) for k, v in load_param_file(preset_path(preset))["/**"].items()}
    if damping is not None:
        shared["machine"]["joint_damping"] = damping
        shared["machine"]["damper_coefficient"] = 0.0
    return suspension_from_dict(shared, preset)


@pytest.mark.parametrize("b", [integrate.B4, integrate.B3], ids=["rk4", "embedded-3"])
def test_butcher_tableau_order_conditions(b):
    c, a = integrate.C, integrate.A
    ac = [sum(a[i][j] * c[j] for j in range(len(a[i]))) for i in range(5)]
    assert all(sum(a[i]) == pytest.approx(c[i]) for i in range(1, 5))
    assert sum(b) == pytest.approx(1.0)
    assert sum(bi * ci for bi, ci in zip(b, c)) == pytest.approx(1 / 2)
    assert sum(bi * ci ** 2 for bi, ci in zip(b, c)) == pytest.approx(1 / 3)
    assert sum(bi * x for bi, x in zip(b, ac)) == pytest.approx(1 / 6)
    a_c2 = [sum(a[i][j] * c[j] ** 2 for j in range(len(a[i]))) for i in range(5)]
    a_ac = [sum(a[i][j] * ac[j] for j in range(len(a[i]))) for i in range(5)]
    fourth = [sum(bi * ci ** 3 for bi, ci in zip(b, c)), sum(bi * ci * x for bi, ci, x in zip(b, c, ac)),
              sum(bi * x for bi, x in zip(b, a_c2)), sum(bi * x for bi, x in zip(b, a_ac))]
    is_fourth = np.allclose(fourth, [1 / 4, 1 / 8, 1 / 12, 1 / 24])
    assert is_fourth == (b is integrate.B4)  # RK4 is fourth order, the embedded solution only third


def _swing(plant, h, t_end, amplitude=0.3, error_control=False, tol=None):
    u = plant.rest_u
    state = (plant.rest_state[0] + amplitude, 0.0)
    inputs = (u, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    stats = StepStats()
    th, _om, _ = integrate_inputs(plant.evaluate, state, h, round(t_end / h), lambda t: inputs, tol=tol,
                                 stats=stats, error_control=error_control)
    return np.array(th), stats


def test_rk4_converges_at_fourth_order_on_a_large_nonlinear_swing():
    plant = RotaryPendulum(rod_length=0.5, joint_damping=2.0)
    reference, _ = _swing(plant, 0.0025, 20.0)
    errors = []
    for h in (0.1, 0.05):
        th, _ = _swing(plant, h, 20.0)
        errors.append(abs(th[-1] - reference[-1]))
    assert errors[0] / errors[1] == pytest.approx(16.0, rel=0.15)


def test_error_control_rejects_and_refines_steps_when_the_tolerance_asks():
    plant = RotaryPendulum(rod_length=0.5, joint_damping=2.0)
    reference, _ = _swing(plant, 0.001, 10.0)
    loose, loose_stats = _swing(plant, 0.1, 10.0, error_control=True, tol=Tolerance(1e-2, 1e-1, 1e-2))
    tight, tight_stats = _swing(plant, 0.1, 10.0, error_control=True, tol=Tolerance(1e-9, 1e-8, 1e-9, max_depth=6))
    assert loose_stats.rejected == 0 and tight_stats.rejected > 0
    assert tight_stats.unresolved == 0 and tight_stats.max_error <= 1.0
    err_loose = abs(loose[-1] - reference[::100][-1])
    err_tight = abs(tight[-1] - reference[::100][-1])
    assert err_tight < err_loose / 100
    # the smooth inputs let every step reuse its last stage: four evaluations a step
    assert loose_stats.evaluations == 4 * loose_stats.steps + 1 or loose_stats.evaluations == 4 * loose_stats.steps


def _linear_check(plant, num, den, which: str, amplitude: float):
    """Drive u (or φ) with a small faded sine; the response equals the linear model's."""
    h, T = 0.01, 60.0
    w = 2 * math.pi * 0.15
    n = round(T / h)

    def signal_at(t):
        win, win1, win2 = (float(x[0]) for x in taper(np.array([t]), 0.0, T, 10.0))
        s, c = math.sin(w * t), math.cos(w * t)
        return (amplitude * win * s, amplitude * (win1 * s + win * w * c),
                amplitude * (win2 * s + 2 * win1 * w * c - win * w * w * s))

    u0 = plant.rest_u

    def inputs_at(t):
        x, xd, xdd = signal_at(t)
        if which == "u":
            return (u0 + x, xd, xdd, 0.0, 0.0, 0.0, 0.0, 0.0)
        return (u0, 0.0, 0.0, x, xd, xdd, 0.0, 0.0)

    th, _, _ = integrate_inputs(plant.evaluate, plant.rest_state, h, n, inputs_at)
    t = np.arange(n + 1) * h
    response = np.array(th) - plant.rest_state[0]
    if not np.any(num):  # e.g. an undamped pendulum: frame roll does not reach the boom at all
        assert np.max(np.abs(response)) < 1e-9 * amplitude
        return
    drive = np.array([signal_at(x)[0] for x in t])
    _, linear, _ = signal.lsim((np.trim_zeros(np.asarray(num, float), "f"), den), drive, t)
    scale = np.max(np.abs(linear))
    assert np.max(np.abs(response - linear)) < 2e-3 * scale


@pytest.mark.parametrize("which", ["u", "phi"])
def test_small_amplitude_response_of_the_reference_pendulum_equals_its_closed_form(which):
    plant = RotaryPendulum(mass=25.0, inertia=33.3, rod_length=0.5, joint_damping=5.0)
    c = plant.linear_coefficients()
    _linear_check(plant, c["num_u"] if which == "u" else c["num_phi"], c["den"], which, 1e-4)


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("which", ["u", "phi"])
def test_small_amplitude_response_equals_the_linear_model(preset, which):
    susp = _suspension(preset)
    lin = susp.linearize()
    tf = lin.theta_u if which == "u" else lin.theta_phi
    num = np.asarray(tf.num[0][0], dtype=float)
    den = np.asarray(tf.den[0][0], dtype=float)
    plant = SimPlant(susp, preset)
    span = susp.actuator_range[1] - susp.actuator_range[0]
    _linear_check(plant, num, den, which, 1e-4 * (span if which == "u" else 1.0))


def _energy_drift(model) -> float:
    u = model.rest_u
    inputs = (u, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    start = (model.rest_state[0] + 0.05, 0.0)
    e_rest = model.energy(model.rest_state, inputs)
    e0 = model.energy(start, inputs)
    th, om, _ = integrate_inputs(model.evaluate, start, 0.01, 60000, lambda t: inputs)
    # the largest departure over the run (every 0.25 s and the end), not only where it ended
    along = [model.energy((a, b), inputs) for a, b in zip(th[::25], om[::25])] + [model.energy((th[-1], om[-1]), inputs)]
    return max(abs(e - e0) for e in along) / (e0 - e_rest)


@pytest.mark.parametrize("preset", PRESETS)
def test_undamped_plant_conserves_energy_over_600_s(preset):
    assert _energy_drift(_suspension(preset, damping=0.0)) < ENERGY_DRIFT_BOUND


def test_undamped_reference_pendulum_conserves_energy_over_600_s():
    assert _energy_drift(RotaryPendulum(joint_damping=0.0)) < ENERGY_DRIFT_BOUND
