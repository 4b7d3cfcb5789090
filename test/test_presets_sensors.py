"""Every preset's height sensors measure the roll to ground the scenarios bring. The estimator's ground
line needs two sensors answering a range (a too-close one is a bound on the line, not a point of it),
so the roll each preset measures is where the second-last sensor leaves its range: counted here by
sweeping the boom's roll over flat ground and intersecting each sensor's beam with it. It must reach
turn_on_slope's 16 degrees with 2 to spare, or on a wide boom, whose tips meet the soil long before,
the roll that puts a tip 0.5 m into the soil."""
from __future__ import annotations

import math

import pytest

from boom_slope.config import list_presets
from boom_slope.sim.compose import (
    inner_sensors,
    load_machine,
    make_sensors,
    measured_roll_range,
    sensors_roll_range,
)
from boom_slope.sim.scenario import load_scenario


def beam_ranges(sensor_y, face_height: float, roll: float) -> list[float]:
    """Range along each sensor's beam (the boom's -z) to flat ground, the boom rolled `roll` (REP 103,
    left up) about the point of its faces' line above y = 0, `face_height` above the ground."""
    return [(face_height + y * math.sin(roll)) / math.cos(roll) for y in sensor_y]


STEP, LIMIT = math.radians(0.01), math.radians(40.0)


def swept_roll_range(sensor_y, face_height, min_range, max_range, step=STEP, limit=LIMIT):
    """The smallest roll (either way) at which fewer than two beams give a range in [min, max], to `step`."""
    for k in range(1, int(limit / step) + 1):
        for roll in (k * step, -k * step):
            answering = [r for r in beam_ranges(sensor_y, face_height, roll) if min_range <= r <= max_range]
            if len(answering) < 2:
                return (k - 1) * step
    return math.inf


@pytest.mark.parametrize("preset", list_presets())
def test_sensors_measure_the_scenarios_slopes(preset):
    machine = load_machine(preset)
    sensor = make_sensors(machine, load_scenario("turn_on_slope"))["left"]
    ys = [machine.plant.sensor_y[0], *(y for _, y in inner_sensors(machine)), machine.plant.sensor_y[1]]
    measured = swept_roll_range(ys, machine.plant.sensor_rest_height, sensor.min_range, sensor.max_range)
    pose = machine.plant.boom_pose(machine.plant.rest_state[0], machine.plant.rest_u, 0.0,
                                   (0.0, machine.plant.frame_height))
    half_width = 0.5 * (pose.tip_left[0] - pose.tip_right[0])
    into_soil = math.atan2(0.5 * (pose.tip_left[1] + pose.tip_right[1]) + 0.5, half_width)
    needed = min(math.radians(16.0 + 2.0), into_soil)
    assert measured >= needed, (f"{preset}: the sensors measure {math.degrees(measured):.1f} deg, "
                                f"{math.degrees(needed):.1f} needed")
    # the design's figure (Plant.roll_range, the closed form) is the sweep's, to its 0.01 deg step
    closed = sensors_roll_range(machine, sensor)
    assert closed is not None and closed == pytest.approx(measured, abs=math.radians(0.011))


def test_the_roll_range_is_where_the_second_last_sensor_leaves_its_range():
    def low_sensor_at_min(y, h, m, r):  # the lower sensor's beam meets min_range at roll r
        return (h - y * math.sin(r)) / math.cos(r) == pytest.approx(m, abs=1e-12)

    # two sensors: the lower one reaching its minimum range
    two = measured_roll_range([0.9, -0.9], 0.6, 0.3, 5.0)
    assert low_sensor_at_min(0.9, 0.6, 0.3, two) and math.degrees(two) == pytest.approx(20.80, abs=0.01)
    # ... or the higher its maximum, if that comes first
    high = measured_roll_range([2.0, -2.0], 4.6, 0.3, 5.0)
    assert (4.6 + 2.0 * math.sin(high)) / math.cos(high) == pytest.approx(5.0, abs=1e-12)
    # tips and a centre sensor: the low tip leaves early, the centre never, the high tip at its maximum
    tips = measured_roll_range([15.3, 0.0, -15.3], 0.7, 0.3, 5.0)
    assert (0.7 + 15.3 * math.sin(tips)) / math.cos(tips) == pytest.approx(5.0, abs=1e-12)
    outer = measured_roll_range([15.3, -15.3], 0.7, 0.3, 5.0)
    assert low_sensor_at_min(15.3, 0.7, 0.3, outer) and tips > 10 * outer
    # against the beam sweep, to its 0.01 deg step
    for ys, h in (([0.9, -0.9], 0.6), ([15.3, 0.0, -15.3], 0.7), ([6.0, 3.0, -1.0, -6.0], 1.0), ([2.0, -2.0], 4.6)):
        assert measured_roll_range(ys, h, 0.3, 5.0) == pytest.approx(swept_roll_range(ys, h, 0.3, 5.0),
                                                                     abs=math.radians(0.011))
    # fewer than two answering at rest: nothing is measured
    assert measured_roll_range([0.9, -0.9], 0.2, 0.3, 5.0) == 0.0
    # sensors at y = 0 read h / cos r: they leave at acos(h / max_range), or never (not limited)
    assert measured_roll_range([0.0, 0.0], 1.0, 0.3, 5.0) == pytest.approx(math.acos(1.0 / 5.0), abs=1e-12)
    assert measured_roll_range([0.0, 0.0], 1.0, 0.3, math.inf) is None
