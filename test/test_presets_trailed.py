"""The trailed sprayers' presets: a 24 m and a 36 m boom with the roll resonance real trailed booms
have (0.15-0.4 Hz), a hydraulic cylinder, lightly damped, and sensors that measure the scenarios'
slopes (the roll to ground at which the lower sensor reaches its minimum range)."""
from __future__ import annotations

import math

import pytest

from boom_slope.models import load_suspension
from boom_slope.sim.compose import load_machine, make_sensors
from boom_slope.sim.scenario import load_scenario


@pytest.mark.parametrize("preset,width", [("trailed_24m", 24.0), ("trailed_36m", 36.0)])
def test_trailed_boom_resonates_at_a_trailed_booms_frequency(preset, width):
    susp = load_suspension(preset)
    lin = susp.linearize()
    f = lin.natural_frequency / (2.0 * math.pi)
    assert 0.15 <= f <= 0.4
    assert 0.03 <= lin.damping_ratio <= 0.1
    assert susp.actuator["type"] == "hydraulic_cylinder"
    assert 2.0 * susp.params["boom_half_width"] == width


@pytest.mark.parametrize("preset", ["trailed_24m", "trailed_36m", "paper_pendulum", "inuma_sprayer",
                                    "trapezium_example", "curved_profile_example", "lab_cable"])
def test_sensors_measure_the_scenarios_slopes(preset):
    machine = load_machine(preset)
    sensor = make_sensors(machine, load_scenario("turn_on_slope"))["left"]
    clearance = machine.plant.sensor_rest_height - sensor.min_range
    measured = math.atan2(clearance, max(abs(y) for y in machine.plant.sensor_y))
    assert measured >= math.radians(16.0) + math.radians(2.0)  # turn_on_slope's 16 deg, with 2 deg to spare
