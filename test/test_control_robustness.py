"""Robust by construction: the plant set is what it says (checked against the plants' poles), a
design is refused on the variant that breaks a floor, the supported sensitivity range is the node's own
loop check, and the QP bound is a bound (no feasible trajectory beats it), as is the tip-clearance bound."""
from __future__ import annotations

import math

import numpy as np
import pytest

from boom_slope.control.bound import passive_disturbance, peak_bound, qp_bound, step_response, tip_bound
from boom_slope.control.evaluate import SlantedStep
from boom_slope.control.lqg import lqg_design
from boom_slope.control.params import loop_check
from boom_slope.control.reference import lab_cable_plant
from boom_slope.control.requirements import passive_settling_time
from boom_slope.control.robustness import PLANT_SET, Variant, check, supported_sensitivity, variant_plant
from boom_slope.control.runtime import sensitivity_gain


@pytest.fixture(scope="module")
def lab():
    return lab_cable_plant()


@pytest.fixture(scope="module")
def design(lab):
    wp, _ = lab.resonance()
    return lqg_design(lab, 1.0, 1.0, 0.5 * wp, 1.0 * wp)


@pytest.mark.parametrize("k", [0.7, 0.85, 1.15, 1.3])
def test_resonance_variants_scale_every_pole_and_zero_and_keep_the_static_gains(lab, k):
    q = variant_plant(lab, Variant("r", resonance_scale=k))
    assert q.resonance()[0] == pytest.approx(k * lab.resonance()[0], rel=1e-9)
    assert q.resonance()[1] == pytest.approx(lab.resonance()[1], rel=1e-9)
    assert np.allclose(np.sort_complex(q.theta_u.zeros()), np.sort_complex(k * lab.theta_u.zeros()))
    assert q.theta_u.dc_gain() == pytest.approx(lab.theta_u.dc_gain(), rel=1e-12)
    assert q.theta_phi.dc_gain() == pytest.approx(lab.theta_phi.dc_gain(), rel=1e-12)
    assert q.delay == lab.delay


@pytest.mark.parametrize("k", [0.5, 2.0])
def test_damping_variants_move_the_resonance_along_its_circle(lab, k):
    q = variant_plant(lab, Variant("d", damping_scale=k))
    wp, zp = lab.resonance()
    assert q.resonance()[0] == pytest.approx(wp, rel=1e-9)
    assert q.resonance()[1] == pytest.approx(k * zp, rel=1e-9)
    assert q.theta_u.dc_gain() == pytest.approx(lab.theta_u.dc_gain(), rel=1e-9)
    assert q.theta_phi.dc_gain() == pytest.approx(lab.theta_phi.dc_gain(), rel=1e-9)
    # the zeros are the plant's (only the denominator moved)
    assert np.allclose(np.sort_complex(q.theta_u.zeros()), np.sort_complex(lab.theta_u.zeros()))


def test_delay_variant(lab):
    assert variant_plant(lab, Variant("t", delay_scale=1.5)).delay == pytest.approx(1.5 * lab.delay)


def test_check_reports_every_variant_and_refuses_on_a_gated_one(lab, design):
    rob = check(design.controller(), lab, 6.0, 30.0)
    assert set(rob.variants) == {v.name for v in PLANT_SET}
    assert rob.worst["gain_margin_db"] == min(f.gain_margin_db for f in rob.variants.values())
    assert rob.worst["min_damping"] == min(f.min_damping for f in rob.variants.values())
    strict = check(design.controller(), lab, 60.0, 30.0, stop_at_refusal=True)
    assert strict.refusal is not None and "gain margin" in strict.refusal
    gated = [v.name for v in PLANT_SET if v.gate]
    assert strict.refusal.startswith(f"with the {gated[0]}")
    # a loop made unstable on the +15 % plant by too much gain is refused there or earlier
    hot = design.scaled(8.0)
    refusal = check(hot.controller(), lab, 0.0, 0.0, damping_floor=lambda q: -1.0).refusal
    assert refusal is not None


def test_supported_sensitivity_is_the_node_loop_check(lab, design):
    hot = design.scaled(3.0)  # leaves room for less, not for all of x2.37 more
    lo, hi, refused = supported_sensitivity(hot.increment_filter(), lab, 3.0, 20.0)
    for s in np.arange(lo, hi + 0.25, 0.5):
        assert loop_check(hot.increment_filter(), lab, sensitivity_gain(s), 3.0, 20.0) is None
    if hi < 10.0:
        assert refused[hi + 0.5] == loop_check(hot.increment_filter(), lab, sensitivity_gain(hi + 0.5), 3.0, 20.0)
        assert refused[hi + 0.5] is not None


def test_passive_settling_time_is_the_resonance_decay(lab):
    step = SlantedStep(math.radians(5.0), tolerance=math.radians(0.5))
    wp, zp = lab.resonance()
    assert passive_settling_time(lab, step) == pytest.approx(math.log(10.0) / (zp * wp))


def test_step_response_matches_the_static_gain(lab):
    s = step_response(lab, 0.1, 2000)
    assert s[-1] == pytest.approx(lab.actuated().dc_gain(), rel=1e-3)


def test_qp_bound_is_a_bound(lab):
    from boom_slope.control.evaluate import _lsim

    step = SlantedStep(math.radians(8.0), ramp_time=3.0)
    t = np.arange(0.0, 20.0, lab.period)
    d = passive_disturbance(lab, t, step.angle(t))
    b = qp_bound(lab, t, d)
    assert b.converged
    passive_rms = float(np.sqrt(np.mean(np.interp(b.t, t, d) ** 2)))
    assert b.rms < 0.5 * passive_rms
    # a feasible trajectory: the static change followed at the speed limit once the delay has passed
    need = (1.0 - lab.theta_phi.dc_gain()) / lab.theta_u.dc_gain() * step.angle(b.t)
    u = np.zeros_like(b.t)
    for k in range(1, len(u)):
        if b.t[k] >= lab.delay:
            u[k] = u[k - 1] + np.clip(need[k] - u[k - 1], -lab.actuator.max_velocity * 0.1, lab.actuator.max_velocity * 0.1)
    r = np.interp(b.t, t, d) + _lsim(lab.actuated(), b.t, u)
    assert b.rms <= float(np.sqrt(np.mean(r ** 2))) + 1e-9
    # speed and delay limits held
    assert np.max(np.abs(np.diff(b.target))) <= lab.actuator.max_velocity * 0.1 * (1 + 1e-9)
    assert np.all(b.target[b.t < lab.delay - 1e-9] == pytest.approx(0.0, abs=1e-12))


def test_peak_bound_of_a_still_actuator_is_the_passive_peak(lab):
    """Held at rest over the whole window (the delay longer than it), no path changes anything."""
    step = SlantedStep(math.radians(8.0), ramp_time=3.0)
    t = np.arange(0.0, 20.0, lab.period)
    d = passive_disturbance(lab, t, step.angle(t))
    b = peak_bound(lab, t, d, delay=60.0)
    assert b.converged and b.peak == pytest.approx(float(np.max(np.abs(np.interp(b.t, t, d)))), rel=1e-9)
    assert np.all(b.target == 0.0)


@pytest.mark.parametrize("max_velocity", [3.14, 0.05])  # lab_cable's motor; a slow screw jack
def test_peak_bound_is_a_bound_and_its_path_gives_its_peak(lab, max_velocity):
    from dataclasses import replace

    from scipy import signal

    plant = replace(lab, actuator=replace(lab.actuator, max_velocity=max_velocity))
    step = SlantedStep(math.radians(8.0), ramp_time=3.0)
    t = np.arange(0.0, 20.0, plant.period)
    d = passive_disturbance(plant, t, step.angle(t))
    b = peak_bound(plant, t, d)
    assert b.converged
    dd = np.interp(b.t, t, d)
    # its path, simulated independently (scipy's lsim of θ/u · servo, zero-order hold), gives its peak
    tf = plant.actuated()
    _, moved, _ = signal.lsim((np.asarray(tf.num, float), np.asarray(tf.den, float)), b.target, b.t, interp=False)
    assert np.max(np.abs(dd + moved)) == pytest.approx(b.peak, rel=1e-3, abs=1e-6)
    # within the actuator's speed, at rest for the loop's delay: the peak until then is the passive one
    assert np.max(np.abs(np.diff(b.target))) <= max_velocity * 0.1 * (1 + 1e-9)
    assert np.all(b.target[b.t < plant.delay - 1e-9] == 0.0)
    assert b.peak >= np.max(np.abs(dd[b.t <= plant.delay + 1e-9])) - 1e-12
    # no lower than the least-squares optimum's peak (a path the program could also take)
    q = qp_bound(plant, t, d)
    assert b.peak <= q.peak + 1e-9
    if max_velocity < 1.0:  # too slow to follow 8 degrees in 3 s: a real share of the passive peak is left
        assert 0.1 * np.max(np.abs(dd)) < b.peak < np.max(np.abs(dd))


TIP_Y = (1.0, -1.0)  # m: tips 1 m either side of the centre


def _tip_heights(lab, grid, target, left, right):
    """Tip heights with the actuator on `target` (held between samples), by an independent simulation
    of θ/u · servo (scipy's lsim with a zero-order hold), to first order in the roll."""
    from scipy import signal

    tf = lab.actuated()
    _, roll, _ = signal.lsim((np.asarray(tf.num, float), np.asarray(tf.den, float)), target, grid, interp=False)
    return left + TIP_Y[0] * roll, right + TIP_Y[1] * roll


def test_tip_bound_finds_a_slow_tilt_preventable_and_its_path_keeps_the_tips_up(lab):
    t = np.arange(0.0, 30.0, 0.01)
    # the passive boom's left tip sinks 0.6 m below its rest height of 0.5 m over 10 s and stays there
    sink = 0.6 * np.clip((t - 2.0) / 10.0, 0.0, 1.0)
    left, right = 0.5 - sink, 0.5 + sink
    b = tip_bound(lab, t, left, right, TIP_Y)
    assert b.converged and b.passive_lowest == pytest.approx(-0.1, abs=1e-9)
    assert b.preventable and b.best_lowest > 0.0
    # its path holds the actuator's limits and, simulated independently, gives the lowest tip it claims
    period = b.t[1] - b.t[0]
    assert np.max(np.abs(np.diff(np.concatenate([[0.0], b.target])))) <= lab.actuator.max_velocity * period * (1 + 1e-9)
    assert lab.actuator.position_min - 1e-9 <= np.min(b.target) and np.max(b.target) <= lab.actuator.position_max + 1e-9
    hl, hr = _tip_heights(lab, b.t, b.target, np.interp(b.t, t, left), np.interp(b.t, t, right))
    assert min(np.min(hl), np.min(hr)) == pytest.approx(b.best_lowest, abs=2e-3)
    # and no path does better than it: one of the best is levelling the two (tip heights symmetric)
    assert b.best_lowest <= 0.5 + 1e-9


def test_tip_bound_cannot_save_a_strike_inside_the_loops_delay(lab):
    t = np.arange(0.0, 10.0, 0.01)
    # a dip of the left tip to -0.2 m at once: before the loop's delay has passed nothing can act
    left = np.where(t < 3.0 * lab.delay, 0.5 - 0.7 * np.minimum(t / lab.delay, 1.0), 0.5)
    right = np.full_like(t, 0.5)
    b = tip_bound(lab, t, left, right, TIP_Y, period=lab.delay / 4.0)
    assert b.converged and not b.preventable
    held = b.t < lab.delay - 1e-9
    assert b.best_lowest <= float(np.min(np.interp(b.t[held], t, left))) + 1e-9
