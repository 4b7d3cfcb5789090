"""The limited-actuator evaluator: without limits it converges to the linear sampled loop (computed
another way), with limits it keeps the motor's envelope, and its metrics are right on closed forms."""
from __future__ import annotations

import math
from dataclasses import replace

import control
import numpy as np
import pytest

from boom_slope.control.analyzer import Analyzer
from boom_slope.control.evaluate import (
    LinearPlantEvaluator,
    SlantedStep,
    passive_response,
    split_improper,
    step_metrics,
)
from boom_slope.control.lqg import lqg_design
from boom_slope.control.paper_lead import paper_lead_design
from boom_slope.control.plant import Rational
from boom_slope.control.reference import lab_cable_plant, paper_pendulum_plant
from boom_slope.control.requirements import DesignOptions
from boom_slope.control.runtime import ControllerSettings

UNLIMITED = ControllerSettings(-1e6, 1e6, 1e6, setpoint_rate=1e9, max_lead_time=1e6)


def test_without_limits_it_converges_to_the_linear_sampled_loop():
    """The evaluator integrates the servo with its acceleration held over sub-steps; the analyser samples
    the same loop exactly (ZOH state space). The difference must shrink with the sub-step."""
    plant = lab_cable_plant()
    wp, _ = plant.resonance()
    design = paper_lead_design(plant, 20.0, 0.35 * wp, 0.5, 8 * wp, 4 * wp)
    options = DesignOptions(horizon=10.0)
    linear = Analyzer(plant, options).linear_signals(design.controller())["roll_to_ground"]
    errors = []
    for substeps in (2, 8, 32):
        r = LinearPlantEvaluator(substeps=substeps, noise=False, limits=False).slanted_step(
            plant, design.increment_filter(), UNLIMITED, options.scenario, 10.0)
        errors.append(np.max(np.abs(r.roll_to_ground - linear[:len(r.t)])))
    assert errors[0] > 3 * errors[1] > 9 * errors[2]
    assert errors[2] < 1e-3 * options.scenario.amplitude


def test_a_weak_actuator_keeps_its_power_and_force_envelope():
    plant = paper_pendulum_plant()
    # a 10 W motor on the paper's machine, so that power rather than speed binds
    plant = replace(plant, actuator=replace(plant.actuator, max_power=10.0))
    wp, _ = plant.resonance()
    design = lqg_design(plant, 100.0, 1.0, 0.5 * wp, 1.0 * wp)  # asks far more than the motor has on 5°
    act = plant.actuator
    r = LinearPlantEvaluator(noise=False).slanted_step(plant, design.increment_filter(), None,
                                                       SlantedStep(math.radians(5.0)), 120.0)
    assert r.metrics.peak_power <= act.max_power * (1 + 1e-6)
    assert r.metrics.peak_power > 0.5 * act.max_power  # it does hit the limit
    assert np.max(np.abs(r.actuator_velocity)) <= act.max_velocity * (1 + 1e-9)
    # the force stays within the DC motor's line F <= F_stall (1 -+ v/v0), and it is what binds
    assert 0.9 < r.extra["force_envelope_ratio"] <= 1.0 + 1e-9


def test_passive_response_matches_python_control():
    plant = lab_cable_plant()
    scenario = SlantedStep(math.radians(5.0), ramp_time=1.0)
    r = passive_response(plant, scenario, 20.0)
    ref = control.forced_response(plant.theta_phi.tf(), r.t, scenario.angle(r.t)).outputs
    np.testing.assert_allclose(r.theta, ref, atol=1e-6 * scenario.amplitude)
    assert r.metrics.peak_power == 0.0 and math.isinf(r.metrics.settling_time)


def test_metrics_on_closed_forms():
    scenario = SlantedStep(amplitude=0.1, ramp_time=1e-9, tolerance=0.01)
    t = np.linspace(0.0, 40.0, 400001)
    slope = np.full_like(t, 0.1)
    a = 0.5
    theta = 0.1 * (1 - np.exp(-a * t))
    m = step_metrics(t, theta, slope, scenario, 0.1, theta, theta, None)
    assert m.settling_time == pytest.approx(math.log(0.1 / 0.01) / a, abs=1e-3)
    assert m.overshoot == 0.0
    zeta, wn = 0.3, 2.0
    wd = wn * math.sqrt(1 - zeta ** 2)
    theta = 0.1 * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * t)))
    m = step_metrics(t, theta, slope, scenario, 0.1, theta, theta, None)
    assert m.overshoot == pytest.approx(math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2)), rel=1e-6)


def test_split_improper():
    tf = Rational((3.0, 2.0, 1.0, 5.0), (1.0, 4.0))
    poly, rest = split_improper(tf)
    s = np.array([0.3j, 2.0 + 1j])
    np.testing.assert_allclose(np.polyval(poly, s) + rest(s), tf(s), rtol=1e-12)
