"""IMU roll: quaternion and accelerometer roll against scipy's rotations, and the complementary filter."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from boom_slope.estimation.imu import ComplementaryRollFilter, accelerometer_roll, quaternion_roll


@given(roll=st.floats(-1.5, 1.5), pitch=st.floats(-1.4, 1.4), yaw=st.floats(-3.1, 3.1))
def test_quaternion_roll_is_the_x_angle_of_yaw_pitch_roll(roll, pitch, yaw):
    x, y, z, w = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_quat()  # intrinsic z-y'-x''
    assert quaternion_roll(x, y, z, w) == pytest.approx(roll, abs=1e-9)


def test_quaternion_roll_refuses_a_zero_quaternion():
    with pytest.raises(ValueError, match="not an orientation"):
        quaternion_roll(0.0, 0.0, 0.0, 0.0)


@given(st.floats(-1.5, 1.5))
def test_accelerometer_at_rest_gives_the_roll(roll):
    # The accelerometer measures the reaction to gravity, (0, 0, +g) in the world, in body axes.
    a = Rotation.from_euler("x", roll).inv().apply([0.0, 0.0, 9.81])
    assert accelerometer_roll(a[1], a[2]) == pytest.approx(roll, abs=1e-12)
    # REP 103: positive roll lifts the left (+y) side (a roll of a few 1e-324 rad underflows to a_y = 0)
    assert a[1] > 0 if roll > 1e-300 else a[1] <= 1e-12


def test_complementary_filter_trusts_the_gyro_for_fast_motion_and_gravity_for_the_mean():
    f = ComplementaryRollFilter(tau=1.0)
    rng = np.random.default_rng(1)
    dt, roll = 0.01, 0.0
    errors = []
    for k in range(3000):
        t = k * dt
        rate = 0.3 * 2 * math.pi * 0.5 * math.cos(2 * math.pi * 0.5 * t)
        roll = 0.1 + 0.3 * math.sin(2 * math.pi * 0.5 * t)
        lateral = rng.normal(0.0, 1.0)  # the boom's own lateral accelerations corrupt the accelerometer
        a = Rotation.from_euler("x", roll).inv().apply([0.0, 0.0, 9.81]) + np.array([0.0, lateral, 0.0])
        est = f.update(rate, a[1], a[2], t)
        if t > 5.0:
            errors.append(est - roll)
    assert abs(np.mean(errors)) < 0.01
    assert np.max(np.abs(errors)) < 0.03
    at_rest = Rotation.from_euler("x", 0.1).inv().apply([0.0, 0.0, 9.81])
    raw = []
    for _ in range(200):
        a = at_rest + np.array([0.0, rng.normal(0.0, 1.0), 0.0])
        raw.append(accelerometer_roll(a[1], a[2]) - 0.1)
    assert np.std(errors) < 0.25 * np.std(raw)  # much better than the accelerometer alone


@pytest.mark.parametrize("tau", [1.0, 4.0])
def test_complementary_filter_trade_between_lateral_sway_and_gyro_bias_in_closed_form(tau):
    """What `imu_gravity_tau` trades (its default's reason): a level IMU swaying sideways at 1 Hz
    (the tractor rocking on its tyres) tilts the apparent gravity by atan(a_y / g), of which the filter
    passes 1 / sqrt(1 + (w tau)^2), a first-order low-pass; a gyro bias b offsets the roll by b tau."""
    w, sway, g, dt = 2 * math.pi * 1.0, 1.0, 9.81, 0.001
    f = ComplementaryRollFilter(tau)
    out = []
    n = round((10 * tau + 20.0) / dt)
    for k in range(n):
        t = k * dt
        est = f.update(0.0, sway * math.sin(w * t), g, t)
        if t > n * dt - 5.0:  # the last five periods, settled
            out.append(est)
    amplitude = 0.5 * (max(out) - min(out))
    assert amplitude == pytest.approx(math.atan(sway / g) / math.hypot(1.0, w * tau), rel=0.02)
    bias = 2e-3  # rad/s: the presets' gyro_initial_bias
    f = ComplementaryRollFilter(tau)
    for k in range(round((10 * tau + 5.0) / dt)):
        est = f.update(bias, 0.0, g, k * dt)
    assert est == pytest.approx(bias * tau, rel=0.01)


@pytest.mark.parametrize("lever", [(0.0, 1.5), (0.4, 2.2)])
def test_lever_arm_taken_out_leaves_the_rocking_frames_true_roll(lever):
    """A frame rocking about a ground-level axis, phi = A sin(w t) at 1.5 Hz, its IMU at `lever` from
    that axis. The accelerometer reads gravity plus the mounting point's tangential and centripetal
    acceleration, computed here in world axes from the point's own path (independently of the filter's
    body-axes correction). Uncorrected, the apparent gravity's rocking (about lever_z w^2 / g = 14x
    the roll for 1.5 m) leaks through the filter's low-pass; with the lever given, the filter gives what
    it gives an IMU on the axis itself (the same gyro, gravity alone), to within a small part of that."""
    amplitude, w, g, dt, tau = 0.01, 2 * math.pi * 1.5, 9.80665, 0.005, 2.0
    r_y, r_z = lever

    def sample(t):
        phi, rate, acc = amplitude * math.sin(w * t), amplitude * w * math.cos(w * t), -amplitude * w * w * math.sin(w * t)
        s, c = math.sin(phi), math.cos(phi)
        # the point's world position p = R(phi) r; its acceleration d2p/dt2 = R'' r, in world axes
        d2y = (-c * rate * rate - s * acc) * r_y + (s * rate * rate - c * acc) * r_z
        d2z = (-s * rate * rate + c * acc) * r_y + (-c * rate * rate - s * acc) * r_z
        up = d2z + g
        # specific force (acceleration minus gravity) in body axes
        return phi, rate, d2y * c + up * s, -d2y * s + up * c

    runs = {}
    for name, given_lever in (("on_the_axis", None), ("without", (0.0, 0.0)), ("with", lever)):
        f = ComplementaryRollFilter(tau, given_lever or (0.0, 0.0))
        out = []
        for k in range(round((5 * tau + 10.0) / dt)):
            phi, rate, a_y, a_z = sample(k * dt)
            if given_lever is None:
                a_y, a_z = g * math.sin(phi), g * math.cos(phi)
            out.append(f.update(rate, a_y, a_z, k * dt))
        runs[name] = np.array(out[round(5 * tau / dt):])
    on_axis = runs["on_the_axis"]
    without = float(np.max(np.abs(runs["without"] - on_axis)))
    with_lever = float(np.max(np.abs(runs["with"] - on_axis)))
    # uncorrected: the tilt's rocking (its tangential part, r_z w^2 / g of the roll), low-passed; a
    # lateral lever adds a vertical part whose product with the tilt has a mean (3.6 mrad here) on top
    leak = amplitude * (r_z * w * w / g) / math.hypot(1.0, w * tau)
    if r_y == 0.0:
        assert without == pytest.approx(leak, rel=0.05)
    else:
        assert without > leak
    assert with_lever < 0.01 * without


def test_a_zero_lever_is_the_plain_filter():
    plain, zero = ComplementaryRollFilter(1.0), ComplementaryRollFilter(1.0, (0.0, 0.0))
    for k in range(200):
        t = 0.01 * k
        args = (0.1 * math.sin(3 * t), 9.81 * math.sin(0.05 * math.cos(t)), 9.81, t)
        assert plain.update(*args) == zero.update(*args)
