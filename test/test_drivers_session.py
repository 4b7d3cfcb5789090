"""The device-session core both driver nodes run, without ROS: open when due, lost, reconnect with
back-off that only an answering device resets, throttled console lines, the protocol core restarted
on every reopen (a half sensor frame never joins the next one), and `--help` in the shared entry."""
from __future__ import annotations

from itertools import pairwise

from boom_slope.drivers.session import ERROR, INFO, ConsoleThrottle, DeviceSession
from boom_slope.drivers.transport import TransportError
from boom_slope.drivers.ultrasonic import UltrasonicCore
from boom_slope.nodes.runtime import help_text, wants_help


class FakePort:
    """A transport whose device can be absent (open fails), present, or pulled out (reads fail)."""

    path, baudrate = "/dev/fake", 9600

    def __init__(self):
        self.present = True
        self.open_now = False
        self.incoming = bytearray()
        self.written = bytearray()
        self.opens = 0

    def open(self):
        if not self.present:
            raise TransportError("device '/dev/fake' does not exist (unplugged? check the cable)")
        self.open_now = True
        self.opens += 1

    def read(self):
        if not self.present:
            self.open_now = False
            raise TransportError("lost '/dev/fake': EIO")
        data, self.incoming = bytes(self.incoming), bytearray()
        return data

    def write(self, data):
        self.written += data

    def flush(self):
        pass

    def close(self):
        self.open_now = False


def test_a_missing_device_is_an_error_on_the_console_and_retried_with_back_off():
    port = FakePort()
    port.present = False
    session = DeviceSession("sensor on '/dev/fake'", port, min_delay=0.5, max_delay=4.0)
    attempts = []
    t = 0.0
    while t < 20.0:
        if session.link.due(t):
            attempts.append(t)
        session.poll(t)
        t = round(t + 0.1, 6)
    gaps = [b - a for a, b in pairwise(attempts)]
    assert gaps[:4] == [0.5, 1.0, 2.0, 4.0] and max(gaps) == 4.0
    notices = session.take_notices()
    assert notices[0].level == ERROR and "does not exist" in notices[0].text
    assert len(notices) <= 3, "throttled: one line, then at most one per 10 s"
    assert session.health(t)[0] == ERROR and "does not exist" in session.health(t)[1]


def test_a_device_that_opens_but_never_answers_backs_off_until_it_answers():
    port = FakePort()
    opened = []
    session = DeviceSession("motor controller", port, min_delay=0.5, max_delay=8.0, on_open=opened.append)
    t = 0.0
    for _ in range(4):  # opens fine, then the protocol core finds it silent
        while not session.connected:
            session.poll(t)
            t = round(t + 0.01, 6)
        session.lost(t, "no answer")
    assert len(opened) == 4 and session.link.retry_delay == 4.0  # 0.5, 1, 2, 4: not every 0.5 s
    while not session.connected:
        session.poll(t)
        t = round(t + 0.01, 6)
    session.alive()
    session.lost(t, "EIO")
    assert session.link.retry_delay == 0.5, "an answering device resets the back-off"
    texts = [n.text for n in session.take_notices()]
    assert any("lost: no answer" in x for x in texts) and any(x.startswith("opened /dev/fake") for x in texts)


def test_console_throttle_says_the_first_at_once_and_counts_the_rest():
    throttle = ConsoleThrottle(interval=10.0)
    assert throttle.say("lost", ERROR, "gone", 0.0).text == "gone"
    assert throttle.say("lost", ERROR, "gone", 1.0) is None
    assert throttle.say("other", INFO, "x", 1.0) is not None
    assert throttle.say("lost", ERROR, "gone", 12.0).text == "gone (1 more like this since)"


def test_a_half_frame_does_not_survive_a_reopen():
    """The issue's case: `R1`, unplug, replug, `234\\r` must not publish 1.234 m."""
    port = FakePort()
    core = UltrasonicCore()
    session = DeviceSession("sensor", port, on_open=lambda t: core.reopened())
    session.poll(0.0)
    port.incoming += b"R1"
    assert core.feed(session.poll(0.1), 0.1) == []
    port.present = False
    assert session.poll(0.2) is None and not session.connected
    port.present = True
    samples = []
    t = 0.3
    while t < 2.0:
        data = session.poll(t)
        if session.connected and not port.incoming and not samples and data == b"":
            port.incoming += b"234\rR1500\r"
        if data:
            samples += core.feed(data, t)
        t = round(t + 0.05, 6)
    assert [round(s.range, 3) for s in samples] == [1.5]
    assert core.parser.stats.bytes_discarded >= 2


def test_sim_session_is_connected_at_once_and_never_reads():
    started = []
    session = DeviceSession("simulated controller", None, on_open=started.append)
    session.start(3.0)
    assert session.connected and started == [3.0] and session.poll(4.0) is None and session.health(4.0) is None


def test_help_is_the_program_s_own_argument_only():
    assert wants_help(["actuator_driver", "--help"])
    assert wants_help(["actuator_driver", "-h", "--ros-args", "-p", "x:=1"])
    assert not wants_help(["actuator_driver", "--ros-args", "--help"])  # ROS's own, passed through
    assert not wants_help(["actuator_driver", "--ros-args", "-p", "device:=/dev/x"])
    from boom_slope.nodes import actuator_driver

    text = help_text(actuator_driver.ActuatorDriverNode, "actuator_driver")
    assert text.startswith("usage: actuator_driver") and "`actuator_driver`" in text
    assert "require_serial_timeout (default True)" in text and "watchdog (default 'stop')" in text


def test_sensor_diagnosis_puts_the_line_first_then_the_core():
    from boom_slope.drivers.ultrasonic import diagnose_sensor

    port = FakePort()
    core = UltrasonicCore()
    session = DeviceSession("sensor on '/dev/fake'", port, on_open=lambda t: core.reopened())
    port.present = False
    session.poll(0.0)
    level, message, values = diagnose_sensor(core, session, 0.1, True)
    assert level == ERROR and "does not exist" in message and values["connects"] == 0
    port.present = True
    session.poll(1.0)
    port.incoming += b"R0800\r"
    core.feed(session.poll(1.1), 1.1)
    assert diagnose_sensor(core, session, 1.2, True)[0] == 0  # OK
    assert diagnose_sensor(core, session, 1.3, False)[0] == 1  # WARN: inactive
    sim_core, sim_session = UltrasonicCore(), DeviceSession("simulated sensor", None)
    sim_session.start(0.0)
    assert sim_core.check_silence(2.0, 0.0)  # nothing on the topic for 2 s
    level, message, _ = diagnose_sensor(sim_core, sim_session, 2.0, True, "sim/ultrasonic/left/raw")
    assert level == ERROR and "no bytes on sim/ultrasonic/left/raw" in message
