"""The `roll_estimator` executable as a process: ranges in, BoomRoll out; staleness, REP 117 limits,
IMU fusion and parameter validation."""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from boom_slope_msgs.msg import BoomRoll
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import qos_profile_sensor_data
from rosgraph_harness import wait_until
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import Imu, Range

TIMEOUT = 20.0
NODE = "/boom/roll_estimator"


class Sensors:
    """Publishes left and right Range messages at 20 Hz (stamped now) from the probe's executor."""

    def __init__(self, probe, left=0.8, right=0.8):
        self.probe = probe
        self.left, self.right = left, right
        self.running = True
        self.published = 0  # Range messages sent
        # added to the left range with a random sign (seeded): a rough ground's scatter. Random, not
        # alternating: a loaded machine drops best-effort samples, and what survives of an alternating
        # pattern can be of one sign for a while
        self.wobble = 0.0
        self.signs = np.random.default_rng(11)
        self.pubs = {side: probe.node.create_publisher(Range, f"/boom/ultrasonic/{side}/range",
                                                       qos_profile_sensor_data) for side in ("left", "right")}
        self.timer = probe.node.create_timer(0.05, self._tick)

    def _tick(self):
        if not self.running:
            return
        stamp = self.probe.node.get_clock().now().to_msg()
        left = self.left + self.wobble * (1.0 if self.signs.random() < 0.5 else -1.0)
        for side, value in (("left", left), ("right", self.right)):
            msg = Range(radiation_type=Range.ULTRASOUND, min_range=0.3, max_range=4.999, range=value)
            msg.header.stamp = stamp
            msg.header.frame_id = f"sonar_{side}"
            self.pubs[side].publish(msg)
            self.published += 1


def test_ranges_give_the_roll_to_ground(probe, start_node):
    out = probe.subscribe(BoomRoll, "/boom/roll/estimate", qos_profile_sensor_data)
    start_node("roll_estimator", "--ros-args", "-p", "sensors.left_y:=2.0", "-p", "sensors.right_y:=-1.5")
    Sensors(probe, left=0.9, right=0.7)
    wait_until(lambda: any(m.valid for m in out), TIMEOUT, "a valid estimate")
    msg = [m for m in out if m.valid][-1]
    assert msg.roll_to_ground == pytest.approx(math.atan2(0.2, 3.5), abs=1e-6)
    assert msg.height_left == pytest.approx(0.9, abs=1e-6) and msg.height_right == pytest.approx(0.7, abs=1e-6)
    assert msg.height_difference == pytest.approx(0.2, abs=1e-6) and msg.height_mean == pytest.approx(0.8, abs=1e-6)
    assert msg.header.frame_id == "boom_link"
    assert msg.status in (BoomRoll.STATUS_OK, BoomRoll.STATUS_COASTING)
    assert not msg.imu_fused and math.isnan(msg.boom_roll) and math.isnan(msg.field_slope)


def test_silent_sensors_make_it_stale_and_it_says_so(probe, start_node):
    out = probe.subscribe(BoomRoll, "/boom/roll/estimate", qos_profile_sensor_data)
    diagnostics = probe.subscribe(DiagnosticArray, "/diagnostics")
    start_node("roll_estimator", "--ros-args", "-p", "timeout:=0.3")
    sensors = Sensors(probe)
    wait_until(lambda: any(m.valid for m in out), TIMEOUT, "a valid estimate")
    sensors.running = False
    wait_until(lambda: out and out[-1].status == BoomRoll.STATUS_STALE, TIMEOUT, "a stale estimate")
    last = out[-1]
    assert not last.valid and math.isnan(last.roll_to_ground)
    wait_until(lambda: any(s.name == f"{NODE}: estimate" and s.message.startswith("invalid (stale)")
                           for a in list(diagnostics) for s in a.status), TIMEOUT, "the stale diagnosis")


def test_ranges_outside_their_limits_are_invalid_per_rep117(probe, start_node):
    out = probe.subscribe(BoomRoll, "/boom/roll/estimate", qos_profile_sensor_data)
    diagnostics = probe.subscribe(DiagnosticArray, "/diagnostics")
    start_node("roll_estimator")
    Sensors(probe, left=6.0, right=0.8)  # above max_range: invalid, never used
    wait_until(lambda: len(out) >= 5, TIMEOUT, "estimates")
    assert not any(m.valid for m in out)

    def counted():
        for a in list(diagnostics):
            for s in a.status:
                values = {kv.key: kv.value for kv in s.values}
                if s.name == f"{NODE}: estimate" and int(values.get("left_out_of_limits", 0)) > 0:
                    return "left" in s.message
        return False

    wait_until(counted, TIMEOUT, "the out-of-limits count and the side named")


def test_imu_gives_boom_roll_and_field_slope(probe, start_node):
    out = probe.subscribe(BoomRoll, "/boom/roll/estimate", qos_profile_sensor_data)
    start_node("roll_estimator", "--ros-args", "-p", "use_imu:=true")
    Sensors(probe, left=0.9, right=0.7)
    imu_pub = probe.node.create_publisher(Imu, "/boom/imu/boom", qos_profile_sensor_data)
    quat = Rotation.from_euler("ZYX", [0.3, 0.02, 0.1]).as_quat()

    def publish_imu():
        msg = Imu()
        msg.header.stamp = probe.node.get_clock().now().to_msg()
        msg.header.frame_id = "imu_boom_link"
        msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = quat
        imu_pub.publish(msg)

    probe.node.create_timer(0.02, publish_imu)
    wait_until(lambda: any(m.valid and m.imu_fused for m in out), TIMEOUT, "a fused estimate")
    msg = [m for m in out if m.valid and m.imu_fused][-1]
    assert msg.boom_roll == pytest.approx(0.1, abs=1e-6)
    assert msg.field_slope == pytest.approx(0.1 - math.atan2(0.2, 3.6), abs=1e-6)


def test_parameters_are_validated(probe, start_node):
    start_node("roll_estimator")
    client = probe.node.create_client(SetParameters, f"{NODE}/set_parameters")
    assert client.wait_for_service(timeout_sec=TIMEOUT)
    value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=-3.0)
    future = client.call_async(SetParameters.Request(parameters=[Parameter(name="sensors.left_y", value=value)]))
    wait_until(future.done, TIMEOUT, "the answer")
    result = future.result().results[0]
    assert not result.successful and "REP 103" in result.reason



def test_an_array_of_floats_takes_integers_at_start_up_and_when_set(probe, start_node):
    """`-p imu.frame_mount:=[0, 1]` is an INTEGER_ARRAY to rclpy, the parameter a DOUBLE_ARRAY: taken
    as [0.0, 1.0], at start-up and by a later set; a mount that is not [y, z] is refused, unchanged."""
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import Parameter as RclpyParameter

    start_node("roll_estimator", "--ros-args", "-p", "imu.frame_mount:=[0, 1]")
    probe.wait_for_node(NODE, timeout=TIMEOUT)

    def get():
        res = probe.call(GetParameters, f"{NODE}/get_parameters", GetParameters.Request(names=["imu.frame_mount"]),
                         30.0)
        return RclpyParameter.from_parameter_msg(ParameterMsg(name="imu.frame_mount", value=res.values[0])).value

    def set_(value):
        req = SetParameters.Request(parameters=[RclpyParameter("imu.frame_mount", value=value).to_parameter_msg()])
        return probe.call(SetParameters, f"{NODE}/set_parameters", req, 30.0).results[0]

    assert list(get()) == [0.0, 1.0] and all(isinstance(v, float) for v in get())
    result = set_([1, 2])
    assert result.successful, result.reason
    assert list(get()) == [1.0, 2.0]
    result = set_([0.0, 1.0, 2.0])
    assert not result.successful and "imu.frame_mount" in result.reason and "[y, z]" in result.reason, result.reason
    assert list(get()) == [1.0, 2.0]

class RawImu:
    """Publishes raw samples (no orientation, REP 145) of one IMU at 100 Hz, stamped now + `offset`,
    rolled by `roll` and turning at `rate` about x (plus a real gyro's noise: a gyro reading the same
    value 25 times in a row is stuck), with `frame_id`; `running` False stops it."""

    def __init__(self, probe, name, roll=0.0, rate=0.0, frame_id=None):
        self.probe, self.roll, self.rate = probe, roll, rate
        self.frame_id = f"imu_{name}_link" if frame_id is None else frame_id
        self.offset = 0.0
        self.gyro = None  # a value that replaces the gyro's (e.g. NaN)
        self.running = True
        self.published = 0
        self.rng = np.random.default_rng(7)
        self.pub = probe.node.create_publisher(Imu, f"/boom/imu/{name}", qos_profile_sensor_data)
        self.timer = probe.node.create_timer(0.01, self._tick)

    def _tick(self):
        if not self.running:
            return
        msg = Imu()
        now = self.probe.node.get_clock().now().nanoseconds * 1e-9 + self.offset
        msg.header.stamp.sec = int(now)
        msg.header.stamp.nanosec = int((now - int(now)) * 1e9)
        msg.header.frame_id = self.frame_id
        msg.orientation_covariance[0] = -1.0
        msg.angular_velocity.x = self.rate + self.rng.normal(0.0, 1e-4) if self.gyro is None else self.gyro
        msg.linear_acceleration.y = 9.80665 * math.sin(self.roll)
        msg.linear_acceleration.z = 9.80665 * math.cos(self.roll)
        self.pub.publish(msg)
        self.published += 1


def _values(diagnostics):
    """The roll estimator's latest diagnostic key-values."""
    for array in reversed(list(diagnostics)):
        for status in array.status:
            if "roll_estimator" in status.name:
                return {kv.key: kv.value for kv in status.values}, status.message
    return {}, ""


def test_raw_frame_and_boom_imus_fill_the_estimate_and_say_their_sources(probe, start_node):
    out = probe.subscribe(BoomRoll, "/boom/roll/estimate", qos_profile_sensor_data)
    diagnostics = probe.subscribe(DiagnosticArray, "/diagnostics")
    start_node("roll_estimator")
    Sensors(probe, left=0.9, right=0.7)
    RawImu(probe, "frame", roll=0.08, rate=0.0)
    RawImu(probe, "boom", roll=0.02, rate=0.0)
    every = BoomRoll.SOURCE_RANGES | BoomRoll.SOURCE_BOOM_IMU | BoomRoll.SOURCE_FRAME_IMU
    wait_until(lambda: any(m.valid and m.sources == every for m in out), TIMEOUT, "an estimate from every source")
    msg = [m for m in out if m.valid and m.sources == every][-1]
    assert msg.frame_roll == pytest.approx(0.08, abs=1e-3) and abs(msg.frame_roll_rate) < 1e-3
    assert abs(msg.boom_roll_rate) < 1e-3
    # a still boom: the fused roll to ground is the ranges' (the filter started there, the gyro reads ~0)
    assert msg.roll_to_ground == pytest.approx(math.atan2(0.2, 3.6), abs=1e-3)
    assert math.isfinite(msg.tip_height_left) and math.isfinite(msg.tip_height_right)
    wait_until(lambda: "ranges + boom IMU + frame IMU" in _values(diagnostics)[1], TIMEOUT, "the sources diagnosed")


@pytest.mark.parametrize("fault, reason", [
    ("nan", "not_finite"), ("frame_id", "wrong_frame_id"), ("future", "from_the_future"), ("old", "too_old")])
def test_bad_imu_samples_are_counted_dropped_and_reported(probe, start_node, fault, reason):
    out = probe.subscribe(BoomRoll, "/boom/roll/estimate", qos_profile_sensor_data)
    diagnostics = probe.subscribe(DiagnosticArray, "/diagnostics")
    start_node("roll_estimator")
    Sensors(probe, left=0.9, right=0.7)
    imu = RawImu(probe, "boom", roll=0.02, frame_id="imu_mast_link" if fault == "frame_id" else None)
    if fault == "nan":
        imu.gyro = math.nan
    imu.offset = {"future": 5.0, "old": -5.0}.get(fault, 0.0)
    wait_until(lambda: int(_values(diagnostics)[0].get(f"boom_imu_{reason}", "0")) > 10, TIMEOUT,
               f"the {reason} count")
    values = _values(diagnostics)[0]
    assert values["boom_imu_accepted"] == "0" and values["boom_imu_last_refusal"]
    recent = [m for m in out if m.valid][-5:]
    assert recent and all(m.sources == BoomRoll.SOURCE_RANGES for m in recent)  # the ranges alone
    assert all(m.roll_to_ground == pytest.approx(math.atan2(0.2, 3.6), abs=1e-6) for m in recent)


def test_an_imu_that_stops_drops_out_of_the_sources_and_is_reported(probe, start_node):
    out = probe.subscribe(BoomRoll, "/boom/roll/estimate", qos_profile_sensor_data)
    diagnostics = probe.subscribe(DiagnosticArray, "/diagnostics")
    start_node("roll_estimator")
    Sensors(probe, left=0.9, right=0.7)
    imu = RawImu(probe, "frame", roll=0.05)
    wait_until(lambda: any(m.sources & BoomRoll.SOURCE_FRAME_IMU for m in out), TIMEOUT, "the frame IMU used")
    imu.running = False
    n = len(out)
    wait_until(lambda: any(m.valid and not m.sources & BoomRoll.SOURCE_FRAME_IMU for m in list(out)[n:]), TIMEOUT,
               "the frame IMU dropped")
    later = [m for m in list(out)[n:] if not m.sources & BoomRoll.SOURCE_FRAME_IMU]
    assert math.isnan(later[-1].frame_roll)
    wait_until(lambda: "frame IMU stopped" in _values(diagnostics)[1], TIMEOUT, "the stopped IMU reported")


def _stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def test_estimates_come_at_the_imu_rate_stamped_with_the_newest_sample_and_fall_back_without_a_jump(
        probe, start_node):
    """Ranges only: one estimate per range. With a boom IMU: one more per IMU sample (100 Hz here, the
    fused roll reaching the controller at the gyro's rate), stamped with that sample, stamps never going
    back; when the IMU stops, the estimate returns to the ranges' roll without a step."""
    out = probe.subscribe(BoomRoll, "/boom/roll/estimate", qos_profile_sensor_data)
    # a filter that averages the rough ground below (a slow ground slope: gain ~0.1 per range pair),
    # so the fused roll sits near the ranges' mean and the ranges' own roll of a sample ~5.6 mrad off
    # it (2.2 at the least, measured over 210 estimates). With the default slope_rate_noise (gain ~0.9)
    # it followed every sample, and whether the two estimates straddling the fall-back differed was
    # down to which samples a loaded machine dropped (seen once in CI: 0.4 mrad apart)
    start_node("roll_estimator", "--ros-args", "-p", "slope_rate_noise:=0.002")
    sensors = Sensors(probe, left=0.9, right=0.7)
    wait_until(lambda: any(m.valid for m in out), TIMEOUT, "a valid estimate")

    def answers_per_input(inputs, wanted=60):
        n0, i0 = len(out), inputs()
        wait_until(lambda: inputs() - i0 >= wanted, TIMEOUT, f"{wanted} input samples")
        i1 = inputs()
        # the answers to the last inputs may still be on their way
        wait_until(lambda: len(out) - n0 >= 0.8 * (i1 - i0), TIMEOUT, "their estimates")
        return (len(out) - n0) / (i1 - i0), list(out)[n0:]

    ratio, _ = answers_per_input(lambda: sensors.published)
    assert 0.8 <= ratio <= 1.3, ratio  # one per range (+ a rare timer one)

    imu = RawImu(probe, "boom", roll=0.02, rate=0.0)
    wait_until(lambda: any(m.valid and m.sources & BoomRoll.SOURCE_BOOM_IMU for m in out), TIMEOUT, "a fused estimate")
    ranges0, imu0 = sensors.published, imu.published
    ratio, fused = answers_per_input(lambda: sensors.published + imu.published, wanted=150)
    assert ratio >= 0.8, ratio  # one per input, the IMU's samples included
    valid = [m for m in fused if m.valid]
    stamps = [_stamp(m) for m in valid]
    assert all(b >= a for a, b in itertools.pairwise(stamps)), "stamps went back"
    # the answers to an IMU sample are stamped with it (newer than the newest range): as many as the
    # IMU's share of the inputs (5 of 7 at 100 Hz against 2 x 20 Hz; less when a loaded machine starves
    # the probe's 10 ms timer), less the few IMU samples a range overtakes on the way
    imu_share = (imu.published - imu0) / (imu.published - imu0 + sensors.published - ranges0)
    newer = [m for m in valid if min(m.age_left, m.age_right) > 1e-4]
    assert imu_share > 0.2, imu_share  # the IMU did run through the window
    assert len(newer) >= 0.7 * imu_share * len(valid), (len(newer), len(valid), imu_share)

    # a rough ground: each left range 2 cm off its mean, up or down at random. The fused roll is near
    # the mean (the gyro says the boom is still), the ranges' own roll of a sample ~5.6 mrad away from
    # it: what a fall-back that took the ranges' roll at once would jump by
    sensors.wobble = 0.02
    n0 = len(out)
    wait_until(lambda: len(out) - n0 > 200, TIMEOUT, "fused estimates over the rough ground")
    imu.running = False
    n = len(out)
    wait_until(lambda: any(m.valid and not m.sources & BoomRoll.SOURCE_BOOM_IMU for m in list(out)[n:]), TIMEOUT,
               "the fall-back to the ranges")
    msgs = [m for m in list(out)[n0:] if m.valid]
    first = next(i for i, m in enumerate(msgs) if i > 0 and not m.sources & BoomRoll.SOURCE_BOOM_IMU
                 and msgs[i - 1].sources & BoomRoll.SOURCE_BOOM_IMU)
    last_fused, fallen_back = msgs[first - 1], msgs[first]

    def ranges_roll(m):
        return math.atan2(m.height_left - m.height_right, 3.6)

    would_jump = abs(ranges_roll(fallen_back) - last_fused.roll_to_ground)
    step = abs(fallen_back.roll_to_ground - last_fused.roll_to_ground)
    assert would_jump > 1e-3, would_jump  # the fall-back had something to jump over
    # The difference fades with fallback_tau (0.5 s) from the fall-back on. Two estimates a range apart
    # (50 ms) differ by a tenth of it; on a loaded machine the probe can lose the (best-effort) ones
    # between, and the pair it has is further apart: what the fade did over that gap is allowed too.
    gap = _stamp(fallen_back) - _stamp(last_fused)
    assert gap < 1.0, f"no estimates received for {gap:.2f} s around the fall-back"
    faded = 1.0 - math.exp(-max(gap, 0.0) / 0.5)
    assert step < would_jump * max(0.5, faded + 0.25), (step, would_jump, gap)
    stamps = [_stamp(m) for m in msgs]
    assert all(b >= a for a, b in itertools.pairwise(stamps)), "stamps went back at the fall-back"


def test_five_height_sensors_a_false_echo_on_one_does_not_move_the_estimate(probe, start_node):
    """sensors.inner adds three sensors between left and right, each on ultrasonic/<id>/range; the ground
    line through the five (a 0.2 m rise over 3.6 m) is the roll to ground, and one sensor's false echoes
    (half its range, every other sample) and dropouts leave it where the four others put it."""
    out = probe.subscribe(BoomRoll, "/boom/roll/estimate", qos_profile_sensor_data)
    start_node("roll_estimator", "--ros-args", "-p", "sensors.inner:=a:0.9 centre:0.0 b:-0.9")
    ys = {"left": 1.8, "a": 0.9, "centre": 0.0, "b": -0.9, "right": -1.8}
    slope = 0.2 / 3.6
    heights = {sid: 0.8 + slope * y for sid, y in ys.items()}
    pubs = {sid: probe.node.create_publisher(Range, f"/boom/ultrasonic/{sid}/range", qos_profile_sensor_data)
            for sid in ys}
    state = {"n": 0, "faulty": False}

    def tick():
        stamp = probe.node.get_clock().now().to_msg()
        state["n"] += 1
        for sid, h in heights.items():
            value = h
            if sid == "a" and state["faulty"]:
                value = (0.5 * h) if state["n"] % 2 else (math.inf if state["n"] % 5 == 0 else h)
            msg = Range(radiation_type=Range.ULTRASOUND, min_range=0.3, max_range=4.999, range=float(value))
            msg.header.stamp = stamp
            msg.header.frame_id = f"sonar_{sid}"
            pubs[sid].publish(msg)

    probe.node.create_timer(0.05, tick)
    wait_until(lambda: any(m.valid and len(m.sensor_ids) == 5 and all(m.sensor_used) for m in out), TIMEOUT,
               "a valid estimate from the five sensors")
    msg = [m for m in out if m.valid][-1]
    assert list(msg.sensor_ids) == ["left", "a", "centre", "b", "right"]
    assert list(msg.sensor_y) == pytest.approx([1.8, 0.9, 0.0, -0.9, -1.8])
    assert msg.roll_to_ground == pytest.approx(math.atan(slope), abs=1e-6)
    state["faulty"] = True
    n = len(out)
    # sensor a's false echoes are rejected: it is left out of the fit, or it stays in with its last
    # good height until it times out (a dropout or a rejected sample does not switch the set of points)
    wait_until(lambda: sum(1 for m in list(out)[n:] if m.valid) >= 60, TIMEOUT,
               "estimates while sensor a sends false echoes")
    later = [m for m in list(out)[n:] if m.valid]
    assert all(not m.sensor_used[1] or m.sensor_heights[1] == pytest.approx(heights["a"], abs=1e-6)
               for m in later), "a false echo entered the ground fit"
    assert later and all(m.roll_to_ground == pytest.approx(math.atan(slope), abs=1e-6) for m in later), \
        max(abs(m.roll_to_ground - math.atan(slope)) for m in later)


def test_a_malformed_inner_sensor_list_is_refused_with_the_reason(start_node):
    proc = start_node("roll_estimator", "--ros-args", "-p", "sensors.inner:=centre=0.0")
    wait_until(lambda: not proc.alive(), TIMEOUT, "the exit")
    assert proc.stop() != 0
    assert "'centre=0.0' is not 'id:y'" in proc.stderr() + proc.stdout()
