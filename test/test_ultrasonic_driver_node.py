"""The `ultrasonic_driver` executable as a process: serial through the MaxSonar emulator on a pty
(unplug, replug, wrong baud, busy port), the sim backend with ByteFrames, no device, parameters and
the lifecycle."""
from __future__ import annotations

import math

import pytest
from boom_slope_msgs.msg import ByteFrame
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import qos_profile_sensor_data
from rosgraph_harness import wait_until
from sensor_msgs.msg import Range

from boom_slope.drivers.maxsonar_emulator import MaxSonarEmulator
from boom_slope.drivers.transport import SerialTransport

TIMEOUT = 20.0


def statuses(diagnostics: list, node: str) -> list[DiagnosticStatus]:
    return [s for array in list(diagnostics) for s in array.status if s.name.startswith(node + ":")]


def wait_for_status(diagnostics, node, predicate, what, timeout=TIMEOUT):
    found = []

    def check():
        for status in statuses(diagnostics, node):
            if predicate(status):
                found.append(status)
                return True
        return False

    wait_until(check, timeout, what)
    return found[0]


OK, WARN, ERROR = 0, 1, 2  # DiagnosticStatus levels (rclpy gives them as one byte)


def level(status: DiagnosticStatus) -> int:
    return status.level[0] if isinstance(status.level, bytes) else int(status.level)


def call(probe, srv_type, name, request, timeout=TIMEOUT):
    return probe.call(srv_type, name, request, timeout)


def set_parameter(probe, node, name, value):
    if isinstance(value, bool):
        pv = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
    elif isinstance(value, int):
        pv = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)
    else:
        pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    request = SetParameters.Request(parameters=[Parameter(name=name, value=pv)])
    return call(probe, SetParameters, f"{node}/set_parameters", request).results[0]


@pytest.fixture
def sonar(tmp_path):
    emulator = MaxSonarEmulator(lambda t: 0.8, link=tmp_path / "sonar_left", rate=20.0)
    emulator.start()
    yield emulator
    emulator.stop()


NODE = "/boom/ultrasonic_left"
TOPIC = "/boom/ultrasonic/left/range"


def test_serial_ranges_follow_rep117(sonar, probe, start_node):
    ranges = probe.subscribe(Range, TOPIC, qos_profile_sensor_data)
    proc = start_node("ultrasonic_driver", "--ros-args", "-p", f"device:={sonar.path}")
    wait_until(lambda: len(ranges) >= 5, TIMEOUT, "5 ranges")
    msg = ranges[-1]
    assert msg.range == pytest.approx(0.8, abs=1e-6)
    assert msg.header.frame_id == "sonar_left"
    assert msg.radiation_type == Range.ULTRASOUND
    assert msg.min_range == pytest.approx(0.300) and msg.max_range == pytest.approx(4.999)
    assert msg.field_of_view == pytest.approx(0.35)
    assert proc.alive()


def test_a_sensor_id_names_the_node_topic_and_frame_one_emulator_per_sensor(tmp_path, probe, start_node):
    """A third (centre) sensor beside the left one: its own emulator on its own pty, its own driver
    node ultrasonic_centre on ultrasonic/centre/range with frame sonar_centre, its position reported."""
    centre = MaxSonarEmulator(lambda t: 1.234, link=tmp_path / "sonar_centre", rate=20.0)
    left = MaxSonarEmulator(lambda t: 0.8, link=tmp_path / "sonar_left", rate=20.0)
    centre.start()
    left.start()
    try:
        ranges = probe.subscribe(Range, "/boom/ultrasonic/centre/range", qos_profile_sensor_data)
        left_ranges = probe.subscribe(Range, TOPIC, qos_profile_sensor_data)
        diagnostics = probe.subscribe(DiagnosticArray, "/diagnostics")
        start_node("ultrasonic_driver", "--ros-args", "-p", "sensor_id:=centre", "-p", "lateral_position:=0.25",
                   "-p", f"device:={centre.path}")
        start_node("ultrasonic_driver", "--ros-args", "-p", f"device:={left.path}")
        wait_until(lambda: len(ranges) >= 3 and len(left_ranges) >= 3, TIMEOUT, "ranges of both sensors")
        assert all(m.range == pytest.approx(1.234, abs=1e-6) and m.header.frame_id == "sonar_centre"
                   for m in list(ranges))
        assert all(m.range == pytest.approx(0.8, abs=1e-6) for m in list(left_ranges))
        probe.wait_for_node("/boom/ultrasonic_centre")
        status = wait_for_status(diagnostics, "/boom/ultrasonic_centre", lambda s: any(
            kv.key == "lateral_position" for kv in s.values), "the centre sensor's diagnostics")
        values = {kv.key: kv.value for kv in status.values}
        assert values["sensor"] == "centre" and float(values["lateral_position"]) == pytest.approx(0.25)
    finally:
        centre.stop()
        left.stop()


def test_a_bad_sensor_id_is_refused_with_the_reason(start_node):
    proc = start_node("ultrasonic_driver", "--ros-args", "-p", "sensor_id:=Centre-1")
    wait_until(lambda: not proc.alive(), TIMEOUT, "the exit")
    assert proc.stop() != 0
    assert "sensor_id must be a lower-case name token" in proc.stderr() + proc.stdout()


def test_unplug_is_reported_nothing_is_published_and_replug_resumes(sonar, probe, start_node):
    ranges = probe.subscribe(Range, TOPIC, qos_profile_sensor_data)
    diagnostics = probe.subscribe(DiagnosticArray, "/diagnostics")
    start_node("ultrasonic_driver", "--ros-args", "-p", f"device:={sonar.path}",
               "-p", "reconnect_max_delay:=0.5")
    wait_until(lambda: len(ranges) >= 3, TIMEOUT, "ranges before the unplug")
    sonar.unplug()
    diagnostics.clear()
    wait_for_status(diagnostics, NODE, lambda s: level(s) == ERROR, "an error after the unplug")
    count = len(ranges)
    diagnostics.clear()
    wait_for_status(diagnostics, NODE, lambda s: level(s) == ERROR, "a second error report")
    assert len(ranges) == count  # nothing made up while the sensor is gone
    sonar.replug()
    wait_until(lambda: len(ranges) > count + 3, TIMEOUT, "ranges after the replug")
    diagnostics.clear()
    status = wait_for_status(diagnostics, NODE, lambda s: level(s) == OK, "OK again")
    values = {kv.key: kv.value for kv in status.values}
    assert int(values["connects"]) >= 2 and int(values["losses"]) >= 1


def test_wrong_baud_rate_is_diagnosed_and_publishes_nothing(sonar, probe, start_node):
    ranges = probe.subscribe(Range, TOPIC, qos_profile_sensor_data)
    diagnostics = probe.subscribe(DiagnosticArray, "/diagnostics")
    start_node("ultrasonic_driver", "--ros-args", "-p", f"device:={sonar.path}", "-p", "baudrate:=19200")
    status = wait_for_status(diagnostics, NODE, lambda s: "baud" in s.message, "a baud rate diagnosis")
    assert level(status) == ERROR
    assert ranges == []


def test_busy_port_is_reported_then_taken_when_free(sonar, probe, start_node):
    holder = SerialTransport(sonar.path, 9600)
    holder.open()
    ranges = probe.subscribe(Range, TOPIC, qos_profile_sensor_data)
    diagnostics = probe.subscribe(DiagnosticArray, "/diagnostics")
    start_node("ultrasonic_driver", "--ros-args", "-p", f"device:={sonar.path}", "-p", "reconnect_max_delay:=0.5")
    wait_for_status(diagnostics, NODE, lambda s: "busy" in s.message, "a busy-device diagnosis")
    holder.close()
    wait_until(lambda: len(ranges) >= 2, TIMEOUT, "ranges once the port is free")


def test_no_device_configured_stays_up_reports_and_publishes_nothing(probe, start_node):
    ranges = probe.subscribe(Range, TOPIC, qos_profile_sensor_data)
    diagnostics = probe.subscribe(DiagnosticArray, "/diagnostics")
    proc = start_node("ultrasonic_driver")
    status = wait_for_status(diagnostics, NODE, lambda s: "no device configured" in s.message, "the diagnosis")
    assert level(status) == ERROR
    diagnostics.clear()
    wait_for_status(diagnostics, NODE, lambda s: True, "another report")
    assert proc.alive() and ranges == []


def test_sim_backend_parses_byte_frames_with_their_stamps(probe, start_node):
    node, topic = "/boom/ultrasonic_right", "/boom/ultrasonic/right/range"
    ranges = probe.subscribe(Range, topic, qos_profile_sensor_data)
    start_node("ultrasonic_driver", "--ros-args", "-p", "side:=right", "-p", "backend:=sim")
    pub = probe.node.create_publisher(ByteFrame, "/boom/sim/ultrasonic/right/raw", qos_profile_sensor_data)
    wait_until(lambda: pub.get_subscription_count() > 0, TIMEOUT, "the driver to subscribe")

    def send(data: bytes, sec: int) -> None:
        msg = ByteFrame(data=data)
        msg.header.stamp.sec = sec
        pub.publish(msg)

    # Best effort right after discovery may lose the first messages: repeat a frame until it is heard.
    wait_until(lambda: send(b"R0400\r", 99) or bool(ranges), TIMEOUT, "the first range", period=0.2)

    def tested() -> list:  # the warm-up frames (stamped 99) may still be arriving
        return [m for m in ranges if m.header.stamp.sec >= 100]

    chunks = [b"R0812\r", b"R0300\r", b"R5000\r", b"\x00\xffR12R1000\r"]
    for i, data in enumerate(chunks):
        send(data, 100 + i)
        wait_until(lambda n=i: len(tested()) > n, TIMEOUT, f"the range of chunk {i}")
    send(b"R0999", 104)  # an unfinished frame: nothing yet
    out = tested()
    values = [m.range for m in out]
    assert values[0] == pytest.approx(0.812)
    assert values[1] == -math.inf and values[2] == math.inf
    assert values[3] == pytest.approx(1.0)
    assert [m.header.stamp.sec for m in out[:4]] == [100, 101, 102, 103]
    send(b"\r", 105)
    wait_until(lambda: len(tested()) >= 5, TIMEOUT, "the frame completed by the next chunk")
    assert tested()[4].range == pytest.approx(0.999)
    assert all(m.header.frame_id == "sonar_right" for m in ranges)
    probe.wait_for_node(node)


def test_parameters_are_validated_and_apply_live(sonar, probe, start_node):
    ranges = probe.subscribe(Range, TOPIC, qos_profile_sensor_data)
    start_node("ultrasonic_driver", "--ros-args", "-p", f"device:={sonar.path}")
    wait_until(lambda: len(ranges) >= 1, TIMEOUT, "a range")
    refused = set_parameter(probe, NODE, "min_code_mm", 6000)
    assert not refused.successful and "no_target_code_mm" in refused.reason
    refused = set_parameter(probe, NODE, "field_of_view", 7.0)
    assert not refused.successful and "3.0" in refused.reason  # the descriptor's range, named
    assert set_parameter(probe, NODE, "temperature_compensation", True).successful
    assert set_parameter(probe, NODE, "air_temperature", 40.0).successful
    factor = math.sqrt((273.15 + 40.0) / (273.15 + 20.0))  # c(40 degC) / c(20 degC)
    ranges.clear()
    wait_until(lambda: ranges and abs(ranges[-1].range - 0.8 * factor) < 1e-5, TIMEOUT, "compensated ranges")
    assert ranges[-1].max_range == pytest.approx(4.999 * factor, rel=1e-6)


def test_lifecycle_without_autostart(sonar, probe, start_node):
    ranges = probe.subscribe(Range, TOPIC, qos_profile_sensor_data)
    start_node("ultrasonic_driver", "--ros-args", "-p", f"device:={sonar.path}", "-p", "autostart:=false")
    for transition in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
        result = call(probe, ChangeState, f"{NODE}/change_state",
                      ChangeState.Request(transition=Transition(id=transition)))
        assert result.success
        if transition == Transition.TRANSITION_CONFIGURE:
            assert ranges == []  # configured, not active: nothing published yet
    wait_until(lambda: len(ranges) >= 2, TIMEOUT, "ranges once active")
    result = call(probe, ChangeState, f"{NODE}/change_state",
                  ChangeState.Request(transition=Transition(id=Transition.TRANSITION_DEACTIVATE)))
    assert result.success


def test_sim_backend_without_a_simulator_says_what_is_missing(probe, start_node):
    diagnostics = probe.subscribe(DiagnosticArray, "/diagnostics")
    start_node("ultrasonic_driver", "--ros-args", "-p", "backend:=sim", "-p", "frame_timeout:=0.2")
    status = wait_for_status(diagnostics, NODE, lambda s: "simulator" in s.message, "the diagnosis")
    assert level(status) == ERROR and "sim/ultrasonic/left/raw" in status.message


def test_a_silent_sensor_is_said_on_the_console_with_back_off(sonar, probe, start_node):
    ranges = probe.subscribe(Range, TOPIC, qos_profile_sensor_data)
    diagnostics = probe.subscribe(DiagnosticArray, "/diagnostics")
    proc = start_node("ultrasonic_driver", "--ros-args", "-p", f"device:={sonar.path}", "-p", "frame_timeout:=0.2")
    wait_until(lambda: len(ranges) >= 2, TIMEOUT, "ranges")
    sonar.silent = True
    wait_until(lambda: "no valid frame for 0.20 s (no data: check the sensor's power" in proc.stderr(), TIMEOUT,
               "the silence on the console")
    wait_for_status(diagnostics, NODE,
                    lambda s: float({kv.key: kv.value for kv in s.values}.get("retry_delay", 0)) >= 1.0,
                    "the reopen backing off (an opened port is not a sensor that talks)", timeout=30.0)
    sonar.silent = False
    count = len(ranges)
    wait_until(lambda: len(ranges) > count + 2, 30.0, "ranges once it talks again")


def test_help_prints_and_exits(start_node):
    proc = start_node("ultrasonic_driver", "--help")
    wait_until(lambda: not proc.alive(), TIMEOUT, "the exit")
    assert proc.stop() == 0
    assert "usage: ultrasonic_driver" in proc.stdout() and "frame_timeout" in proc.stdout()
