"""Simulated IMUs: the accelerometer's physics against scipy's rotations and finite differences, the
error model's statistics, and the samples in the closed loop against the run's ground truth."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from boom_slope.params import ParameterError
from boom_slope.sim.compose import load_machine, make_sensors, run_variant
from boom_slope.sim.imu import GRAVITY, ImuSpec, SimulatedImu, frame_point_acceleration, specific_force
from boom_slope.sim.scenario import load_scenario, scenario_from_mapping


@given(roll=st.floats(-1.5, 1.5), ay=st.floats(-5, 5), az=st.floats(-5, 5))
def test_specific_force_is_acceleration_minus_gravity_in_body_axes(roll, ay, az):
    world = np.array([0.0, ay, az + GRAVITY])  # a - g, g = (0, 0, -9.81) in the world (z up)
    body = Rotation.from_euler("x", roll).inv().apply(world)
    f_y, f_z = specific_force(ay, az, roll)
    assert f_y == pytest.approx(body[1], abs=1e-9) and f_z == pytest.approx(body[2], abs=1e-9)


def test_frame_point_acceleration_is_the_second_derivative_of_its_position():
    mount = (0.3, 0.5)
    h = 1e-4

    def position(t):  # a pivot moving on a parabola, the frame rolling sinusoidally
        roll = 0.2 * math.sin(3.0 * t)
        s, c = math.sin(roll), math.cos(roll)
        return np.array([0.5 * 1.2 * t * t + c * mount[0] - s * mount[1], -0.4 * t * t + s * mount[0] + c * mount[1]])

    t = 0.7
    numeric = (position(t + h) - 2 * position(t) + position(t - h)) / h ** 2
    roll, rate, acc = 0.2 * math.sin(3 * t), 0.6 * math.cos(3 * t), -1.8 * math.sin(3 * t)
    assert frame_point_acceleration(1.2, -0.8, roll, rate, acc, mount) == pytest.approx(tuple(numeric), abs=1e-4)


def test_error_model_has_the_stated_statistics_and_is_seeded():
    spec = ImuSpec(frame=True, rate=200.0, gyro_noise_density=1e-3, gyro_bias_instability=2e-3, gyro_bias_time=1.0,
                   gyro_initial_bias=0.0, accel_noise_density=1e-2, accel_bias=0.0)
    n, h = 200_000, 0.005
    imu = SimulatedImu(spec, "frame", n, h, np.random.default_rng(3))
    assert len(imu.steps) == n + 1  # one sample a plant step at 200 Hz on a 200 Hz plant
    noise = np.array(imu.gyro_noise)
    assert np.std(noise) == pytest.approx(1e-3 * math.sqrt(200.0), rel=0.02)
    bias = np.array(imu.gyro_bias)
    assert np.std(bias) == pytest.approx(2e-3, rel=0.15)  # 1000 correlation times: a fair sample
    lag = 200  # 1 s = one correlation time: autocorrelation exp(-1)
    rho = np.corrcoef(bias[:-lag], bias[lag:])[0, 1]
    assert rho == pytest.approx(math.exp(-1.0), abs=0.07)
    assert np.std(np.array(imu.accel_noise)[:, 0]) == pytest.approx(1e-2 * math.sqrt(200.0), rel=0.02)
    again = SimulatedImu(spec, "frame", n, h, np.random.default_rng(3))
    assert again.gyro_noise == imu.gyro_noise and again.gyro_bias == imu.gyro_bias


def test_bad_imu_values_are_refused_with_their_key():
    with pytest.raises(ParameterError, match=r"imu\.rate"):
        ImuSpec.from_mapping({"rate": 0.0})
    with pytest.raises(ParameterError, match=r"imu\.gyro_nosie_density"):
        ImuSpec.from_mapping({"gyro_nosie_density": 1e-4})
    with pytest.raises(ParameterError, match=r"imu\.latency"):
        scenario_from_mapping({**load_scenario("hill_drive").raw, "imu": {"latency": -1.0}}, "x")


class SpyEstimator:
    """The composed RollEstimator, its raw IMU samples and estimates kept."""

    def __init__(self, estimator):
        self.inner = estimator
        self.name = "spy"
        self.samples: list[tuple] = []

    def update(self, *args):
        return self.inner.update(*args)

    def update_inertial(self, which, gyro, ay, az, stamp):
        self.samples.append((which, gyro, ay, az, stamp))
        return self.inner.update_inertial(which, gyro, ay, az, stamp)

    def estimate(self, t):
        return self.inner.estimate(t)


class SpyController:
    """The passive suspension, keeping what the controller was given."""

    name = "spy controller"

    def __init__(self):
        from boom_slope.sim.parts import PassiveController

        self.passive = PassiveController()
        self.seen: list = []

    def step(self, t, estimate, position):
        if estimate is not None:
            self.seen.append((t, estimate.sources, estimate.frame_roll, estimate.frame_roll_rate,
                              estimate.roll_to_ground))
        return self.passive.step(t, estimate, position)


@pytest.fixture(scope="module")
def hill_run():
    from boom_slope.sim.compose import make_estimator

    machine = load_machine("lab_cable")
    scenario = load_scenario("hill_drive").with_(duration=20.0)
    spy, controller = SpyEstimator(make_estimator(machine)), SpyController()
    noiseless = {"frame": True, "boom": True, "gyro_noise_density": 0.0, "gyro_bias_instability": 0.0,
                 "gyro_initial_bias": 0.0, "accel_noise_density": 0.0, "accel_bias": 0.0, "latency": 0.0,
                 "rate": 100.0}
    result = run_variant(scenario, machine, "controller", controller=controller, estimator=spy, imus=noiseless)
    return result, spy, controller


def _samples(spy, which):
    rows = [s[1:] for s in spy.samples if s[0] == which]
    return np.array(rows)


def test_noiseless_imus_in_the_loop_measure_the_truth(hill_run):
    result, spy, _ = hill_run
    assert result.parts["imus"] == "frame IMU, boom IMU"
    truth = result.series
    step = result.h
    for which, rate_name in (("frame", "frame_roll_rate"), ("boom", "boom_roll_rate")):
        s = _samples(spy, which)
        assert len(s) > 0.95 * 20.0 * 100.0  # 100 Hz over 20 s
        assert np.all(np.diff(s[:, 3]) > 0)
        # the recorded truth is at 20 Hz: compare at its instants
        t_rec = truth["t"]
        idx = np.searchsorted(s[:, 3], t_rec)
        ok = (idx < len(s)) & (np.abs(s[np.minimum(idx, len(s) - 1), 3] - t_rec) < 0.5 * step)
        gyro = s[np.minimum(idx, len(s) - 1), 0][ok]
        assert np.max(np.abs(gyro - truth[rate_name][ok])) < 1e-9
    # the frame's accelerometer: gravity plus its point's acceleration; its roll atan2(ay, az) is the
    # frame's roll only as far as the lateral acceleration allows
    f = _samples(spy, "frame")
    t_rec = truth["t"]
    idx = np.minimum(np.searchsorted(f[:, 3], t_rec), len(f) - 1)
    accel_roll = np.arctan2(f[idx, 1], f[idx, 2])
    error = accel_roll - truth["frame_roll"]
    magnitude = np.hypot(f[:, 1], f[:, 2])
    assert abs(np.mean(magnitude) - GRAVITY) < 0.05 * GRAVITY  # the track's bumps average out
    assert np.std(error) > 0  # the frame's motion tilts the apparent gravity ...
    assert abs(np.mean(error)) < 0.02  # ... but only about the true roll


def test_the_boom_imu_accelerometer_sees_gravity_about_the_boom_roll(hill_run):
    result, spy, _ = hill_run
    b = _samples(spy, "boom")
    truth = result.series
    idx = np.minimum(np.searchsorted(b[:, 3], truth["t"]), len(b) - 1)
    error = np.arctan2(b[idx, 1], b[idx, 2]) - truth["boom_roll"]
    # the swinging boom's and the bumping frame's accelerations tilt the apparent gravity by a lot
    # (why the estimator trusts only the accelerometer's mean), but not on average
    assert abs(np.mean(error)) < 0.02
    # in the world (rotated back by the true boom roll) the specific force is gravity plus the
    # acceleration of a point that stays near where it was: zero on average
    s, c = np.sin(truth["boom_roll"]), np.cos(truth["boom_roll"])
    world_y = c * b[idx, 1] - s * b[idx, 2]
    world_z = s * b[idx, 1] + c * b[idx, 2] - GRAVITY
    assert abs(np.mean(world_y)) < 0.1 and abs(np.mean(world_z)) < 0.1 and np.std(world_z) > 0.1


def test_the_controller_gets_the_imu_fields_of_the_estimate(hill_run):
    from boom_slope.estimation.imu import SOURCE_BOOM_IMU, SOURCE_FRAME_IMU, SOURCE_RANGES

    result, spy, controller = hill_run
    late = [row for row in controller.seen if row[0] > 2.0]
    assert late and all(row[1] == SOURCE_RANGES | SOURCE_BOOM_IMU | SOURCE_FRAME_IMU for row in late)
    t = np.array([row[0] for row in late])
    rate = np.array([row[3] for row in late])
    truth_rate = np.interp(t, result.series["t"], result.series["frame_roll_rate"])
    assert np.max(np.abs(rate - truth_rate)) < 0.05  # the latest gyro sample (up to 10 ms old)
    frame_roll = np.array([row[2] for row in late])
    truth_roll = np.interp(t, result.series["t"], result.series["frame_roll"])
    assert np.all(np.isfinite(frame_roll))
    # gyro and gravity together: better than the accelerometer's own roll at the same instants
    f = _samples(spy, "frame")
    idx = np.minimum(np.searchsorted(f[:, 3], t), len(f) - 1)
    accel_error = np.arctan2(f[idx, 1], f[idx, 2]) - truth_roll
    rms = np.sqrt(np.mean((frame_roll - truth_roll) ** 2))
    assert rms < 0.3 * np.sqrt(np.mean(accel_error ** 2))


def test_a_run_without_imus_fills_no_imu_fields():
    from boom_slope.sim.compose import make_estimator

    machine = load_machine("lab_cable")
    scenario = load_scenario("hill_drive").with_(duration=3.0)
    spy, controller = SpyEstimator(make_estimator(machine)), SpyController()
    result = run_variant(scenario, machine, "controller", controller=controller, estimator=spy,
                         imus={"frame": False, "boom": False})
    assert result.parts["imus"] == "none" and spy.samples == []
    late = [row for row in controller.seen if row[0] > 2.0]
    assert late and all(row[1] == 1 and math.isnan(row[2]) and math.isnan(row[3]) for row in late)


class TipSpy:
    """The passive suspension, keeping the estimate's tip heights."""

    name = "tip spy"

    def __init__(self):
        from boom_slope.sim.parts import PassiveController

        self.passive = PassiveController()
        self.seen: list = []

    def step(self, t, estimate, position):
        if estimate is not None and estimate.valid:
            self.seen.append((t, estimate.stamp, estimate.tip_height_left, estimate.tip_height_right))
        return self.passive.step(t, estimate, position)


@pytest.mark.parametrize("preset", ["lab_cable", "inuma_sprayer"])
def test_tip_heights_in_the_loop_follow_the_true_tips_over_a_plane(preset):
    """On a plane (the slant rig: no roughness, no canopy) the ground line through the sensors is the
    ground under the tips too: the estimate's tip heights are the truth's, to the range noise and the
    sample's age."""
    machine = load_machine(preset)
    sc = scenario_from_mapping({"kind": "slant", "duration": 12.0, "variants": ["passive"],
                                "slant": {"slope": 0.035, "ramp_time": 1.0},
                                "sensor": {"dropout_probability": 0.0, "false_echo_probability": 0.0,
                                           "noise_std": 0.0}}, "plane")
    spy = TipSpy()
    result = run_variant(sc, machine, "controller", controller=spy)
    truth = result.series
    # where both sensors see the plane within their range (nearer than min_range they report too close)
    seen = np.array([r for r in spy.seen if r[0] > 1.0])
    low = np.minimum(np.interp(seen[:, 1], truth["t"], truth["height_left"]),
                     np.interp(seen[:, 1], truth["t"], truth["height_right"]))
    rows = seen[low > make_sensors(machine, sc)["left"].min_range + 0.05]
    assert len(rows) > 0.3 * len(seen)
    for column, name in ((2, "tip_height_left"), (3, "tip_height_right")):
        expected = np.interp(rows[:, 1], truth["t"], truth[name])  # the truth at the samples' stamp
        swing = np.max(np.abs(np.diff(truth[name]))) / np.diff(truth["t"])[0]  # fastest tip speed, m/s
        tolerance = 0.002 + swing * 0.2  # mm resolution and the other side's sample up to 0.1 s older
        assert np.max(np.abs(rows[:, column] - expected)) < tolerance
    assert np.ptp(truth["tip_height_left"]) > 0.05  # the boom really swung


def test_an_estimator_that_takes_no_imu_samples_is_said_to_get_none():
    """A plug-in estimator without `update_inertial` is handed no IMU sample; the run says so rather
    than naming IMUs that nothing read (the slope bench's ideal-frame wrapper once dropped them)."""
    from boom_slope.estimation.imu import SOURCE_BOOM_IMU
    from boom_slope.sim.compose import make_estimator

    class RangesOnly:
        def __init__(self, inner):
            self.inner = inner
            self.update = inner.update
            self.estimate = inner.estimate

    machine = load_machine("lab_cable")
    scenario = load_scenario("hill_drive").with_(duration=2.0)
    estimator = RangesOnly(make_estimator(machine))
    result = run_variant(scenario, machine, "controller", controller=SpyController(), estimator=estimator,
                         imus={"frame": True, "boom": True})
    assert result.parts["imus"].startswith("frame IMU, boom IMU (not delivered")
    assert not estimator.inner.estimate(2.0).sources & SOURCE_BOOM_IMU  # the gyro never fused
