"""The gyro + ranges Kalman filter of the roll estimator: against a synthetic boom whose roll to ground
is known exactly, with and without faults."""
from __future__ import annotations

import math

import numpy as np
import pytest

from boom_slope.estimation.imu import SOURCE_BOOM_IMU, SOURCE_RANGES
from boom_slope.estimation.roll import RollEstimator, RollEstimatorConfig

Y = 1.8
G = 9.80665


def true_roll(t):
    """Roll to ground of a boom swinging at 0.8 Hz over level ground (rad) and its rate."""
    w = 2 * math.pi * 0.8
    return 0.03 * math.sin(w * t), 0.03 * w * math.cos(w * t)


def drive(est, duration, gyro=lambda t, rate: rate, rng=None, range_noise=0.005, imu=True, start=0.0,
          record=None):
    """Ranges at 10 Hz per side (alternating), gyro at 100 Hz, the estimate asked at 100 Hz."""
    rng = rng or np.random.default_rng(0)
    out = []
    for k in range(round(start * 100), round((start + duration) * 100)):
        t = k * 0.01
        roll, rate = true_roll(t)
        if imu:
            est.update_inertial("boom", gyro(t, rate), G * math.sin(roll), G * math.cos(roll), t)
        if k % 10 == 0:
            r, _ = true_roll(t)
            est.update("left", 0.8 + Y * math.tan(r) + rng.normal(0, range_noise), t)
        if k % 10 == 5:
            r, _ = true_roll(t)
            est.update("right", 0.8 - Y * math.tan(r) + rng.normal(0, range_noise), t)
        e = est.estimate(t)
        out.append((t, e.roll_to_ground, roll, e.sources, e.valid))
    return np.array(out)


# a jump: a step bigger than the ranges-only estimate's biggest plus 3 sigma of its noise (the
# roll from two ranges of 5 mm noise each over the 3.6 m baseline)
NOISE_MARGIN = 3 * math.sqrt(2) * 0.005 / (2 * Y)


def rms(rows, t0=2.0):
    keep = rows[:, 0] > t0
    return float(np.sqrt(np.mean((rows[keep, 1] - rows[keep, 2]) ** 2)))


def test_with_a_gyro_the_estimate_is_closer_and_says_so():
    ranges = drive(RollEstimator(RollEstimatorConfig()), 20.0, imu=False)
    fused = drive(RollEstimator(RollEstimatorConfig()), 20.0)
    assert rms(fused) < 0.5 * rms(ranges)
    assert set(fused[fused[:, 0] > 1, 3]) == {SOURCE_RANGES | SOURCE_BOOM_IMU}
    assert set(ranges[ranges[:, 0] > 1, 3]) == {SOURCE_RANGES}


def test_without_a_boom_imu_the_estimate_is_todays_ranges_only_one():
    plain = drive(RollEstimator(RollEstimatorConfig(fuse_gyro=False)), 5.0)
    none = drive(RollEstimator(RollEstimatorConfig()), 5.0, imu=False)
    np.testing.assert_array_equal(plain[:, 1], none[:, 1])


def test_a_gyro_bias_is_learnt_from_the_ranges():
    est = RollEstimator(RollEstimatorConfig())
    rows = drive(est, 60.0, gyro=lambda t, rate: rate + 0.01)
    assert est.fusion.bias == pytest.approx(0.01, abs=0.004)
    assert est.fusion.fault is None and rms(rows, 30.0) < 0.005


@pytest.mark.parametrize("fault, reason", [
    (lambda t, rate: 0.0 if t > 5.0 else rate, "stuck"),        # stuck at zero
    (lambda t, rate: rate + (0.1 if t > 5.0 else 0.0), "bias"),  # a sudden bias of 6 deg/s
])
def test_a_faulty_gyro_is_detected_and_left_out_without_a_jump(fault, reason):
    est = RollEstimator(RollEstimatorConfig())
    rows = drive(est, 30.0, gyro=fault)
    assert est.fusion.fault is not None and reason in est.fusion.fault and est.fusion.faults == 1
    # the bias twice the limit: the filter, tuned to trust the ranges, learns it slowly; its drift
    # against the ranges (1 rad more in 20 s than the limit allows, 0.5 rad of slope change aside) is
    # what says it, 15 s after it started
    late = rows[rows[:, 0] > 22.0]
    assert set(late[:, 3]) == {SOURCE_RANGES}  # the ranges alone
    # never a step larger than the boom's own motion over a step plus the ranges' noise
    steps = np.abs(np.diff(rows[:, 1]))
    clean = drive(RollEstimator(RollEstimatorConfig()), 30.0, imu=False)
    assert np.max(steps[rows[1:, 0] > 3.0]) <= np.max(np.abs(np.diff(clean[:, 1]))[clean[1:, 0] > 3.0]) + NOISE_MARGIN


def test_an_imu_that_stops_hands_over_to_the_ranges_without_a_jump():
    cfg = RollEstimatorConfig()
    est = RollEstimator(cfg)
    first = drive(est, 10.0)
    after = drive(est, 5.0, imu=False, start=10.0)
    rows = np.vstack([first, after])
    assert set(after[after[:, 0] > 10.5, 3]) == {SOURCE_RANGES}
    clean = drive(RollEstimator(cfg), 15.0, imu=False)
    biggest_range_step = np.max(np.abs(np.diff(clean[:, 1]))[clean[1:, 0] > 3.0])
    assert np.max(np.abs(np.diff(rows[:, 1]))[rows[1:, 0] > 3.0]) <= biggest_range_step + NOISE_MARGIN
    # and back: the gyro returns, fused again from the present value
    back = drive(est, 5.0, start=15.0)
    assert set(back[back[:, 0] > 15.5, 3]) == {SOURCE_RANGES | SOURCE_BOOM_IMU}
    assert abs(back[0, 1] - after[-1, 1]) <= biggest_range_step + NOISE_MARGIN


def test_bad_raw_imu_samples_are_counted_and_change_nothing():
    est = RollEstimator(RollEstimatorConfig())
    drive(est, 3.0)
    before = est.estimate(2.99)
    assert not est.update_inertial("boom", math.nan, 0.0, G, 3.0)
    assert not est.update_inertial("boom", 0.0, 0.0, G, 1.0)  # older than the latest
    assert est.inertial["boom"].invalid == 1 and est.inertial["boom"].out_of_order == 1
    assert est.estimate(2.99).roll_to_ground == before.roll_to_ground
    with pytest.raises(ValueError, match="IMU must be one of"):
        est.update_inertial("mast", 0.0, 0.0, G, 3.0)


def test_the_closed_form_model_predicts_the_filters_noise_and_crossover():
    """A still boom over level ground: ranges of 1 cm noise per side at 20 pairs/s, a gyro of white
    noise only. The filter's own estimate scatters as `fusion_model` says, and its settled gain is the
    crossover over the pair rate."""
    from boom_slope.estimation.fusion import RollFusion, fusion_model

    rng = np.random.default_rng(5)
    slope_noise, gyro_noise, sigma = 0.05, 1e-3, math.sqrt(2) * 0.01 / 3.6
    f = RollFusion(slope_noise, gyro_noise, bias_walk=1e-7, initial_bias_sigma=1e-6, stuck_count=10 ** 9,
                   drift_limit=1e9)
    f.start(0.0, 0.0, sigma)
    out = []
    for k in range(1, 200_001):  # ending on an update
        t = k * 0.01
        f.predict(rng.normal(0.0, gyro_noise * 10.0), t)  # 100 Hz: sigma = density * sqrt(rate)
        if k % 5 == 0:
            f.update(rng.normal(0.0, sigma), t, sigma)
            out.append(f.roll)
    model = fusion_model(slope_noise, gyro_noise, sigma, 20.0, 0.0, 100.0, 0.0)
    assert np.std(out[1000:]) == pytest.approx(model.noise_std, rel=0.1)
    gain = (f.p[0][0] + (slope_noise ** 2 + gyro_noise ** 2) * 0.05) / (
        f.p[0][0] + (slope_noise ** 2 + gyro_noise ** 2) * 0.05 + sigma ** 2)  # the next update's gain
    assert -math.log(1.0 - gain) * 20.0 == pytest.approx(model.crossover, rel=0.05)


def test_a_filter_tuned_for_smooth_ground_does_not_call_a_slope_change_a_gyro_fault():
    """A small slope_rate_noise makes the filter lag a real change of the ground's slope (the
    innovations are one-sided while it catches up, as with a biased gyro); a sound gyro over a
    slope change of 0.3 rad in 3 s is not faulted, while the same filter still catches a gyro whose
    roll drifts from the ranges' by more than a bias at the limit and any slope change explain."""
    def ramp(t):  # the ground under the boom tilts 0.3 rad between 10 and 13 s: roll to ground
        return -0.3 * min(max((t - 10.0) / 3.0, 0.0), 1.0)

    def run(bias: float) -> RollEstimator:
        est = RollEstimator(RollEstimatorConfig(slope_rate_noise=0.003))
        rng = np.random.default_rng(1)
        for k in range(4000):  # 40 s; the boom itself is still: the gyro reads its bias and noise
            t = k * 0.01
            r = ramp(t)
            est.update_inertial("boom", bias + rng.normal(0.0, 1e-3), 0.0, G, t)
            if k % 10 == 0:
                est.update("left", 0.8 + Y * math.tan(r) + rng.normal(0, 0.005), t)
            if k % 10 == 5:
                est.update("right", 0.8 - Y * math.tan(r) + rng.normal(0, 0.005), t)
        return est

    sound = run(0.0)
    assert sound.fusion.fault is None, sound.fusion.fault
    assert sound.estimate(40.0).roll_to_ground == pytest.approx(-0.3, abs=0.01)
    faulty = run(0.1)  # twice the bias limit
    assert faulty.fusion.fault is not None and "bias" in faulty.fusion.fault
