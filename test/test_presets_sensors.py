"""Every preset's height sensors measure the roll to ground the scenarios bring: the lower sensor
reaches its minimum range only beyond turn_on_slope's 16 degrees (with 2 degrees to spare), at
atan((sensor height - min_range) / |y|) on flat ground with the boom at rest."""
from __future__ import annotations

import math

import pytest

from boom_slope.config import list_presets
from boom_slope.sim.compose import load_machine, make_sensors
from boom_slope.sim.scenario import load_scenario


@pytest.mark.parametrize("preset", list_presets())
def test_sensors_measure_the_scenarios_slopes(preset):
    machine = load_machine(preset)
    sensor = make_sensors(machine, load_scenario("turn_on_slope"))["left"]
    clearance = machine.plant.sensor_rest_height - sensor.min_range
    measured = math.atan2(clearance, max(abs(y) for y in machine.plant.sensor_y))
    assert measured >= math.radians(16.0 + 2.0), f"{preset}: the sensors measure {math.degrees(measured):.1f} deg"
