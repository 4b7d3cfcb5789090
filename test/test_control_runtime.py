"""The runtime core: it reproduces python-control's sampled design exactly, never leaves the actuator's
limits, recovers from saturation without windup, holds on a stale or invalid estimate, and changes
mode and parameters without a bump."""
from __future__ import annotations

import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from boom_slope.control.evaluate import LinearPlantEvaluator, SlantedStep, default_horizon
from boom_slope.control.lqg import lqg_design
from boom_slope.control.paper_lead import paper_lead_design
from boom_slope.control.reference import lab_cable_plant, paper_pendulum_plant
from boom_slope.control.runtime import (
    COMMAND_HOLD,
    COMMAND_POSITION,
    MODE_AUTO,
    MODE_HOLD,
    MODE_MANUAL,
    MODE_OFF,
    ActuatorCommand,
    ControllerSettings,
    IncrementFilter,
    RollEstimate,
    SlopeController,
    SosState,
    sensitivity_gain,
)

T = 0.02
UNLIMITED = ControllerSettings(-1e6, 1e6, 1e6, setpoint_rate=1e9, max_lead_time=1e6)


@pytest.fixture(scope="module")
def lab():
    return lab_cable_plant()


@pytest.fixture(scope="module")
def lead(lab):
    wp, _ = lab.resonance()
    return paper_lead_design(lab, 20.0, 0.35 * wp, 0.5, 8 * wp, 4 * wp)


@pytest.fixture(scope="module")
def lqg(lab):
    wp, _ = lab.resonance()
    return lqg_design(lab, 1.0, 1.0, 0.5 * wp, 1.0 * wp)


def both(controller, t, estimate, actuator):
    command = controller.step(t, estimate, actuator)
    return command, controller.status


def run_open_loop(filt, errors, settings=UNLIMITED, actuator=None, period=T):
    """Feed a sequence of errors (setpoint 0, so roll = -error); the actuator follows the command
    exactly unless `actuator(k, command)` says where it is."""
    c = SlopeController(filt, settings, mode=MODE_AUTO)
    out, pos = [], 0.0
    for k, e in enumerate(errors):
        cmd, status = both(c, k * period, RollEstimate(stamp=k * period, roll_to_ground=-e, valid=True), pos)
        out.append((cmd, status))
        pos = cmd.position if actuator is None else actuator(k, cmd)
    return out


@pytest.mark.parametrize("rate", [20.0, 50.0, 100.0])
def test_paper_design_runs_as_python_control_samples_it(lab, rate):
    """Step response of the runtime (sections + accumulator) against python-control's Tustin-sampled
    continuous design simulated by python-control, at loop rates across 20-100 Hz."""
    plant = lab.with_loop(loop_rate=rate)
    wp, _ = plant.resonance()
    lead = paper_lead_design(plant, 20.0, 0.35 * wp, 0.5, 8 * wp, 4 * wp)
    period = plant.period
    C = control.tf(list(lead.continuous.num), list(lead.continuous.den))
    D = control.sample_system(C, period, "tustin", prewarp_frequency=lead.prewarp)
    n, e = int(16.0 * rate), 0.01
    expected = np.asarray(control.forced_response(D, np.arange(n) * period, np.full(n, e)).outputs).ravel()
    got = np.array([cmd.position for cmd, _ in run_open_loop(lead.increment_filter(), np.full(n, e), period=period)])
    assert np.max(np.abs(expected)) > 0.05  # a response that means something
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)


def test_lqg_design_runs_as_its_state_space_says(lqg):
    inc = lqg.increment
    D = control.ss(inc.A, inc.B, inc.C, inc.D, T) * control.tf([1.0, 0.0], [1.0, -1.0], T)
    n = 800
    rng = np.random.default_rng(7)
    e = np.cumsum(rng.normal(size=n)) * 1e-3
    expected = np.asarray(control.forced_response(D, np.arange(n) * T, e).outputs).ravel()
    got = np.array([cmd.position for cmd, _ in run_open_loop(lqg.increment_filter(), e)])
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(errors=st.lists(st.floats(-0.5, 0.5), min_size=5, max_size=120),
       lag=st.floats(0.0, 1.0), vmax=st.floats(0.01, 2.0), lo=st.floats(-1.0, -0.01), hi=st.floats(0.01, 1.0))
def test_commands_never_leave_the_actuator_limits(lqg, errors, lag, vmax, lo, hi):
    s = ControllerSettings(lo, hi, vmax, setpoint_rate=1e9, max_lead_time=0.3)
    state = {"pos": 0.0}

    def actuator(k, cmd):  # an actuator that only gets part of the way each period
        state["pos"] += (1.0 - lag) * (cmd.position - state["pos"])
        return state["pos"]

    prev = 0.0
    for cmd, _ in run_open_loop(lqg.increment_filter(), errors, s, actuator):
        assert lo - 1e-12 <= cmd.position <= hi + 1e-12
        assert abs(cmd.position - prev) <= vmax * T * (1 + 1e-9) + 1e-15
        assert abs(cmd.velocity) <= vmax * (1 + 1e-9)
        assert cmd.max_velocity == vmax
        prev = cmd.position


def test_leaves_the_stroke_limit_as_soon_as_the_error_turns(lead):
    """Windup test: 200 periods pushing against the stroke, then the error reverses. The target must
    come off the limit at once; a naive accumulator (clipping only its output) stays stuck for long."""
    s = ControllerSettings(-0.3, 0.3, 10.0, setpoint_rate=1e9, max_lead_time=10.0)
    errors = np.concatenate([np.full(200, 0.2), np.full(60, -0.05)])
    out = run_open_loop(lead.increment_filter(), errors, s)
    targets = np.array([c.position for c, _ in out])
    assert targets[199] == pytest.approx(0.3)
    assert any(st.saturated_position for _, st in out[:200])
    assert targets[201] < 0.3 - 1e-6  # off the limit within two periods of the reversal

    naive, acc = SosState(lead.increment_filter()), 0.0
    naive_targets = []
    for e in errors:
        acc += naive.step(e)
        naive_targets.append(min(max(acc, -0.3), 0.3))
    stuck = int(np.sum(np.isclose(naive_targets[200:], 0.3)))
    assert stuck > 30  # the classic windup the runtime avoids


def test_blocked_actuator_does_not_wind_the_target_up(lead):
    s = ControllerSettings(-1.0, 1.0, 0.5, setpoint_rate=1e9, max_lead_time=0.4)
    out = run_open_loop(lead.increment_filter(), np.full(300, 0.1), s, actuator=lambda k, cmd: 0.0)
    lead_limit = 0.5 * 0.4
    assert max(abs(c.position) for c, _ in out) == pytest.approx(lead_limit)
    assert out[-1][1].saturated_velocity


def _naive_controller(design, settings, mode=MODE_AUTO):
    """The same filter without anti-windup: increments accumulated unclipped (the servo still limits
    the actuator's speed), as a controller unaware of its actuator would."""
    class Naive:
        def __init__(self):
            self.f, self.u = SosState(design), None

        def step(self, t, estimate, actuator):
            if self.u is None:
                self.u = actuator
            self.u += self.f.step(-estimate.roll_to_ground)
            return ActuatorCommand(stamp=estimate.stamp, mode=COMMAND_POSITION, position=self.u, velocity=0.0,
                                   max_velocity=settings.max_velocity)

    return Naive()


def test_closed_loop_recovers_from_speed_saturation_without_windup_overshoot():
    """The paper's pendulum with its 0.05 m/s actuator and an LQG design that asks more than that on
    a 5° slanted step: with the runtime's anti-windup the boom overshoots little; the same filter
    without it overshoots several times as much."""
    plant = paper_pendulum_plant()
    wp, _ = plant.resonance()
    design = lqg_design(plant, 10.0, 1.0, 0.0, 0.5 * wp).increment_filter()
    scenario = SlantedStep(math.radians(5.0))
    horizon = 0.5 * default_horizon(plant)
    good = LinearPlantEvaluator(noise=False).slanted_step(plant, design, None, scenario, horizon)
    naive = LinearPlantEvaluator(noise=False, controller_factory=_naive_controller).slanted_step(
        plant, design, None, scenario, horizon)
    assert np.max(np.abs(good.actuator_velocity)) <= plant.actuator.max_velocity * (1 + 1e-9)
    assert good.metrics.overshoot < 0.1
    assert naive.metrics.overshoot > 3 * good.metrics.overshoot
    assert math.isfinite(good.metrics.settling_time)


def test_hold_on_a_stale_invalid_or_missing_estimate(lead):
    s = ControllerSettings(-1.0, 1.0, 0.5, estimate_timeout=0.25)
    c = SlopeController(lead.increment_filter(), s, mode=MODE_AUTO)
    cmd, st_ = both(c, 0.0, None, 0.1)
    assert (cmd.mode, st_.mode, st_.requested_mode) == (COMMAND_HOLD, MODE_HOLD, MODE_AUTO)
    assert "no roll estimate" in st_.reason
    cmd, st_ = both(c, 0.02, RollEstimate(stamp=0.0, roll_to_ground=0.02, valid=True), 0.1)
    assert cmd.mode == COMMAND_POSITION and st_.mode == MODE_AUTO and st_.reason == ""
    cmd, st_ = both(c, 0.30, RollEstimate(stamp=0.0, roll_to_ground=0.02, valid=True), 0.1)  # 0.30 s old
    assert cmd.mode == COMMAND_HOLD and st_.mode == MODE_HOLD and "stale" in st_.reason
    assert cmd.position == 0.1  # held where the actuator is, no jump
    cmd, st_ = both(c, 0.32, RollEstimate(stamp=0.31, roll_to_ground=0.02, valid=False), 0.1)
    assert cmd.mode == COMMAND_HOLD and "invalid" in st_.reason
    cmd, st_ = both(c, 0.34, RollEstimate(stamp=0.33, roll_to_ground=math.nan, valid=True), 0.1)
    assert cmd.mode == COMMAND_HOLD and "finite" in st_.reason
    cmd, st_ = both(c, 0.36, RollEstimate(stamp=0.35, roll_to_ground=0.02, valid=True), None)
    assert cmd.mode == COMMAND_HOLD and "actuator" in st_.reason


def test_resuming_after_hold_starts_from_the_actuator_and_the_boom(lead):
    s = ControllerSettings(-1.0, 1.0, 0.5, setpoint_rate=0.1)
    c = SlopeController(lead.increment_filter(), s, mode=MODE_AUTO)
    c.step(0.0, RollEstimate(stamp=-1.0, roll_to_ground=0.05, valid=True), 0.2)          # stale: HOLD
    cmd, st_ = both(c, 0.02, RollEstimate(stamp=0.02, roll_to_ground=0.05, valid=True), 0.2)  # fresh again
    assert st_.mode == MODE_AUTO
    # the setpoint starts at the measured roll and moves at setpoint_rate: a tiny first error
    assert st_.setpoint == pytest.approx(0.05 - 0.1 * 0.02)
    assert abs(cmd.position - 0.2) < 0.5 * 0.02  # from where the actuator is


def test_mode_requests(lead):
    s = ControllerSettings(-1.0, 1.0, 0.5)
    none = SlopeController(None, s)
    ok, why = none.request_mode(MODE_AUTO)
    assert not ok and "design" in why and none.requested_mode == MODE_OFF
    ok, why = none.request_mode(7)
    assert not ok and "unknown mode" in why
    with pytest.raises(ValueError, match="design"):
        SlopeController(None, s, mode=MODE_AUTO)
    c = SlopeController(lead.increment_filter(), s)
    cmd, st_ = both(c, 0.0, RollEstimate(stamp=0.0, roll_to_ground=0.05, valid=True), 0.1)
    assert cmd.mode == COMMAND_HOLD and st_.mode == MODE_OFF  # OFF: the passive suspension, actuator held
    assert c.request_mode(MODE_HOLD)[0]
    cmd, st_ = both(c, 0.02, RollEstimate(stamp=0.02, roll_to_ground=0.05, valid=True), 0.1)
    assert cmd.mode == COMMAND_HOLD and st_.mode == MODE_HOLD and st_.reason == ""


def test_manual_tilt_moves_the_setpoint_at_its_rate(lead):
    s = ControllerSettings(-1.0, 1.0, 0.5, manual_tilt=0.05, setpoint_rate=0.1)
    c = SlopeController(lead.increment_filter(), s, mode=MODE_MANUAL)
    setpoints = []
    for k in range(60):
        _, st_ = both(c, k * T, RollEstimate(stamp=k * T, roll_to_ground=0.0, valid=True), 0.0)
        setpoints.append(st_.setpoint)
    assert st_.mode == MODE_MANUAL
    np.testing.assert_allclose(np.diff(setpoints)[:20], 0.1 * T, rtol=1e-9)
    assert setpoints[-1] == pytest.approx(0.05)


def test_deadband_removes_small_errors_continuously(lead):
    s = ControllerSettings(-1.0, 1.0, 0.5, deadband=0.01, setpoint_rate=1e9)
    for roll, expected in ((0.005, 0.0), (-0.009, 0.0), (0.03, -0.02), (-0.05, 0.04)):
        c = SlopeController(lead.increment_filter(), s, mode=MODE_AUTO)
        c.step(0.0, RollEstimate(stamp=0.0, roll_to_ground=0.0, valid=True), 0.0)
        _, st_ = both(c, T, RollEstimate(stamp=T, roll_to_ground=roll, valid=True), 0.0)
        assert st_.error == pytest.approx(expected)


def test_sensitivity_change_scales_increments_without_a_bump(lead):
    s = ControllerSettings(-1.0, 1.0, 10.0, setpoint_rate=1e9)
    c = SlopeController(lead.increment_filter(), s, mode=MODE_AUTO)
    twin = SlopeController(lead.increment_filter(), s, mode=MODE_AUTO)
    pos = pos_twin = 0.0
    for k in range(100):
        cmd = c.step(k * T, RollEstimate(stamp=k * T, roll_to_ground=-0.01, valid=True), pos)
        cmd_t = twin.step(k * T, RollEstimate(stamp=k * T, roll_to_ground=-0.01, valid=True), pos_twin)
        pos, pos_twin = cmd.position, cmd_t.position
    before = pos
    c.update_settings(ControllerSettings(-1.0, 1.0, 10.0, sensitivity=8.0, setpoint_rate=1e9))
    cmd = c.step(100 * T, RollEstimate(stamp=100 * T, roll_to_ground=-0.01, valid=True), pos)
    cmd_t = twin.step(100 * T, RollEstimate(stamp=100 * T, roll_to_ground=-0.01, valid=True), pos_twin)
    ratio = sensitivity_gain(8.0) / sensitivity_gain(5.0)
    assert cmd.position - before == pytest.approx(ratio * (cmd_t.position - pos_twin), rel=1e-9)
    assert abs(cmd.position - before) < 0.01  # a period's increment, not a jump


def test_design_change_starts_the_new_filter_in_steady_state(lead, lqg):
    s = ControllerSettings(-1.0, 1.0, 10.0, setpoint_rate=1e9)
    c = SlopeController(lead.increment_filter(), s, mode=MODE_AUTO)
    pos = 0.0
    for k in range(200):
        cmd = c.step(k * T, RollEstimate(stamp=k * T, roll_to_ground=-0.01, valid=True), pos)
        pos = cmd.position
    c.update_design(lqg.increment_filter())
    cmd, st_ = both(c, 200 * T, RollEstimate(stamp=200 * T, roll_to_ground=-0.01, valid=True), pos)
    # in steady state for a constant error the increment is the integral action alone: K(1) e
    assert cmd.position - pos == pytest.approx(lqg.increment_filter().dc_gain() * 0.01, rel=1e-9)
    assert st_.design == lqg.name


def test_increment_filter_refuses_bad_sections():
    with pytest.raises(ValueError, match="multiple of 6"):
        IncrementFilter.from_flat("x", 50.0, [1.0, 0.0, 0.0, 1.0, 0.0])
    with pytest.raises(ValueError, match="not stable"):
        IncrementFilter.from_flat("x", 50.0, [1.0, 0.0, 0.0, 1.0, -2.0, 1.0])  # pole pair at z = 1
    with pytest.raises(ValueError, match="finite"):
        IncrementFilter.from_flat("x", 50.0, [1.0, 0.0, 0.0, 1.0, math.inf, 0.0])
    f = IncrementFilter.from_flat("x", 50.0, [2.0, 0.0, 0.0, 2.0, -1.0, 0.25])
    assert f.sos[0] == (1.0, 0.0, 0.0, 1.0, -0.5, 0.125)  # normalised by a0


def test_a_lab_step_with_the_default_settings_and_limits(lab, lead):
    """With the actuator's own limits as settings the loop still follows the slope."""
    r = LinearPlantEvaluator(noise=False).slanted_step(lab, lead.increment_filter(), None, SlantedStep(),
                                                       default_horizon(lab))
    assert abs(r.metrics.final_error) < math.radians(0.5)
    assert np.all(np.abs(r.actuator_velocity) <= lab.actuator.max_velocity * (1 + 1e-9))
    assert np.all((r.actuator_position >= lab.actuator.position_min) & (r.actuator_position <= lab.actuator.position_max))


def test_mode_and_command_constants_are_the_messages():
    from boom_slope_msgs.msg import ActuatorCommand as ActuatorCommandMsg
    from boom_slope_msgs.msg import ControllerStatus
    from boom_slope_msgs.srv import SetMode

    for cls in (ControllerStatus, SetMode.Request):
        assert (cls.MODE_OFF, cls.MODE_AUTO, cls.MODE_MANUAL, cls.MODE_HOLD) == (MODE_OFF, MODE_AUTO, MODE_MANUAL,
                                                                                 MODE_HOLD)
    assert (ActuatorCommandMsg.MODE_POSITION, ActuatorCommandMsg.MODE_HOLD) == (COMMAND_POSITION, COMMAND_HOLD)


def test_preview_is_the_next_steps_command_and_changes_nothing(lead):
    """command_on_estimate: what preview() gives at an estimate's arrival is what the tick one period
    after the last step then computes, and the controller's state is as if it had not been asked."""
    import copy

    ctl = SlopeController(lead.increment_filter(), ControllerSettings(-1.0, 1.0, 0.5), mode=MODE_AUTO)
    period = ctl.period
    assert ctl.preview(0.0, RollEstimate(stamp=0.0, roll_to_ground=0.02), 0.0) is None  # not running yet
    t, position = 0.0, 0.0
    for k in range(40):
        t = k * period
        estimate = RollEstimate(stamp=t, roll_to_ground=0.02 * math.cos(0.3 * t))
        position = ctl.step(t, estimate, position).position
    twin = copy.deepcopy(ctl)
    arrival = t + 0.4 * period
    estimate = RollEstimate(stamp=arrival, roll_to_ground=0.03)
    early = ctl.preview(arrival, estimate, position)
    assert early is not None and early.mode == COMMAND_POSITION
    assert ctl.preview(arrival, estimate, position) == early  # asking twice: the same answer
    assert ctl.step(t + period, estimate, position) == early
    assert twin.step(t + period, estimate, position) == early  # the twin never saw a preview
    assert ctl.status == twin.status
    # not running: HOLD, or an estimate that would put it in HOLD, gives no preview
    invalid = RollEstimate(stamp=arrival, roll_to_ground=0.03, valid=False)
    assert ctl.preview(t + 2 * period, invalid, position) is None
    ctl.request_mode(MODE_HOLD)
    assert ctl.preview(t + 2 * period, estimate, position) is None
