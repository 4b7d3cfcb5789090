"""The lockstep pacing's bookkeeping (boom_slope.sim.lockstep), without ROS: which stage a step waits
for, when a wait is given up, and that a silent node stops the simulation with an error naming it."""
from __future__ import annotations

import pytest

from boom_slope.sim.lockstep import CONTROLLER, DRIVER, ESTIMATOR, Lockstep, parse_stages


def make(**kw) -> Lockstep:
    return Lockstep(h=0.01, controller_period=0.02, driver_period=0.02, timeout=kw.pop("timeout", 5.0), **kw)


def test_nothing_is_waited_for_until_a_stage_is_expected_or_seen():
    ls = make()
    ls.frames_sent(3)
    assert ls.blocking_a(0.0) is None and ls.blocking_b(1.0, 0.0) is None


def test_the_estimator_owes_one_estimate_per_frame_sent():
    ls = make()
    ls.expect(ESTIMATOR)
    ls.frames_sent(2)
    assert ls.blocking_a(0.0) == ESTIMATOR
    ls.estimate_received(0.1)
    assert ls.blocking_a(0.1) == ESTIMATOR
    ls.estimate_received(0.2)
    assert ls.blocking_a(0.2) is None
    ls.estimate_received(0.3)  # an extra one (the estimator's own timer) is no credit for later frames
    ls.frames_sent(1)
    assert ls.blocking_a(0.3) == ESTIMATOR


def test_the_estimator_owes_one_estimate_per_imu_sample_sent_too():
    ls = make()
    ls.expect(ESTIMATOR)
    ls.imu_samples_sent(2)  # the step's boom and frame IMU samples
    assert ls.blocking_a(0.0) == ESTIMATOR
    ls.estimate_received(0.1)
    ls.estimate_received(0.2)
    assert ls.blocking_a(0.2) is None  # now the frames may go
    ls.frames_sent(1)
    assert ls.blocking_a(0.2) == ESTIMATOR
    ls.estimate_received(0.3)
    assert ls.blocking_a(0.3) is None
    assert ls.summary()["lockstep_imu_samples"] == "2"
    assert ls.summary()["lockstep_estimator"] == "3 received, 0 given up"


def test_imu_samples_are_not_owed_before_the_estimator_is_expected_or_seen():
    ls = make()
    ls.imu_samples_sent(5)
    assert ls.blocking_a(0.0) is None
    ls.estimate_received(0.1)  # seen: from now on its answers are waited for
    ls.imu_samples_sent(1)
    assert ls.blocking_a(0.1) == ESTIMATOR


def test_a_ticking_stage_is_waited_for_until_its_tick_at_or_before_the_clock():
    ls = make()
    ls.expect(CONTROLLER)
    ls.status_received(0.00, 0.0)
    assert ls.blocking_b(0.01, 0.0) is None  # its next tick is at 0.02
    assert ls.blocking_b(0.02, 0.0) == CONTROLLER
    ls.status_received(0.02, 0.1)
    assert ls.blocking_b(0.02, 0.1) is None and ls.blocking_b(0.03, 0.1) is None
    assert ls.blocking_b(0.04, 0.1) == CONTROLLER


def test_a_stage_expected_from_the_start_is_waited_for_from_its_first_tick():
    # a controller slow to start: without its first tick waited for, the simulator would run ahead of
    # it (what boom-slope sim saw under load: its first status at 0.34 s of sim time)
    ls = make()
    ls.expect(CONTROLLER)  # discovered at the start: from its first message on
    assert ls.blocking_b(0.30, 0.0) is None
    named = make()
    named.expect(CONTROLLER, since=0.0)
    assert named.blocking_b(0.01, 0.0) is None  # its first tick is at 0.02
    assert named.blocking_b(0.02, 0.0) == CONTROLLER
    named.status_received(0.02, 0.5)
    assert named.blocking_b(0.03, 0.5) is None and named.blocking_b(0.04, 0.5) == CONTROLLER


def test_a_named_stage_that_never_ticks_is_given_up_then_dead_as_any_other():
    ls = make(timeout=1.0)
    ls.expect(DRIVER, since=0.0)
    assert ls.blocking_b(0.02, 0.0) == DRIVER
    assert ls.blocking_b(0.02, 1.0) is None and ls.stages[DRIVER].gave_up == 1
    assert ls.blocking_b(0.04, 1.0) == DRIVER
    assert ls.blocking_b(0.04, 2.0) is None
    assert "heard never" in ls.dead()[0]


def test_the_stage_names_are_parsed_and_an_unknown_one_is_refused_by_name():
    assert parse_stages(" Controller,estimator ,") == (ESTIMATOR, CONTROLLER)
    assert parse_stages("") == ()
    with pytest.raises(ValueError, match=r"unknown lockstep stage 'estimater' .*estimator, controller, driver"):
        parse_stages("estimater,driver")
    with pytest.raises(ValueError, match="unknown lockstep stage 'plant'"):
        make().expect("plant")


def test_the_tick_period_follows_a_change_of_the_nodes_rate():
    ls = make()
    for k, t in enumerate((0.0, 0.05, 0.10)):  # the driver now runs at 20 Hz: two equal intervals
        ls.driver_bytes_received(t, 0.01 * k)
    assert ls.blocking_b(0.14, 0.1) is None
    assert ls.blocking_b(0.15, 0.1) == DRIVER


def test_a_lost_message_gives_the_wait_up_after_the_timeout_and_goes_on():
    ls = make(timeout=1.0)
    ls.expect(ESTIMATOR)
    ls.frames_sent(2)
    ls.estimate_received(0.0)  # the second frame's estimate was lost
    assert ls.blocking_a(0.5) == ESTIMATOR
    assert ls.blocking_a(1.4) == ESTIMATOR  # still within the timeout (waiting since 0.5)
    ls.estimate_received(1.45)  # the estimator is alive (a timer estimate), so it is not dead
    assert ls.blocking_a(1.6) is None
    assert ls.stages[ESTIMATOR].gave_up == 0  # that one paid the debt: nothing given up


def test_a_wait_that_outlasts_the_timeout_is_given_up_once_and_counted():
    ls = make(timeout=1.0)
    ls.expect(CONTROLLER)
    ls.status_received(0.00, 0.0)
    ls.status_received(0.02, 0.1)
    assert ls.blocking_b(0.04, 1.0) == CONTROLLER  # the tick at 0.04 lost
    assert ls.blocking_b(0.04, 1.5) == CONTROLLER
    assert ls.blocking_b(0.04, 2.0) is None  # given up after 1 s: step on
    assert ls.stages[CONTROLLER].gave_up == 1
    assert ls.blocking_b(0.05, 2.0) is None  # re-based on the clock: the next tick is waited for again
    assert ls.blocking_b(0.06, 2.0) == CONTROLLER
    ls.status_received(0.06, 2.1)  # alive: it ticked again
    assert ls.blocking_b(0.06, 2.1) is None
    assert ls.blocking_b(0.08, 2.2) == CONTROLLER
    assert ls.blocking_b(0.08, 3.3) is None  # another loss, after a message: given up again, not dead
    assert ls.stages[CONTROLLER].gave_up == 2


def test_a_silent_node_is_declared_dead_named_and_no_longer_waited_for():
    ls = make(timeout=2.0)
    ls.driver_bytes_received(0.0, 0.0)  # seen, then killed
    assert ls.blocking_b(0.02, 10.0) == DRIVER
    assert ls.blocking_b(0.02, 12.5) is None  # first wait given up: it might have been one lost message
    assert ls.blocking_b(0.03, 12.5) is None
    assert ls.blocking_b(0.04, 12.6) == DRIVER
    assert ls.blocking_b(0.04, 14.6) is None
    (why,) = ls.dead()
    assert "actuator driver: heard not for 14.6 s" in why and ls.deaths == [why]
    assert ls.blocking_b(0.10, 14.7) is None  # not waited for any more
    ls.driver_bytes_received(0.10, 15.0)  # back (restarted): waited for again
    assert ls.dead() == [] and ls.blocking_b(0.12, 15.1) == DRIVER


def test_an_expected_stage_that_never_answers_is_dead():
    ls = make(timeout=1.0)
    ls.expect(ESTIMATOR)
    ls.frames_sent(1)
    assert ls.blocking_a(0.0) == ESTIMATOR
    assert ls.blocking_a(1.0) is None
    ls.frames_sent(1)
    assert ls.blocking_a(1.1) == ESTIMATOR
    assert ls.blocking_a(2.1) is None
    assert "roll estimator" in ls.dead()[0] and "heard never" in ls.dead()[0]


def test_a_timeout_must_be_positive():
    with pytest.raises(ValueError, match="timeout"):
        make(timeout=0.0)
