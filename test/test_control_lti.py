"""The sampled-loop toolkit against python-control (an independent implementation): discretisation,
frequency responses, closed-loop poles, margins, lifted simulation and second-order sections."""
from __future__ import annotations

import math

import control
import numpy as np
import pytest

from boom_slope.control.lqg import lqg_design
from boom_slope.control.lti import (
    DiscreteSS,
    closed_loop,
    freqresp_zinv,
    loop_response,
    margins,
    sample_plant,
    sos_freqresp,
    ss_from_sos,
    tustin,
    with_accumulator,
)
from boom_slope.control.paper_lead import paper_lead_design
from boom_slope.control.plant import Rational
from boom_slope.control.reference import lab_cable_plant


@pytest.fixture(scope="module")
def lab():
    return lab_cable_plant()


@pytest.fixture(scope="module")
def lead(lab):
    wp, _ = lab.resonance()
    return paper_lead_design(lab, 20.0, 0.35 * wp, 0.5, 8 * wp, 4 * wp)


def _pc_loop(plant, design):
    """The sampled loop built with python-control alone: ZOH plant x servo, the delay, Tustin controller."""
    T = plant.period
    G = control.tf(list(plant.actuated().num), list(plant.actuated().den))
    Gd = control.sample_system(G, T, "zoh")
    delay = control.tf([1.0], [1.0] + [0.0] * plant.delay_samples, T)
    C = control.tf(list(design.continuous.num), list(design.continuous.den))
    Cd = control.sample_system(C, T, "tustin", prewarp_frequency=design.prewarp)
    return Cd * delay * Gd


@pytest.mark.parametrize("prewarp", [None, 3.0])
def test_tustin_matches_python_control(prewarp):
    tf = Rational((2.0, 3.0, 1.0), (1.0, 0.4, 9.0))
    T = 0.02
    b, a = tustin(tf, T, prewarp)
    pc = control.sample_system(control.tf(list(tf.num), list(tf.den)), T, "tustin", prewarp_frequency=prewarp)
    w = np.geomspace(0.1, 100, 50)
    np.testing.assert_allclose(freqresp_zinv(b, a, w, T), pc(np.exp(1j * w * T)), rtol=1e-10)


def test_sampled_plant_matches_python_control_zoh(lab):
    sp = sample_plant(lab)
    T = lab.period
    G = control.tf(list(lab.actuated().num), list(lab.actuated().den))
    Gd = control.sample_system(G, T, "zoh") * control.tf([1.0], [1.0] + [0.0] * lab.delay_samples, T)
    w = np.geomspace(0.05, 0.99 * math.pi / T, 60)
    np.testing.assert_allclose(sp.loop.freqresp(w), Gd(np.exp(1j * w * T)), rtol=1e-8)
    np.testing.assert_allclose(sp.ss.freqresp(w), Gd(np.exp(1j * w * T)), rtol=1e-8)


def test_closed_loop_poles_match_python_control_feedback(lab, lead):
    L = _pc_loop(lab, lead)
    pc_poles = np.sort_complex(control.poles(control.feedback(L, 1)))
    ours = closed_loop(lead.controller(), sample_plant(lab)).poles()
    ours = np.sort_complex(ours[np.abs(ours) > 1e-9])
    pc_poles = np.sort_complex(pc_poles[np.abs(pc_poles) > 1e-9])
    assert len(ours) == len(pc_poles)
    # polynomial roots are the less accurate side here; the lab plant is well conditioned enough
    np.testing.assert_allclose(ours, pc_poles, atol=1e-6)


@pytest.mark.filterwarnings("ignore:stability_margins")
def test_margins_match_python_control(lab, lead):
    L = _pc_loop(lab, lead)
    gm, pm, _, _, wgc, _ = control.stability_margins(L)
    m = margins(lead.controller(), sample_plant(lab))
    assert m.gain_margin_db == pytest.approx(20 * math.log10(gm), abs=0.01)
    assert m.phase_margin_deg == pytest.approx(pm, abs=0.05)
    assert m.crossover == pytest.approx(wgc, rel=1e-3)
    w = np.geomspace(1e-2, 0.99 * math.pi / lab.period, 3000)
    # python-control evaluates expanded polynomials, which lose digits near z = 1 (the integrator)
    np.testing.assert_allclose(loop_response(lead.controller(), sample_plant(lab), w),
                               L(np.exp(1j * w * lab.period)), rtol=1e-5)
    S_peak = np.max(np.abs(1 / (1 + L(np.exp(1j * w * lab.period)))))
    assert m.sensitivity_peak_db == pytest.approx(20 * math.log10(S_peak), abs=0.02)


def test_delay_margin_is_what_destabilises(lab, lead):
    """Adding the reported delay margin (rounded down to whole samples) keeps the loop stable, one more
    sample beyond it does not."""
    from dataclasses import replace

    m = margins(lead.controller(), sample_plant(lab))
    extra = int(m.delay_margin / lab.period)
    stable = replace(lab, delay=lab.delay + extra * lab.period - 1e-6)
    unstable = replace(lab, delay=lab.delay + (extra + 1) * lab.period + 1e-6)
    radius = [np.max(np.abs(closed_loop(lead.controller(), sample_plant(p)).poles())) for p in (stable, unstable)]
    assert radius[0] < 1.0 < radius[1]


def test_lifted_simulation_matches_python_control(lab, lead):
    cl = closed_loop(lead.controller(), sample_plant(lab), full=True)
    rng = np.random.default_rng(3)
    w = np.cumsum(rng.normal(size=700)) * 1e-3
    ours = cl.simulate(w)
    pc = control.ss(cl.A, cl.B, cl.C, cl.D, lab.period)
    ref = control.forced_response(pc, np.arange(len(w)) * lab.period, w).outputs
    np.testing.assert_allclose(ours.T, ref, atol=1e-12)


def test_sections_keep_the_frequency_response_of_a_high_order_filter(lab):
    wp, _ = lab.resonance()
    d = lqg_design(lab, 1.0, 1.0, 0.5 * wp, 1.0 * wp)
    w = np.geomspace(0.01, 0.99 * math.pi / lab.period, 200)
    np.testing.assert_allclose(sos_freqresp(d.sections(), w, lab.period), d.increment.freqresp(w), rtol=1e-8)
    back = ss_from_sos(d.sections(), lab.period)
    np.testing.assert_allclose(back.freqresp(w), d.increment.freqresp(w), rtol=1e-8)


def test_accumulator_adds_a_pole_at_one():
    inc = DiscreteSS(np.array([[0.5]]), np.array([[1.0]]), np.array([[0.2]]), np.array([[0.1]]), 0.1)
    d = with_accumulator(inc)
    poles = np.sort(d.poles().real)
    np.testing.assert_allclose(poles, [0.5, 1.0])
    w = np.array([0.3, 2.0])
    z = np.exp(1j * w * 0.1)
    np.testing.assert_allclose(d.freqresp(w), inc.freqresp(w) / (1 - 1 / z), rtol=1e-12)


def test_an_undamped_pole_on_the_frequency_grid_does_not_break_the_margins(lab, lead):
    """The paper's pendulum has no damping: its sampled poles sit on the unit circle, and the margins'
    search can land on them exactly. The response there is unbounded, not an error, and the loop's
    margins come out."""
    w0 = 2.0
    T = 0.02
    A = np.array([[math.cos(w0 * T), -math.sin(w0 * T)], [math.sin(w0 * T), math.cos(w0 * T)]])
    ss = DiscreteSS(A, np.array([[1.0], [0.0]]), np.array([[0.0, 1.0]]), np.zeros((1, 1)), T)
    h = ss.freqresp(np.array([w0, 1.0]))
    assert np.all(np.isfinite(h)) and abs(h[0]) > 1e6 * abs(h[1])
    from dataclasses import replace

    undamped = replace(lab, theta_u=Rational((*lab.theta_u.num[:1], 0.0, *lab.theta_u.num[2:]),
                                             (*lab.theta_u.den[:1], 0.0, *lab.theta_u.den[2:])))
    design = paper_lead_design(undamped, 2.0, 0.35 * lab.resonance()[0], 0.5, 8 * lab.resonance()[0],
                               4 * lab.resonance()[0])
    m = margins(design.controller(), sample_plant(undamped))
    assert math.isfinite(m.phase_margin_deg) and math.isfinite(m.crossover)
