"""The simulators' 2 to 6 height sensors: the ground line of a sensor added between two others (drawn
given theirs, on the same field), each sensor's own seeded errors, the inner sensors' geometry on a
rigid boom, and a two-sensor run unchanged by the machinery."""
from __future__ import annotations

import math

import numpy as np
import pytest

from boom_slope.params import ParameterError


def _roughness():
    from boom_slope.sim.field import Roughness

    return Roughness.from_mapping({"iso_class": "D", "min_spatial_frequency": 0.05, "max_spatial_frequency": 5.0,
                                   "coherence_decay": 3.0})


def _correlation(rough, dy: float) -> float:
    """The two lines' correlation from the model: ∫ G(n) γ(n, dy) dn / ∫ G(n) dn (an integral on a
    fine grid, independent of how the lines are drawn)."""
    n = np.linspace(1e-4, 6.0, 600001)
    g = rough.psd(n)
    return float(np.trapezoid(g * rough.coherence(n, dy), n) / np.trapezoid(g, n)) if hasattr(np, "trapezoid") \
        else float(np.trapz(g * rough.coherence(n, dy), n) / np.trapz(g, n))


def test_an_added_ground_line_leaves_the_others_bit_for_bit():
    rough = _roughness()
    lateral = np.array([0.9, -0.9, 1.8, -1.8])
    s, z = rough.lines(lateral, 500.0, np.random.default_rng(7))
    s2, z2 = rough.lines(lateral, 500.0, np.random.default_rng(7), ((0.0, np.random.default_rng(8)),
                                                                      (1.2, np.random.default_rng(9))))
    np.testing.assert_array_equal(s, s2)
    np.testing.assert_array_equal(z, z2[:4])
    assert z2.shape == (6, s.size)


def test_an_added_ground_line_has_the_fields_correlations_with_its_neighbours():
    """Drawn given the lines at +-1.8 m, a line at 0.6 m correlates with them (and has the variance)
    as the field's coherence model says: the same law as a line drawn with them."""
    rough = _roughness()
    _, z = rough.lines(np.array([1.8, -1.8]), 60000.0, np.random.default_rng(1),
                       ((0.6, np.random.default_rng(2)),))
    left, right, added = z
    var = rough.variance()
    assert np.var(added) == pytest.approx(var, rel=0.08)
    assert np.corrcoef(added, left)[0, 1] == pytest.approx(_correlation(rough, 1.2), abs=0.03)
    assert np.corrcoef(added, right)[0, 1] == pytest.approx(_correlation(rough, 2.4), abs=0.03)
    assert np.corrcoef(left, right)[0, 1] == pytest.approx(_correlation(rough, 3.6), abs=0.03)


def _runs(duration=20.0, scenario="hill_drive", inner=5, overrides=None):
    from boom_slope.sim.compose import load_machine, run_variant, with_inner_sensors
    from boom_slope.sim.scenario import load_scenario, scenario_from_mapping

    base = load_scenario(scenario).with_(duration=duration)
    if overrides:
        raw = dict(base.raw)
        raw["sensor"] = {**(raw.get("sensor") or {}), **overrides}
        base = scenario_from_mapping(raw, base.name, base.source)
    machine = load_machine("lab_cable")
    two = None if overrides else run_variant(base, machine, "passive", imus={"frame": False, "boom": False})
    many = run_variant(base, with_inner_sensors(machine, inner), "passive", imus={"frame": False, "boom": False})
    return two, many


def test_five_sensors_ping_each_with_its_own_draws_and_leave_the_two_sensor_field_alone():
    two, five = _runs()
    assert list(five.pings) == ["left", "right", "inner1", "inner2", "inner3"]
    # the left and the right sensor, the boom and the truth: as with two sensors (passive boom)
    for side in ("left", "right"):
        for channel in two.pings[side]:
            np.testing.assert_array_equal(two.pings[side][channel], five.pings[side][channel])
    np.testing.assert_array_equal(two.series["roll_to_ground"], five.series["roll_to_ground"])
    # every inner sensor pings at the sensor's rate, from its own phase, with its own errors
    rate = 10.0  # lab_cable's update_rate
    starts = set()
    for sid in ("inner1", "inner2", "inner3"):
        p = five.pings[sid]
        assert len(p["t"]) == pytest.approx(rate * 20.0, abs=2)
        starts.add(round(float(p["t"][0]), 3))
        echo = p["outcome"] == 0
        # hill_drive's canopy: most pings come back from the crop, 0.25 m above the soil
        assert np.median(p["height"][echo] - p["true_range"][echo]) == pytest.approx(0.25, abs=0.06)
    assert len(starts) == 3, "each sensor free-runs from its own seeded phase"
    reported = [five.pings[s]["reported"][:150] for s in ("inner1", "inner2", "inner3")]
    assert not np.array_equal(reported[0] - five.pings["inner1"]["true_range"][:150],
                              reported[1] - five.pings["inner2"]["true_range"][:150])
    # the same seed, the same run
    _, again = _runs()
    for sid in five.pings:
        np.testing.assert_array_equal(five.pings[sid]["reported"], again.pings[sid]["reported"])


def test_an_inner_sensor_sits_on_the_rigid_boom_between_the_outer_two():
    """On a plane (no roughness, no canopy) the heights of points of a rigid boom are affine in their
    lateral position: an inner sensor's true height is the outer two's interpolated, at every step."""
    from boom_slope.sim import signals as sig
    from boom_slope.sim.compose import geometry, load_machine, make_sensors, streams_for, with_inner_sensors
    from boom_slope.sim.physics import Physics
    from boom_slope.sim.scenario import load_scenario

    machine = with_inner_sensors(load_machine("lab_cable"), "a:1.1 b:-0.4")
    scenario = load_scenario("slanted_step").with_(duration=3.0)
    sensors = make_sensors(machine, scenario)
    streams = streams_for(machine, 4)
    ol = sig.slant(scenario.setup, geometry(machine), sensors, 3.0, 0.01, streams)
    phys = Physics(machine.plant, machine.actuator, machine.potentiometer, sensors, ol, streams["potentiometer"])
    assert phys.sensor_ids == ("left", "right", "a", "b")
    y_left, y_right = machine.plant.sensor_y
    spread = []
    for _ in range(300):  # the boom swings after the ramp onto the slope
        heights = [phys.ping(si, 0)[2] for si in range(4)]
        for si, y in ((2, 1.1), (3, -0.4)):
            w = (y - y_right) / (y_left - y_right)
            assert heights[si] == pytest.approx(heights[1] + w * (heights[0] - heights[1]), abs=1e-9)
        spread.append(heights[0] - heights[1])
        phys.advance(0.0)
    assert max(spread) - min(spread) > 0.05  # the boom moved


def test_per_sensor_overrides_and_bad_sensor_lists_are_refused_with_the_reason():
    from boom_slope.sim.compose import load_machine, make_sensors, with_inner_sensors
    from boom_slope.sim.scenario import load_scenario, scenario_from_mapping

    machine = with_inner_sensors(load_machine("lab_cable"), 3)
    assert machine.shared["sensors"]["inner"] == "inner1:0"
    base = load_scenario("hill_drive")
    raw = dict(base.raw) | {"sensor": {"noise_std": 0.004, "inner1": {"dropout_probability": 0.2}}}
    sensors = make_sensors(machine, scenario_from_mapping(raw, base.name, base.source))
    assert sensors["inner1"].dropout_probability == 0.2 and sensors["inner1"].noise_std == 0.004
    assert sensors["left"].dropout_probability == base.sensor.dropout_probability
    assert sensors["left"].noise_std == 0.004
    raw["sensor"] = {"centre": {"dropout_probability": 0.2}}
    with pytest.raises(ParameterError, match="no height sensor 'centre'"):
        make_sensors(machine, scenario_from_mapping(raw, base.name, base.source))
    raw["sensor"] = {"inner1": {"dropout_probability": 2.0}}
    with pytest.raises(ParameterError, match=r"sensor\.inner1\.dropout_probability"):
        scenario_from_mapping(raw, base.name, base.source)
    with pytest.raises(ParameterError, match="left to right"):
        with_inner_sensors(machine, "a:2.5")
    with pytest.raises(ParameterError, match="2 to 6"):
        with_inner_sensors(machine, 7)
    with pytest.raises(ParameterError, match="not 'id:y'"):
        with_inner_sensors(machine, "a=0.5")


def test_one_sensor_dropping_out_a_fifth_of_its_pings_does_not_step_the_five_sensor_estimate():
    """With five sensors and 20 % dropouts on one, the ranges-only estimate hardly changes: its
    difference to the run without those dropouts is well under the estimate's own error."""
    _, five = _runs(duration=30.0)
    _, dropping = _runs(duration=30.0, overrides={"inner2": {"dropout_probability": 0.2}})
    p = dropping.pings["inner2"]
    assert np.mean(np.isposinf(p["reported"])) == pytest.approx(0.2, abs=0.06)
    keep = (five.series["t"] > 5.0) & (five.series["estimate_valid"] > 0.5) & (dropping.series["estimate_valid"] > 0.5)
    assert np.mean(keep[five.series["t"] > 5.0]) > 0.99
    error = five.series["estimate_roll"][keep] - five.series["roll_to_ground"][keep]
    change = dropping.series["estimate_roll"][keep] - five.series["estimate_roll"][keep]
    assert math.sqrt(np.mean(change ** 2)) < 0.5 * math.sqrt(np.mean(error ** 2))


def test_the_toolchain_runs_a_machine_with_inner_sensors(tmp_path):
    """Every open-loop run takes the inner sensors' random streams (compose.streams_for): the design's
    rough field (tuning.simulated.rough_field, the feedforward's band) and the commissioning link ran
    the field without them and failed with a KeyError on a three-sensor machine."""
    from test_commission import _Sine  # the sequencer tests' one-line excitation

    from boom_slope.commission.core import Limits, Plan, Sequencer
    from boom_slope.commission.run import geometry_of
    from boom_slope.commission.simlink import SimulatorLink
    from boom_slope.sim.compose import load_machine, with_inner_sensors
    from boom_slope.tuning.plant import design_plant
    from boom_slope.tuning.simulated import rough_field

    machine = with_inner_sensors(load_machine("lab_cable"), "centre:0.0")
    plant = design_plant(machine)
    field = rough_field(machine, plant)
    two = rough_field(load_machine("lab_cable"), plant)
    # the ground under the boom is the outer sensors' line, and the inner sensor's draws are its own
    # (signals.random_streams: spawned after the shared ones), so the field is the two-sensor one
    assert len(field.t) == len(two.t) > 1000
    np.testing.assert_array_equal(field.frame_roll, two.frame_roll)
    np.testing.assert_array_equal(field.ground, two.ground)
    link = SimulatorLink(machine)
    seq = Sequencer(geometry_of(machine), _Sine(), Limits(), Plan(move_amplitude=0.05, lead_in_speed=0.1,
                                                                      safe_speed=0.1))
    result = link.run(seq)
    assert {"range_left", "range_right", "range_centre"} <= set(result.measured)
    assert len(result.measured["range_centre"]["t"]) > 0.5 * 10.0 * seq.duration()  # it pinged at ~10 Hz
    # and its bag carries the inner sensor's ranges beside the outer two
    from boom_slope.analysis.bagio import list_topics
    from boom_slope.analysis.report import analyze, table_rows

    bag = link.write_bag(tmp_path / "commissioning")
    topics = list_topics(bag)
    assert topics["/boom/ultrasonic/centre/range"].count == len(result.measured["range_centre"]["t"])
    # boom-slope analyze reports every sensor the bag carries: the inner one beside the outer pair
    analysis = analyze(bag)
    sensors = analysis.metrics["sensors"]
    assert sensors["centre"]["count"] == len(result.measured["range_centre"]["t"])
    assert sensors["centre"]["rate_hz"] == pytest.approx(10.0, rel=0.05)
    keys = [row["key"] for row in table_rows([analysis])]
    assert keys.index("sensors.centre.dropout_rate") == keys.index("sensors.right.dropout_rate") + 1
