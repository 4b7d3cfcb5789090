"""Controller design: the paper-style lead and the LQG design meet what they were designed for, both
have integral action, and the default is the better one, measured."""
from __future__ import annotations

import math

import control
import numpy as np
import pytest

from boom_slope.control.analyzer import Analyzer, transmissibility
from boom_slope.control.controller_design import integral_gain
from boom_slope.control.design import design_all
from boom_slope.control.lti import DiscreteSS, loop_response, sample_plant, with_accumulator
from boom_slope.control.paper_lead import design_paper_lead, paper_lead_design
from boom_slope.control.reference import lab_cable_plant, paper_pendulum_plant
from boom_slope.control.requirements import DesignError, DesignOptions


@pytest.fixture(scope="module")
def lab():
    return lab_cable_plant()


@pytest.fixture(scope="module")
def lab_set(lab):
    return design_all(lab)


def test_an_integrator_alone_pushes_the_suspension_unstable(lab):
    """The reason for the lead (section 4): with C = k/s, the lightly damped poles leave towards the
    right half-plane as soon as k grows; the paper-style zero pair and lead pole draw them left."""
    analyzer = Analyzer(lab, DesignOptions())
    wp, zeta_p = lab.resonance()
    T = lab.period
    integrator = with_accumulator(DiscreteSS(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)),
                                             np.array([[T]]), T))  # target += T k e
    k0 = wp / lab.theta_u.dc_gain()
    damping_integrator = [analyzer.poles(integrator, g * k0)[2].min() for g in (0.02, 0.05, 0.1)]
    assert all(d < zeta_p for d in damping_integrator)
    assert damping_integrator[0] > damping_integrator[1] > damping_integrator[2]
    lead = paper_lead_design(lab, 1.0, 0.35 * wp, 0.3, 16 * wp, 4 * wp).controller()
    damping_lead = [analyzer.poles(lead, g * k0)[2].min() for g in (0.5, 1.0, 2.0)]
    assert max(damping_lead) > 2 * zeta_p


def test_paper_style_increment_is_tustin_of_the_continuous_design_times_one_minus_z(lab):
    wp, _ = lab.resonance()
    d = paper_lead_design(lab, 12.0, 0.3 * wp, 0.5, 8 * wp, 4 * wp)
    assert d.continuous.den[-1] == 0.0  # the integrator
    T = lab.period
    C = control.sample_system(control.tf(list(d.continuous.num), list(d.continuous.den)), T, "tustin",
                              prewarp_frequency=wp)
    w = np.geomspace(0.05, 0.9 * math.pi / T, 40)
    z = np.exp(1j * w * T)
    np.testing.assert_allclose(d.increment.freqresp(w), C(z) * (1 - 1 / z), rtol=1e-8)


def _check_requirements(analyzer: Analyzer, result, envelope_amplitude=None):
    o = analyzer.options
    a = result.analysis
    assert a.stable and a.increment_stable
    assert analyzer.refusal(a, envelope_amplitude) is None
    assert a.margins.gain_margin_db >= o.min_gain_margin_db
    assert a.margins.phase_margin_deg >= o.min_phase_margin_deg
    # sensor noise alone moves the actuator by at most the design step's change a minute
    assert a.noise_velocity_rms <= analyzer.noise_budget
    assert a.noise_travel_ratio <= o.noise_travel_per_minute
    # above twice the resonance the passive suspension filters
    assert a.tilt_follow_ratio <= o.tilt_follow and a.sensitivity_above <= o.sensitivity_allowance
    assert math.isfinite(a.linear_step.settling_time)
    # integral action: no steady-state slope error, |S| -> 0 as the frequency does
    assert integral_gain(result.design) * analyzer.plant.theta_u.dc_gain() > 0
    L = loop_response(result.design.controller(), analyzer.sampled, np.array([1e-4, 1e-6]))
    S = np.abs(1 / (1 + L))
    assert S[1] < 1e-4 and S[1] < S[0] / 50


def _resonance_peak(design, plant):
    wp, _ = plant.resonance()
    w = np.geomspace(0.5 * wp, 2 * wp, 400)
    return float(np.max(transmissibility(design, plant, w)))


@pytest.fixture(scope="module")
def lab_lead(lab, lab_set):
    """The paper-style design for the lab plant, made to its own requirements: design_all refuses it
    on this plant (on the resonance +15 % plant it damps the resonance less than the passive boom)."""
    from dataclasses import replace

    return lab_set.results.get("paper_lead") or design_paper_lead(lab, replace(lab_set.options, robust=False))


def test_paper_style_design_meets_its_requirements(lab, lab_set, lab_lead):
    analyzer = Analyzer(lab, lab_set.options)
    result = lab_lead
    _check_requirements(analyzer, result)
    a = result.analysis
    assert a.speed_ratio <= 1.0 and a.stroke_ratio <= 1.0
    assert _resonance_peak(result.design, lab) <= _resonance_peak(None, lab)


def test_paper_style_design_adds_damping_on_the_lab_preset():
    """The lab cable preset (the frame rolling about the ground, the sensors' noise held between their
    pings): the lead brings the resonance's transmissibility peak down, within the noise budget."""
    from boom_slope.tuning.plant import plant_from_preset

    plant = plant_from_preset("lab_cable")
    options = DesignOptions()
    analyzer = Analyzer(plant, options)
    result = design_paper_lead(plant, options, analyzer)
    _check_requirements(analyzer, result)
    assert _resonance_peak(result.design, plant) < 0.7 * _resonance_peak(None, plant)
    assert result.analysis.dominant_damping > plant.resonance()[1]


def test_lqg_design_meets_its_requirements(lab, lab_set):
    analyzer = Analyzer(lab, lab_set.options)
    result = lab_set.results["lqg"]
    _check_requirements(analyzer, result, lab_set.options.small_signal_amplitude)
    assert result.analysis.dominant_damping >= lab_set.options.target_damping
    assert _resonance_peak(result.design, lab) < 0.3 * _resonance_peak(None, lab)


def test_noise_bounds_the_gain_and_the_bound_is_named(lab, lab_set, lab_lead):
    """Each design says which requirement it uses most and why a loop 1.5 dB stronger is refused; the
    noise budget is what holds the paper-style design back: loosened, it is used beyond the default."""
    from dataclasses import replace

    from boom_slope.control.analyzer import bounds

    analyzer = Analyzer(lab, lab_set.options)
    for result in [*lab_set.results.values(), lab_lead]:
        b = bounds(analyzer, result)
        assert set(b["used"]) >= {"sensor_noise_travel", "above_resonance_tilt_follow", "gain_margin"}
        assert b["used"][b["binding"]] == max(b["used"].values())
        assert 0.0 < b["used"]["sensor_noise_travel"] <= 1.0
    loose = replace(lab_set.options, noise_travel_per_minute=4.0, robust=False)
    relaxed = design_paper_lead(lab, loose)
    assert relaxed.analysis.noise_travel_ratio > lab_set.options.noise_travel_per_minute
    assert relaxed.analysis.dominant_damping >= lab_lead.analysis.dominant_damping


def test_a_design_that_cannot_be_met_says_which_requirement_bound(lab):
    from dataclasses import replace

    slow = replace(lab, actuator=replace(lab.actuator, max_velocity=1e-4))
    with pytest.raises(DesignError, match="speed"):
        design_paper_lead(slow, DesignOptions())
    with pytest.raises(DesignError, match="sensor noise"):
        design_paper_lead(lab.with_loop(noise_std=0.5), DesignOptions())


def test_a_step_beyond_the_stroke_is_made_smaller_and_says_so(lab):
    from dataclasses import replace

    from boom_slope.control.requirements import step_actuator_change

    short = replace(lab, actuator=replace(lab.actuator, position_min=-0.05, position_max=0.05))
    options = DesignOptions()
    step, why = options.design_step(short)
    reach = abs(0.05 / step_actuator_change(short, options.scenario.amplitude)) * options.scenario.amplitude
    assert step.amplitude == pytest.approx(options.stroke_use * reach)
    assert "stroke" in why and f"{math.degrees(step.amplitude):.2f}" in why
    assert options.design_step(lab) == (options.scenario, "")


def test_default_is_the_better_design_measured(lab_set):
    from boom_slope.control.design import score

    ds = lab_set
    # both designs are made; one that does nothing useful (slower than the passive resonance decays)
    # or holds no floor over the plant set is refused with the reason, not a success
    assert set(ds.results) | set(ds.failures) == {"paper_lead", "lqg"} and ds.results
    for why in ds.failures.values():
        assert "does nothing useful" in why or "plant set" in why or "not robust" in why, why
    scores = {k: score(r, ds.measured[k], ds.step.tolerance) for k, r in ds.results.items()}
    for other in ds.results:
        assert scores[ds.default].key() <= scores[other].key()
        assert other in ds.choice
    assert math.isinf(ds.measured["passive"].metrics.settling_time)  # the passive boom stays level


def test_closed_loop_transmissibility_matches_python_control(lab_set, lab, lab_lead):
    design = lab_lead.design
    T = lab.period
    G = control.sample_system(control.tf(list(lab.actuated().num), list(lab.actuated().den)), T, "zoh")
    delay = control.tf([1.0], [1.0] + [0.0] * lab.delay_samples, T)
    C = control.sample_system(control.tf(list(design.continuous.num), list(design.continuous.den)), T, "tustin",
                              prewarp_frequency=design.prewarp)
    w = np.geomspace(0.3, 30.0, 25)
    L = (C * delay * G)(np.exp(1j * w * T))
    expected = np.abs(lab.theta_phi(1j * w) / (1 + L))
    np.testing.assert_allclose(transmissibility(design, lab, w), expected, rtol=1e-5)
    np.testing.assert_allclose(transmissibility(None, lab, w), np.abs(lab.theta_phi(1j * w)), rtol=1e-12)
    # on the shaker the ground rolls with the frame: S θ/φ + T
    shaker = np.abs((lab.theta_phi(1j * w) + L) / (1 + L))
    np.testing.assert_allclose(transmissibility(design, lab, w, ground_follows_frame=True), shaker, rtol=1e-5)


def test_the_papers_machine_gets_both_designs():
    """The 600 kg pendulum with the 70 W actuator: a slow suspension (0.056 Hz) sampled at 50 Hz, the
    case the state-space analysis is there for."""
    plant = paper_pendulum_plant()
    ds = design_all(plant)
    assert not ds.failures
    for kind, result in ds.results.items():
        sp = sample_plant(plant)
        poles = result.analysis.poles_z
        assert np.all(np.abs(poles) < 1.0), kind
        assert ds.measured[kind].metrics.peak_power <= plant.actuator.max_power * (1 + 1e-6)
        assert sp.delay_samples == plant.delay_samples
    assert ds.results["lqg"].analysis.dominant_damping >= 0.4
    # the paper's undamped frequency response is singular on its resonance: margins still come out
    assert math.isfinite(ds.results["lqg"].analysis.margins.phase_margin_deg)
