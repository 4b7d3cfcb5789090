"""The `actuator_driver` executable as a process: serial through the Jrk emulator on a pty, the sim
backend against a JrkDevice in the test process, the watchdog, refused commands, device errors,
unplug and replug, no device, and the stop on exit. What must not happen is checked after the
driver has demonstrably had the chance (device exchanges and commands counted), not after a sleep."""
from __future__ import annotations

import signal
import time

import pytest
from boom_slope_msgs.msg import ActuatorCommand, ByteFrame
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rclpy.qos import qos_profile_sensor_data
from rosgraph_harness import wait_until
from sensor_msgs.msg import JointState

from boom_slope.drivers.actuator import Calibration
from boom_slope.drivers.jrk import JrkError
from boom_slope.drivers.jrk_device import JrkDevice, JrkSettings
from boom_slope.drivers.jrk_emulator import CONFIGURED_SERIAL_TIMEOUT, JrkEmulator
from boom_slope.drivers.servo_motor import ServoMotorModel
from boom_slope.nodes.runtime import RELIABLE_QOS

TIMEOUT = 20.0
NODE = "/boom/actuator_driver"
CAL = Calibration()  # the driver's default calibration
OK, WARN, ERROR = 0, 1, 2


def level(status: DiagnosticStatus) -> int:
    return status.level[0] if isinstance(status.level, bytes) else int(status.level)


def wait_for_status(diagnostics, task, predicate, what, timeout=TIMEOUT):
    found = []

    def check():
        for array in list(diagnostics):
            for s in array.status:
                if s.name == f"{NODE}: {task}" and predicate(s):
                    found.append(s)
                    return True
        return False

    wait_until(check, timeout, what)
    return found[0]


class Commander:
    """Publishes an ActuatorCommand at 20 Hz from the probe's executor while `command` is set."""

    def __init__(self, probe):
        self.pub = probe.node.create_publisher(ActuatorCommand, "/boom/actuator/command", RELIABLE_QOS)
        self.command: ActuatorCommand | None = None
        self.published = 0
        self.timer = probe.node.create_timer(0.05, self._tick)

    def position(self, position, max_velocity=0.5):
        self.command = ActuatorCommand(mode=ActuatorCommand.MODE_POSITION, position=position,
                                       max_velocity=max_velocity)

    def _tick(self):
        if self.command is not None:
            self.pub.publish(self.command)
            self.published += 1


@pytest.fixture
def jrk(tmp_path):
    device = JrkDevice(feedback=CAL.target(0.0), crc=True,  # set up as the README says
                       settings=JrkSettings(serial_timeout=CONFIGURED_SERIAL_TIMEOUT))
    emulator = JrkEmulator(tmp_path / "jrk", 9600, device,
                           ServoMotorModel(counts=float(CAL.target(0.0)), max_speed=3000.0), period=0.002)
    emulator.start()
    yield emulator
    emulator.stop()


def device_exchanges(jrk) -> int:
    with jrk.lock:
        return jrk.device.stats.commands


def wait_driver_cycles(jrk, cycles: int, what: str, cmd: Commander | None = None, commands: int = 0):
    """Until the driver has spoken to the device `cycles` more times (and, with `cmd`, `commands` more
    commands were published to it): the chance for whatever must not happen to have happened."""
    start, published = device_exchanges(jrk), cmd.published if cmd else 0
    wait_until(lambda: device_exchanges(jrk) >= start + cycles and (cmd is None or cmd.published >= published + commands),
               TIMEOUT, what)


def near(states, position, tol=0.003):
    return bool(states) and abs(states[-1].position[0] - position) < tol


def test_serial_position_command_moves_the_actuator_and_reports_its_state(jrk, probe, start_node):
    states = probe.subscribe(JointState, "/boom/actuator/state")
    start_node("actuator_driver", "--ros-args", "-p", f"device:={jrk.path}")
    wait_until(lambda: len(states) >= 3, TIMEOUT, "joint states")
    assert states[-1].name == ["boom_tilt_actuator"]
    assert states[-1].position[0] == pytest.approx(0.0, abs=0.001)
    cmd = Commander(probe)
    cmd.position(0.12, max_velocity=0.5)
    wait_until(lambda: near(states, 0.12), TIMEOUT, "the actuator at 0.12 rad")
    with jrk.lock:
        assert jrk.device.target == CAL.target(0.12)
        assert jrk.device.stats.protocol_errors == 0


def test_lifecycle_without_autostart(jrk, probe, start_node):
    """Under a lifecycle manager: configure opens the device (nothing published), activate publishes
    and follows commands, deactivate holds the actuator where it is (commands are ignored), cleanup
    switches the motor off."""
    states = probe.subscribe(JointState, "/boom/actuator/state")
    start_node("actuator_driver", "--ros-args", "-p", f"device:={jrk.path}", "-p", "autostart:=false")

    def transition(transition_id):
        return probe.call(ChangeState, f"{NODE}/change_state",
                          ChangeState.Request(transition=Transition(id=transition_id)), TIMEOUT)

    assert transition(Transition.TRANSITION_CONFIGURE).success
    wait_until(lambda: jrk.device.stats.commands > 0, TIMEOUT, "the device opened and spoken to")
    wait_driver_cycles(jrk, 20, "20 device exchanges while configured")  # its feedback answers came back
    assert states == []  # configured, not active
    assert transition(Transition.TRANSITION_ACTIVATE).success
    wait_until(lambda: len(states) >= 3, TIMEOUT, "joint states once active")
    cmd = Commander(probe)
    cmd.position(0.05)
    wait_until(lambda: near(states, 0.05), TIMEOUT, "the actuator at 0.05 rad")
    assert transition(Transition.TRANSITION_DEACTIVATE).success
    cmd.position(0.15)  # an inactive driver must not follow it
    wait_driver_cycles(jrk, 20, "device exchanges and commands after the deactivation", cmd, commands=5)
    with jrk.lock:
        # held where it was (within the 3 mrad the move was judged by), nowhere near 0.15 rad
        assert CAL.target(0.044) <= jrk.device.target <= CAL.target(0.056), "deactivated, but the target moved"
    assert transition(Transition.TRANSITION_CLEANUP).success
    wait_until(lambda: not jrk.device.motor_enabled, TIMEOUT, "the motor off on cleanup")


def test_wrong_baud_rate_is_diagnosed_and_nothing_moves(jrk, probe, start_node):
    """The driver at 19200 baud, the Jrk at 9600: garbage both ways. Nothing is published, the
    motor never runs, and the diagnosis names the baud rate."""
    states = probe.subscribe(JointState, "/boom/actuator/state")
    diagnostics = probe.subscribe(DiagnosticArray, "/diagnostics")
    start_node("actuator_driver", "--ros-args", "-p", f"device:={jrk.path}", "-p", "baudrate:=19200")
    cmd = Commander(probe)
    cmd.position(0.1)
    status = wait_for_status(diagnostics, "device", lambda s: "baud rate (19200)" in s.message, "the diagnosis")
    assert level(status) == ERROR
    assert states == []
    with jrk.lock:
        assert not jrk.device.motor_enabled and jrk.device.target != CAL.target(0.1)


def test_watchdog_holds_when_commands_stop_and_says_so(jrk, probe, start_node):
    states = probe.subscribe(JointState, "/boom/actuator/state")
    diagnostics = probe.subscribe(DiagnosticArray, "/diagnostics")
    start_node("actuator_driver", "--ros-args", "-p", f"device:={jrk.path}", "-p", "command_timeout:=0.3",
               "-p", "max_velocity:=0.05", "-p", "watchdog:=hold")
    wait_until(lambda: len(states) >= 1, TIMEOUT, "joint states")
    cmd = Commander(probe)
    cmd.position(0.2, max_velocity=0.05)  # slow: still moving when the commands stop
    wait_until(lambda: states and states[-1].position[0] > 0.02, TIMEOUT, "motion")
    cmd.command = None
    status = wait_for_status(diagnostics, "actuator", lambda s: "watchdog" in s.message, "the watchdog report")
    assert level(status) == WARN and "command_timeout" in status.message
    with jrk.lock:
        held = jrk.device.target
    diagnostics.clear()
    wait_for_status(diagnostics, "actuator", lambda s: "watchdog" in s.message, "a second report")
    with jrk.lock:
        assert jrk.device.target == held  # holding, not creeping on towards 0.2
    assert CAL.position(held) < 0.19


def test_exit_stops_the_motor_while_the_context_is_up(jrk, probe, start_node):
    states = probe.subscribe(JointState, "/boom/actuator/state")
    proc = start_node("actuator_driver", "--ros-args", "-p", f"device:={jrk.path}")
    cmd = Commander(probe)
    cmd.position(0.05)
    wait_until(lambda: near(states, 0.05), TIMEOUT, "the actuator at 0.05 rad")
    with jrk.lock:
        assert jrk.device.motor_enabled
    assert proc.stop(signal.SIGTERM) == 0
    wait_until(lambda: not jrk.device.motor_enabled, TIMEOUT, "the motor off command")
    with jrk.lock:
        assert jrk.device.error_flags_halting & (1 << JrkError.AWAITING_COMMAND)


def test_refused_commands_are_reported_and_change_nothing(jrk, probe, start_node):
    states = probe.subscribe(JointState, "/boom/actuator/state")
    diagnostics = probe.subscribe(DiagnosticArray, "/diagnostics")
    start_node("actuator_driver", "--ros-args", "-p", f"device:={jrk.path}")
    wait_until(lambda: len(states) >= 1, TIMEOUT, "joint states")
    cmd = Commander(probe)
    cmd.command = ActuatorCommand(mode=ActuatorCommand.MODE_POSITION, position=0.1, max_velocity=0.0)
    status = wait_for_status(diagnostics, "actuator",
                             lambda s: any(kv.key == "commands_rejected" and int(kv.value) > 0 for kv in s.values),
                             "the refusal in diagnostics")
    values = {kv.key: kv.value for kv in status.values}
    assert "max_velocity must be > 0" in values["last_rejection"]
    assert states[-1].position[0] == pytest.approx(0.0, abs=0.001)


def test_device_errors_are_surfaced(jrk, probe, start_node):
    diagnostics = probe.subscribe(DiagnosticArray, "/diagnostics")
    start_node("actuator_driver", "--ros-args", "-p", f"device:={jrk.path}")
    Commander(probe).position(0.0)
    wait_for_status(diagnostics, "device", lambda s: level(s) == OK, "a healthy device")
    with jrk.lock:
        jrk.device.set_condition(JrkError.NO_POWER, True)
    status = wait_for_status(diagnostics, "device", lambda s: "no_power" in s.message, "the no-power error")
    assert level(status) == ERROR


def test_unplug_and_replug_without_a_restart(jrk, probe, start_node):
    states = probe.subscribe(JointState, "/boom/actuator/state")
    diagnostics = probe.subscribe(DiagnosticArray, "/diagnostics")
    start_node("actuator_driver", "--ros-args", "-p", f"device:={jrk.path}", "-p", "reconnect_max_delay:=0.5")
    wait_until(lambda: len(states) >= 2, TIMEOUT, "joint states")
    jrk.unplug()
    wait_for_status(diagnostics, "device", lambda s: level(s) == ERROR, "the loss reported")
    count = len(states)
    diagnostics.clear()
    wait_for_status(diagnostics, "device", lambda s: level(s) == ERROR, "a second report")
    assert len(states) == count
    jrk.replug()
    wait_until(lambda: len(states) > count + 2, TIMEOUT, "joint states after the replug")


def test_no_device_configured_stays_up_and_publishes_nothing(probe, start_node):
    states = probe.subscribe(JointState, "/boom/actuator/state")
    diagnostics = probe.subscribe(DiagnosticArray, "/diagnostics")
    proc = start_node("actuator_driver")
    status = wait_for_status(diagnostics, "device", lambda s: "no device configured" in s.message, "the report")
    assert level(status) == ERROR
    diagnostics.clear()
    wait_for_status(diagnostics, "device", lambda s: True, "another report")
    assert proc.alive() and states == []


def test_sim_backend_talks_to_a_simulated_device(probe, start_node):
    """The test process plays the simulator: the driver's bytes go to a JrkDevice, its answers come
    back as ByteFrames stamped with the device's time."""
    device = JrkDevice(feedback=CAL.target(0.0), crc=True)  # the simulator's Jrk has "Enable CRC", as the driver
    answers = probe.node.create_publisher(ByteFrame, "/boom/sim/actuator/raw_out", qos_profile_sensor_data)

    def on_bytes(msg):
        reply = device.receive(bytes(msg.data), 0.0)
        device.set_feedback(device.target)  # an ideal actuator: instantly where it is told
        if reply:
            out = ByteFrame(data=reply)
            out.header.stamp = probe.node.get_clock().now().to_msg()
            answers.publish(out)

    probe.node.create_subscription(ByteFrame, "/boom/sim/actuator/raw_in", on_bytes, qos_profile_sensor_data)
    states = probe.subscribe(JointState, "/boom/actuator/state")
    start_node("actuator_driver", "--ros-args", "-p", "backend:=sim")
    wait_until(lambda: len(states) >= 3, TIMEOUT, "joint states from the simulated device")
    Commander(probe).position(-0.1, max_velocity=1.0)
    wait_until(lambda: near(states, -0.1, tol=0.001), TIMEOUT, "the simulated actuator at -0.1")
    assert device.target == CAL.target(-0.1)


def test_watchdog_stops_the_motor_by_default(jrk, probe, start_node):
    states = probe.subscribe(JointState, "/boom/actuator/state")
    diagnostics = probe.subscribe(DiagnosticArray, "/diagnostics")
    start_node("actuator_driver", "--ros-args", "-p", f"device:={jrk.path}", "-p", "command_timeout:=0.3")
    cmd = Commander(probe)
    cmd.position(0.05)
    wait_until(lambda: near(states, 0.05), TIMEOUT, "the actuator at 0.05 rad")
    cmd.command = None
    status = wait_for_status(diagnostics, "actuator", lambda s: "watchdog" in s.message, "the watchdog report")
    assert level(status) == WARN and "motor stopped" in status.message
    wait_until(lambda: not jrk.device.motor_enabled, TIMEOUT, "Stop motor")
    with jrk.lock:
        assert jrk.device.error_flags_halting & (1 << JrkError.AWAITING_COMMAND)


def test_a_killed_driver_is_stopped_by_the_device_s_own_serial_timeout(jrk, probe, start_node):
    states = probe.subscribe(JointState, "/boom/actuator/state")
    proc = start_node("actuator_driver", "--ros-args", "-p", f"device:={jrk.path}")
    cmd = Commander(probe)
    cmd.position(0.08)
    wait_until(lambda: near(states, 0.08), TIMEOUT, "the actuator at 0.08 rad")
    with jrk.lock:
        assert jrk.device.motor_enabled
    assert proc.stop(signal.SIGKILL) == -signal.SIGKILL  # no chance to send anything
    killed = time.monotonic()
    wait_until(lambda: not jrk.device.motor_enabled, TIMEOUT, "the device's serial timeout")
    stopped_after = time.monotonic() - killed
    with jrk.lock:
        assert jrk.device.error_flags_halting & (1 << JrkError.SERIAL_TIMEOUT), "stopped by something else"
        assert not jrk.device.error_flags_halting & (1 << JrkError.AWAITING_COMMAND), "the driver sent Stop motor"
    print(f"killed driver: motor stopped by the device {stopped_after:.3f} s after SIGKILL")


def test_a_device_without_serial_timeout_is_refused_and_said_on_the_console(tmp_path, probe, start_node):
    device = JrkDevice(feedback=CAL.target(0.0), crc=True)  # serial timeout 0: as from the factory
    emulator = JrkEmulator(tmp_path / "jrk0", 9600, device, ServoMotorModel(counts=float(CAL.target(0.0))))
    emulator.start()
    try:
        diagnostics = probe.subscribe(DiagnosticArray, "/diagnostics")
        proc = start_node("actuator_driver", "--ros-args", "-p", f"device:={emulator.path}")
        Commander(probe).position(0.1)
        status = wait_for_status(diagnostics, "device", lambda s: "refusing" in s.message, "the refusal")
        assert level(status) == ERROR and "serial timeout is off" in status.message
        wait_until(lambda: "refusing to drive the motor" in proc.stderr(), TIMEOUT, "the refusal on the console")
        with emulator.lock:
            assert not device.motor_enabled and device.target != CAL.target(0.1)
    finally:
        emulator.stop()


def test_a_mute_controller_is_an_error_at_once_backs_off_and_is_stopped_when_it_answers(jrk, probe, start_node):
    diagnostics = probe.subscribe(DiagnosticArray, "/diagnostics")
    states = probe.subscribe(JointState, "/boom/actuator/state")
    proc = start_node("actuator_driver", "--ros-args", "-p", f"device:={jrk.path}")
    cmd = Commander(probe)
    cmd.position(0.05)
    wait_until(lambda: near(states, 0.05), TIMEOUT, "the actuator at 0.05 rad")
    with jrk.lock:
        jrk.responding = False
    status = wait_for_status(diagnostics, "device", lambda s: level(s) == ERROR, "the loss reported")
    assert "motor stopped" in status.message or "lost" in status.message or "retrying" in status.message
    wait_until(lambda: "Stop motor sent" in proc.stderr(), TIMEOUT, "the fault on the console")
    wait_for_status(diagnostics, "device",
                    lambda s: float({kv.key: kv.value for kv in s.values}.get("retry_delay", 0)) >= 1.0,
                    "the reconnects backing off (a port that opens is not a device that answers)", timeout=30.0)
    with jrk.lock:
        jrk.responding = True
    wait_until(lambda: jrk.device.stats.commands > 0 and not jrk.device.motor_enabled, TIMEOUT,
               "Stop motor when the line comes back")
    count = len(states)
    wait_until(lambda: len(states) > count + 2, TIMEOUT, "feedback again")
    wait_until(lambda: near(states, 0.05), TIMEOUT, "commands followed again")


def test_a_missing_device_is_said_on_the_console(tmp_path, start_node):
    proc = start_node("actuator_driver", "--ros-args", "-p", f"device:={tmp_path / 'nothing'}",
                      "-p", "reconnect_max_delay:=0.5")
    wait_until(lambda: "does not exist" in proc.stderr(), TIMEOUT, "the missing device on the console")
    assert proc.alive()


def test_help_prints_and_exits(start_node):
    proc = start_node("actuator_driver", "--help")
    wait_until(lambda: not proc.alive(), TIMEOUT, "the exit")
    assert proc.stop() == 0
    out = proc.stdout()
    assert "usage: actuator_driver" in out and "require_serial_timeout" in out and "watchdog" in out
