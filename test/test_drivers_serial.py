"""The serial path end to end without ROS: pyserial on a pseudo-terminal, the device emulators on the
other side, the drivers' cores in between; unplug, replug, wrong baud rate, busy and missing devices."""
from __future__ import annotations

import math
import time

import pytest

from boom_slope.drivers.actuator import MODE_POSITION, ActuatorConfig, ActuatorDriverCore, byte_time
from boom_slope.drivers.jrk_device import JrkDevice, JrkSettings
from boom_slope.drivers.jrk_emulator import CONFIGURED_SERIAL_TIMEOUT, JrkEmulator
from boom_slope.drivers.jrk_host import JrkHost
from boom_slope.drivers.maxbotix import ReadingKind
from boom_slope.drivers.maxsonar_emulator import MaxSonarEmulator
from boom_slope.drivers.servo_motor import ServoMotorModel
from boom_slope.drivers.transport import DeviceLink, SerialTransport, TransportError
from boom_slope.drivers.ultrasonic import ERROR, OK, UltrasonicConfig, UltrasonicCore

TIMEOUT = 15.0  # generous: two shared cores


def poll(step, done, timeout=TIMEOUT, what="condition"):
    """Call `step()` every few ms until `done()`; fail after `timeout` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        step()
        if done():
            return
        time.sleep(0.005)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


@pytest.fixture
def sonar(tmp_path):
    emulator = MaxSonarEmulator(lambda t: 0.8 + 0.1 * math.sin(t), link=tmp_path / "sonar", rate=20.0)
    emulator.start()
    yield emulator
    emulator.stop()


class SensorReader:
    def __init__(self, path, baudrate=9600):
        self.transport = SerialTransport(str(path), baudrate)
        self.core = UltrasonicCore(UltrasonicConfig(baudrate=baudrate))
        self.samples = []
        self.errors = []

    def step(self):
        if not self.transport.is_open:
            return
        try:
            data = self.transport.read()
        except TransportError as exc:
            self.errors.append(str(exc))
            return
        if data:
            self.samples += self.core.feed(data, time.monotonic())


def test_ranges_arrive_through_a_real_serial_port(sonar):
    reader = SensorReader(sonar.path)
    reader.transport.open()
    poll(reader.step, lambda: len(reader.samples) >= 10, what="10 range frames")
    assert all(s.kind is ReadingKind.RANGE for s in reader.samples)
    assert all(0.69 <= s.range <= 0.91 for s in reader.samples)
    assert reader.core.parser.stats.frames_garbled == 0
    reader.transport.close()


def test_unplug_is_reported_and_replug_resumes(sonar):
    reader = SensorReader(sonar.path)
    reader.transport.open()
    poll(reader.step, lambda: len(reader.samples) >= 3, what="frames before unplugging")
    sonar.unplug()
    poll(reader.step, lambda: bool(reader.errors), what="the driver to notice the unplug")
    assert "lost" in reader.errors[0] and not reader.transport.is_open
    with pytest.raises(TransportError, match="does not exist"):
        reader.transport.open()
    sonar.replug()
    reader.transport.open()
    before = len(reader.samples)
    poll(reader.step, lambda: len(reader.samples) >= before + 3, what="frames after replugging")


def test_wrong_baud_rate_gives_garbage_and_says_so(sonar):
    reader = SensorReader(sonar.path, baudrate=19200)
    reader.transport.open()
    reader.core.status(time.monotonic())  # start the diagnostic window
    poll(reader.step, lambda: reader.core.parser.stats.bytes_in >= 60, what="bytes at the wrong speed")
    assert reader.core.parser.stats.frames_good == 0
    level, message, _ = reader.core.status(time.monotonic())
    assert level == ERROR and "baud rate" in message


def test_a_silent_sensor_is_noticed(sonar):
    sonar.silent = True
    reader = SensorReader(sonar.path)
    reader.transport.open()
    opened = time.monotonic()
    poll(reader.step, lambda: reader.core.check_silence(time.monotonic(), opened), what="the silence")
    level, message, values = reader.core.status(time.monotonic())
    assert level == ERROR and "not answering" in message and values["timeouts"] == 1
    before = len(reader.samples)  # a frame sent before the silence may have been read
    sonar.silent = False
    poll(reader.step, lambda: len(reader.samples) > before, what="frames once it talks again")
    assert reader.core.status(time.monotonic())[0] == OK


def test_busy_and_missing_devices_are_refused_with_the_reason(sonar, tmp_path):
    first = SerialTransport(sonar.path, 9600)
    first.open()
    with pytest.raises(TransportError, match="busy"):
        SerialTransport(sonar.path, 9600).open()
    first.close()
    with pytest.raises(TransportError, match="does not exist"):
        SerialTransport(str(tmp_path / "nothing"), 9600).open()
    with pytest.raises(TransportError, match="no device configured"):
        SerialTransport("", 9600)
    not_a_tty = tmp_path / "file"
    not_a_tty.write_text("x")
    with pytest.raises(TransportError, match=r"not a serial port|cannot open"):
        SerialTransport(str(not_a_tty), 9600).open()


def test_device_link_backs_off_and_resets():
    link = DeviceLink("serial '/dev/x'", min_delay=0.5, max_delay=2.0)
    assert link.due(0.0)
    delays = []
    for _ in range(4):
        link.failed(0.0, "missing")
        delays.append(link.retry_delay)
    assert delays == [0.5, 1.0, 2.0, 2.0]
    assert not link.due(1.9) and link.due(2.0)
    link.opened(2.0)
    assert link.connected and "connected" in link.describe(3.0)
    link.lost(4.0, "silent")  # opened, but the device never answered: the back-off goes on
    assert not link.connected and not link.due(5.9) and link.due(6.0) and "silent" in link.describe(4.2)
    link.opened(6.0)
    link.alive()  # it answered: the next loss retries quickly again
    assert link.retry_delay == 0.0
    link.lost(7.0, "EIO")
    assert not link.connected and link.due(7.5) and "EIO" in link.describe(7.2)


# -- the motor controller ----------------------------------------------------------------------

class ControllerDriver:
    """The actuator driver's loop, without ROS: a cycle every 40 ms, reads as often as possible."""

    def __init__(self, path, baudrate=9600, device_number=None, crc=False):
        self.transport = SerialTransport(str(path), baudrate)
        self.driver = ActuatorDriverCore(ActuatorConfig(max_velocity=1.0),
                                         JrkHost(device_number, crc, response_timeout=0.1),
                                         byte_time=byte_time(baudrate))
        self.states = []
        self.next_cycle = 0.0
        self.errors = []

    def step(self, command=None):
        t = time.monotonic()
        try:
            data = self.transport.read()
            if data:
                self.states += self.driver.receive(data, t)
            if t >= self.next_cycle:
                self.next_cycle = t + 0.04
                if command is not None:
                    self.driver.core.command(*command, t)
                self.transport.write(self.driver.cycle(t))
        except TransportError as exc:
            self.errors.append(str(exc))


@pytest.fixture
def jrk(tmp_path):
    device = JrkDevice(feedback=1000, settings=JrkSettings(serial_timeout=CONFIGURED_SERIAL_TIMEOUT))
    emulator = JrkEmulator(tmp_path / "jrk", 9600, device, ServoMotorModel(counts=1000.0, max_speed=3000.0))
    emulator.start()
    yield emulator
    emulator.stop()


@pytest.mark.parametrize("device_number", [None, 11], ids=["compact", "pololu"])
def test_actuator_reaches_a_commanded_position_over_the_serial_line(jrk, device_number):
    ctl = ControllerDriver(jrk.path, device_number=device_number)
    ctl.transport.open()
    target = 0.1
    command = (MODE_POSITION, target, 0.0, 0.5)
    cal = ctl.driver.config.calibration
    poll(lambda: ctl.step(command), lambda: bool(ctl.states) and abs(ctl.states[-1].position - target) < 0.002,
         what="the actuator at 0.1 rad")
    with jrk.lock:
        assert jrk.device.target == cal.target(target)
        assert jrk.device.stats.protocol_errors == 0
    assert ctl.driver.host.stats.timeouts == 0 and ctl.driver.host.stats.rejected == 0
    # Never faster than the commanded 0.5 rad/s: the move took at least distance / speed, less the lag
    # behind the ramp the motor had when it started moving (the device's target is ahead by it; the
    # motor starts from rest, braked, when the first target arrives).
    start = ctl.states[0]
    moved = [s for s in ctl.states if abs(s.position - start.position) > 0.01]
    arrived = next(s for s in ctl.states if abs(s.position - target) < 0.002)
    lag = abs(moved[0].target_counts - moved[0].feedback_counts) * abs(cal.per_count)
    assert lag < 0.1, "the target ran far ahead of the motor"
    assert arrived.stamp - moved[0].stamp >= (abs(target - start.position) - 0.012 - lag) / 0.5


def test_a_controller_that_stops_answering_times_out_and_recovers(jrk):
    ctl = ControllerDriver(jrk.path)
    ctl.transport.open()
    poll(ctl.step, lambda: len(ctl.states) >= 3, what="feedback")
    jrk.responding = False
    poll(ctl.step, lambda: ctl.driver.host.stats.consecutive_timeouts >= 3, what="timeouts")
    jrk.responding = True
    before = len(ctl.states)
    poll(ctl.step, lambda: len(ctl.states) > before + 2, what="feedback again")
    assert ctl.driver.host.stats.consecutive_timeouts == 0


def test_controller_unplug_and_replug(jrk):
    ctl = ControllerDriver(jrk.path)
    ctl.transport.open()
    poll(ctl.step, lambda: len(ctl.states) >= 2, what="feedback")
    jrk.unplug()
    poll(ctl.step, lambda: bool(ctl.errors), what="the unplug to be noticed")
    ctl.driver.device_lost()
    jrk.replug()
    ctl.transport.open()
    ctl.driver.start(time.monotonic())  # a new session: Stop motor, settings read back
    before = len(ctl.states)
    poll(ctl.step, lambda: len(ctl.states) > before + 2, what="feedback after replugging")


# -- the emulators by hand -----------------------------------------------------------------------

def run_emulator(module, *args):
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", module, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    first = proc.stdout.readline()
    return proc, first


def test_maxsonar_emulator_runs_by_hand(tmp_path):
    import signal

    link = tmp_path / "sonar"
    proc, first = run_emulator("boom_slope.drivers.maxsonar_emulator", "--link", str(link), "--range", "1.25",
                               "--rate", "20")
    try:
        assert "MaxSonar emulator on /dev/pts/" in first and str(link) in first
        reader = SensorReader(link)
        reader.transport.open()
        poll(reader.step, lambda: len(reader.samples) >= 2, what="frames from the emulator process")
        assert reader.samples[-1].range == pytest.approx(1.25)
        reader.transport.close()
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=TIMEOUT)
    assert proc.returncode == 0, err
    assert "sent" in out and not link.exists()


def test_jrk_emulator_runs_by_hand(tmp_path):
    import signal

    link = tmp_path / "jrk"
    proc, first = run_emulator("boom_slope.drivers.jrk_emulator", "--link", str(link), "--feedback", "1500")
    try:
        assert "Jrk G2 emulator on /dev/pts/" in first
        ctl = ControllerDriver(link, crc=True)  # the emulator requires the CRC, as a Jrk set up for the driver
        ctl.transport.open()
        poll(ctl.step, lambda: bool(ctl.states), what="feedback from the emulator process")
        assert ctl.states[-1].feedback_counts == 1500
        ctl.transport.close()
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=TIMEOUT)
    assert proc.returncode == 0, err
    assert "feedback" in out
