"""Tip protection: the guard's prediction is the closed form of its filtered derivative, its hysteresis
holds, and in the controller the slope loop never lowers a low tip (its increments towards the tip are
dropped, those that lift it pass), both tips low is said and not "fixed" by rolling, unknown heights
change nothing, and preview still changes nothing."""
from __future__ import annotations

import itertools
import math

import pytest

from boom_slope.control.paper_lead import paper_lead_design
from boom_slope.control.reference import lab_cable_plant
from boom_slope.control.runtime import MODE_AUTO, ControllerSettings, RollEstimate, SlopeController
from boom_slope.control.tip_guard import (
    GUARD_BOTH_LOW,
    GUARD_LIFT_LEFT,
    GUARD_LIFT_RIGHT,
    GUARD_NONE,
    TipGuard,
    TipGuardSettings,
)

T = 0.02


@pytest.fixture(scope="module")
def lead():
    lab = lab_cable_plant()
    wp, _ = lab.resonance()
    return paper_lead_design(lab, 20.0, 0.35 * wp, 0.5, 8 * wp, 4 * wp).increment_filter()


def test_prediction_is_height_plus_filtered_falling_rate_times_horizon():
    s = TipGuardSettings(min_tip_height=-10.0, horizon=0.7, rate_time_constant=0.1)
    guard = TipGuard(s)
    rate, h0, dt = -0.4, 1.0, 0.02
    a = dt / (s.rate_time_constant + dt)
    for k in range(40):
        state = guard.update(k * dt, h0 + rate * k * dt, 5.0 + 0.3 * k * dt)
        # first-order filter of a constant derivative from 0: rate (1 - (1 - a)^k)
        filtered = rate * (1.0 - (1.0 - a) ** k)
        assert state.predicted_left == pytest.approx(h0 + rate * k * dt + filtered * s.horizon, abs=1e-12)
        # a rising tip is predicted at its present height (only falling counts)
        assert state.predicted_right == pytest.approx(5.0 + 0.3 * k * dt, abs=1e-12)
        assert state.action == GUARD_NONE


def test_hysteresis_low_below_min_released_only_above_min_plus_release():
    s = TipGuardSettings(min_tip_height=0.3, horizon=0.0, release=0.05)
    guard = TipGuard(s)
    seq = [(0.5, GUARD_NONE), (0.31, GUARD_NONE), (0.29, GUARD_LIFT_LEFT), (0.32, GUARD_LIFT_LEFT),
           (0.349, GUARD_LIFT_LEFT), (0.351, GUARD_NONE), (0.33, GUARD_NONE)]
    for k, (h, expected) in enumerate(seq):
        state = guard.update(k * T, h, 1.0)
        assert state.action == expected, (h, state)
    state = guard.update(10.0, 1.0, 0.1)
    assert state.action == GUARD_LIFT_RIGHT and "right" in state.reason and state.lift_direction == -1
    state = guard.update(10.02, 0.1, 0.1)
    assert state.action == GUARD_BOTH_LOW and state.lift_direction == 0 and "both" in state.reason


def test_unknown_heights_forget_the_tip():
    guard = TipGuard(TipGuardSettings(min_tip_height=0.3, horizon=0.0))
    assert guard.update(0.0, 0.1, 1.0).action == GUARD_LIFT_LEFT
    state = guard.update(0.02, math.nan, 1.0)
    assert state.action == GUARD_NONE and math.isnan(state.predicted_left)


@pytest.mark.parametrize("bad", [dict(horizon=-1.0), dict(release=0.0), dict(rate_time_constant=0.0),
                                 dict(min_tip_height=math.nan)])
def test_bad_settings_are_refused_by_name(bad):
    values = dict(min_tip_height=0.2) | bad
    with pytest.raises(ValueError, match=next(iter(bad))):
        TipGuardSettings(**values)


def run(controller, tips, n=50, roll=0.02, actuator=0.0):
    """Steps with a constant roll error and tip heights; the actuator is where it was told."""
    commands, statuses = [], []
    for k in range(n):
        t = k * T
        left, right = tips(t)
        estimate = RollEstimate(stamp=t, roll_to_ground=roll, valid=True, tip_height_left=left,
                                tip_height_right=right)
        c = controller.step(t, estimate, actuator)
        actuator = c.position
        commands.append(c)
        statuses.append(controller.status)
    return commands, statuses


def settings(**kw):
    return ControllerSettings(-1.0, 1.0, 0.8, **kw)


def test_the_slope_loop_never_lowers_a_low_tip_and_says_so(lead):
    assert lead.dc_gain() > 0  # this design: a positive error (more roll, left tip up) raises the actuator
    free, _ = run(SlopeController(lead, settings(), MODE_AUTO), lambda t: (1.0, 1.0))
    # roll 0.02 > 0: the slope loop lowers the left tip (actuator going negative)
    assert free[-1].position < 0.0
    cmds, stats = run(SlopeController(lead, settings(min_tip_height=0.3), MODE_AUTO), lambda t: (0.1, 1.0))
    # the left tip is low: none of the slope loop's lowering increments is applied (the lead filter's
    # lifting ones are), so the actuator never goes below where it started
    assert all(b.position >= a.position for a, b in itertools.pairwise(cmds))
    assert min(c.position for c in cmds) == cmds[0].position == 0.0
    assert all(s.tip_guard == GUARD_LIFT_LEFT and "left" in s.tip_guard_reason for s in stats[1:])
    assert stats[-1].min_tip_height == 0.3 and stats[-1].tip_height_left == 0.1
    cmds, stats = run(SlopeController(lead, settings(min_tip_height=0.3), MODE_AUTO), lambda t: (1.0, 0.1))
    # the right tip low: the slope loop's increments that lift it (actuator negative) pass, the others not
    assert all(b.position <= a.position for a, b in itertools.pairwise(cmds))
    assert cmds[-1].position <= free[-1].position < 0.0
    assert stats[-1].tip_guard == GUARD_LIFT_RIGHT


def test_both_tips_low_is_reported_and_the_slope_loop_runs_as_without_guard(lead):
    free, _ = run(SlopeController(lead, settings(min_tip_height=0.3), MODE_AUTO), lambda t: (math.nan, math.nan))
    both, stats = run(SlopeController(lead, settings(min_tip_height=0.3), MODE_AUTO), lambda t: (0.1, 0.1))
    assert [c.position for c in both] == [c.position for c in free]
    assert stats[-1].tip_guard == GUARD_BOTH_LOW
    # and with tip heights unknown, the guard changes nothing against a controller that never sees them
    plain, _ = run(SlopeController(lead, settings(min_tip_height=3.0), MODE_AUTO), lambda t: (math.nan, math.nan))
    assert [c.position for c in plain] == [c.position for c in free]


def test_a_falling_tip_is_lifted_before_it_reaches_min_tip_height(lead):
    # left tip falling at 0.5 m/s from 0.8 m: predicted 0.5 s ahead it reaches 0.3 m while it is still
    # at about 0.55 m (the rate filter lags a little)
    _, stats = run(SlopeController(lead, settings(min_tip_height=0.3), MODE_AUTO),
                   lambda t: (0.8 - 0.5 * t, 1.0), n=40)
    first = next(s for s in stats if s.tip_guard == GUARD_LIFT_LEFT)
    assert first.tip_height_left > 0.45
    assert first.tip_predicted_left < 0.3


def test_preview_changes_nothing_with_the_guard_active(lead):
    a = SlopeController(lead, settings(min_tip_height=0.3), MODE_AUTO)
    b = SlopeController(lead, settings(min_tip_height=0.3), MODE_AUTO)
    act_a = act_b = 0.0
    for k in range(30):
        t = k * T
        est = RollEstimate(stamp=t, roll_to_ground=0.02, valid=True, tip_height_left=0.6 - 0.02 * k,
                           tip_height_right=1.0)
        if k > 2:
            a.preview(t + 0.005, est, act_a)
        act_a = a.step(t, est, act_a).position
        act_b = b.step(t, est, act_b).position
        assert act_a == act_b
        assert a.status == b.status


def test_lifting_increments_pass_while_a_tip_is_low(lead):
    # roll -0.02: the slope loop raises the actuator, i.e. lifts the left tip: the guard lets it
    free, _ = run(SlopeController(lead, settings(), MODE_AUTO), lambda t: (1.0, 1.0), roll=-0.02)
    guarded, stats = run(SlopeController(lead, settings(min_tip_height=0.3), MODE_AUTO), lambda t: (0.1, 1.0),
                         roll=-0.02)
    assert all(b.position >= a.position for a, b in itertools.pairwise(guarded))
    assert guarded[-1].position >= free[-1].position > 0.0 and stats[-1].tip_guard == GUARD_LIFT_LEFT


def test_the_horizon_is_a_sixth_of_the_resonance_period_within_its_limits():
    from boom_slope.control.tip_guard import HORIZON_MAX, HORIZON_MIN, horizon_for_frequency

    # 0.1 Hz: a 10 s period, a sixth of it
    assert horizon_for_frequency(2 * math.pi * 0.1) == pytest.approx(10.0 / 6.0, rel=1e-12)
    assert horizon_for_frequency(2 * math.pi * 1.0) == HORIZON_MIN == 0.5      # 1/6 s, below the floor
    assert horizon_for_frequency(2 * math.pi * 0.01) == HORIZON_MAX == 5.0     # 16.7 s, above the ceiling
    for bad in (0.0, -1.0, math.nan, math.inf):
        assert horizon_for_frequency(bad) == HORIZON_MIN


def test_the_design_file_sets_the_horizon_from_the_plant_and_the_controller_uses_it():
    import numpy as np

    from boom_slope.control.params import complete_values, plant_values, settings_from_values

    lab = lab_cable_plant()
    # independently: the slowest oscillatory root of θ/u's denominator
    roots = [r for r in np.roots(np.asarray(lab.theta_u.den, float)) if r.imag > 1e-9]
    period = 2 * math.pi / min(abs(r) for r in roots)
    values = complete_values(plant_values(lab))
    assert values["tip_horizon"] == pytest.approx(max(period / 6.0, 0.5), rel=1e-9)
    settings = settings_from_values(values)
    assert settings.tip_horizon == values["tip_horizon"]
    guard = TipGuard(TipGuardSettings(min_tip_height=0.3, horizon=settings.tip_horizon))
    state = guard.update(0.0, 0.2, 1.0)
    assert state.action == GUARD_LIFT_LEFT and f"in {settings.tip_horizon:.2f} s" in state.reason
