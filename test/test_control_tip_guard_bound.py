"""The tip-strike bound without preview (boom_slope.control.bound.slope_change_bounds): it finds the
slope changes where they are, calls a change that no path from rest can ride out unpreventable (a
step, checked against the closed form of the boom not having moved yet), a slow one preventable (a
path that follows it, simulated independently, keeps the tips up), and its `clear_from` is where the
tips can first be kept up."""
from __future__ import annotations

import math

import numpy as np
import pytest

from boom_slope.control.bound import slope_change_bounds, slope_changes, tip_bound
from boom_slope.control.reference import lab_cable_plant

TIP_Y = (6.0, -6.0)   # m: a 12 m boom
REST = (0.5, 0.5)     # m: the tips above the soil, settled


@pytest.fixture(scope="module")
def lab():
    return lab_cable_plant()


def test_slope_changes_are_found_where_the_slope_moves():
    t = np.arange(0.0, 100.0, 0.05)
    slope = (np.interp(t, [10.0, 13.0], [0.0, 0.14]) + np.interp(t, [60.0, 66.0], [0.0, -0.09]))
    found = slope_changes(t, slope)
    assert len(found) == 2
    (a0, b0), (a1, b1) = found
    assert a0 == pytest.approx(10.0, abs=0.051) and b0 == pytest.approx(13.0, abs=0.051)
    assert a1 == pytest.approx(60.0, abs=0.051) and b1 == pytest.approx(66.0, abs=0.051)
    assert slope_changes(t, np.full_like(t, 0.1)) == []


def test_a_slope_step_is_unpreventable_and_clears_once_the_boom_can_follow(lab):
    t = np.arange(0.0, 20.0, 0.01)
    step = math.radians(8.0)
    slope = np.where(t >= 5.0, step, 0.0)
    period = 0.01  # the bound's grid as fine as the slope's: the step is inside the loop's delay
    (c,) = slope_change_bounds(lab, t, slope, REST, TIP_Y, period=period)
    assert c.start == pytest.approx(5.0, abs=0.011) and c.change == pytest.approx(step)
    # the step comes before any answer: the boom has not moved (θ/φ strictly proper), so the left tip
    # is at once y·step (to first order) lower, below the soil, whatever the actuator does later (to
    # the millimetre or two the boom moves over the sample the step is linear on)
    assert REST[0] - TIP_Y[0] * step < 0.0
    assert not c.preventable and c.best_lowest <= REST[0] - TIP_Y[0] * step + 5e-3
    # likewise the roll to ground: the whole step at once, for the passive boom (which then swings
    # further, the cable's first answer to the frame being the wrong way) and for every path
    assert c.passive_peak >= step * (1 - 5e-3) and step * (1 - 5e-3) <= c.best_peak <= c.passive_peak + 1e-12
    assert c.peak_ratio >= step / c.passive_peak * (1 - 5e-3)
    # after clear_from some path keeps both tips up to the window's end; a grid step before, none does
    assert c.start < c.clear_from <= c.window_end
    keep = (t >= c.start) & (t <= c.window_end)
    from boom_slope.control.bound import passive_disturbance

    d = passive_disturbance(lab, t[keep] - t[keep][0], slope[keep] - slope[keep][0])
    left, right = REST[0] + TIP_Y[0] * d, REST[1] + TIP_Y[1] * d
    after = tip_bound(lab, t[keep], left, right, TIP_Y, period=period, judged_from=c.clear_from)
    before = tip_bound(lab, t[keep], left, right, TIP_Y, period=period, judged_from=c.clear_from - period)
    assert after.best_lowest > 0.0 >= before.best_lowest


def test_a_slow_slope_change_is_preventable_by_a_path_that_follows_it(lab):
    from scipy import signal

    t = np.arange(0.0, 80.0, 0.05)
    slope = np.interp(t, [5.0, 65.0], [0.0, math.radians(8.0)])
    (c,) = slope_change_bounds(lab, t, slope, REST, TIP_Y)
    assert c.converged and c.preventable and c.clear_from == c.start
    # an independent feasible path: the static actuator change the slope needs, followed at the speed
    # limit after the delay; simulated by scipy's lsim of θ/u · servo and θ/φ
    keep = (t >= c.start) & (t <= c.window_end)
    tt = t[keep] - t[keep][0]
    phi = slope[keep] - slope[keep][0]
    need = (1.0 - lab.theta_phi.dc_gain()) / lab.theta_u.dc_gain() * phi
    u = np.zeros_like(tt)
    step = lab.actuator.max_velocity * (tt[1] - tt[0])
    for k in range(1, len(u)):
        if tt[k] >= lab.delay:
            u[k] = u[k - 1] + np.clip(need[k] - u[k - 1], -step, step)

    def lsim(tf, x):
        return signal.lsim((np.asarray(tf.num, float), np.asarray(tf.den, float)), x, tt)[1]

    roll = lsim(lab.theta_phi, phi) - phi + lsim(lab.actuated(), u)
    lowest = min(np.min(REST[0] + TIP_Y[0] * roll), np.min(REST[1] + TIP_Y[1] * roll))
    assert lowest > 0.0
    # the bound is at least what that path gives (on its coarser grid, to a few mm)
    assert c.best_lowest >= lowest - 5e-3
    # and its peak roll to ground no more than that path's (to 0.05 degrees), far below the passive boom's
    assert c.passive_peak == pytest.approx(float(np.max(np.abs(lsim(lab.theta_phi, phi) - phi))), rel=1e-2)
    assert c.best_peak <= float(np.max(np.abs(roll))) + math.radians(0.05)
    assert c.peak_ratio < 0.1
