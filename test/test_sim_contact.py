"""Tip-ground contact in the simulator (sim.physics.TipContact): a boom resting on a tip is in the
static balance of the pendulum's closed form (gravity's moment against the contact force k p on its
lever), a tip never goes deep into the soil, the contact is reported in the state, and the tip-strike
metrics (analysis.metrics.tip_strikes) count, time and measure strikes as a hand count does."""
from __future__ import annotations

import math

import numpy as np
import pytest

from boom_slope.analysis.metrics import tip_strikes
from boom_slope.sim.compose import load_machine, machine_from_plant, run_variant
from boom_slope.sim.physics import TIP_CONTACT, TipContact
from boom_slope.sim.plant import GRAVITY, RotaryPendulum
from boom_slope.sim.scenario import load_scenario, scenario_from_mapping


def test_tip_strikes_count_time_and_depth_by_hand():
    t = np.arange(10.0)
    left = np.array([1.0, -0.1, -0.3, 0.2, 0.1, -0.05, 0.3, 0.3, 0.3, 0.3])
    right = np.array([-0.2, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, -0.4])
    s = tip_strikes(t, left, right)
    # left enters at 1 and at 5; right starts in the ground and enters again at 9
    assert (s.count, s.count_left, s.count_right) == (4, 2, 2)
    # samples 0, 1, 2, 5, 9 have a tip in the ground, 1 s each (the last gets the median step)
    assert s.time == pytest.approx(5.0) and s.share == pytest.approx(0.5)
    assert s.deepest == pytest.approx(0.4)
    clear = tip_strikes(t, np.ones(10), np.full(10, np.nan))
    assert (clear.count, clear.time, clear.deepest) == (0, 0.0, 0.0)


def test_bad_contact_values_are_refused_by_name():
    with pytest.raises(ValueError, match="stiffness"):
        TipContact(stiffness=0.0)
    with pytest.raises(ValueError, match="damping_ratio"):
        TipContact(damping_ratio=-1.0)


@pytest.fixture(scope="module")
def resting_on_a_tip():
    """A 24 m reference pendulum (tips 1.0 m above level ground) stood on an 8.6-degree slope: held
    level by gravity, without contact its uphill (left) tip would be 0.8 m in the soil."""
    pend = RotaryPendulum(mass=600.0, inertia=33000.0, rod_length=0.5, joint_damping=3000.0, half_width=12.0,
                          sensor_y=11.0, frame_height=1.5, stroke=0.35)
    machine = machine_from_plant(pend)
    base = load_scenario("slanted_step")
    raw = dict(base.raw) | {"duration": 40.0, "slant": dict(base.raw["slant"]) | {"slope": 0.15}}
    sc = scenario_from_mapping(raw, "slanted_step_8.6deg")
    return pend, run_variant(sc, machine, "passive", seed=1)


def test_a_boom_resting_on_its_tip_is_in_the_pendulums_static_balance(resting_on_a_tip):
    pend, result = resting_on_a_tip
    s = result.series
    theta = float(s["boom_roll"][-1])
    depth = -float(s["tip_height_left"][-1])
    force = float(s["tip_contact_force_left"][-1])
    assert s["tip_contact_left"][-1] == 1.0 and s["tip_contact_right"][-1] == 0.0
    assert abs(float(s["boom_roll_rate"][-1])) < 1e-6   # at rest
    # the contact law at rest: F = k p
    assert force == pytest.approx(TIP_CONTACT.stiffness * depth, rel=1e-3)
    # the pendulum's closed form (u = 0, γ = θ): gravity's moment m g r sin θ about the pivot is held by
    # the ground's normal force (vertical part F, frictionless) on the tip's lever: the tip at
    # y = y_cg + 12 cos θ, z = z_cg + 12 sin θ with the centre of gravity at (r sin θ, -r cos θ) from the
    # pivot, so the height above ground of slope s changes as dz/dθ - tan(s) dy/dθ
    slope = float(s["field_slope"][-1])
    assert slope == pytest.approx(0.15)
    dz = pend.r * math.sin(theta) + 12.0 * math.cos(theta)
    dy = pend.r * math.cos(theta) - 12.0 * math.sin(theta)
    lever = dz - math.tan(slope) * dy
    assert pend.m * GRAVITY * pend.r * math.sin(theta) == pytest.approx(force * lever, rel=1e-3)
    # so the tip is a few millimetres in the soil, not the 0.8 m of a boom that passes through it
    assert 0.0 < depth < 0.01


def test_a_tip_strike_in_motion_stays_shallow_and_is_reported_first(resting_on_a_tip):
    _, result = resting_on_a_tip
    m = result.metrics()
    assert list(m)[:4] == ["tip_strikes", "tip_strike_time", "tip_strike_share", "tip_strike_deepest"]
    assert m["tip_strikes"] >= 1 and m["tip_strike_time"] > 20.0
    # the ground under the left tip rises into it as the machine rolls onto the slope (a cosine ramp of
    # 0.15 rad in 1 s: at most 0.15 pi / 2 rad/s at 12 m); a contact of frequency w = sqrt(k / m_tip)
    # stops such an approach within v / w, far less than the geometry's 0.8 m
    pend = RotaryPendulum(mass=600.0, inertia=33000.0, rod_length=0.5, half_width=12.0)
    m_tip = (pend.inertia + pend.m * pend.r ** 2) / 12.0 ** 2
    bound = 0.15 * math.pi / 2 * 12.0 / math.sqrt(TIP_CONTACT.stiffness / m_tip)
    assert 0.0 < m["tip_strike_deepest"] < bound < 0.8
    lowest = min(float(np.min(result.series["tip_height_left"])), float(np.min(result.series["tip_height_right"])))
    assert m["tip_strike_deepest"] == pytest.approx(-lowest, rel=1e-12)


def test_hill_drive_passive_on_paper_pendulum_keeps_its_tips_out_of_the_soil():
    """Before the contact existed, tips went down to -1.0 m on this drive (issue 14)."""
    machine = load_machine("paper_pendulum")
    result = run_variant(load_scenario("hill_drive").with_(duration=120.0), machine, "passive")
    m = result.metrics()
    assert m["tip_strikes"] >= 1            # the passive boom does hit the soil on these slopes
    assert m["tip_strike_deepest"] < 0.05   # but rests on it instead of passing through
    contact = result.series["tip_contact_left"] + result.series["tip_contact_right"]
    force = result.series["tip_contact_force_left"] + result.series["tip_contact_force_right"]
    assert np.all(force[contact == 0] == 0.0) and np.all(force >= 0.0)


def test_analyze_reports_the_recorded_tip_strikes_first(tmp_path):
    """A recorded simulation's bag: analyze finds the same strikes as the simulator, and its summary
    starts with them."""
    from boom_slope.analysis.report import analyze, render_text
    from boom_slope.sim.record import write_bag

    machine = load_machine("paper_pendulum")
    result = run_variant(load_scenario("hill_drive").with_(duration=60.0), machine, "passive")
    bag = write_bag(result, tmp_path / "bag")
    a = analyze(bag, preset="paper_pendulum", warmup=0.0)
    strikes = a.metrics["tip_strikes"]
    m = result.metrics()
    assert strikes["count"] == m["tip_strikes"] >= 1
    assert strikes["deepest"] == pytest.approx(m["tip_strike_deepest"], rel=1e-9)
    assert strikes["time"] == pytest.approx(m["tip_strike_time"], abs=0.1)
    text = render_text([a]).splitlines()
    first_group = next(line for line in text if line.startswith("-- "))
    assert first_group == "-- Tip strikes"
