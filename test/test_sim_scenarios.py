"""Scenarios by name: every file loads and is documented; bad names and values are refused with
the key, its range, and the known names; the rigs' signals are what they say."""
from __future__ import annotations

import math

import numpy as np
import pytest

from boom_slope.params import ParameterError
from boom_slope.sim.rigs import PlateSegments, Shaker
from boom_slope.sim.scenario import (
    ScenarioError,
    list_scenarios,
    load_scenario,
    scenario_dir,
    scenario_from_mapping,
)

NAMED = ["hill_drive", "shaker_sweep", "slanted_step", "turn_on_slope", "two_plate_bench"]


def test_the_named_scenarios_exist_and_are_documented():
    assert set(NAMED) <= set(list_scenarios())
    for name in list_scenarios():
        sc = load_scenario(name)
        assert sc.name == name and sc.description
        text = (scenario_dir() / f"{name}.yaml").read_text()
        assert text.startswith(f"# {name}:"), "each file opens with a comment saying what it is"


def test_unknown_scenario_lists_the_known_ones():
    with pytest.raises(ScenarioError) as info:
        load_scenario("moon_landing")
    for name in NAMED:
        assert name in str(info.value)


@pytest.mark.parametrize("data, key, words", [
    ({"kind": "field_drive", "duration": 10, "feild": {}}, "feild", "unknown key"),
    ({"kind": "glacier"}, "kind", "not one of"),
    ({"kind": "slant", "duration": 1e9}, "duration", "86400"),
    ({"kind": "slant", "slant": {"slope": 0.5}}, "slant.slope", "maximum"),
    ({"kind": "slant", "field": {}}, "field", "has no 'field' section"),
    ({"kind": "field_drive", "field": {"route": {"speed": [40.0]}}}, "field.route.speed", "maximum"),
    ({"kind": "shaker", "shaker": {"sweep": "random"}}, "shaker.sweep", "not one of"),
    ({"kind": "slant", "variants": ["controller", "turbo"]}, "variants", "expected a list"),
    ({"kind": "slant", "variants": ["dampers"]}, "dampers", "needs a damper"),
    ({"kind": "slant", "timing": {"controller_rate": 500.0}}, "timing.controller_rate", "plant rate"),
    ({"kind": "plates", "plates": {"mode": ["sideways"]}}, "plates.mode", "in_phase"),
])
def test_bad_values_are_refused_with_the_key(data, key, words):
    with pytest.raises(ParameterError) as info:
        scenario_from_mapping(data, "mine")
    assert info.value.name == f"mine: {key}"
    assert words in str(info.value)


def test_overrides_are_checked_like_the_file():
    sc = load_scenario("hill_drive")
    assert sc.with_(duration=12.5, seed=7).duration == 12.5
    with pytest.raises(ParameterError, match="duration"):
        sc.with_(duration=0.0)


def test_shaker_roll_derivatives_are_exact():
    rig = Shaker(roll_amplitude=0.05, frequency_start=0.05, frequency_end=1.5, ramp_time=5.0)
    dt = 1e-3
    t = np.arange(0.0, 100.0, dt)
    phi, phi1, phi2 = rig.roll(t, 100.0)
    assert np.allclose(np.gradient(phi, dt)[5:-5], phi1[5:-5], atol=1e-5)
    # (the fade's second derivative jumps where it starts and ends: leave those samples out)
    smooth = (np.abs(t - 5.0) > 0.01) & (np.abs(t - 95.0) > 0.01) & (t > 0.01) & (t < 99.99)
    assert np.allclose(np.gradient(phi1, dt)[smooth], phi2[smooth], atol=1e-4 * np.max(np.abs(phi2)))
    assert np.max(np.abs(phi)) == pytest.approx(0.05, rel=1e-3)
    f = rig.frequency(t, 100.0)
    assert f[0] == pytest.approx(0.05) and f[-1] == pytest.approx(1.5, rel=1e-3)


def test_plate_segments_move_in_and_against_phase():
    rig = PlateSegments(("in_phase", "anti_phase"), (0.05, 0.02), (0.1, 0.1), (50.0, 50.0), 5.0)
    t = np.linspace(0.0, 100.0, 10001)
    left, right = rig.heights(t)
    first = t < 50.0
    assert np.array_equal(left[first], right[first])
    assert np.allclose(left[~first], -right[~first])
    assert np.max(np.abs(left[first])) == pytest.approx(0.05, rel=1e-3)
    assert np.max(np.abs(left[~first])) == pytest.approx(0.02, rel=1e-3)


def test_slant_rolls_frame_and_ground_together_or_releases_the_boom():
    from boom_slope.sim import signals
    from boom_slope.sim.compose import geometry, load_machine, make_sensors
    from boom_slope.sim.rigs import Slant

    machine = load_machine("lab_cable")
    sc = load_scenario("slanted_step")
    g, sensors = geometry(machine), make_sensors(machine, sc)
    ol = signals.slant(sc.setup, g, sensors, 3.0, 0.01, signals.random_streams(0))
    assert ol.initial_roll is None  # at rest, level, before the ramp
    assert ol.half["frame_roll"][0] == 0.0 and ol.half["frame_roll"][-1] == pytest.approx(sc.setup.slope)
    assert np.array_equal(ol.steps["field_slope"], ol.half["frame_roll"][::2])
    t = np.arange(ol.half["frame_roll"].size) * 0.005
    assert np.allclose(np.gradient(ol.half["frame_roll"], t), ol.half["frame_roll_rate"], atol=2e-3)
    released = Slant(slope=0.1, ramp_time=0.0, release_roll=0.02)
    ol = signals.slant(released, g, sensors, 1.0, 0.01, signals.random_streams(0))
    assert ol.initial_roll == pytest.approx(0.12)
    assert np.all(ol.half["frame_roll"] == 0.1)
    with pytest.raises(ParameterError, match="needs ramp_time 0"):
        Slant.from_mapping({"release_roll": 0.1})


def test_shaker_sweep_is_the_papers_fig_10():
    """The named file on the lab set-up: the table rolls 3° through 0.02-2 Hz with the plates (the
    ground under the sensors is the table), and as section 4 of the paper says, the controlled boom
    follows the slow motion better than the passive one, while above the resonance the slow loop
    leaves it to the passive suspension."""
    from boom_slope.sim.compose import load_machine
    from boom_slope.tuning.controllers import run_variant

    machine = load_machine("lab_cable")
    sc = load_scenario("shaker_sweep")
    runs = {v: run_variant(sc, machine, v) for v in ("controller", "passive")}
    s = runs["passive"].series
    np.testing.assert_array_equal(s["field_slope"], s["frame_roll"])  # the plates roll with the table
    assert np.max(np.abs(s["frame_roll"])) == pytest.approx(sc.setup.roll_amplitude, rel=1e-3)
    freq = runs["passive"].frequency
    f = np.interp(s["t"], np.arange(len(freq)) * runs["passive"].h, freq)
    assert f[0] == pytest.approx(0.02, rel=0.01) and f[-1] == pytest.approx(2.0, rel=0.01)
    resonance = machine.linear.natural_frequency / (2 * math.pi)

    def rms(variant, lo, hi):
        band = (f >= lo) & (f < hi) & (s["t"] > sc.setup.ramp_time)
        return float(np.sqrt(np.mean(runs[variant].series["roll_to_ground"][band] ** 2)))

    slow = (0.02, 0.04)  # below a fifth of the lab set-up's resonance (0.22 Hz)
    assert slow[1] < 0.2 * resonance
    assert rms("controller", *slow) < 0.8 * rms("passive", *slow)
    fast = (3 * resonance, 2.0)
    assert rms("controller", *fast) == pytest.approx(rms("passive", *fast), rel=0.1)
