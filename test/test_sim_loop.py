"""The in-process closed loop: determinism, limits, sensor rates seen through the loop, the rigs'
geometry, the paper's slanted step, and the node's core running the same physics."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from boom_slope.control.runtime import COMMAND_POSITION, ActuatorCommand
from boom_slope.params import ParameterError
from boom_slope.sim.actuator import DcMotorActuator
from boom_slope.sim.compose import load_machine, loop_timing, machine_from_plant, make_sensors
from boom_slope.sim.machine import MachineSimulator
from boom_slope.sim.physics import TRUTH_FIELDS
from boom_slope.sim.plant import RotaryPendulum
from boom_slope.sim.scenario import load_scenario, scenario_from_mapping
from boom_slope.tuning.controllers import run_variant


@pytest.fixture(scope="module")
def lab():
    return load_machine("lab_cable")


def test_a_seed_reproduces_a_run_bit_for_bit(lab):
    sc = load_scenario("hill_drive").with_(duration=20.0)
    a = run_variant(sc, lab, "controller", seed=42)
    b = run_variant(sc, lab, "controller", seed=42)
    for name in a.series:
        np.testing.assert_array_equal(a.series[name], b.series[name], err_msg=name)
    for side in a.pings:
        for name in a.pings[side]:
            np.testing.assert_array_equal(a.pings[side][name], b.pings[side][name])
    c = run_variant(sc, lab, "controller", seed=43)
    assert not np.array_equal(a.pings["left"]["reported"], c.pings["left"]["reported"])


def test_closed_loop_keeps_the_actuator_within_power_speed_and_stroke(lab):
    sc = load_scenario("turn_on_slope").with_(duration=40.0)
    r = run_variant(sc, lab, "controller")
    s, m = r.series, r.machine
    assert np.max(s["motor_power"]) <= m["max_power"] * (1 + 1e-12)
    assert np.max(np.abs(s["actuator_velocity"])) <= m["max_speed"] * (1 + 1e-12)
    lo, hi = m["stroke"]
    assert np.all((s["actuator_position"] >= lo) & (s["actuator_position"] <= hi))
    assert np.ptp(s["actuator_position"]) > 0.01  # it did work
    assert r.integrator["unresolved"] == 0


class EndToEnd:
    """A plug-in controller that asks for the stroke's ends in turn, every `period` seconds: the
    motor controller drives at full duty towards the end stops."""

    name = "end to end"

    def __init__(self, stroke, max_velocity, period):
        self.stroke, self.max_velocity, self.period = stroke, max_velocity, period

    def step(self, t, estimate, actuator_position):
        return ActuatorCommand(stamp=t, mode=COMMAND_POSITION, position=self.stroke[int(t // self.period) % 2],
                               velocity=0.0, max_velocity=self.max_velocity)


def _end_to_end(machine, plant_rate: float):
    sc = load_scenario("slanted_step").with_(duration=30.0)
    timing = dataclasses.replace(loop_timing(machine, sc), record_rate=0.0, plant_rate=plant_rate)
    lo, hi = machine.plant.actuator_range
    return run_variant(sc, machine, "controller", timing=timing,
                       controller=EndToEnd((lo, hi), 10 * machine.actuator.max_speed, 4.0))


def _energy_excess(r, rotor_inertia: float, window: float = 1.0) -> float:
    """The most energy the plant received in any `window` beyond what the motor supplied and its
    rotor gave up (trapezoidal integrals of the step-end powers)."""
    s, h = r.series, r.h

    def integral(power):
        return np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1])) * h])

    into_plant, from_motor = integral(s["actuator_power"]), integral(s["motor_power"])
    rotor = 0.5 * rotor_inertia * s["actuator_velocity"] ** 2
    n = round(window / h)
    b = np.arange(0, len(into_plant) - n)
    return float(np.max((into_plant[b + n] - into_plant[b]) - (from_motor[b + n] - from_motor[b])
                        - (rotor[b] - rotor[b + n])))


@pytest.mark.parametrize("preset", ["inuma_sprayer", "paper_pendulum"])  # a 70 W-class DC motor; a cylinder
def test_driven_to_its_limits_the_actuator_stays_within_them(preset):
    """Full duty from end to end, every plant step recorded: the speed and the power reach their
    limits and do not pass them, and the stroke holds."""
    machine = load_machine(preset)
    act = machine.actuator
    lo, hi = machine.plant.actuator_range
    r = _end_to_end(machine, 100.0)
    s = r.series
    speed = np.abs(s["actuator_velocity"])
    assert np.max(speed) >= 0.95 * act.max_speed  # the limit was reached...
    assert np.max(speed) <= act.max_speed * (1 + 1e-12)  # ...and held
    assert np.all((s["actuator_position"] >= lo) & (s["actuator_position"] <= hi))
    assert np.ptp(s["actuator_position"]) > 0.8 * (hi - lo)
    if isinstance(act, DcMotorActuator):
        assert act.max_power * 0.95 <= np.max(s["motor_power"]) <= act.max_power * (1 + 1e-12)
    else:  # flow at the relief pressure: the valve's power is the most the plant can get
        assert 0.2 * act.max_power <= np.max(s["actuator_power"]) <= act.max_power * (1 + 1e-9)


def test_the_plant_gets_no_more_energy_than_the_motor_gives():
    """Energy conservation seen from the plant: over any second, the work F u' done on the plant is
    at most the motor's work plus what its rotor's kinetic energy fell by. The actuator takes the
    plant's force from the step before (an explicit coupling), which makes a first-order error:
    within 3 % of the motor's most work in a second at 100 Hz, and falling with the step."""
    machine = load_machine("inuma_sprayer")
    act = machine.actuator
    excess = {rate: _energy_excess(_end_to_end(machine, rate), act.rotor_inertia) for rate in (100.0, 400.0)}
    assert excess[100.0] <= 0.03 * act.max_power * 1.0, excess
    # first order: a quarter at a quarter of the step, with a margin (and none where there was none)
    assert excess[400.0] <= max(0.35 * excess[100.0], 0.0), excess


def test_transport_delays_delay_what_they_carry(lab):
    """A longer command delay starts the actuator that much later, a longer range delay makes the
    first valid estimate that much later, and the run's notes say what each delay came out as."""
    sc = load_scenario("slanted_step").with_(duration=1.5)
    lo, hi = lab.plant.actuator_range

    def run(**delays):
        timing = dataclasses.replace(loop_timing(lab, sc), record_rate=0.0, **delays)
        r = run_variant(sc, lab, "controller", timing=timing,
                        controller=EndToEnd((lo, hi), 10 * lab.actuator.max_speed, 10.0))
        s = r.series
        moves = s["t"][np.argmax(s["actuator_velocity"] != 0.0)]
        valid = s["t"][np.argmax(s["estimate_valid"] > 0.5)]
        return moves, valid, r.notes

    moves0, valid0, notes0 = run(command_delay=0.0, range_delay=0.0)
    moves1, valid1, notes1 = run(command_delay=0.05, range_delay=0.1)
    # the driver acts on its 50 Hz cycle and the controller reads the estimator on its own: ±20 ms
    assert moves1 - moves0 == pytest.approx(0.05, abs=0.02 + 1e-9)
    assert valid1 - valid0 == pytest.approx(0.1, abs=0.02 + 1e-9)
    sensor_latency = 0.02
    assert notes0["effective_command_delay"] == pytest.approx(0.01)  # sent after the step's deliveries
    assert notes1["effective_command_delay"] == pytest.approx(0.05)
    assert notes0["effective_range_delay_left"] == pytest.approx(sensor_latency)
    assert notes1["effective_range_delay_left"] == pytest.approx(0.1 + sensor_latency)
    assert notes0["effective_state_delay"] == pytest.approx(0.01)


def test_every_command_takes_at_least_a_step_to_reach_the_driver(lab, monkeypatch):
    """The slope controller sends commands at its ticks and early, on an estimate's arrival
    (command_on_estimate): with the default 5 ms, both reach the actuator driver one plant step
    after they were made, as the run's notes say."""
    from boom_slope.sim import compose

    sent, delivered = {}, []

    class Spied(compose.ClosedLoop):
        def run(self, *args):
            controller, driver = self.controller, self.driver
            for name in ("step", "preview"):
                made = getattr(controller, name)

                def logged(t, *rest, _made=made, _name=name):
                    command = _made(t, *rest)
                    if command is not None:
                        sent.setdefault(command.position, (t, _name))
                    return command
                setattr(controller, name, logged)
            take = driver.command

            def taken(mode, position, velocity, max_velocity, t):
                delivered.append((position, t))
                return take(mode, position, velocity, max_velocity, t)
            driver.command = taken
            return super().run(*args)

    monkeypatch.setattr(compose, "ClosedLoop", Spied)
    r = run_variant(load_scenario("hill_drive").with_(duration=10.0), lab, "controller")
    delays = {name: [] for name in ("step", "preview")}
    for position, t in delivered:
        if position in sent:
            t_sent, name = sent[position]
            delays[name].append(t - t_sent)
    assert len(delays["preview"]) > 50 and len(delays["step"]) > 100
    for name, values in delays.items():
        assert min(values) == pytest.approx(r.notes["effective_command_delay"], abs=1e-9), name
    assert r.notes["effective_command_delay"] == pytest.approx(r.h)


def test_sensor_rates_seen_through_the_loop(lab):
    """Dropouts, false echoes and noise as asked, within 4 σ of their sampling distributions."""
    from boom_slope.sim.ultrasonic import DROPOUT, FALSE_ECHO

    p, q = 0.2, 0.05
    sc = scenario_from_mapping({"kind": "slant", "duration": 400.0, "slant": {"slope": 0.0},
                                "sensor": {"dropout_probability": p, "false_echo_probability": q}}, "drops")
    r = run_variant(sc, lab, "passive", seed=9)
    sigma = make_sensors(lab, sc)["left"].noise_std
    for side in ("left", "right"):
        pings = r.pings[side]
        n = len(pings["t"])
        assert n == pytest.approx(400.0 * r.machine["sensor_rate"], abs=2)
        outcome = pings["outcome"]
        dropped = np.isposinf(pings["reported"])
        np.testing.assert_array_equal(dropped, outcome == DROPOUT)  # flat floor: only a dropout loses the echo
        for code, rate in ((DROPOUT, p), (FALSE_ECHO, q)):
            assert abs(np.mean(outcome == code) - rate) <= 4 * math.sqrt(rate * (1 - rate) / n)
        # a false echo comes from nearer than the floor
        false = outcome == FALSE_ECHO
        assert np.all(pings["reported"][false] < pings["true_range"][false])
        # the echoes: true range plus N(0, σ²), rounded to the device's millimetres (variance 1 mm² / 12)
        echo = outcome == 0
        err = pings["reported"][echo] - pings["true_range"][echo]
        m = int(np.sum(echo))
        spread = math.sqrt(sigma ** 2 + 0.001 ** 2 / 12)
        assert abs(np.mean(err)) <= 4 * spread / math.sqrt(m)
        assert np.std(err) == pytest.approx(spread, rel=4 * math.sqrt(0.5 / m))


def test_plates_in_phase_do_not_tilt_the_ground_and_in_anti_phase_do(lab):
    sc = scenario_from_mapping({"kind": "plates", "plates": {
        "mode": ["in_phase", "anti_phase"], "amplitude": [0.05, 0.05], "frequency": [0.05, 0.05],
        "duration": [40.0, 40.0], "ramp_time": 5.0}}, "plates")
    r = run_variant(sc, lab, "passive")
    s = r.series
    first, second = s["t"] < 40.0, s["t"] >= 40.0
    assert np.max(np.abs(s["field_slope"][first])) < 1e-12
    baseline = lab.plant.sensor_y[0] - lab.plant.sensor_y[1]
    assert np.max(np.abs(s["field_slope"][second])) == pytest.approx(math.atan2(0.1, baseline), rel=1e-3)
    # the passive boom stays where it is: the heights follow the plates
    assert np.ptp(s["height_left"][first]) == pytest.approx(0.1, rel=0.05)


def test_slanted_step_only_the_controller_ends_parallel_to_the_field():
    pend = RotaryPendulum(mass=25.0, inertia=33.3, rod_length=0.5, joint_damping=5.0)
    machine = machine_from_plant(pend)
    sc = load_scenario("slanted_step").with_(duration=150.0)
    controlled = run_variant(sc, machine, "controller")
    passive = run_variant(sc, machine, "passive")
    slope = sc.setup.slope
    assert abs(controlled.metrics()["final_roll_to_ground"]) < math.radians(0.5)
    # the pendulum alone hangs level: -slope to the ground
    assert passive.metrics()["final_roll_to_ground"] == pytest.approx(-slope, abs=math.radians(0.2))


def _damping_from_release(result, half_cycles: int) -> float:
    """ζ from the logarithmic decrement of the boom's free roll after its release: the peak-to-peak
    swings (offset-free) shrink by exp(-π ζ / sqrt(1 - ζ²)) each half cycle."""
    x = result.series["boom_roll"]
    d = np.diff(x)
    turns = np.flatnonzero(d[:-1] * d[1:] < 0) + 1
    extremes = x[np.concatenate([[0], turns])]
    swings = np.abs(np.diff(extremes))
    decrement = math.log(swings[0] / swings[half_cycles]) / half_cycles
    return decrement / math.sqrt(math.pi ** 2 + decrement ** 2)


def test_slanted_release_decays_as_the_linear_model_and_the_dampers_say(lab):
    """Fig. 11's runs without controller: released 1° from its rest on the slope, the passive boom
    rings down at the linearisation's damping ratio, and with the pair of dampers at the ratio they
    were sized for (`dampers_damping_ratio`)."""
    sc = scenario_from_mapping({"kind": "slant", "duration": 40.0, "variants": ["passive", "dampers"],
                                "dampers_damping_ratio": 0.5, "slant": {"slope": 0.0175, "ramp_time": 0.0},
                                "sensor": {"dropout_probability": 0.0, "false_echo_probability": 0.0}}, "release")
    passive = run_variant(sc, lab, "passive")
    dampers = run_variant(sc, lab, "dampers")
    assert lab.linear.damping_ratio < 0.1  # a lightly damped suspension: the dampers change it a lot
    assert _damping_from_release(passive, 4) == pytest.approx(lab.linear.damping_ratio, rel=0.01)
    assert _damping_from_release(dampers, 2) == pytest.approx(0.5, rel=0.01)


def _run_node_core(sim):
    truth, frames = [], {"left": [], "right": []}
    while not sim.finished:
        for o in sim.step():
            if o.kind == "state":
                truth.append(o.truth)
            elif o.kind == "ultrasonic":
                frames[o.side].append((o.stamp, o.data))
    return np.array(truth), frames


def test_the_node_core_runs_the_same_physics_as_the_in_process_loop(lab):
    """suspension_sim's core and the in-process loop, same scenario and seed, actuator held: the
    same ground truth bit for bit, and the sensors' frames are the loop's pings, as bytes."""
    sc = load_scenario("slanted_step").with_(duration=5.0)
    loop = run_variant(sc, lab, "passive", seed=3)
    record_rate = 20.0  # the loop's default record rate
    got, frames = _run_node_core(MachineSimulator(sc, lab, seed=3, state_rate=record_rate))
    assert len(got) == len(loop.series["t"]) - 1  # the loop also records the state after its last step
    for i, name in enumerate(TRUTH_FIELDS):
        if name in ("drive", "motor_power"):
            continue  # the held Jrk and the stand-in loop both give zero duty here
        np.testing.assert_array_equal(got[:, i], loop.series[name][: len(got)], err_msg=name)
    sensor = make_sensors(lab, sc)["left"]
    for side in ("left", "right"):
        pings = loop.pings[side]
        sent = [sensor.frame(r) for r in pings["reported"]][: len(frames[side])]
        assert len(frames[side]) >= len(pings["t"]) - 1  # the last ping's frame may still be in flight
        assert [data for _, data in frames[side]] == sent
        stamps = np.array([t for t, _ in frames[side]])
        np.testing.assert_allclose(stamps, pings["t"][: len(stamps)] + sensor.latency, atol=1e-12)


def test_the_node_core_reproduces_a_seed_and_publishes_state_at_its_rate(lab):
    sc = load_scenario("hill_drive").with_(duration=10.0)
    a, frames_a = _run_node_core(MachineSimulator(sc, lab, seed=5, state_rate=30.0))
    b, frames_b = _run_node_core(MachineSimulator(sc, lab, seed=5, state_rate=30.0))
    np.testing.assert_array_equal(a, b)
    assert frames_a == frames_b
    # 30 Hz on 100 Hz plant steps: 30 a second (3 or 4 steps apart), not 33.3
    assert len(a) == 300
    assert set(np.round(np.diff(a[:, TRUTH_FIELDS.index("t")]), 9)) == {0.03, 0.04}
    with pytest.raises(ParameterError, match=r"state_rate.*plant rate 100\.0 Hz"):
        MachineSimulator(sc, lab, state_rate=250.0)


def test_plug_in_estimator_and_controller_are_used():
    class Spy:
        name = "spy estimator"

        def __init__(self):
            self.updates = 0

        def update(self, side, range_m, stamp, min_range=None):
            self.updates += 1
            return True

        def estimate(self, t):
            from boom_slope.control.runtime import RollEstimate

            return RollEstimate(stamp=t, roll_to_ground=math.nan, valid=False)

    spy = Spy()
    machine = machine_from_plant(RotaryPendulum())
    sc = load_scenario("two_plate_bench").with_(duration=10.0)
    r = run_variant(sc, machine, "controller", estimator=spy)
    assert r.parts["estimator"] == "spy estimator"
    assert spy.updates == len(r.pings["left"]["t"]) + len(r.pings["right"]["t"]) - _in_flight(r)
    # an invalid estimate: the controller holds; the motor controller keeps the actuator within a few
    # potentiometer counts of where it was (its noise is all that moves it)
    assert np.all(r.series["command_hold"][1:] == 1.0)
    assert np.ptp(r.series["actuator_position"]) <= 4 * machine.potentiometer.resolution


def _in_flight(result) -> int:
    """Pings whose range had not reached the estimator when the run ended."""
    end = result.duration
    delay = 0.02 + 0.002
    return sum(int(np.sum(p["t"] > end - delay - 1e-9)) for p in result.pings.values())


def test_a_settled_start_rests_the_boom_parallel_to_the_field(lab):
    base = {"kind": "slant", "duration": 2.0, "variants": ["passive"], "slant": {"slope": 0.05, "ramp_time": 0.0}}
    settled = run_variant(scenario_from_mapping({**base, "start": "settled"}, "settled"), lab, "passive")
    s = settled.series
    assert abs(s["roll_to_field"][0]) < 1e-9  # the equilibrium the actuator was set for
    assert np.max(np.abs(s["boom_roll_rate"])) < 1e-6  # and it stays there
    lo, hi = lab.plant.actuator_range
    assert lo < s["actuator_position"][0] < hi
    # beyond the stroke the actuator waits at the end stop nearest to it
    steep = {**base, "start": "settled", "slant": {"slope": 0.25, "ramp_time": 0.0}}
    r = run_variant(scenario_from_mapping(steep, "steep"), lab, "passive")
    assert r.series["actuator_position"][0] in (lo, hi)
