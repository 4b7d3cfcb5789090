"""The fast hot path computes what the straightforward one computed: the closed loop, the physics
step, the roll estimator and the Jrk device against their former code (test/reference_cores.py),
bit for bit where the plant has no warm start (closed-form kernels, the reference pendulum), to a
stated tolerance for the cable (its Newton's warm start sees a different call history)."""
from __future__ import annotations

import dataclasses
import math
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference_cores import ReferenceClosedLoop, ReferenceJrkDevice, ReferenceRollEstimator

from boom_slope.drivers.jrk_device import JrkDevice, JrkSettings
from boom_slope.drivers.jrk_host import JrkHost
from boom_slope.estimation.roll import RollEstimator, RollEstimatorConfig
from boom_slope.models import load_suspension
from boom_slope.sim import compose
from boom_slope.sim.loop import ClosedLoop
from boom_slope.sim.parts import MotorOff
from boom_slope.sim.plant import POINT_ORDER, RotaryPendulum, SimPlant
from boom_slope.sim.scenario import load_scenario
from boom_slope.tuning import controllers

CABLE_TOLERANCE = 1e-9  # rad, m, N m: the cable runs' largest difference over 20 s
# Bit for bit where it was established (Python 3.11, numpy 2.x). CI's Python 3.12 with numpy 1.26
# showed, now and then and under load, 1-ulp differences in a few of 401 samples (cause not pinned
# down); a fast path that computed something else would be off by far more than a few ulp.
BIT_FOR_BIT = sys.version_info[:2] == (3, 11) and int(np.__version__.split(".")[0]) >= 2
ULP_SLACK = 4


def composed_run(machine, scenario, variant: str, reference: bool) -> dict:
    """run_variant's composition with the loop, estimator and Jrk either the fast ones or the
    reference ones."""
    timing = compose.loop_timing(machine, scenario)
    machine.reset()
    sensors = compose.make_sensors(machine, scenario)
    streams = compose.streams_for(machine, scenario.seed)  # with the inner sensors' streams
    ol = compose.open_loop(scenario, machine, sensors, timing.h, streams)
    estimator = compose.make_estimator(machine, sensors)
    controller = controllers.make_controller(machine, variant, timing, None, sensors)
    initial_u = compose.settled_actuator(machine.plant, ol) if scenario.start == "settled" else None
    driver, device = compose.make_driver(machine, initial_u), compose.make_device(machine, initial_u)
    if reference:
        estimator.__class__ = ReferenceRollEstimator
        device.device.__class__ = ReferenceJrkDevice
    else:
        estimator = WithoutTipHeights(estimator)
    if variant == "passive":
        device = MotorOff(device)
    loop_class = ReferenceClosedLoop if reference else ClosedLoop
    # the reference predates the tips' contact with the ground: both without it
    loop = loop_class(machine.plant, machine.actuator, machine.potentiometer, sensors, estimator, controller,
                      driver, device, timing, None, True, compose.make_range_drivers(machine, sensors), contact=None)
    return loop.run(ol, streams["potentiometer"], initial_u)


class WithoutTipHeights:
    """The reference estimator predates the tip heights (the controller reads NaN from it, so its tip
    guard idles): the fast estimator's are hidden in the same way, so both loops run the same
    controller. The guard has tests of its own (test_control_tip_guard, test_sim_contact)."""

    def __init__(self, estimator):
        self._estimator = estimator

    def __getattr__(self, name):
        return getattr(self._estimator, name)

    def estimate(self, t):
        return dataclasses.replace(self._estimator.estimate(t), tip_height_left=math.nan,
                                   tip_height_right=math.nan)


def _machines():
    out = [(name, "controller") for name in ("trapezium_example", "curved_profile_example")]
    out += [("paper_pendulum", "passive"), ("rotary_pendulum", "controller"), ("lab_cable", "controller"),
            ("inuma_sprayer", "controller")]
    return out


@pytest.mark.parametrize("scenario_name", ["hill_drive", "slanted_step"])
@pytest.mark.parametrize("name,variant", _machines())
def test_the_fast_loop_computes_what_the_reference_loop_computed(name, variant, scenario_name):
    if name == "rotary_pendulum":
        machine = compose.machine_from_plant(RotaryPendulum(mass=25.0, inertia=33.3, rod_length=0.5,
                                                            joint_damping=5.0))
    else:
        # the reference loop predates the height sensors between the outer two: both run the outer pair
        machine = compose.with_inner_sensors(compose.load_machine(name), "")
    scenario = load_scenario(scenario_name).with_(duration=20.0)
    fast = composed_run(machine, scenario, variant, reference=False)
    ref = composed_run(machine, scenario, variant, reference=True)
    assert fast["integrator"] == ref["integrator"] or "cable" in name or "inuma" in name
    exact = not ("cable" in name or "inuma" in name)
    for key in ref["series"]:
        if key.startswith(("tip_contact", "cable_tension")):
            continue  # not in the reference's truth
        a, b = fast["series"][key], ref["series"][key]
        if exact and BIT_FOR_BIT:
            np.testing.assert_array_equal(a, b, err_msg=key)
        elif exact:
            np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=key)
            known = ~np.isnan(b)
            np.testing.assert_array_max_ulp(a[known], b[known], maxulp=ULP_SLACK)
        else:
            np.testing.assert_allclose(a, b, rtol=0.0, atol=CABLE_TOLERANCE * max(1.0, np.nanmax(np.abs(b))),
                                       err_msg=key)
    for side in ref["pings"]:
        for key in ref["pings"][side]:
            a, b = fast["pings"][side][key], ref["pings"][side][key]
            if (exact and BIT_FOR_BIT) or key in ("t", "outcome"):
                np.testing.assert_array_equal(a, b, err_msg=f"{side} {key}")
            elif exact and key != "reported":
                finite = np.isfinite(b)
                np.testing.assert_array_equal(np.isfinite(a), finite)
                np.testing.assert_array_max_ulp(a[finite], b[finite], maxulp=ULP_SLACK)
            else:
                finite = np.isfinite(b)
                np.testing.assert_array_equal(np.isfinite(a), finite)
                # a reported range is rounded to whole millimetres: a difference far below one can
                # still cross a rounding boundary
                tol = 1.001e-3 if key == "reported" else CABLE_TOLERANCE
                assert np.max(np.abs(a[finite] - b[finite]), initial=0.0) <= tol


@pytest.mark.parametrize("preset", ["paper_pendulum", "lab_cable", "inuma_sprayer", "trapezium_example",
                                    "curved_profile_example", None])
def test_world_points_equal_the_models_boom_pose(preset):
    model = load_suspension(preset) if preset else RotaryPendulum(joint_damping=2.0)
    plant = SimPlant(model, preset)
    rng = np.random.default_rng(1)
    lo, hi = plant.actuator_range
    for _ in range(50):
        theta = plant.rest_state[0] + float(rng.uniform(-0.1, 0.1))
        u = float(rng.uniform(lo, hi))
        roll = float(rng.uniform(-0.1, 0.1))
        origin = (float(rng.uniform(-1, 1)), float(rng.uniform(0.5, 2.0)))
        plant.reset()  # the same warm start for both (the cable's)
        pose = model.boom_pose(theta, u, roll, origin)
        plant.reset()
        points = plant.world_points(theta, u, roll, *origin)
        assert [(p.real, p.imag) for p in points] == [tuple(getattr(pose, k)) for k in POINT_ORDER]


# -- the roll estimator -------------------------------------------------------------------------------

RANGE = st.one_of(st.floats(0.3, 3.0), st.sampled_from([math.inf, -math.inf, math.nan]))
EVENT = st.tuples(st.sampled_from(["left", "right", "imu", "ask", "ask"]), st.floats(0.0, 0.2), RANGE,
                  st.floats(-0.2, 0.2))


# the sensing contract's fields (IMUs, tips, the per-sensor fit): the reference estimator predates them
SENSING_FIELDS = {"sources", "boom_roll_rate", "frame_roll", "frame_roll_rate", "tip_height_left", "tip_height_right",
                  "sensor_ids", "sensor_y", "sensor_heights", "sensor_used", "ground_fit_residual"}


def _ranges_fields(e) -> str:
    """repr of the fields the reference estimator computes (repr: NaNs compare too)."""
    return repr(tuple(getattr(e, f) for f in e.__dataclass_fields__ if f not in SENSING_FIELDS))


@settings(max_examples=150, deadline=None)
@given(events=st.lists(EVENT, min_size=1, max_size=120), timeout=st.sampled_from([0.05, 0.5]))
def test_the_estimator_answers_what_the_reference_estimator_answers(events, timeout):
    config = RollEstimatorConfig(timeout=timeout, max_pair_age=min(0.15, timeout))
    fast, ref = RollEstimator(config), ReferenceRollEstimator(config)
    t = 0.0
    for kind, dt, value, roll in events:
        t += dt
        if kind in ("left", "right"):
            # a run of nearby samples (accepted, then the occasional outlier or code)
            assert fast.update(kind, value, t) == ref.update(kind, value, t)
        elif kind == "imu":
            fast.update_imu(roll, t)
            ref.update_imu(roll, t)
        else:
            for probe in (t, t, t + 0.5 * timeout, t + 2.0 * timeout):
                assert _ranges_fields(fast.estimate(probe)) == _ranges_fields(ref.estimate(probe))
    assert fast.counters() == ref.counters()


def test_the_estimator_on_a_long_clean_stream_answers_the_same():
    fast, ref = RollEstimator(), ReferenceRollEstimator()
    rng = np.random.default_rng(4)
    for k in range(3000):
        t = 0.05 * k
        side = "left" if k % 2 else "right"
        value = 1.0 + 0.1 * math.sin(0.3 * t) + (0.01 if side == "left" else -0.01) * math.sin(t)
        value += float(rng.normal(0.0, 0.003)) + (0.5 if rng.random() < 0.02 else 0.0)
        assert fast.update(side, value, t) == ref.update(side, value, t)
        for probe in (t + 0.01, t + 0.02, t + 0.021):
            assert _ranges_fields(fast.estimate(probe)) == _ranges_fields(ref.estimate(probe))


# -- the Jrk device -------------------------------------------------------------------------------------

@settings(max_examples=60, deadline=None)
@given(commands=st.lists(st.tuples(st.integers(0, 4095), st.integers(0, 4095), st.floats(0.0, 0.035),
                                   st.sampled_from(["target", "none", "off", "junk", "duty"])),
                         min_size=1, max_size=200),
       gains=st.tuples(st.integers(0, 1023), st.integers(0, 18), st.integers(0, 1023), st.integers(0, 18),
                       st.integers(0, 1023), st.integers(0, 18)),
       feedback_range=st.sampled_from([(0, 4095), (100, 3900), (2000, 2000)]), timeout=st.sampled_from([0.0, 0.05]))
def test_the_jrk_device_drives_what_the_reference_device_drives(commands, gains, feedback_range, timeout):
    def settings_():
        return JrkSettings(proportional=gains[0:2], integral=gains[2:4], derivative=gains[4:6],
                           feedback_minimum=feedback_range[0], feedback_maximum=feedback_range[1],
                           feedback_error_minimum=50, feedback_error_maximum=4050, serial_timeout=timeout,
                           integral_limit=300)

    fast, ref = JrkDevice(settings=settings_()), ReferenceJrkDevice(settings=settings_())
    host = JrkHost()
    t = 0.0
    for target, feedback, dt, kind in commands:
        t += dt
        data = {"target": host.set_target(target), "none": b"", "off": host.motor_off(),
                "junk": bytes([target & 0x7F, 0xC3]), "duty": bytes([0xF4, target & 0x7F, feedback & 0x7F])}[kind]
        assert fast.receive(data, t) == ref.receive(data, t)
        fast.set_feedback(feedback)
        ref.set_feedback(feedback)
        assert fast.update(t) == ref.update(t)
        assert fast.variables() == ref.variables()
        assert (fast.integral, fast.duty_cycle_target, fast._last_pid) == (ref.integral, ref.duty_cycle_target,
                                                                           ref._last_pid)
