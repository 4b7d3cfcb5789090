"""The default design judged where it runs: the in-process simulator (nonlinear suspension, the 70 W
motor's torque-speed line behind the Jrk, ultrasonic noise and dropouts, the roll estimator). On the
lab cable preset it puts the boom parallel to the field without chatter, leaves fast ground tilts to
the passive suspension, beats the passive machine on a hilly field; the design file, the simulator's
controller variant and the node's settings are one reading of it; the linear evaluator used inside
the design loop agrees with the simulator. Runs are short; the long ones are in bench/bench_control.py."""
from __future__ import annotations

import math

import numpy as np
import pytest

from boom_slope.control.design import TRAVEL_GOAL, design_all
from boom_slope.control.evaluate import LinearPlantEvaluator
from boom_slope.control.params import design_parameters, write_param_file
from boom_slope.control.requirements import DesignOptions
from boom_slope.sim.compose import load_machine, loop_timing, make_sensors
from boom_slope.sim.scenario import load_scenario, scenario_from_mapping
from boom_slope.tuning.controllers import controller_from_file, designed_controller, run_variant
from boom_slope.tuning.plant import design_plant
from boom_slope.tuning.simulated import SimulatorEvaluator, design_machine, scenario_metrics

HALF_DEGREE = math.radians(0.5)


@pytest.fixture(scope="module")
def lab():
    return load_machine("lab_cable")


@pytest.fixture(scope="module")
def lab_designs(lab):
    """The default design of the lab cable preset (what `boom-slope design lab_cable` writes and the
    simulator's controller variant runs), with the passive machine measured beside it."""
    return design_machine(lab, design_plant(lab), measure_passive=True)


def test_the_default_is_chosen_by_measuring_both_designs_in_the_simulator(lab, lab_designs):
    ds = lab_designs
    # a design that does nothing useful on this machine is refused with the reason (issue 14)
    assert "simulator" in ds.evaluator and set(ds.results) | set(ds.failures) == {"paper_lead", "lqg"}
    assert all("does nothing useful" in why or "plant set" in why for why in ds.failures.values())
    for kind in ds.results:
        result = ds.measured[kind].extra["result"]
        assert result.parts["plant"] == "Suspension" and "RollEstimator" in result.parts["estimator"]
        assert ds.results[kind].design.name in result.parts["controller"]
    # the simulator's controller variant runs the same design
    sc = load_scenario("slanted_step")
    controller = designed_controller(lab, make_sensors(lab, sc), loop_timing(lab, sc))
    assert controller.controller.design.sos == ds.design().increment_filter().sos


def test_boom_slope_design_writes_the_default_the_simulator_runs(lab_designs, tmp_path, capsys):
    import argparse

    from boom_slope.commands import design as command
    from boom_slope.control.params import read_param_file

    parser = argparse.ArgumentParser()
    command.add_arguments(parser)
    out = tmp_path / "lab.yaml"
    assert command.run(parser.parse_args(["lab_cable", "-o", str(out)])) == 0
    values = read_param_file(out)
    expected = design_parameters(lab_designs.design())
    assert values["design.increment_sos"] == pytest.approx(expected["design.increment_sos"], rel=1e-12)
    assert values["design.kind"] == lab_designs.default
    for key in ("limits.position_min", "limits.position_max", "limits.max_velocity", "plant.delay", "loop_rate"):
        assert values[key] == pytest.approx(expected[key]), key
    header = [line for line in out.read_text().splitlines() if line.startswith("#")]
    assert any("in-process simulator" in line and "settles in" in line for line in header)
    assert f"chosen: {lab_designs.default}" in capsys.readouterr().out


def test_slanted_step_ends_parallel_to_the_field_without_chatter(lab, lab_designs):
    ds = lab_designs
    best = ds.measured[ds.default]
    s = best.extra["result"].series
    settled = best.metrics.settling_time
    assert settled < 20.0
    after = s["t"] >= settled
    assert np.max(np.abs(s["roll_to_ground"][after])) <= HALF_DEGREE
    # actuator travel a small multiple of what the slope change needs (the design's own no-chatter
    # bound, TRAVEL_GOAL; measured with its rate damping, which works the actuator against the
    # resonance too: 2.07x on lab_cable), within the motor's envelope
    assert best.extra["actuator_travel"] <= TRAVEL_GOAL * best.extra["travel_needed"]
    assert best.extra["travel"] <= TRAVEL_GOAL * best.extra["travel_needed"]  # what the controller asked for
    assert np.max(s["motor_power"]) <= lab.actuator.max_power * (1 + 1e-9)
    # the passive machines do not end parallel to the field
    for passive in ("passive", "passive_with_dampers"):
        assert abs(ds.measured[passive].metrics.final_error) > math.radians(3.0)


def test_the_design_file_runs_as_the_simulators_default(lab, lab_designs, tmp_path):
    design = lab_designs.design()
    path = tmp_path / "lab_controller.yaml"
    write_param_file(path, design_parameters(design))
    sc = load_scenario("slanted_step").with_(duration=8.0)
    from_file = run_variant(sc, lab, "controller", controller_file=path)
    default = run_variant(sc, lab, "controller")
    for name in ("actuator_position", "boom_roll", "command_position"):
        np.testing.assert_array_equal(from_file.series[name], default.series[name], err_msg=name)
    controller, rate = controller_from_file(path, lab)
    settings = controller.controller.settings
    lo, hi = lab.plant.actuator_range
    assert (settings.position_min, settings.position_max) == pytest.approx((lo, hi))
    assert settings.max_velocity == pytest.approx(lab.actuator.max_speed) and rate == design.loop_rate


def test_fast_ground_tilts_are_left_to_the_passive_suspension(lab, lab_designs):
    """Plates under the sensors tilting at 0.5 Hz, above the 0.22 Hz resonance: the actuator stays
    off its end stops and moves a small part of its stroke; the boom barely follows."""
    plant = lab_designs.plant
    sc = scenario_from_mapping({"kind": "plates", "duration": 30.0, "seed": 5, "plates": {
        "mode": ["anti_phase"], "amplitude": [0.05], "frequency": [0.5], "duration": [30.0], "ramp_time": 3.0},
        "sensor": {"dropout_probability": 0.002, "false_echo_probability": 0.0}}, "fast_plates")
    r = SimulatorEvaluator(lab).run(sc, plant, lab_designs.design().increment_filter())
    m = scenario_metrics(r)
    s = r.series
    inside = (s["t"] > 5.0) & (s["t"] < 25.0)
    lo, hi = lab.plant.actuator_range
    assert m["time_at_end_stops"] == 0.0
    assert np.ptp(s["actuator_position"][inside]) < 0.25 * (hi - lo)
    tilt = np.ptp(s["field_slope"][inside])
    assert np.ptp(s["boom_roll"][inside]) < 0.25 * tilt


def test_on_a_hilly_field_the_boom_is_clearly_better_than_passive(lab, lab_designs):
    """The first minute of hill_drive: level, the ramp onto 8° and the long 8° stretch, undulations and
    a crop canopy under the sensors (the lab's stroke reaches 5.4°, so the end stop takes part)."""
    plant = lab_designs.plant
    sc = load_scenario("hill_drive").with_(duration=60.0)
    evaluator = SimulatorEvaluator(lab)
    controlled = scenario_metrics(evaluator.run(sc, plant, lab_designs.design().increment_filter()))
    passive = scenario_metrics(evaluator.run(sc, plant, None))
    assert controlled["roll_to_ground_rms"] < 0.7 * passive["roll_to_ground_rms"]
    assert controlled["tip_rmsd"] < 0.7 * passive["tip_rmsd"]
    assert controlled["tip_f10"] > passive["tip_f10"] + 0.1
    assert controlled["motor_power_max"] <= lab.actuator.max_power * (1 + 1e-9)


def test_the_frame_roll_above_the_resonance_is_no_worse_than_passive(lab, lab_designs):
    """A shaker sweep from 2.5x to 8x the resonance (the ground rolling with the frame, as on the
    paper's Fig. 10): the boom's roll over the frame's no worse than the passive suspension's."""
    plant = lab_designs.plant
    f0 = plant.resonance()[0] / (2 * math.pi)
    sc = scenario_from_mapping({"kind": "shaker", "duration": 40.0, "seed": 3, "shaker": {
        "roll_amplitude": 0.0524, "frequency_start": 2.5 * f0, "frequency_end": 8 * f0, "sweep": "logarithmic",
        "ramp_time": 4.0, "roll_axis_height": 0.0},
        "sensor": {"dropout_probability": 0.002, "false_echo_probability": 0.0}}, "fast_shaker")
    evaluator = SimulatorEvaluator(lab)
    ratio = {}
    for name, design in (("controller", lab_designs.design().increment_filter()), ("passive", None)):
        s = evaluator.run(sc, plant, design).series
        keep = (s["t"] > 5.0) & (s["t"] < 35.0)
        ratio[name] = np.std(s["boom_roll"][keep]) / np.std(s["frame_roll"][keep])
    assert ratio["controller"] <= 1.1 * ratio["passive"]


def test_the_linear_evaluator_agrees_with_the_simulator(lab, lab_designs):
    """The fast check inside the design loop: the runtime on the linear plant with the actuator's
    limits, the sensors' held noise and the loop's delay, against the simulator, on the design step."""
    ds = lab_designs
    design = ds.design()
    # on the plant the design runs on, with its rate damping closed inside (the simulator runs the
    # damping in the controller): the design's own plant when it was designed so, else damped here
    from boom_slope.control.damping_design import damped_plant

    plant = design.plant
    if design.damping is not None and plant.damping_loop is None:
        plant = damped_plant(plant, design.damping)
    linear = LinearPlantEvaluator(seed=1).slanted_step(plant, design.increment_filter(), None, ds.step, ds.horizon)
    simulated = ds.measured[ds.default]
    assert linear.metrics.settling_time == pytest.approx(simulated.metrics.settling_time, rel=0.35, abs=1.0)
    t = simulated.t
    lin = np.interp(t, linear.t, linear.roll_to_ground)
    assert np.sqrt(np.mean((lin - simulated.roll_to_ground) ** 2)) < 0.15 * abs(ds.step.amplitude)


@pytest.mark.parametrize("preset", ["trapezium_example", "curved_profile_example"])
def test_the_other_suspensions_get_a_design_that_runs(preset):
    """Trapezium and curved profile: hydraulic cylinders, designed on the linear evaluator and run
    briefly in the simulator. Their sensors sit on the centre section (they measure the scenarios'
    slopes), so the design step is the full 5° unless the stroke bounds it, and then less."""
    machine = load_machine(preset)
    plant = design_plant(machine)
    ds = design_all(plant, DesignOptions(), measure_passive=False)
    assert abs(ds.step.amplitude) <= math.radians(5.0) + 1e-12
    if ds.step_bound:  # what bounds it says so and takes it below 5°
        assert abs(ds.step.amplitude) < math.radians(5.0)
    design = ds.design()
    assert design.plant.rest_position == machine.plant.rest_u
    duration = 2.0 * ds.measured[ds.default].metrics.settling_time + 5.0
    sc = scenario_from_mapping({"kind": "slant", "duration": duration, "seed": 2,
                                "slant": {"slope": float(ds.step.amplitude), "ramp_time": 1.0},
                                "sensor": {"dropout_probability": 0.002, "false_echo_probability": 0.0}}, "step")
    r = SimulatorEvaluator(machine).run(sc, plant, design.increment_filter())
    s = r.series
    lo, hi = machine.plant.actuator_range
    assert np.all((s["actuator_position"] >= lo) & (s["actuator_position"] <= hi))
    assert np.mean(s["command_hold"][s["t"] > 2.0]) == 0.0  # it controlled throughout
    assert abs(r.metrics()["final_roll_to_ground"]) < HALF_DEGREE
