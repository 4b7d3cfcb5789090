"""The ultrasonic sensor (geometry of the first echo, speed of sound, error rates) and the actuators
(DC motor on the pulley, hydraulic cylinder, potentiometer) against closed forms and their limits."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from boom_slope.params import ParameterError
from boom_slope.sim.actuator import (
    ActuatorState,
    DcMotorActuator,
    HydraulicCylinder,
    Potentiometer,
    actuator_from_preset,
    potentiometer_from_preset,
)
from boom_slope.sim.ultrasonic import (
    DROPOUT,
    ECHO,
    FALSE_ECHO,
    UltrasonicSensor,
    encode_range,
    first_echo_range,
    speed_of_sound,
)


# -- ultrasonic sensor --------------------------------------------------------------------------
def test_first_echo_is_the_nearest_point_of_the_plane_inside_the_beam():
    d = 0.8
    assert first_echo_range(d, 0.0, 0.17) == d
    assert first_echo_range(d, 0.15, 0.17) == d  # the normal is inside the beam
    # outside the beam: the cone's edge, at (tilt - half-angle) from the normal
    assert first_echo_range(d, 0.3, 0.17) == pytest.approx(d / math.cos(0.13))
    assert first_echo_range(d, -0.3, 0.17) == pytest.approx(d / math.cos(0.13))
    # a narrow beam measures along its axis
    assert first_echo_range(d, 0.3, 0.0) == pytest.approx(d / math.cos(0.3))


def test_speed_of_sound_and_an_uncompensated_sensor_in_cold_air():
    assert speed_of_sound(0.0) == pytest.approx(331.3)
    assert speed_of_sound(20.0) == pytest.approx(343.2, abs=0.1)
    cold = UltrasonicSensor(air_temperature_c=0.0, assumed_temperature_c=20.0, noise_std=0.0,
                            dropout_probability=0.0, false_echo_probability=0.0)
    # echo time 2d / c(air), converted with c(assumed): reads long in cold air
    assert cold.reported(1.0, ECHO, 0.0, 0.0) == pytest.approx(speed_of_sound(20.0) / speed_of_sound(0.0))
    with pytest.raises(ValueError, match="absolute zero"):
        speed_of_sound(-300.0)


def test_codes_for_out_of_range_targets_and_the_device_frames():
    s = UltrasonicSensor(noise_std=0.0)
    assert s.reported(0.2, ECHO, 0.0, 0.0) == -math.inf  # too close (REP 117)
    assert s.reported(7.0, ECHO, 0.0, 0.0) == math.inf  # beyond range: no echo
    assert s.reported(1.0, DROPOUT, 0.0, 0.0) == math.inf
    near = s.reported(1.0, FALSE_ECHO, 0.0, 0.5)
    assert s.min_range < near < 1.0
    assert encode_range(0.4567) == b"R0457\r"
    assert encode_range(math.inf) == b"R5000\r"
    assert encode_range(-math.inf) == b"R0300\r"


@pytest.mark.parametrize("p_drop, p_false, sigma", [(0.01, 0.005, 0.003), (0.3, 0.1, 0.02), (0.0, 0.0, 0.0)])
def test_dropout_false_echo_and_noise_rates_match_what_was_asked(p_drop, p_false, sigma):
    s = UltrasonicSensor(dropout_probability=p_drop, false_echo_probability=p_false, noise_std=sigma)
    n = 40000
    outcome, noise, _ = s.draw_errors(n, np.random.default_rng(11))
    for value, p in ((DROPOUT, p_drop), (FALSE_ECHO, p_false)):
        rate = np.mean(outcome == value)
        bound = 4.0 * math.sqrt(p * (1 - p) / n) + 1e-12  # 4 standard deviations of a binomial rate
        assert abs(rate - p) <= bound
    if sigma > 0:
        # the sample variance of n normals: chi-square, relative std sqrt(2 / n)
        assert np.std(noise) == pytest.approx(sigma, rel=4.0 * math.sqrt(0.5 / n))
    else:
        assert not np.any(noise)


def test_sensor_settings_are_checked_with_names_and_ranges():
    with pytest.raises(ParameterError, match=r"sensor\.rate.*above the maximum 100\.0"):
        UltrasonicSensor.from_mapping({"rate": 500.0})
    with pytest.raises(ParameterError, match="exceeds 1"):
        UltrasonicSensor.from_mapping({"dropout_probability": 0.7, "false_echo_probability": 0.6})


def test_a_presets_sensor_value_is_refused_under_the_presets_own_key():
    """The preset says `sensors: update_rate:`; the error names that file and key, with the range."""
    from boom_slope.sim.compose import _preset_sections, load_machine

    name, shared, source = _preset_sections("lab_cable")
    shared = dict(shared, sensors=dict(shared["sensors"], update_rate=900.0), name=name, source=str(source))
    with pytest.raises(ParameterError) as refused:
        load_machine(shared)
    assert refused.value.name == f"{source}: sensors.update_rate"
    assert "900.0 is above the maximum 100.0 Hz" in refused.value.reason
    assert "allowed range [0.5, 100.0] Hz" in refused.value.reason


# -- DC motor ---------------------------------------------------------------------------------------
MOTOR = DcMotorActuator(no_load_speed=3.14, stall_torque=63.0, rotor_inertia=0.5, position_min=-0.35,
                        position_max=0.35)


def _settle(actuator, duty, load, steps=4000, h=0.001, u0=0.0, load_inertia=0.0):
    s = ActuatorState(u0)
    for _ in range(steps):
        actuator.step(s, duty, h, load, load_inertia)
    return s


def test_dc_motor_speed_follows_its_torque_speed_line():
    wide = DcMotorActuator(no_load_speed=3.14, stall_torque=63.0, rotor_inertia=0.5, position_min=-100,
                           position_max=100)
    for duty, load in ((1.0, 0.0), (1.0, 31.5), (0.5, 10.0), (-1.0, -20.0)):
        s = _settle(wide, duty, load)
        assert s.velocity == pytest.approx(wide.no_load_speed * (duty - load / wide.stall_torque), rel=1e-6)
    assert wide.max_power == pytest.approx(63.0 * 3.14 / 4)
    # at half the stall torque and half speed the motor gives its maximum power
    s = _settle(wide, 1.0, 31.5)
    assert s.motor_power == pytest.approx(wide.max_power, rel=1e-6)


def test_dc_motor_first_order_lag_has_its_mechanical_time_constant():
    wide = DcMotorActuator(no_load_speed=2.0, stall_torque=40.0, rotor_inertia=1.0, back_drivable=True,
                           position_min=-100, position_max=100)
    tau = wide.time_constant
    h = tau / 200
    s = ActuatorState(0.0)
    for _ in range(200):
        wide.step(s, 1.0, h, 0.0, 0.0)
    # the torque ramps in over the first step (the acceleration is continuous): half a step late
    assert s.velocity / wide.no_load_speed == pytest.approx(1 - math.exp(-(tau - 0.5 * h) / tau), rel=1e-4)


def test_worm_gear_holds_the_load_and_stalls_above_its_stall_torque():
    # duty 0 and a load pushing backwards: a self-locking gear does not move
    s = _settle(MOTOR, 0.0, -40.0, steps=500)
    assert s.velocity == 0.0 and s.position == 0.0
    # a load above the stall torque stalls a driving motor (and never pushes it back)
    s = _settle(MOTOR, 1.0, 80.0, steps=500)
    assert s.velocity == 0.0 and s.position == 0.0 and s.stalled
    back = DcMotorActuator(no_load_speed=3.14, stall_torque=63.0, rotor_inertia=0.5, back_drivable=True,
                           position_min=-100, position_max=100)
    s = _settle(back, 1.0, 80.0, steps=4000)
    assert s.velocity == pytest.approx(3.14 * (1 - 80.0 / 63.0), rel=1e-6)  # pushed back along the line


def test_end_stops_stop_the_output():
    s = _settle(MOTOR, 1.0, 0.0, steps=3000, h=0.001)
    assert s.position == MOTOR.position_max and s.velocity == 0.0
    s = _settle(MOTOR, -1.0, 0.0, steps=3000, h=0.001)
    assert s.position == MOTOR.position_min


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(st.floats(-1.0, 1.0), st.floats(-150.0, 150.0)), min_size=5, max_size=60),
       st.floats(0.0, 5.0), st.booleans(), st.sampled_from([0.001, 0.005, 0.01, 0.02]))
def test_actuator_never_exceeds_its_power_speed_and_stroke(commands, load_inertia, back_drivable, h):
    motor = DcMotorActuator(no_load_speed=3.14, stall_torque=63.0, rotor_inertia=0.5, back_drivable=back_drivable,
                            position_min=-0.35, position_max=0.35)
    cylinder = HydraulicCylinder(max_speed=0.05, max_force=20000.0, position_min=0.62, position_max=0.8)
    for actuator, u0, scale in ((motor, 0.0, 1.0), (cylinder, 0.7, 200.0)):
        s = ActuatorState(u0)
        for duty, load in commands:
            for _ in range(10):
                actuator.step(s, duty, h, load * scale, load_inertia)
                assert actuator.position_min <= s.position <= actuator.position_max
                assert s.motor_power <= actuator.max_power * (1 + 1e-12)
                if actuator is cylinder or not back_drivable:
                    assert abs(s.velocity) <= actuator.max_speed * (1 + 1e-12)
                u, w, a = s.at(s.h)
                assert math.isfinite(u) and math.isfinite(w) and math.isfinite(a)
                # the plant's integrator reads the step's trajectory between its ends too
                for tau in (0.25 * s.h, 0.5 * s.h, 0.75 * s.h):
                    u = s.at(tau)[0]
                    assert actuator.position_min - 1e-12 <= u <= actuator.position_max + 1e-12, (tau, u)


def test_actuator_cubic_is_consistent_with_its_end_state():
    s = ActuatorState(0.0)
    MOTOR.step(s, 0.6, 0.01, 5.0, 1.0)
    MOTOR.step(s, 0.7, 0.01, 5.0, 1.0)
    u, w, a = s.at(0.01)
    assert (u, w, a) == pytest.approx((s.position, s.velocity, s.acceleration), abs=1e-15)
    assert s.at(0.0) == pytest.approx((s.u0, s.w0, s.a0))
    # the velocity is the derivative of the position along the cubic
    e = 1e-6
    assert (s.at(0.005 + e)[0] - s.at(0.005 - e)[0]) / (2 * e) == pytest.approx(s.at(0.005)[1], rel=1e-6)


def test_hydraulic_cylinder_is_flow_limited_and_stalls_at_the_relief_pressure():
    cyl = HydraulicCylinder(max_speed=0.05, max_force=20000.0, time_constant=0.05, position_min=0.0, position_max=10.0)
    s = _settle(cyl, 0.5, 1000.0, steps=2000)
    assert s.velocity == pytest.approx(0.025, rel=1e-6)
    s = _settle(cyl, 1.0, 25000.0, steps=200)
    assert s.velocity == 0.0 and s.stalled


def test_preset_actuators_and_potentiometers():
    section = {"type": "dc_motor_pulley", "motor_no_load_speed": 314.0, "motor_stall_torque": 0.9,
               "gear_ratio": 100.0, "gear_efficiency": 0.7, "potentiometer_range": 5.236, "potentiometer_bits": 10}
    motor = actuator_from_preset(section, (-0.35, 0.35))
    assert motor.no_load_speed == pytest.approx(3.14)
    assert motor.stall_torque == pytest.approx(63.0)
    assert motor.max_power == pytest.approx(0.7 * 0.9 * 314.0 / 4)
    pot = potentiometer_from_preset(section, 0.0, (-0.35, 0.35))
    assert pot.step_counts == 4  # a 10-bit converter on the Jrk's 12-bit scale
    assert pot.counts(0.0) % 4 == 0
    assert pot.position(pot.counts(0.2)) == pytest.approx(0.2, abs=pot.resolution)
    with pytest.raises(ParameterError, match=r"actuator\.type"):
        actuator_from_preset({"type": "stepper"})
    with pytest.raises(ParameterError, match="position_min"):
        DcMotorActuator.from_mapping({"position_min": 0.5, "position_max": 0.1})


@given(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0))
def test_potentiometer_counts_are_monotonic_and_in_range(a, b):
    pot = Potentiometer(-2.618, 2.618, 4)
    ca, cb = pot.counts(a), pot.counts(b)
    assert 0 <= ca <= 4095 and 0 <= cb <= 4095
    if a <= b:
        assert ca <= cb
