"""The `roll_estimator` executable as a process: ranges in, BoomRoll out; staleness, REP 117 limits,
IMU fusion and parameter validation."""
from __future__ import annotations

import math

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
        self.pubs = {side: probe.node.create_publisher(Range, f"/boom/ultrasonic/{side}/range",
                                                       qos_profile_sensor_data) for side in ("left", "right")}
        self.timer = probe.node.create_timer(0.05, self._tick)

    def _tick(self):
        if not self.running:
            return
        stamp = self.probe.node.get_clock().now().to_msg()
        for side, value in (("left", self.left), ("right", self.right)):
            msg = Range(radiation_type=Range.ULTRASOUND, min_range=0.3, max_range=4.999, range=value)
            msg.header.stamp = stamp
            msg.header.frame_id = f"sonar_{side}"
            self.pubs[side].publish(msg)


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
