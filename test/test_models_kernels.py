"""The fast kernels' closure against the generic mechanism's Newton solve: it closes wherever the
generic one does (over the actuator's range and a band of boom rolls, from any warm start), agrees
with it, and its warm start is explicit state that `reset()` forgets."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from boom_slope.models import ClosureError, Inputs, load_suspension
from boom_slope.models.kernels import CableKernel

PRESETS = ["paper_pendulum", "lab_cable", "inuma_sprayer", "trapezium_example", "curved_profile_example", "trailed_24m",
           "trailed_36m"]
SUSPENSIONS = {name: load_suspension(name) for name in PRESETS}
ROLL_BAND = 0.25  # rad of boom roll relative to the frame, either side of rest


def generic_kinematics(susp, theta_rel: float, u: float):
    """The generic mechanism's centre of gravity and its derivatives, or None where it does not
    close (its own Newton from the rest drawing)."""
    ref = susp.reference
    ref.reset()
    try:
        kin = ref.boom_kinematics(theta_rel, u)
    except (ClosureError, np.linalg.LinAlgError):
        return None
    c = complex(*kin["p"])
    if not all(math.isfinite(x) for x in (c.real, c.imag)):
        return None
    return kin


def fraction(susp, x: float) -> float:
    """x in [0, 1] -> an actuator coordinate over the whole range."""
    lo, hi = susp.actuator_range
    return lo + x * (hi - lo)


def _close(a: complex, b: complex, scale: float, rel: float = 1e-9) -> bool:
    return abs(a - b) <= rel * scale


@pytest.mark.parametrize("preset", PRESETS)
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(x=st.floats(0.0, 1.0), roll=st.floats(-ROLL_BAND, ROLL_BAND), x0=st.floats(0.0, 1.0),
       roll0=st.floats(-ROLL_BAND, ROLL_BAND), thd=st.floats(-0.5, 0.5), ud=st.floats(-0.5, 0.5))
def test_fast_kernel_closes_wherever_the_generic_mechanism_does(preset, x, roll, x0, roll0, thd, ud):
    susp = SUSPENSIONS[preset]
    u, u0 = fraction(susp, x), fraction(susp, x0)
    theta_rel = susp.rest_theta + roll
    kin = generic_kinematics(susp, theta_rel, u)
    assume(kin is not None)
    kernel = susp.kernel
    kernel.reset()
    try:  # a warm start from anywhere in the range (where the chain closes there)
        kernel.kin(susp.rest_theta + roll0, u0, 0.1, 0.0)
    except ClosureError:
        kernel.reset()
    scale = abs(susp.cg_rest) + 1.0
    for _ in range(3):  # and again from the solution itself (the former kernel's failure)
        c, c_th, c_u, acc = kernel.kin(theta_rel, u, thd, ud)
        assert _close(c, complex(*kin["p"]), scale)
        assert _close(c_th, complex(*kin["p_theta"]), scale, 1e-8)
        assert _close(c_u, complex(*kin["p_u"]), scale, 1e-8)
        c_vv = (complex(*kin["p_theta_theta"]) * thd * thd + 2.0 * complex(*kin["p_theta_u"]) * thd * ud
                + complex(*kin["p_u_u"]) * ud * ud)
        assert _close(acc, c_vv, scale, 1e-7)
        assert kernel.closure(theta_rel, u) == pytest.approx(c, abs=1e-13 * scale)


def test_the_slanted_step_that_stalled_the_former_newton_closes():
    """θr and u where the former stopping test (|step| < 1e-15 · scale) sat below the residual's
    rounding floor and the iteration never ended, from the warm start it had."""
    susp = SUSPENSIONS["inuma_sprayer"]
    theta_rel, u = 0.00011935918872502116, -0.3409488396005327
    kin = generic_kinematics(susp, theta_rel, u)
    assert kin is not None
    for warm in (susp.cg_rest, complex(*kin["p"])):
        kernel = susp.kernel
        kernel.reset()
        kernel._c = warm
        assert abs(kernel.closure(theta_rel, u) - complex(*kin["p"])) < 1e-12


@pytest.mark.parametrize("preset", ["lab_cable", "inuma_sprayer"])
@settings(max_examples=60, deadline=None)
@given(x=st.floats(0.0, 1.0), roll=st.floats(-ROLL_BAND, ROLL_BAND),
       dy=st.integers(-8, 8), dz=st.integers(-8, 8))
def test_cable_newton_stops_from_within_rounding_of_the_solution(preset, x, roll, dy, dz):
    """The root of the former failure: a stopping test below the residual's rounding floor. From a
    start a few ulp off the solution, every step is rounding noise: the solve must stop at once
    (no restart, no refusal) and return the solution."""
    susp = SUSPENSIONS[preset]
    kernel = susp.kernel
    u, theta_rel = fraction(susp, x), susp.rest_theta + roll
    kernel.reset()
    c = kernel.closure(theta_rel, u)
    start = complex(c.real + dy * 1.2e-16, c.imag + dz * 1.2e-16)
    r = complex(math.cos(theta_rel), math.sin(theta_rel))
    out = kernel._newton(start, kernel._a1 * r - kernel.q, kernel._a2 * r - kernel.q,
                         complex(math.cos(u), -math.sin(u)))
    assert out is not None
    assert abs(out[0] - c) < 1e-14 * kernel.scale


def test_closure_is_accurate_to_its_stated_tolerance():
    """The cable's closure residual, evaluated independently (mechanism's cable length), is at the
    rounding level after the kernel's solve: the stopping bound holds."""
    from boom_slope.models.mechanism import cable_length

    susp = SUSPENSIONS["lab_cable"]
    kernel = susp.kernel
    rng = np.random.default_rng(5)
    kernel.reset()
    for _ in range(200):
        theta_rel = susp.rest_theta + float(rng.uniform(-0.1, 0.1))
        u = fraction(susp, float(rng.uniform(0.0, 1.0)))
        c = kernel.closure(theta_rel, u)
        r = complex(math.cos(theta_rel), math.sin(theta_rel))
        for a, s, clamp, length, wrap in kernel.halves:
            v = c + r * a - kernel.q
            value, _ = cable_length(v.real, v.imag, kernel.R, int(s), clamp + u, wrap)
            assert abs(value - length) < 1e-14 * kernel.scale


@pytest.mark.parametrize("preset", PRESETS)
def test_reset_makes_the_same_calls_give_the_same_bits(preset):
    susp = SUSPENSIONS[preset]
    rng = np.random.default_rng(2)
    lo, hi = susp.actuator_range
    calls = []
    for _ in range(30):
        u = float(rng.uniform(lo, hi) * 0.5 + 0.5 * susp.rest_u)
        state = (susp.equilibrium(u, susp.rest_theta) + float(rng.uniform(-0.02, 0.02)), float(rng.uniform(-0.1, 0.1)))
        calls.append((state, Inputs(u, 0.01, 0.1, float(rng.uniform(-0.03, 0.03)), 0.02, 0.1, 0.3, -0.2)))

    def run():
        susp.reset()
        return [susp.evaluate(s, i) for s, i in calls]

    first = run()
    for s, i in calls[::-1]:  # another history in between
        susp.evaluate(s, i)
    assert run() == first
    fresh = load_suspension(preset)
    assert [fresh.evaluate(s, i) for s, i in calls] == first


def test_cable_kernel_keeps_its_warm_start_as_explicit_state():
    susp = SUSPENSIONS["lab_cable"]
    kernel = susp.kernel
    assert isinstance(kernel, CableKernel)
    kernel.reset()
    assert kernel.last_c == kernel.rest_c
    c = kernel.closure(0.05, 0.2)
    assert kernel.last_c == c != kernel.rest_c
    kernel.reset()
    assert kernel.last_c == kernel.rest_c


def test_a_chain_that_cannot_close_is_still_refused():
    susp = SUSPENSIONS["lab_cable"]
    susp.reset()
    with pytest.raises(ClosureError, match=r"does not close|entered the pulley|unwound"):
        susp.kernel.closure(2.0, 3.0)  # the boom turned on its side: the generic Newton fails too
    assert susp.kernel.closure(0.0, 0.0) == pytest.approx(susp.cg_rest, abs=1e-12)
