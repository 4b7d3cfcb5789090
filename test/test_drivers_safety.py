"""The actuator driver's safety, without ROS: every answer checked (dropped, extra and flipped bytes
never become a published position), the speed limit held at the actuator (no power, stall, a slow
motor), faults stop the motor, the device's serial timeout read back and required, the watchdog and
start-up behaviour both ways. Driver core + JrkDevice + motor model, bytes both ways, on a
simulated clock."""
from __future__ import annotations

import math
import random

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from boom_slope.drivers.actuator import (
    MODE_HOLD,
    MODE_POSITION,
    ActuatorConfig,
    ActuatorDriverCore,
    Calibration,
    DriverLimits,
    byte_time,
    diagnose_actuator,
    diagnose_device,
)
from boom_slope.drivers.jrk import JrkError
from boom_slope.drivers.jrk_device import JrkDevice, JrkSettings
from boom_slope.drivers.jrk_host import JrkHost
from boom_slope.drivers.servo_motor import ServoMotorModel
from boom_slope.drivers.session import ERROR, OK, WARN

CAL = Calibration()
PERIOD = 0.04  # the driver's cycle at its default 25 Hz
AWAITING = 1 << JrkError.AWAITING_COMMAND


class Rig:
    """Driver core and device on one simulated clock: the driver cycles every 40 ms, the device and
    motor step every millisecond, answers reach the driver `latency` after the cycle. `faults(answer)`
    may change an answer on its way; `reported` is every scaled feedback the device put on the line."""

    def __init__(self, position=0.0, config=None, limits=None, settings=None, max_speed=1500.0, faults=None):
        self.device = JrkDevice(feedback=CAL.target(position),
                                settings=settings or JrkSettings(serial_timeout=0.2))
        self.motor = ServoMotorModel(counts=float(CAL.target(position)), max_speed=max_speed)
        self.driver = ActuatorDriverCore(config or ActuatorConfig(), JrkHost(), byte_time=byte_time(9600),
                                         limits=limits or DriverLimits())
        self.driver.start(0.0)
        self.faults = faults
        self.t = 0.0
        self.next_cycle = 0.0
        self.states = []
        self.reported: set[int] = set()
        self.sent = []  # (t, bytes) the driver sent
        self.command = None  # (mode, position, max_velocity), sent every cycle while set
        self.log = []  # (t, measured position, setpoint, device target counts, motor enabled)

    def run(self, duration, every=None):
        end = self.t + duration
        while self.t < end - 1e-12:
            if self.t >= self.next_cycle - 1e-12:
                self.next_cycle += PERIOD
                if self.command is not None:
                    mode, position, max_velocity = self.command
                    self.driver.core.command(mode, position, 0.0, max_velocity, self.t)
                out = self.driver.cycle(self.t)
                self.sent.append((self.t, out))
                answer = self.device.receive(out, self.t)
                if answer:
                    self.reported.add(self.device.scaled_feedback)
                if answer and self.faults is not None:
                    answer = self.faults(answer)
                if answer:
                    self.states += self.driver.receive(answer, self.t + 0.015)
                self.log.append((self.t, self.driver.core.position, self.driver.core.setpoint,
                                 self.device.target, self.device.motor_enabled))
                if every is not None:
                    every(self)
            self.t += 0.001
            self.device.set_feedback(self.motor.step(0.001, self.device.update(self.t)))


def test_settings_are_read_back_before_anything_is_driven():
    rig = Rig()
    rig.run(0.2)
    first = rig.sent[0][1]
    assert first[0] == 0xFF and 0xE3 in first  # Stop motor, then "get EEPROM settings"
    assert rig.driver.settings is not None and rig.driver.settings.serial_timeout == pytest.approx(0.2)
    assert rig.driver.refusal is None and rig.states


@pytest.mark.parametrize(("settings", "why"), [
    (JrkSettings(serial_timeout=0.0), "serial timeout is off"),
    (JrkSettings(serial_timeout=2.0), "longer than serial_timeout_max"),
    (JrkSettings(serial_timeout=0.2, error_enable=0), "error is disabled"),
])
def test_a_device_without_a_safe_serial_timeout_is_refused(settings, why):
    rig = Rig(settings=settings)
    rig.command = (MODE_POSITION, 0.1, 0.5)
    rig.run(1.0)
    assert why in rig.driver.refusal
    assert not any(b & 0xE0 == 0xC0 for _, out in rig.sent for b in out[:1]), "a target was sent"
    assert rig.device.target == 2048 and not rig.device.motor_enabled
    assert {s.feedback_counts for s in rig.states} <= rig.reported  # measuring is harmless; driving is not
    level, message, _ = diagnose_device(rig.driver, None, "")
    assert level == ERROR and "refusing to drive the motor" in message and why in message


def test_without_require_serial_timeout_it_drives_with_a_warning():
    rig = Rig(settings=JrkSettings(serial_timeout=0.0), limits=DriverLimits(require_serial_timeout=False))
    rig.command = (MODE_POSITION, 0.1, 0.5)
    rig.run(1.5)
    assert rig.driver.refusal is None and "serial timeout is off" in rig.driver.warning
    assert abs(rig.states[-1].position - 0.1) < 0.003
    level, message, _ = diagnose_device(rig.driver, None, "")
    assert level == WARN and "without a safe serial timeout" in message


def drop_first(answer):
    return answer[1:]


def add_byte(answer):
    return answer[:3] + b"\x55" + answer[3:]


def flip(bit):
    return lambda answer: bytes(b ^ (1 << (bit % 8)) if i == bit // 8 else b for i, b in enumerate(answer))


# answer bytes: target 0-1, feedback 2-3, scaled feedback 4-5, ... (bit n is in byte n // 8)
@pytest.mark.parametrize("fault", [drop_first, add_byte, flip(2), flip(17), flip(33), flip(43)],
                         ids=["dropped first byte", "extra byte", "target bit", "feedback bit",
                              "scaled feedback bit", "scaled feedback high bit"])
def test_a_corrupted_answer_is_counted_and_never_published(fault):
    """One faulty answer among good ones: dropped, the next good one published."""
    count = {"n": 0}

    def faults(answer):
        count["n"] += 1
        return fault(answer) if count["n"] == 30 else answer

    rig = Rig(position=0.0001, faults=faults)
    rig.command = (MODE_POSITION, 0.05, 0.25)
    rig.run(2.0)
    assert {s.feedback_counts for s in rig.states} <= rig.reported
    assert all(-0.30 <= s.position <= 0.30 for s in rig.states)
    refused = rig.driver.host.stats.rejected + rig.driver.host.stats.timeouts
    assert refused >= 1, "the faulty answer went unnoticed"
    assert rig.driver.fault is None and abs(rig.states[-1].position - 0.05) < 0.003


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.integers(0, 80), st.sampled_from(["drop", "extra", "flip"]), st.integers(0, 200)),
                max_size=12),
       st.floats(-0.25, 0.25))
def test_no_published_position_differs_from_one_the_device_reported(schedule, goal):
    """Property: whatever bytes are lost, added or flipped in the answers, every published position is
    the calibration of a scaled feedback the device really sent."""
    plan = {}
    for index, kind, where in schedule:
        plan.setdefault(index, []).append((kind, where))
    count = {"n": 0}

    def faults(answer):
        count["n"] += 1
        for kind, where in plan.get(count["n"], ()):
            i = where % len(answer) if answer else 0
            if kind == "drop" and answer:
                answer = answer[:i] + answer[i + 1:]
            elif kind == "extra":
                answer = answer[:i] + bytes([where & 0xFF]) + answer[i:]
            elif answer:
                answer = answer[:i] + bytes([answer[i] ^ (1 << (where % 8))]) + answer[i + 1:]
        return answer

    rig = Rig(faults=faults)
    rig.command = (MODE_POSITION, goal, 0.5)
    rig.run(3.5)
    for state in rig.states:
        assert state.feedback_counts in rig.reported
        assert state.position == CAL.position(state.feedback_counts)


def test_bad_answers_in_a_row_are_an_error_that_stops_the_motor():
    garble = {"on": False}
    rig = Rig(faults=lambda a: flip(41)(a) if garble["on"] else a)
    rig.command = (MODE_POSITION, 0.1, 0.5)
    rig.run(1.0)
    assert rig.device.motor_enabled
    published = len(rig.states)
    garble["on"] = True
    rig.run(1.0)
    assert rig.driver.fault is not None and "in a row" in rig.driver.fault
    assert not rig.device.motor_enabled and rig.device.error_flags_halting & AWAITING  # Stop motor
    assert len(rig.states) == published
    level, message, _ = diagnose_device(rig.driver, None, "")
    assert level == ERROR and "motor stopped" in message
    garble["on"] = False
    rig.run(1.0)
    assert rig.driver.fault is None and len(rig.states) > published
    assert rig.device.motor_enabled, "commands resume from the measured position once answers are good"


def test_a_silent_device_is_an_error_within_device_timeout_and_stopped():
    mute = {"on": False}
    rig = Rig(faults=lambda a: b"" if mute["on"] else a)
    rig.command = (MODE_POSITION, 0.05, 0.5)
    rig.run(1.0)
    mute["on"] = True
    muted_at = rig.t
    seen = {}
    rig.run(1.0, every=lambda r: seen.setdefault("at", r.t) if r.driver.fault else None)
    assert seen["at"] - muted_at <= 0.5
    assert not rig.device.motor_enabled, "Stop motor reaches a device that still listens"


def speed_after(rig, since):
    """Fastest measured speed over 0.2 s windows after `since`."""
    samples = [(t, p) for t, p, *_ in rig.log if t >= since and p is not None]
    fastest = 0.0
    for i, (t0, p0) in enumerate(samples):
        for t1, p1 in samples[i + 1:]:
            if t1 - t0 >= 0.2:
                fastest = max(fastest, abs(p1 - p0) / (t1 - t0))
                break
    return fastest


def test_no_power_restarts_the_ramp_so_the_motor_never_runs_faster_than_commanded():
    """The issue's case: 0.25 rad at 0.05 rad/s with the motor halted for 3 s."""
    rig = Rig(max_speed=3000.0)
    rig.command = (MODE_POSITION, 0.25, 0.05)
    rig.run(0.5)
    rig.device.set_condition(JrkError.NO_POWER, True)
    rig.run(3.0)
    halted_at = rig.driver.core.position
    ahead = max(abs(s - p) for t, p, s, *_ in rig.log[-50:] if s is not None and p is not None)
    assert ahead <= 0.05 * 0.2 + abs(CAL.per_count), "the setpoint ran ahead of a halted motor"
    rig.device.set_condition(JrkError.NO_POWER, False)
    restored = rig.t
    rig.run(2.0)
    assert rig.driver.core.position > halted_at + 0.05
    assert speed_after(rig, restored) <= 0.05 * 1.25, "faster than commanded after the power came back"
    assert rig.driver.core.stop_reason == "", "a halt the device reports is not a stall"


def test_a_stall_is_detected_reported_and_stops_the_motor():
    rig = Rig(max_speed=0.0)  # the motor does not turn
    rig.command = (MODE_POSITION, 0.2, 0.25)
    rig.run(0.4)
    assert rig.device.motor_enabled
    rig.run(2.0)
    core = rig.driver.core
    assert core.stop_reason == "stall" and core.stats.stalls == 1
    assert not rig.device.motor_enabled and rig.device.error_flags_halting & AWAITING
    level, message, _ = diagnose_device(rig.driver, None, "")
    assert level == ERROR and "stall" in message
    assert diagnose_actuator(rig.driver, True, "rad")[0] == ERROR
    rig.run(1.0)
    assert not rig.device.motor_enabled, "a stall stays stopped while commands keep coming"
    core.clear_stall()  # re-activation
    rig.motor.max_speed = 1500.0
    rig.run(1.5)
    assert rig.device.motor_enabled and abs(rig.states[-1].position - 0.2) < 0.01


def test_a_slow_motor_is_not_a_stall_and_the_setpoint_stays_near_it():
    rig = Rig(max_speed=100.0)  # 100 counts/s ~ 0.018 rad/s, slower than the commanded 0.1 rad/s
    rig.command = (MODE_POSITION, 0.2, 0.1)
    rig.run(4.0)
    core = rig.driver.core
    assert core.stop_reason == "" and core.stats.ramp_restarts > 0
    assert all(abs(s - p) <= 0.1 * 0.2 + 0.1 * PERIOD + 1e-9 for _, p, s, *_ in rig.log
               if s is not None and p is not None)


@pytest.mark.parametrize("watchdog", ["stop", "hold"])
def test_watchdog_both_ways(watchdog):
    rig = Rig(config=ActuatorConfig(watchdog=watchdog, command_timeout=0.3))
    rig.command = (MODE_POSITION, 0.1, 0.05)
    rig.run(1.0)
    rig.command = None
    rig.run(1.0)
    core = rig.driver.core
    assert core.holding_by_watchdog and core.stats.watchdog_trips >= 1
    if watchdog == "stop":
        assert core.stopped and not rig.device.motor_enabled
        assert "motor stopped" in diagnose_actuator(rig.driver, True, "rad")[1]
    else:
        assert not core.stopped and rig.device.motor_enabled
        assert rig.device.target == CAL.target(core.setpoint)
    rig.command = (MODE_POSITION, 0.1, 0.05)
    rig.run(0.5)
    assert rig.device.motor_enabled and not core.stopped  # a valid command resumes


@pytest.mark.parametrize("startup", ["stop", "hold"])
def test_startup_both_ways(startup):
    rig = Rig(position=0.05, config=ActuatorConfig(startup=startup))
    rig.run(1.0)
    assert rig.states, "the position is published either way"
    if startup == "stop":
        assert not rig.device.motor_enabled and rig.device.error_flags_halting & AWAITING
        assert diagnose_actuator(rig.driver, True, "rad")[1].startswith("no command yet: motor off")
    else:
        assert rig.device.motor_enabled and rig.device.target == CAL.target(0.05)
    rig.command = (MODE_HOLD, math.nan, math.nan)
    rig.run(0.3)
    assert rig.device.motor_enabled and abs(CAL.position(rig.device.target) - 0.05) < 0.002


def test_the_emulated_device_stops_the_motor_on_its_serial_timeout():
    device = JrkDevice(settings=JrkSettings(serial_timeout=0.2))
    host = JrkHost()
    device.receive(host.set_target(3000), 0.0)
    duties = [device.update(0.01 * k) for k in range(1, 11)]
    assert duties[-1] > 0 and device.motor_enabled
    for k in range(11, 22):
        device.update(0.01 * k)
    assert not device.motor_enabled and device.update(0.23) == 0
    assert device.error_flags_halting & (1 << JrkError.SERIAL_TIMEOUT)


def test_diagnosis_when_healthy():
    rig = Rig()
    rig.command = (MODE_POSITION, 0.0, 0.5)
    rig.run(1.0)
    assert diagnose_device(rig.driver, None, "")[0] == OK
    assert diagnose_actuator(rig.driver, True, "rad")[0] == OK
    assert diagnose_device(rig.driver, (ERROR, "x: gone"), "")[:2] == (ERROR, "x: gone")


def test_random_byte_noise_never_publishes_a_false_position():
    rng = random.Random(7)

    def noise(answer):
        if rng.random() < 0.3:
            i = rng.randrange(len(answer))
            answer = answer[:i] + bytes([rng.randrange(256)]) + answer[i + 1:]
        return answer

    rig = Rig(faults=noise)
    rig.command = (MODE_POSITION, 0.15, 0.25)
    rig.run(6.0)
    assert rig.states and {s.feedback_counts for s in rig.states} <= rig.reported
    assert rig.driver.stats.check_failures + rig.driver.host.stats.rejected > 0
