"""ActuatorCommand semantics in the actuator driver's core: speed and stroke limits, hold, the watchdog,
calibration, and the poll cycle against the Jrk device core with a motor model."""
from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from boom_slope.drivers.actuator import (
    MODE_HOLD,
    MODE_POSITION,
    PARAMS,
    ActuatorConfig,
    ActuatorCore,
    ActuatorDriverCore,
    Calibration,
    byte_time,
    validate,
)
from boom_slope.drivers.jrk import JrkError
from boom_slope.drivers.jrk_device import JrkDevice, JrkSettings
from boom_slope.drivers.jrk_host import JrkHost
from boom_slope.drivers.servo_motor import ServoMotorModel
from boom_slope.params import check_values, defaults

CAL = Calibration((410, 3685), (-0.30, 0.30))


def test_calibration_is_the_line_through_its_two_points():
    assert CAL.position(410) == pytest.approx(-0.30)
    assert CAL.position(3685) == pytest.approx(0.30)
    assert CAL.position((410 + 3685) / 2) == pytest.approx(0.0)
    assert CAL.target(0.0) == round((410 + 3685) / 2)
    assert CAL.target(5.0) == 4095 and CAL.target(-5.0) == 0  # clipped to the device's 12 bits


@given(st.floats(-0.3, 0.3))
def test_calibration_round_trip_within_half_a_count(position):
    assert abs(CAL.position(CAL.target(position)) - position) <= 0.5 * abs(CAL.per_count) + 1e-12


def test_calibration_refuses_degenerate_points():
    with pytest.raises(ValueError, match="differ"):
        Calibration((1000, 1000), (0.0, 1.0))
    with pytest.raises(ValueError, match="differ"):
        Calibration((100, 200), (0.5, 0.5))


def measured(position: float) -> float:
    """What the driver measures at `position`: the calibration of the nearest whole count."""
    return CAL.position(CAL.target(position))


def core_at(position: float = 0.0, **config) -> ActuatorCore:
    """A core that has measured `position` once. No motor moves here, so the not-following window is
    put out of the way (test_drivers_safety tests it) and the start-up and watchdog behaviour are
    'hold' unless a test says otherwise."""
    config = {"tracking_window_time": 10.0, "startup": "hold", "watchdog": "hold", **config}
    core = ActuatorCore(ActuatorConfig(**config))
    core.feedback(CAL.target(position), 0.0)
    return core


def test_no_target_before_the_first_feedback():
    core = ActuatorCore()
    assert core.command(MODE_POSITION, 0.1, 0.0, 1.0, 0.0) is None
    assert core.step(0.01) is None  # never command from a position we have not measured


def test_position_mode_moves_no_faster_than_the_command_allows():
    core = core_at(0.0, max_velocity=0.5)
    core.step(0.0)
    for k in range(1, 11):
        t = 0.04 * k
        core.command(MODE_POSITION, 0.2, 0.0, 0.1, t)
        target = core.step(t)
        # The limit counts from the first command's arrival (t = 0.04).
        assert target == pytest.approx(min(0.2, measured(0.0) + 0.1 * (t - 0.04)), abs=1e-12)
    assert core.saturated_velocity


def test_driver_speed_limit_wins_over_a_faster_command():
    core = core_at(0.0, max_velocity=0.05)
    core.step(0.0)
    core.command(MODE_POSITION, 0.2, 0.0, 10.0, 0.0)
    assert core.step(0.1) == pytest.approx(measured(0.0) + 0.005)


def test_stroke_limits_clip_the_command():
    core = core_at(0.25, max_velocity=10.0)
    core.step(0.0)
    core.command(MODE_POSITION, 0.8, 0.0, 10.0, 0.0)
    assert core.step(0.4) == pytest.approx(0.30)
    assert core.saturated_position


def test_feedforward_extrapolates_within_its_horizon():
    core = core_at(0.0, max_velocity=10.0, feedforward_horizon=0.1, command_timeout=1.0)
    core.step(0.0)
    core.command(MODE_POSITION, 0.0, 0.2, 10.0, 0.0)
    assert core.step(0.05) == pytest.approx(0.01)  # 0.2 rad/s * 0.05 s
    assert core.step(0.5) == pytest.approx(0.02)  # no further than the horizon
    assert core.saturated_velocity is False


def test_hold_stops_where_the_actuator_is():
    core = core_at(0.0, max_velocity=10.0)
    core.step(0.0)
    core.command(MODE_POSITION, 0.2, 0.0, 10.0, 0.0)
    core.step(0.01)
    core.feedback(CAL.target(0.07), 0.02)  # measured on its way
    core.command(MODE_HOLD, math.nan, math.nan, math.nan, 0.02)  # position fields unused in HOLD
    held = core.step(0.03)
    assert held == pytest.approx(CAL.position(CAL.target(0.07)))
    core.feedback(CAL.target(0.09), 0.04)  # overshoot: the hold point does not follow it
    core.command(MODE_HOLD, 0.0, 0.0, 0.0, 0.05)
    assert core.step(0.06) == pytest.approx(held)


def test_watchdog_holds_after_command_timeout_and_resumes_without_a_jump():
    core = core_at(0.0, max_velocity=10.0, command_timeout=0.5)
    core.step(0.0)
    core.command(MODE_POSITION, 0.1, 0.0, 0.1, 0.0)
    core.step(0.4)
    assert not core.holding_by_watchdog
    core.feedback(CAL.target(0.04), 0.45)
    hold = core.step(0.6)
    assert core.holding_by_watchdog and core.stats.watchdog_trips == 1
    assert hold == pytest.approx(CAL.position(CAL.target(0.04)))
    assert core.step(0.7) == pytest.approx(hold)
    core.command(MODE_POSITION, 0.2, 0.0, 0.1, 0.8)
    assert not core.holding_by_watchdog
    assert core.step(0.9) == pytest.approx(hold + 0.1 * 0.1)  # from the held point, at the limit


@pytest.mark.parametrize(("args", "reason"), [
    ((7, 0.0, 0.0, 1.0), "unknown mode 7"),
    ((MODE_POSITION, math.nan, 0.0, 1.0), "position"),
    ((MODE_POSITION, 0.0, math.inf, 1.0), "velocity"),
    ((MODE_POSITION, 0.0, 0.0, 0.0), "max_velocity must be > 0"),
    ((MODE_POSITION, 0.0, 0.0, -1.0), "max_velocity must be > 0"),
])
def test_bad_commands_are_refused_with_a_reason_and_change_nothing(args, reason):
    core = core_at(0.1)
    core.step(0.0)
    before = core.step(0.01)
    assert reason in core.command(*args, 0.02)
    assert core.mode == MODE_HOLD and core.step(0.03) == before
    assert core.stats.rejected == 1 and reason in core.stats.last_rejection


def test_velocity_estimate_of_a_ramp_converges_to_its_slope():
    core = ActuatorCore(ActuatorConfig(velocity_filter_tau=0.05))
    slope = 0.1
    for k in range(100):
        t = 0.02 * k
        core.feedback(CAL.counts_for(slope * t), t)  # exact counts: no quantisation here
    assert core.velocity == pytest.approx(slope, rel=1e-6)


def test_parameter_validation_names_what_is_wrong():
    values = defaults(PARAMS)
    assert validate(values) is None
    assert "position_min" in validate(dict(values, position_min=0.5, position_max=0.1))
    assert "outside the device" in validate(dict(values, position_max=2.0))
    with pytest.raises(Exception, match="calibration_counts"):
        check_values(PARAMS, {"calibration_counts": [410]})


def test_poll_cycle_drives_the_device_to_the_commanded_position():
    """Driver core + device core + motor model, bytes both ways, at the line's byte time."""
    driver = ActuatorDriverCore(ActuatorConfig(max_velocity=1.0), JrkHost(), byte_time=byte_time(9600))
    device = JrkDevice(feedback=CAL.target(0.0), settings=JrkSettings(serial_timeout=0.2))
    motor = ServoMotorModel(counts=float(CAL.target(0.0)))
    states = []
    t, next_cycle = 0.0, 0.0
    while t < 3.0:
        if t >= next_cycle:
            driver.core.command(MODE_POSITION, 0.15, 0.0, 0.2, t)
            answer = device.receive(driver.cycle(t), t)
            states += driver.receive(answer, t + 0.015)
            next_cycle += 0.04
        t += 0.001
        device.set_feedback(motor.step(0.001, device.update(t)))
    assert states, "no state from the device"
    assert states[-1].position == pytest.approx(0.15, abs=2 * abs(CAL.per_count))
    assert device.motor_enabled
    # The first two cycles stop the motor and read the settings back (twice: they must agree). Then
    # the device samples when the read has arrived: 3 bytes into the third cycle (no target yet, the
    # driver has measured nothing), 2 + 3 bytes into the next ones (set target, then the read).
    assert states[0].stamp == pytest.approx(0.08 + 3 * 10 / 9600)
    assert states[1].stamp == pytest.approx(0.12 + 5 * 10 / 9600)


def test_feedback_disconnect_publishes_no_state():
    driver = ActuatorDriverCore(ActuatorConfig(), JrkHost())
    device = JrkDevice(feedback=2000, settings=JrkSettings(serial_timeout=0.2))
    for t in (0.0, 0.04):  # the settings read back, twice
        assert driver.receive(device.receive(driver.cycle(t), t), t + 0.01) == []
    states = driver.receive(device.receive(driver.cycle(0.08), 0.08), 0.09)
    assert len(states) == 1
    device.set_condition(JrkError.FEEDBACK_DISCONNECT, True)
    driver.receive(device.receive(driver.cycle(0.1), 0.1), 0.11)  # learns the flag
    states = driver.receive(device.receive(driver.cycle(0.2), 0.2), 0.21)
    assert states == [] and "feedback_disconnect" in driver.errors()


def test_stop_bytes():
    driver = ActuatorDriverCore(ActuatorConfig(), JrkHost())
    assert driver.stop_bytes("motor_off") == bytes([0xFF])
    driver.core.feedback(1000, 0.0)
    assert driver.stop_bytes("hold") == JrkHost().set_target(1000)
