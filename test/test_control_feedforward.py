"""Frame-roll feedforward: the design cancels the frame roll's transmission where it should (checked
against the plant's own transfer functions, computed independently), the sampled filter is the
continuous one, and the runtime adds it bumplessly, within the limits, and not at all without a frame
roll or when switched off."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from boom_slope.control.feedforward_design import (
    TRACTOR_ROLL_FREQUENCY,
    TRACTOR_ROLL_LEAK,
    design_feedforward,
    flat_field_transmissibility,
    residual_response,
)
from boom_slope.control.lti import sos_freqresp
from boom_slope.control.params import (
    complete_values,
    design_parameters,
    feedforward_from_values,
    validate_values,
)
from boom_slope.control.reference import lab_cable_plant, paper_pendulum_plant
from boom_slope.control.runtime import (
    MODE_AUTO,
    ControllerSettings,
    IncrementFilter,
    RollEstimate,
    SlopeController,
)

T = 0.02
UNLIMITED = ControllerSettings(-1e6, 1e6, 1e6, setpoint_rate=1e9, max_lead_time=1e6)
NO_FEEDBACK = IncrementFilter("none", 50.0, ((0.0, 0.0, 0.0, 1.0, 0.0, 0.0),))


@pytest.fixture(scope="module", params=["lab_cable", "paper_pendulum"])
def plant(request):
    return lab_cable_plant() if request.param == "lab_cable" else paper_pendulum_plant()


@pytest.fixture(scope="module")
def ff(plant):
    return design_feedforward(plant, slope_change=None, peak_gain=None)


def test_standstill_gain_is_the_actuator_change_that_levels_the_boom(plant, ff):
    # θ/φ(0) φ + θ/u(0) u = φ  <=>  u = (1 - θ/φ(0)) / θ/u(0) φ
    expected = (1.0 - plant.theta_phi.dc_gain()) / plant.theta_u.dc_gain()
    assert ff.dc_gain() == pytest.approx(expected, rel=1e-9)
    flat = IncrementFilter("ff", plant.loop_rate, tuple(map(tuple, ff.sos)))
    # the increment filter's DC gain is 0 (its zero at z = 1); the accumulated one is F(1)
    assert flat.dc_gain() == pytest.approx(0.0, abs=1e-12)
    w = np.array([1e-4])
    F1 = sos_freqresp(ff.sos, w, plant.period) / (1.0 - np.exp(-1j * w * plant.period))
    assert abs(F1[0]) == pytest.approx(abs(expected), rel=1e-4)


def test_sampled_filter_is_the_continuous_one_inside_the_band(plant, ff):
    w = np.geomspace(1e-3, ff.bandwidth, 30)
    z_inv = np.exp(-1j * w * plant.period)
    sampled = sos_freqresp(ff.sos, w, plant.period) / (1.0 - z_inv)
    # bilinear: s -> (2/T)(1 - z^-1)/(1 + z^-1); warping is (ωT/2)^2/3 in relative frequency
    assert np.allclose(sampled, ff.target_response(w), rtol=2e-3 + (w * plant.period) ** 2)


def test_slope_transmission_cancelled_below_the_band_and_tractor_roll_left_to_the_suspension(plant, ff):
    # independent: boom roll to ground on a slope the frame stands on, from the plant's transfer functions
    w_low = np.array([0.01, 0.03]) * plant.resonance()[0]
    s = 1j * w_low
    passive = np.abs(plant.theta_phi(s) - 1.0)
    with_ff = np.abs(plant.theta_phi(s) - 1.0 + plant.theta_u(s) * plant.actuator.servo()(s) * ff.target_response(w_low))
    assert np.all(with_ff < 0.05 * passive)
    assert np.allclose(residual_response(plant, ff, w_low), with_ff)
    # the tractor's roll from 1 Hz up reaches the boom through the feedforward at most the leak
    w = np.array([TRACTOR_ROLL_FREQUENCY, 2 * TRACTOR_ROLL_FREQUENCY])
    assert np.abs(ff.lowpass(1j * w[0])) == pytest.approx(TRACTOR_ROLL_LEAK, rel=1e-3)
    extra = flat_field_transmissibility(plant, ff, w) - flat_field_transmissibility(plant, None, w)
    actuated = np.abs(plant.theta_u(1j * w) * plant.actuator.servo()(1j * w) * ff.target_response(w))
    assert np.all(np.abs(extra) <= actuated + 1e-12)
    assert np.all(actuated <= 3.0 * TRACTOR_ROLL_LEAK * np.abs(1.0 - plant.theta_phi(1j * w)) + 1e-12)


def test_increment_filter_is_stable_and_loads_through_the_parameters(plant, ff):
    from dataclasses import replace

    from boom_slope.control.lqg import lqg_design

    wp, _ = plant.resonance()
    design = replace(lqg_design(plant, 1.0, 1.0, 0.5 * wp, 1.0 * wp), feedforward=ff)
    values = complete_values(design_parameters(design))
    assert validate_values(values) is None
    loaded = feedforward_from_values(values)
    assert loaded is not None and len(loaded.sos) == len(ff.sos)
    assert np.allclose(np.asarray(loaded.sos), ff.sos / ff.sos[:, 3:4])
    bad = dict(values, **{"design.feedforward_sos": [1.0, 0.0, 0.0, 1.0, -2.5, 1.5]})
    assert "design.feedforward_sos" in validate_values(bad)
    orphan = dict(values, **{"design.increment_sos": [0.0]})
    assert "without a feedback design" in validate_values(orphan)


def _controller(ff_filter, settings=UNLIMITED, feedback=NO_FEEDBACK):
    return SlopeController(feedback, settings, mode=MODE_AUTO, feedforward=ff_filter)


def _run(controller, frame_rolls, rolls=None, actuator=0.0):
    out = []
    for k, phi in enumerate(frame_rolls):
        r = 0.0 if rolls is None else rolls[k]
        estimate = RollEstimate(stamp=k * T, roll_to_ground=r, frame_roll=phi)
        out.append(controller.step(k * T, estimate, actuator).position)
    return np.array(out)


@pytest.fixture(scope="module")
def lab_ff():
    plant = lab_cable_plant()
    ff = design_feedforward(plant, slope_change=None, peak_gain=None)
    return plant, ff, IncrementFilter("ff", plant.loop_rate, tuple(map(tuple, ff.sos)))


def test_runtime_target_is_the_filtered_frame_roll(lab_ff):
    _plant, ff, filt = lab_ff
    n = 3000
    phi = math.radians(3.0) * np.clip((np.arange(n) * T - 1.0) / 3.0, 0.0, 1.0)
    target = _run(_controller(filt), phi)
    # independent: the same sections through scipy, accumulated
    expected = np.cumsum(signal.sosfilt(ff.sos, phi - phi[0]))
    assert np.allclose(target, expected, atol=1e-9)
    assert target[-1] == pytest.approx(ff.dc_gain() * phi[-1], rel=1e-3)


def test_no_frame_roll_or_switched_off_runs_feedback_only_bit_for_bit(lab_ff):
    plant, _ff, filt = lab_ff
    from boom_slope.control.lqg import lqg_design

    wp, _ = plant.resonance()
    fb = lqg_design(plant, 1.0, 1.0, 0.5 * wp, 1.0 * wp).increment_filter()
    rng = np.random.default_rng(3)
    rolls = 0.01 * rng.standard_normal(400)
    plain = _run(_controller(None, feedback=fb), np.full(400, math.nan), rolls)
    nan_frame = _run(_controller(filt, feedback=fb), np.full(400, math.nan), rolls)
    off = _run(_controller(filt, settings=ControllerSettings(-1e6, 1e6, 1e6, setpoint_rate=1e9, max_lead_time=1e6,
                                                             feedforward=False), feedback=fb),
               0.05 * np.ones(400), rolls)
    assert np.array_equal(plain, nan_frame)
    assert np.array_equal(plain, off)


def test_frame_roll_appearing_and_going_is_bumpless(lab_ff):
    _plant, ff, filt = lab_ff
    c = _controller(filt)
    phi = np.full(600, math.nan)
    phi[100:400] = math.radians(4.0)   # the IMU comes up reading a slope already
    target = _run(c, phi)
    assert np.all(target[:101] == 0.0)        # nothing before, no jump on arrival
    # a constant frame roll gives no increments: the feedforward acts on changes only
    assert np.allclose(target[100:400], 0.0, atol=1e-12)
    phi2 = np.concatenate([np.full(50, math.radians(1.0)), np.full(300, math.radians(2.0)), np.full(50, math.nan)])
    c2 = _controller(filt)
    t2 = _run(c2, phi2)
    held = t2[349]
    assert abs(held) > 0.5 * abs(ff.dc_gain() * math.radians(1.0))
    assert np.all(t2[350:] == held)           # the IMU drops out: the target stays where it was


def test_feedforward_respects_the_speed_and_stroke_limits(lab_ff):
    _plant, _ff, filt = lab_ff
    settings = ControllerSettings(-0.05, 0.08, 0.2, setpoint_rate=1e9, max_lead_time=1e6)
    phi = np.concatenate([np.zeros(10), np.full(500, math.radians(-10.0))])
    target = _run(_controller(filt, settings), phi)
    assert np.max(np.abs(np.diff(target))) <= 0.2 * T + 1e-12
    assert target.min() >= -0.05 - 1e-12 and target.max() <= 0.08 + 1e-12


def test_preview_changes_nothing_with_the_feedforward(lab_ff):
    _plant, _ff, filt = lab_ff
    a, b = _controller(filt), _controller(filt)
    rng = np.random.default_rng(5)
    for k in range(300):
        est = RollEstimate(stamp=k * T, roll_to_ground=0.0, frame_roll=0.02 * rng.standard_normal())
        if k % 3 == 0:
            early = a.preview(k * T, est, 0.0)
            if early is not None:
                assert early.position == b.preview(k * T, est, 0.0).position
        assert a.step(k * T, est, 0.0).position == b.step(k * T, est, 0.0).position


def test_the_feedforward_amplifies_the_frame_roll_at_most_peak_gain_over_its_static_gain():
    plant = paper_pendulum_plant()  # stiff pendulum: 1/θ/u is large near the resonance
    free = design_feedforward(plant, slope_change=None, peak_gain=None)
    bounded = design_feedforward(plant, slope_change=None, peak_gain=3.0)
    w = np.geomspace(1e-3 * plant.resonance()[0], math.pi * plant.loop_rate, 800)
    assert np.max(np.abs(free.target_response(w))) > 3.0 * abs(free.dc_gain())
    assert np.max(np.abs(bounded.target_response(w))) <= 3.0 * abs(bounded.dc_gain()) * (1 + 1e-6)
    assert bounded.bandwidth < free.bandwidth and "amplify" in bounded.notes[-1]
    assert bounded.dc_gain() == pytest.approx(free.dc_gain(), rel=1e-9)
