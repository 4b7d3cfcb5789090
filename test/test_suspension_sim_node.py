"""The `suspension_sim` node as a process: /clock, the sensors' MaxSonar frames, the motor
controller's answers to Jrk bytes, the ground truth on sim/state, its parameters and bad input."""
from __future__ import annotations

import itertools
import math
import re
import struct
import subprocess

import pytest
from rosgraph_harness import BIN, wait_until

NODE = "/boom/suspension_sim"
FRAME = re.compile(rb"R(\d{4})\r")


def _start(start_node, *params: str):
    args = ["--ros-args"]
    for p in params:
        args += ["-p", p]
    return start_node("suspension_sim", *args)


def _with_crc(packet: bytes) -> bytes:
    # the simulated Jrk has "Enable CRC", as the actuator driver's default: CRC-7 (0x91, LSB first) appended
    crc = 0
    for byte in packet:
        crc ^= byte
        for _ in range(8):
            crc = (crc ^ 0x91) >> 1 if crc & 1 else crc >> 1
    return packet + bytes([crc])


def _jrk_set_target(counts: int) -> bytes:
    # Jrk G2 compact protocol: 0xC0 + the low 5 bits, then the high 7 bits
    return _with_crc(bytes([0xC0 + (counts & 0x1F), (counts >> 5) & 0x7F]))


def _jrk_get_variables(offset: int, length: int) -> bytes:
    return _with_crc(bytes([0xE5, offset, length]))


@pytest.fixture
def slanted(probe, start_node):
    from boom_slope_msgs.msg import ByteFrame, SuspensionState
    from rosgraph_msgs.msg import Clock

    from boom_slope.nodes.runtime import SENSOR_QOS

    clock = probe.subscribe(Clock, "/clock", 10)
    state = probe.subscribe(SuspensionState, "/boom/sim/state", SENSOR_QOS)
    left = probe.subscribe(ByteFrame, "/boom/sim/ultrasonic/left/raw", SENSOR_QOS)
    right = probe.subscribe(ByteFrame, "/boom/sim/ultrasonic/right/raw", SENSOR_QOS)
    answers = probe.subscribe(ByteFrame, "/boom/sim/actuator/raw_out", SENSOR_QOS)
    raw_in = probe.node.create_publisher(ByteFrame, "/boom/sim/actuator/raw_in", SENSOR_QOS)
    proc = _start(start_node, "scenario:=slanted_step", "preset:=lab_cable", "rate_factor:=3.0",
                  "autostart:=true")
    probe.wait_for_node(NODE, timeout=30.0)
    return {"proc": proc, "clock": clock, "state": state, "left": left, "right": right, "answers": answers,
            "raw_in": raw_in}


def _sim_time(msgs) -> float:
    return msgs[-1].header.stamp.sec + msgs[-1].header.stamp.nanosec * 1e-9 if msgs else -1.0


def test_clock_state_and_sensor_frames(slanted):
    # past the 1 s ramp onto the slope
    wait_until(lambda: _sim_time(slanted["state"]) > 2.0 and len(slanted["left"]) >= 5 and len(slanted["right"]) >= 5,
               60.0, "sim/state and both sensors' frames")
    assert slanted["proc"].alive(), slanted["proc"].stderr()
    ticks = [c.clock.sec + c.clock.nanosec * 1e-9 for c in list(slanted["clock"])]
    assert len(ticks) > 10 and all(b > a for a, b in itertools.pairwise(ticks)), "the clock must advance"
    states = list(slanted["state"])
    s = states[-1]
    assert s.scenario == "slanted_step" and s.header.frame_id == "base_link"
    assert s.field_slope == pytest.approx(0.0873) and s.frame_roll == pytest.approx(0.0873)
    assert s.roll_to_field == pytest.approx(s.boom_roll - s.field_slope, abs=1e-12)
    for side in ("left", "right"):
        frames = list(slanted[side])
        assert all(f.header.frame_id == f"sonar_{side}" for f in frames)
        values = []
        for f in frames:
            m = FRAME.fullmatch(bytes(f.data))
            assert m, f"not a MaxSonar frame: {bytes(f.data)!r}"
            values.append(int(m.group(1)) / 1000.0)
        # the frames say the sensors' heights over the floor (perpendicular to the 5° slope)
        height = getattr(s, f"height_{side}")
        good = [v for v in values[-5:] if abs(v - height * math.cos(0.0873)) < 0.1]
        assert len(good) >= 4, (values, height)


def test_motor_controller_answers_the_driver(slanted):
    from boom_slope_msgs.msg import ByteFrame

    wait_until(lambda: len(slanted["state"]) >= 3, 60.0, "sim/state")
    start_u = slanted["state"][-1].actuator_position
    msg = ByteFrame()
    msg.data = list(_jrk_set_target(2400) + _jrk_get_variables(0x04, 4))  # feedback, scaled feedback
    # publish until the subscription is matched and an answer comes back
    wait_until(lambda: (slanted["raw_in"].publish(msg) or True) and len(slanted["answers"]) > 0, 30.0,
               "an answer from the emulated motor controller")
    data = bytes(slanted["answers"][0].data)
    assert len(data) == 4
    feedback, scaled = struct.unpack("<HH", data)
    assert 0 <= feedback <= 4095 and 0 <= scaled <= 4095
    # target 2400 counts is above the rest position: the actuator moves up
    wait_until(lambda: slanted["state"][-1].actuator_position > start_u + 0.05, 60.0, "the actuator moving")


def test_rate_factor_is_validated_live(slanted):
    cli = [str(BIN / "boom-slope"), "param", "set", NODE]
    out = subprocess.run([*cli, "rate_factor", "0.0"], capture_output=True, text=True, timeout=60)
    assert out.returncode != 0 and "rate_factor" in out.stderr
    out = subprocess.run([*cli, "rate_factor", "2"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    out = subprocess.run([*cli, "preset", "paper_pendulum"], capture_output=True, text=True, timeout=60)
    assert out.returncode != 0  # read-only: the machine does not change under a running simulation
    assert slanted["proc"].alive()


def test_waits_for_start_then_runs(probe, start_node):
    from boom_slope_msgs.msg import SuspensionState
    from std_srvs.srv import Trigger

    from boom_slope.nodes.runtime import SENSOR_QOS

    state = probe.subscribe(SuspensionState, "/boom/sim/state", SENSOR_QOS)
    _start(start_node, "scenario:=two_plate_bench", "rate_factor:=4.0")
    probe.wait_for_node(NODE, timeout=30.0)
    wait_until(lambda: len(state) >= 2, 30.0, "the waiting simulator's t = 0 state")
    assert _sim_time(state) == 0.0
    client = probe.node.create_client(Trigger, f"{NODE}/start")
    assert client.wait_for_service(timeout_sec=30.0)
    for expected in ("started two_plate_bench", "already running"):
        future = client.call_async(Trigger.Request())
        wait_until(future.done, 30.0, "the start service's answer")
        assert future.result().success and expected in future.result().message
    wait_until(lambda: _sim_time(state) > 1.0, 60.0, "simulated time advancing after ~/start")


@pytest.mark.parametrize("rate_param, period", [
    (None, 0.02),  # lab_cable's 50 Hz loop: its first tick is at 0.02 s
    ("lockstep_controller_rate:=25.0", 0.04),  # a controller file's other rate, as boom-slope sim passes it
])
def test_a_stage_named_in_lockstep_expect_is_waited_for_from_the_start(probe, start_node, rate_param, period):
    import time

    from boom_slope_msgs.msg import ControllerStatus
    from rosgraph_msgs.msg import Clock

    from boom_slope.nodes.runtime import SENSOR_QOS, seconds_to_stamp

    clock = probe.subscribe(Clock, "/clock", 10)

    def now() -> float:
        return clock[-1].clock.sec + clock[-1].clock.nanosec * 1e-9 if clock else -1.0

    # no estimator, no driver: only the controller (this probe) is named, with a timeout the test
    # cannot reach, so that nothing is given up
    _start(start_node, "scenario:=slanted_step", "preset:=lab_cable", "autostart:=true", "rate_factor:=50.0",
           "lockstep_expect:=controller", "lockstep_timeout:=120.0", *([rate_param] if rate_param else []))
    probe.wait_for_node(NODE, timeout=30.0)
    wait_until(lambda: len(clock) >= 2, 30.0, "the simulator's t = 0 clock")
    time.sleep(1.5)  # at 50x, 75 s of sim time, were it not waiting for a controller to appear
    assert now() == 0.0
    status = probe.node.create_publisher(ControllerStatus, "/boom/controller/status", SENSOR_QOS)
    # there: it steps up to the controller's first tick and waits for it
    wait_until(lambda: now() >= period - 1e-9, 30.0, "steps up to the first tick")
    time.sleep(1.0)
    assert now() <= period + 1e-9
    for k in range(1, 6):  # five ticks answered: five periods, no more
        msg = ControllerStatus()
        msg.header.stamp = seconds_to_stamp(k * period)
        status.publish(msg)
        wait_until(lambda k=k: now() >= (k + 1) * period - 1e-9, 30.0, f"steps after tick {k}")
    time.sleep(1.0)
    assert now() <= 6 * period + 1e-9


@pytest.mark.parametrize("param, words", [
    ("preset:=no_such_machine", ["unknown preset 'no_such_machine'", "lab_cable"]),
    ("scenario:=no_such_scenario", ["unknown scenario 'no_such_scenario'", "hill_drive"]),
    ("plant_rate:=5.0", ["plant_rate", "10.0"]),
    ("lockstep_expect:=estimator,contoller", ["unknown lockstep stage 'contoller'", "controller"]),
])
def test_bad_parameters_stop_the_node_with_the_reason(start_node, param, words):
    proc = _start(start_node, param)
    proc.popen.wait(timeout=60)
    err = proc.stderr()
    assert proc.popen.returncode == 2, err
    for word in words:
        assert word in err
    assert "Traceback" not in err


def test_the_imus_are_published_as_rep_145_raw_imus(probe, start_node):
    from sensor_msgs.msg import Imu

    from boom_slope.nodes.runtime import SENSOR_QOS

    imus = {name: probe.subscribe(Imu, f"/boom/imu/{name}", SENSOR_QOS) for name in ("frame", "boom")}
    _start(start_node, "scenario:=slanted_step", "preset:=lab_cable", "rate_factor:=2.0", "autostart:=true")
    wait_until(lambda: all(len(m) >= 50 for m in imus.values()), 60.0, "50 samples of each IMU")
    for name, msgs in imus.items():
        got = list(msgs)
        assert {m.header.frame_id for m in got} == {f"imu_{name}_link"}
        assert all(m.orientation_covariance[0] == -1.0 for m in got)  # no orientation
        assert all(m.angular_velocity_covariance[0] > 0.0 and m.linear_acceleration_covariance[0] > 0.0 for m in got)
        stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in got]
        assert all(b > a for a, b in itertools.pairwise(stamps))
        # the preset's 100 Hz, in simulated time (the median spacing: a loaded machine may drop some
        # best-effort messages on the way)
        spacing = sorted(b - a for a, b in itertools.pairwise(stamps))[len(stamps) // 2]
        assert spacing == pytest.approx(0.01, abs=0.002)
        # gravity, the boom and the frame near level
        assert all(abs(math.hypot(m.linear_acceleration.y, m.linear_acceleration.z) - 9.81) < 1.0 for m in got)
