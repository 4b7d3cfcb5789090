"""Roll estimator: geometry against ray-plane intersection, gating, dropouts, validity, rates, IMU fusion."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from boom_slope.estimation.roll import (
    PARAMS,
    STATUS_COASTING,
    STATUS_NO_DATA,
    STATUS_OK,
    STATUS_STALE,
    RollEstimator,
    RollEstimatorConfig,
    validate,
)
from boom_slope.params import defaults

CFG = RollEstimatorConfig()


def beam_length_to_plane(y: float, height: float, boom_roll: float, slope: float) -> float:
    """Independent geometry: a sensor at boom-frame (0, y, 0), boom centre `height` above the origin of
    the ground plane z = y tan(slope), boom rolled by `boom_roll` about x; the beam points along the
    boom's -z. Returns the distance along the beam to the plane (solved numerically, not in closed
    form, so that it checks the estimator's formula rather than repeating it)."""
    c, s = math.cos(boom_roll), math.sin(boom_roll)
    origin = np.array([y * c, height + y * s])  # (y_world, z_world)
    direction = np.array([s, -c])
    normal = np.array([-math.tan(slope), 1.0])
    return float(-(normal @ origin) / (normal @ direction))


def feed_pairs(est, left, right, rate=10.0, t0=0.0, skew=0.0):
    t = t0
    for hl, hr in zip(left, right):
        if hl is not None:
            est.update("left", hl, t)
        if hr is not None:
            est.update("right", hr, t + skew)
        t += 1.0 / rate
    return t - 1.0 / rate + skew


@settings(max_examples=300, deadline=None)
@given(boom_roll=st.floats(-0.3, 0.3), slope=st.floats(-0.25, 0.25), height=st.floats(0.6, 2.0),
       y_left=st.floats(0.5, 15.0), y_right=st.floats(-15.0, -0.5))
def test_roll_to_ground_is_the_boom_roll_relative_to_a_sloped_field(boom_roll, slope, height, y_left, y_right):
    cfg = RollEstimatorConfig(y_left=y_left, y_right=y_right)
    est = RollEstimator(cfg)
    hl = beam_length_to_plane(y_left, height, boom_roll, slope)
    hr = beam_length_to_plane(y_right, height, boom_roll, slope)
    for k in range(3):
        est.update("left", hl, 0.1 * k)
        est.update("right", hr, 0.1 * k)
        est.update_imu(boom_roll, 0.1 * k)
    e = est.estimate(0.2)
    assert e.valid and e.status == STATUS_OK
    assert e.roll_to_ground == pytest.approx(boom_roll - slope, abs=1e-9)
    assert e.imu_fused and e.field_slope == pytest.approx(slope, abs=1e-9)
    assert e.height_difference == pytest.approx(hl - hr) and e.height_mean == pytest.approx((hl + hr) / 2)


@given(st.floats(0.4, 3.0), st.lists(st.floats(-0.05, 0.05), min_size=3, max_size=40))
def test_symmetric_sensors_give_zero_roll(start, steps):
    heights = list(start + np.cumsum(steps))  # rolling ground under both sensors alike
    est = RollEstimator()
    t = feed_pairs(est, heights, heights)
    e = est.estimate(t)
    assert e.valid
    assert e.roll_to_ground == 0.0 and e.height_difference == 0.0 and e.roll_to_ground_rate == 0.0


def test_offsets_are_added_to_the_ranges():
    est = RollEstimator(RollEstimatorConfig(offset_left=0.05, offset_right=-0.05))
    t = feed_pairs(est, [0.70] * 3, [0.80] * 3)
    assert est.estimate(t).roll_to_ground == pytest.approx(0.0, abs=1e-12)


def test_no_data_until_both_sides_and_two_pairs():
    est = RollEstimator()
    assert est.estimate(0.0).status == STATUS_NO_DATA
    est.update("left", 0.8, 0.0)
    est.update("left", 0.8, 0.1)
    e = est.estimate(0.1)
    assert not e.valid and e.status == STATUS_NO_DATA and math.isnan(e.roll_to_ground)
    est.update("right", 0.8, 0.1)
    assert est.estimate(0.1).status == STATUS_NO_DATA  # one pair: no rate yet
    est.update("left", 0.8, 0.2)
    assert est.estimate(0.2).valid


def test_timeout_makes_the_estimate_stale_and_nan():
    est = RollEstimator(RollEstimatorConfig(timeout=0.5))
    t = feed_pairs(est, [0.8] * 5, [0.7] * 5)
    assert est.estimate(t + 0.5).valid
    e = est.estimate(t + 0.51)
    assert not e.valid and e.status == STATUS_STALE
    assert math.isnan(e.roll_to_ground) and math.isnan(e.roll_to_ground_rate)
    assert e.height_left == pytest.approx(0.8)  # the last measurement is still reported, with its age


def test_rep117_codes_are_dropouts_and_coast():
    est = RollEstimator()
    t = feed_pairs(est, [0.8] * 5, [0.7] * 5)
    for code in (math.inf, -math.inf, math.nan):
        t += 0.1
        est.update("left", code, t)
        est.update("right", 0.7, t)
        e = est.estimate(t)
        assert e.valid and e.status == STATUS_COASTING
        assert e.height_left == pytest.approx(0.8)
    c = est.counters()["left"]
    assert (c["no_echo"], c["too_close"], c["invalid"]) == (1, 1, 1)


def test_too_close_with_the_sensors_min_range_is_an_upper_bound_that_keeps_steering():
    """A tip sinking below the sensor's minimum range: without min_range the side goes stale (the
    controller would HOLD with the tip on the soil); with it the estimate stays valid at the bound,
    and roll_to_ground says which way to lift."""
    cfg = RollEstimatorConfig(timeout=0.5)
    baseline = cfg.y_left - cfg.y_right
    descent = [0.60 - 0.05 * i for i in range(7)]  # left tip down to 0.30 m at 0.5 m/s
    for min_range, expect_valid in ((None, False), (0.3, True)):
        est = RollEstimator(cfg)
        t = feed_pairs(est, descent, [0.8] * len(descent))
        for _ in range(10):  # 1 s of too-close answers from the left sensor
            t += 0.1
            est.update("left", -math.inf, t, min_range)
            est.update("right", 0.8, t)
        e = est.estimate(t)
        assert est.counters()["left"]["too_close"] == 10
        assert e.valid is expect_valid, (min_range, e.status)
        if expect_valid:
            assert e.status == STATUS_OK
            assert e.height_left == pytest.approx(0.3)
            # left tip down: negative roll to ground, at most what the bound says
            assert e.roll_to_ground == pytest.approx(math.atan2(0.3 - 0.8, baseline))


def _tips_and_centre(left, right, min_range=0.3):
    """Tips at +-10 m and a centre sensor (y = 0) at 0.5 m, 10 Hz, the tips' true ranges `left` and
    `right` (lists), each answered -Inf below `min_range` as a real sensor does. Returns the
    estimator and its estimate after the last sample."""
    cfg = RollEstimatorConfig(y_left=10.0, y_right=-10.0, half_width=10.5, mount_z=0.0, timeout=0.5,
                              inner_sensors=(("centre", 0.0),))
    est = RollEstimator(cfg)
    for k, sample in enumerate(zip(left, [0.5] * len(left), right)):
        for j, (sid, h) in enumerate(zip(("left", "centre", "right"), sample)):
            est.update(sid, -math.inf if h < min_range else h, 0.1 * k + 0.002 * j, min_range)
    return est, est.estimate(0.1 * (len(left) - 1) + 0.005)


def test_with_three_sensors_a_too_close_tip_bounds_the_line_instead_of_bending_it():
    """The right tip sinks inside its sensor's 0.3 m minimum range while the centre and the left
    sensor still measure the ground line: the too-close answers (at min_range, an upper bound) are
    left out, so the roll to ground and the tips are those of the true line. Taken as a point at 0.3 m
    the right tip would have bent the line to (0.8 - 0.3) / 20 = 0.025 against the true 0.03."""
    slope = 0.03  # the right tip's sensor down to 0.5 - 0.3 = 0.2 m: inside its minimum range
    ramp = [slope * k / 20 for k in range(21)] + [slope] * 10
    est, e = _tips_and_centre([0.5 + 10.0 * b for b in ramp], [0.5 - 10.0 * b for b in ramp])
    assert est.counters()["right"]["too_close"] >= 10 and est.sides["right"].last_accepted
    assert e.valid and e.status == STATUS_OK and e.height_right == pytest.approx(0.3)
    assert e.roll_to_ground == pytest.approx(math.atan(slope), abs=1e-12)
    assert e.sensor_used == (True, True, False)
    # the tips over the fitted line: the right one 0.5 - 10.5 x 0.03 = 0.185 m up, below the bound
    assert e.tip_height_right == pytest.approx(0.5 - 10.5 * slope, abs=1e-12)
    assert e.tip_height_left == pytest.approx(0.5 + 10.5 * slope, abs=1e-12)
    # with the outer two alone the bound is all there is of the right side: the line goes through it
    two = RollEstimator(RollEstimatorConfig(y_left=10.0, y_right=-10.0, timeout=0.5))
    for k, b in enumerate(ramp):
        two.update("left", 0.5 + 10.0 * b, 0.1 * k, 0.3)
        two.update("right", 0.5 - 10.0 * b if b <= 0.02 else -math.inf, 0.1 * k + 0.002, 0.3)
    assert math.tan(two.estimate(0.1 * k + 0.005).roll_to_ground) == pytest.approx((0.8 - 0.3) / 20.0, abs=1e-9)


def test_a_bound_the_line_of_the_others_breaks_is_a_point_of_the_line_and_steps_nothing():
    """Where the line of the measured sensors runs above a too-close sensor's bound (the others say it
    should read beyond min_range, it says nearer: a ridge under it), the bound is a point of the line.
    Swept 1 mm at a time through 7 cm the slope moves continuously: at the switch the bound lies on the
    others' line, so taking it in moves nothing; beyond, each mm moves the slope by the bound's
    least-squares pull on it (1/3 of the others' change of slope for these three sensors)."""
    from boom_slope.estimation.roll import ground_fit

    cfg = RollEstimatorConfig()
    approach = [0.5 - 0.02 * k for k in range(10)] + [0.31]  # the right sensor's last ranges before -Inf
    slopes, used, others = [], [], []
    for k in range(71):  # the line of the left and the centre sensor at y = -10: 0.28 ... 0.35 m
        right_line = 0.28 + 0.001 * k
        left = [0.5 + (0.5 - right_line)] * (len(approach) + 1)
        est, e = _tips_and_centre(left, [*approach, 0.0])
        assert e.valid and est.sides["right"].bound and e.height_right == pytest.approx(0.3)
        slopes.append(math.tan(e.roll_to_ground))
        used.append(e.sensor_used[2])
        others.append((0.5 - right_line) / 10.0)
    assert used[:20] == [False] * 20 and all(used[21:])  # 0.300 m itself: on the bound, either way
    assert slopes[:21] == pytest.approx(others[:21], abs=1e-12)  # a bound the line keeps: left out
    points = {"left": (10.0, 0.65), "centre": (0.0, 0.5), "right": (-10.0, 0.3)}  # the line 0.05 above
    assert slopes[-1] == pytest.approx(ground_fit(points, cfg.gate_min_deviation)[0], abs=1e-12)
    # least squares through (10, h_left), (0, 0.5), (-10, 0.3): slope (h_left - 0.3) / 20, so each
    # mm of h_left moves it 0.05 / m, against 0.1 / m of the others' line
    assert np.max(np.abs(np.diff(slopes))) <= 1e-4 + 1e-12
    assert np.max(np.abs(np.abs(np.diff(slopes)[21:]) - 0.5e-4)) <= 1e-12


def test_too_close_far_from_the_track_goes_through_the_gate():
    """A false too-close (an echo off a leaf) from a boom 1 m up is an outlier like any other."""
    est = RollEstimator()
    t = feed_pairs(est, [1.0] * 5, [1.0] * 5)
    t += 0.1
    assert not est.update("left", -math.inf, t, 0.3)
    assert est.counters()["left"]["rejected"] == 1
    assert est.estimate(t).height_left == pytest.approx(1.0)


def test_skewed_pairs_coast():
    est = RollEstimator(RollEstimatorConfig(max_pair_age=0.05))
    t = feed_pairs(est, [0.8] * 5, [0.7] * 5, skew=0.06)
    assert est.estimate(t).status == STATUS_COASTING
    est2 = RollEstimator(RollEstimatorConfig(max_pair_age=0.05))
    t = feed_pairs(est2, [0.8] * 5, [0.7] * 5, skew=0.04)
    assert est2.estimate(t).status == STATUS_OK


def test_out_of_order_samples_are_ignored():
    est = RollEstimator()
    feed_pairs(est, [0.8] * 5, [0.7] * 5)
    assert not est.update("left", 0.81, 0.05)
    assert est.counters()["left"]["out_of_order"] == 1


def test_a_real_step_in_the_ground_is_followed_after_relock_count_samples():
    cfg = RollEstimatorConfig(gate_window=5, max_step=0.15, relock_count=3)
    est = RollEstimator(cfg)
    t = feed_pairs(est, [0.80] * 6, [0.80] * 6)
    accepted = []
    for _ in range(6):
        t += 0.1
        accepted.append(est.update("left", 1.30, t))  # a 0.5 m drop into a ditch
        est.update("right", 0.80, t)
        assert est.estimate(t).valid  # coasting on the old value meanwhile, never invalid
    assert accepted == [False, False, True, True, True, True]
    assert est.estimate(t).height_left == pytest.approx(1.30)
    assert est.counters()["left"]["relocks"] == 1


def test_garbage_that_lies_on_no_line_never_relocks():
    est = RollEstimator(RollEstimatorConfig(relock_count=3, timeout=10.0))
    t = feed_pairs(est, [0.80] * 6, [0.80] * 6)
    for value in [1.5, 2.4, 1.2, 2.9, 1.6, 2.2, 1.1, 2.7]:
        t += 0.1
        assert not est.update("left", value, t)
    assert est.counters()["left"]["relocks"] == 0


def test_a_swinging_boom_is_not_mistaken_for_outliers():
    """A boom swinging at 0.5 Hz with 0.2 m at the sensor (about 2 m/s^2, the tracker's assumption)
    moves up to 0.13 m between 10 Hz samples. With every sample arriving none is rejected; with 30 %
    lost, a sample is rejected only at least 0.3 s after the last accepted one (two lost), and the
    side relocks within `relock_count` samples, so the estimate never goes invalid for it."""
    cfg = RollEstimatorConfig()
    for drop in (0.0, 0.3):
        est = RollEstimator(cfg)
        rng = np.random.default_rng(7)
        last_accepted = None
        run_of_rejections = 0
        for k in range(600):
            t = 0.1 * k
            h = 0.9 + 0.2 * math.sin(2 * math.pi * 0.5 * t)
            if k > 5 and rng.random() < drop:
                continue
            accepted = est.update("left", h, t)
            est.update("right", 0.9, t)
            if not accepted:
                assert drop > 0 and t - last_accepted >= 0.3 - 1e-9
                run_of_rejections += 1
                assert run_of_rejections < cfg.relock_count
            else:
                run_of_rejections = 0
                last_accepted = t
        if drop == 0.0:
            assert est.counters()["left"]["rejected"] == 0


# -- the single-outlier bound -------------------------------------------------------------------

def run(est_cfg, left, right, times):
    est = RollEstimator(est_cfg)
    out = []
    for t, hl, hr in zip(times, left, right):
        est.update("left", hl, t)
        est.update("right", hr, t)
        out.append(est.estimate(t))
    return out


@settings(max_examples=400, deadline=None)
@given(index=st.integers(5, 59), value=st.floats(-20.0, 20.0), side=st.sampled_from(["left", "right"]),
       seed=st.integers(0, 2**32 - 1), noise=st.floats(0.0, 0.01))
def test_a_single_outlier_moves_roll_by_at_most_the_stated_bound(index, value, side, seed, noise):
    """Stated bound (estimation/roll.py): |d roll| <= (max_step + spread) / (y_left - y_right), where
    spread is the range of the clean samples over any median window plus one."""
    cfg = CFG
    rng = np.random.default_rng(seed)
    times = 0.1 * np.arange(64)
    left = 0.8 + 0.05 * np.sin(0.9 * times) + rng.normal(0, noise, times.size)
    right = 0.8 + 0.05 * np.sin(0.6 * times + 1.0) + rng.normal(0, noise, times.size)
    clean = run(cfg, left, right, times)
    corrupted_left, corrupted_right = left.copy(), right.copy()
    (corrupted_left if side == "left" else corrupted_right)[index] = value
    dirty = run(cfg, corrupted_left, corrupted_right, times)
    series = left if side == "left" else right
    n = cfg.gate_window + 1
    spread = max(np.ptp(series[k:k + n]) for k in range(series.size - n + 1))
    bound = (cfg.max_step + spread) / cfg.baseline
    for a, b in zip(clean, dirty):
        assert a.valid == b.valid
        if a.valid:
            assert abs(a.roll_to_ground - b.roll_to_ground) <= bound + 1e-12


def test_an_outlier_just_inside_the_gate_is_accepted_and_bounded():
    """The bound above is not vacuous: an outlier 2.5 cm off on smooth ground passes the gate and moves
    the roll by its size over the baseline, no more."""
    times = 0.1 * np.arange(40)
    left = np.full(times.size, 0.8)
    right = np.full(times.size, 0.8)
    dirty_left = left.copy()
    dirty_left[20] += 0.025
    clean, dirty = run(CFG, left, right, times), run(CFG, dirty_left, right, times)
    shift = max(abs(a.roll_to_ground - b.roll_to_ground) for a, b in zip(clean, dirty) if a.valid)
    assert shift == pytest.approx(math.atan2(0.025, CFG.baseline), rel=1e-9)
    assert shift <= CFG.max_step / CFG.baseline


# -- dropouts ------------------------------------------------------------------------------------

@settings(max_examples=300, deadline=None)
@given(st.lists(st.booleans(), min_size=20, max_size=200), st.lists(st.booleans(), min_size=20, max_size=200))
def test_validity_is_exactly_the_timeout_on_each_sides_gaps(left_drops, right_drops):
    """At any instant the estimate is valid iff both sides had an accepted sample within `timeout`."""
    cfg = RollEstimatorConfig(timeout=0.35)
    est = RollEstimator(cfg)
    n = min(len(left_drops), len(right_drops))
    last = {"left": None, "right": None}
    pairs = 0
    for k in range(n):
        t = 0.1 * k
        for side, drops in (("left", left_drops), ("right", right_drops)):
            if k < 3 or not drops[k]:  # the first samples always arrive, to get going
                est.update(side, 0.8 if side == "left" else 0.7, t)
                last[side] = t
        pairs += 1
        if k == 0:
            continue  # one pair: no rate yet (NO_DATA), tested elsewhere
        for probe in (t, t + 0.05):
            e = est.estimate(probe)
            fresh = all(probe - last[s] <= cfg.timeout for s in last)
            assert e.valid == fresh
            if e.valid:
                assert e.roll_to_ground == pytest.approx(math.atan2(0.1, cfg.baseline))


def test_thirty_percent_random_dropouts_keep_it_valid():
    """30 % independent dropouts on each side, 10 Hz sensors, 60 s over rolling ground: the estimate is
    valid at every instant except right after a run of 5 or more lost samples on a side (longer than
    the 0.5 s timeout), which at 30 % happens about once a minute; and it stays accurate."""
    cfg = RollEstimatorConfig()
    est = RollEstimator(cfg)
    rng = np.random.default_rng(20030613)
    times = 0.1 * np.arange(600)
    roll_true = 0.05 * np.sin(2 * np.pi * times / 8.0)
    lost = rng.random((2, times.size)) < 0.3
    run_length = np.zeros((2,), dtype=int)
    valid = 0
    unexplained = 0
    errors = []
    for k, t in enumerate(times):
        hl = 0.8 + cfg.baseline * math.tan(roll_true[k])
        for i, (side, h) in enumerate((("left", hl), ("right", 0.8))):
            if lost[i, k]:
                run_length[i] += 1
            else:
                run_length[i] = 0
                est.update(side, h, t)
        e = est.estimate(t)
        if e.valid:
            valid += 1
            errors.append(abs(e.roll_to_ground - roll_true[k]))
        elif k > 2 and run_length.max() < 5:
            unexplained += 1
    assert unexplained == 0
    assert valid / times.size > 0.98
    # Coasting on a value at most `timeout` old: the error is at most the roll's change over that time.
    assert max(errors) <= 0.05 * 2 * np.pi / 8.0 * cfg.timeout + 1e-9


# -- rates ---------------------------------------------------------------------------------------

def test_height_rate_of_a_ramp_is_exact_and_roll_rate_matches_its_derivative():
    est = RollEstimator(RollEstimatorConfig(rate_window=0.3))
    times = 0.05 * np.arange(40)
    v, w = 0.2, 0.01  # mean height rises at 0.2 m/s; the difference opens at 0.01 m/s
    for t in times:
        est.update("left", 0.8 + v * t + w * t / 2, t)
        est.update("right", 0.8 + v * t - w * t / 2, t)
    e = est.estimate(times[-1])
    assert e.height_rate == pytest.approx(v, rel=1e-9)
    diff = w * times[-1]
    expected = w / cfg_baseline() / (1 + (diff / cfg_baseline()) ** 2)
    assert e.roll_to_ground_rate == pytest.approx(expected, rel=1e-3)


def cfg_baseline() -> float:
    return CFG.baseline


# -- IMU and configuration -------------------------------------------------------------------------

def test_imu_is_fused_only_while_fresh():
    est = RollEstimator(RollEstimatorConfig(imu_timeout=0.2))
    t = feed_pairs(est, [0.8] * 4, [0.7] * 4)
    est.update_imu(0.1, t)
    assert est.estimate(t + 0.1).imu_fused
    e = est.estimate(t + 0.3)
    assert not e.imu_fused and math.isnan(e.boom_roll) and math.isnan(e.field_slope)


def test_bad_configuration_is_refused_with_the_reason():
    with pytest.raises(ValueError, match="REP 103"):
        RollEstimatorConfig(y_left=-1.0, y_right=1.0)
    with pytest.raises(ValueError, match="max_pair_age"):
        RollEstimatorConfig(max_pair_age=1.0, timeout=0.5)
    values = defaults(PARAMS)
    assert validate(values) is None
    assert "REP 103" in validate({**values, "sensors.left_y": -2.0})
    with pytest.raises(ValueError, match="side"):
        RollEstimator().update("middle", 0.8, 0.0)


def test_tip_heights_are_the_ground_line_at_the_tips_plus_their_height_over_the_sensors():
    from boom_slope.estimation.roll import RollEstimator, RollEstimatorConfig

    cfg = RollEstimatorConfig(y_left=1.5, y_right=-1.7, half_width=2.5, mount_z=-0.08)
    est = RollEstimator(cfg)
    for k in range(6):
        t = 0.1 * k
        est.update("left", 0.62, t)
        est.update("right", 0.94, t + 0.01)
    e = est.estimate(0.6)
    # independent: the line through (1.5, 0.62) and (-1.7, 0.94), evaluated at +-2.5, tips 0.08 m up
    line = np.polyfit([1.5, -1.7], [0.62, 0.94], 1)
    assert e.tip_height_left == pytest.approx(np.polyval(line, 2.5) + 0.08, abs=1e-12)
    assert e.tip_height_right == pytest.approx(np.polyval(line, -2.5) + 0.08, abs=1e-12)
    assert e.tip_height_left < e.height_left < e.height_right < e.tip_height_right


@pytest.mark.parametrize("mode", ["crop", "soil", "hybrid"])
def test_echo_modes_follow_the_canopy_the_soil_or_a_blend(mode):
    """A first-echo sensor over a sparse crop: 60 % of the pings return from the canopy top (0.25 m
    above the ground, 2 cm rough), the rest from the ground. CROP follows the canopy, SOIL the ground,
    HYBRID half-way; the roll to ground is the ground's in every mode."""
    from boom_slope.estimation.roll import RollEstimator, RollEstimatorConfig

    rng = np.random.default_rng(11)
    est = RollEstimator(RollEstimatorConfig(echo_mode=mode, soil_share=0.5))
    ground = {"left": 0.9, "right": 0.7}
    heights = []
    for k in range(600):  # 30 s at 20 Hz per side
        t = 0.05 * k
        for side in ("left", "right"):
            canopy = rng.random() < 0.6
            value = ground[side] - (0.25 + rng.normal(0.0, 0.02) if canopy else 0.0) + rng.normal(0.0, 0.003)
            est.update(side, value, t + (0.01 if side == "right" else 0.0))
        e = est.estimate(t + 0.01)
        if t > 5.0:
            heights.append((e.height_left, e.height_right, e.roll_to_ground))
    h = np.array(heights)
    expected = {"crop": 0.25, "soil": 0.0, "hybrid": 0.125}[mode]  # how far above the ground it follows
    assert np.median(ground["left"] - h[:, 0]) == pytest.approx(expected, abs=0.04)
    assert np.median(ground["right"] - h[:, 1]) == pytest.approx(expected, abs=0.04)
    assert np.median(h[:, 2]) == pytest.approx(math.atan2(0.2, 3.6), abs=0.01)


def test_an_unknown_echo_mode_is_refused():
    from boom_slope.estimation.roll import validate

    assert "echo_mode" in validate({"echo_mode": "canopy"})


def test_the_ground_fit_drops_a_false_echo_and_keeps_the_line():
    from boom_slope.estimation.roll import ground_fit

    ys = [6.0, 3.0, 0.0, -3.0, -6.0]
    points = {f"s{i}": (y, 0.8 + 0.05 * y) for i, y in enumerate(ys)}
    points["s1"] = (3.0, 0.8 + 0.05 * 3.0 - 0.35)  # a false echo from a weed, 0.35 m short
    slope, used, residual = ground_fit(points, 0.03)
    assert used == {"s0": True, "s1": False, "s2": True, "s3": True, "s4": True}
    assert slope == pytest.approx(0.05, abs=1e-12) and residual == pytest.approx(0.0, abs=1e-12)
    noisy = {k: (y, h + d) for (k, (y, h)), d in zip(points.items(), [0.004, 0.0, -0.003, 0.002, -0.001])}
    del noisy["s1"]
    expected = np.polyfit([p[0] for p in noisy.values()], [p[1] for p in noisy.values()], 1)[0]
    assert ground_fit(noisy, 0.03)[0] == pytest.approx(expected, abs=1e-12)


def test_the_ground_fit_fades_a_sensor_out_of_the_line_without_a_step():
    """A sensor whose residual grows through the tolerance (a crop's texture does that all the time)
    leaves the line continuously: the slope never moves by more than a few times that sensor's own
    least-squares influence per millimetre, where a hard rejection would jump by its influence times
    the whole tolerance; past twice the tolerance the line is the others' exactly."""
    from boom_slope.estimation.roll import ground_fit, ground_fit_weights, outlier_weight

    ys = [6.0, 3.0, 0.0, -3.0, -6.0]
    base = {f"s{i}": (y, 0.8 + 0.05 * y + d) for i, (y, d) in enumerate(zip(ys, [0.004, 0.0, -0.003, 0.002, -0.001]))}
    others = {k: v for k, v in base.items() if k != "s1"}
    others_slope = np.polyfit([p[0] for p in others.values()], [p[1] for p in others.values()], 1)[0]
    influence = (3.0 - np.mean(ys)) / sum((y - np.mean(ys)) ** 2 for y in ys)  # d slope / d h_s1, all in
    step = 0.001
    slopes, weights = [], []
    for k in range(301):  # s1 from on the line to 0.3 m above it, 1 mm at a time
        points = dict(base, s1=(3.0, base["s1"][1] + k * step))
        slope, w, _ = ground_fit_weights(points, 0.03)
        slopes.append(slope)
        weights.append(w["s1"])
        assert ground_fit(points, 0.03)[0] == slope
    jumps = np.abs(np.diff(slopes))
    assert weights[0] == 1.0 and weights[-1] == 0.0 and 0.0 < min(w for w in weights if w > 0.0)
    assert any(0.0 < w < 1.0 for w in weights)  # it fades: weights between 0 and 1 on the way out
    assert np.max(jumps) <= 5.0 * influence * step, (np.max(jumps), influence * step)
    assert slopes[-1] == pytest.approx(others_slope, abs=1e-12)
    assert [outlier_weight(r) for r in (0.0, 1.0, 1.5, 2.0, 3.0)] == [1.0, 1.0, pytest.approx(0.5625), 0.0, 0.0]
    # a prior weight scales a point's part in the line: halving one is its weighted least squares
    half = ground_fit_weights(base, 0.03, prior={"s1": 0.5})
    w = np.array([0.5 if k == "s1" else 1.0 for k in base])
    expected = np.polyfit([p[0] for p in base.values()], [p[1] for p in base.values()], 1, w=np.sqrt(w))[0]
    assert half[0] == pytest.approx(expected, abs=1e-12) and half[1]["s1"] == 0.5


def _five_sensor_run(dropout_probability, seed=3):
    from boom_slope.estimation.roll import RollEstimator, RollEstimatorConfig

    inner = (("mid_left", 3.0), ("centre", 0.0), ("mid_right", -3.0))
    est = RollEstimator(RollEstimatorConfig(y_left=6.0, y_right=-6.0, half_width=7.5, inner_sensors=inner))
    ys = {"left": 6.0, "mid_left": 3.0, "centre": 0.0, "mid_right": -3.0, "right": -6.0}
    rng = np.random.default_rng(seed)
    rolls = []
    for k in range(3000):  # 30 s; each sensor at 10 Hz, staggered by 2 ms
        t = 0.01 * k
        if k % 10 == 0:
            for j, (sid, y) in enumerate(ys.items()):
                value = 0.8 + y * math.tan(0.03) + rng.normal(0.0, 0.003)
                if sid == "mid_left" and rng.random() < dropout_probability:
                    value = math.inf  # no echo
                est.update(sid, value, t + 0.002 * j)
        e = est.estimate(t + 0.009)
        if t > 2.0:
            rolls.append(e.roll_to_ground)
    return np.array(rolls), est.estimate(30.0)


def test_five_sensors_with_dropouts_on_one_make_no_step_larger_than_the_noise():
    clean, last = _five_sensor_run(0.0)
    dropping, _ = _five_sensor_run(0.2)
    assert last.sensor_ids == ("left", "mid_left", "centre", "mid_right", "right")
    assert all(last.sensor_used) and last.sensor_y == (6.0, 3.0, 0.0, -3.0, -6.0)
    assert np.median(clean) == pytest.approx(0.03, abs=1e-3)
    noise = np.std(clean)
    # the noise's own steps (each new range moves the fit) are the yardstick: a dropout adds none
    # bigger (the fit loses a point, not its line)
    assert np.max(np.abs(np.diff(dropping))) <= 1.05 * np.max(np.abs(np.diff(clean)))
    assert np.max(np.abs(np.diff(dropping))) <= 5.0 * noise
    assert np.std(dropping) <= 1.3 * noise
    # more sensors, less noise than the outer two alone
    from boom_slope.estimation.roll import RollEstimator, RollEstimatorConfig

    two = RollEstimator(RollEstimatorConfig(y_left=6.0, y_right=-6.0))
    rng = np.random.default_rng(3)
    rolls = []
    for k in range(300):
        t = 0.1 * k
        two.update("left", 0.8 + 6.0 * math.tan(0.03) + rng.normal(0, 0.003), t)
        two.update("right", 0.8 - 6.0 * math.tan(0.03) + rng.normal(0, 0.003), t + 0.008)
        rolls.append(two.estimate(t + 0.009).roll_to_ground)
    assert noise < np.std(rolls[20:])


def test_height_sensors_must_be_left_to_right_and_at_most_six():
    from boom_slope.estimation.roll import RollEstimatorConfig

    with pytest.raises(ValueError, match="left to right"):
        RollEstimatorConfig(y_left=6.0, y_right=-6.0, inner_sensors=(("a", -1.0), ("b", 1.0)))
    with pytest.raises(ValueError, match="at most 6"):
        RollEstimatorConfig(y_left=6.0, y_right=-6.0, inner_sensors=tuple((f"s{i}", 4.0 - i) for i in range(5)))


def test_the_inner_sensors_parameter_gives_the_config_its_sensors_or_says_what_is_wrong():
    from boom_slope.estimation.roll import PARAMS, RollEstimatorConfig, parse_inner_sensors, validate
    from boom_slope.params import defaults

    assert parse_inner_sensors("") == ()
    assert parse_inner_sensors("a:0.9, centre:0 b:-0.9") == (("a", 0.9), ("centre", 0.0), ("b", -0.9))
    values = defaults(PARAMS) | {"sensors.inner": "centre:0.0"}
    config = RollEstimatorConfig.from_params(values)
    assert config.inner_sensors == (("centre", 0.0),) and config.y_left == 1.8
    spec = next(p for p in PARAMS if p.name == "sensors.inner")
    assert "is not 'id:y'" in spec.check("centre=0.0")
    assert "not a number" in spec.check("centre:x")
    assert "lower-case name token" in spec.check("Centre:0.0")
    assert spec.check("a:0.5 b:-0.5") is None
    # the geometry is checked with the outer two: inside them, left to right
    assert "left to right" in validate(defaults(PARAMS) | {"sensors.inner": "b:-0.5 a:0.5"})
    assert "left to right" in validate(defaults(PARAMS) | {"sensors.inner": "far:2.5"})


def test_a_silent_inner_sensor_is_named_and_left_out_while_the_outer_pair_carries_on():
    """The centre sensor of three goes quiet (its driver killed): after `timeout` it is named silent
    with its age and left out of the fit, and the estimate stays valid on the tips' line; a silent
    outer sensor is named too, and makes the estimate stale."""
    cfg = RollEstimatorConfig(y_left=10.0, y_right=-10.0, half_width=10.0, timeout=0.5,
                              inner_sensors=(("centre", 0.0),))
    est = RollEstimator(cfg)
    assert est.silent_sensors(0.0) == {"left": math.inf, "centre": math.inf, "right": math.inf}
    t = 0.0
    for k in range(20):  # a line of slope 0.02 under the boom: 0.7, 0.5, 0.3 m
        t = 0.1 * k
        for sid, y in (("left", 10.0), ("centre", 0.0), ("right", -10.0)):
            est.update(sid, 0.5 + 0.02 * y, t)
    assert est.silent_sensors(t + 0.4) == {}
    last_centre = t
    for k in range(20, 30):  # the centre sends nothing more; its last height was 0.5 m
        t = 0.1 * k
        est.update("left", 0.7, t)
        est.update("right", 0.3, t)
    e = est.estimate(t)
    assert est.silent_sensors(t) == {"centre": pytest.approx(t - last_centre)}
    assert e.valid and e.sensor_used == (True, False, True)
    assert e.roll_to_ground == pytest.approx(math.atan(0.02), abs=1e-12)
    # now the left one stops too: stale, and named
    later = t + 0.6
    assert set(est.silent_sensors(later)) == {"left", "centre", "right"}
    assert not est.estimate(later).valid
    assert set(est.silent_sensors(t + 0.3)) == {"centre"}


def test_the_frame_imus_lever_arm_comes_from_the_presets_geometry_and_refuses_a_bad_mount():
    """The estimator reads the frame IMU's lever about the frame's roll axis from the same shared
    `machine.frame_height` and `imu.frame_mount` the simulator's IMU is placed by: lab_cable's IMU at
    its pivot 1.5 m above the ground; a roll axis raised 0.3 m shortens it; switched off it is none;
    a mount that is not [y, z] is refused, naming what is wrong."""
    from dataclasses import replace

    from boom_slope.estimation.roll import PARAMS, RollEstimatorConfig
    from boom_slope.sim.compose import estimator_values, load_machine

    values = estimator_values(load_machine("lab_cable"))
    assert values["machine.frame_height"] == 1.5 and list(values["imu.frame_mount"]) == [0.0, 0.0]
    config = RollEstimatorConfig.from_params(values)
    assert config.frame_imu_lever == (0.0, 1.5)
    assert replace(config, frame_roll_axis_height=0.3, frame_imu_mount=(0.2, 0.1)).frame_imu_lever == \
        pytest.approx((0.2, 1.3))
    assert replace(config, frame_imu_lever_arm=False).frame_imu_lever == (0.0, 0.0)
    spec = next(s for s in PARAMS if s.name == "imu.frame_mount")
    assert "is not [y, z] in metres" in spec.check([0.0, 0.1, 0.2])
    assert "is not [y, z] in metres" in spec.check([0.0, float("nan")])
    assert spec.check([0.1, -0.2]) is None
