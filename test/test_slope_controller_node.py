"""The slope_controller executable in a real ROS graph: it loads the design file, runs in AUTO on the
estimates it gets (echoing their stamps), holds on a stale or invalid estimate, serves set_mode, and
refuses a parameter change that would make the loop unstable while taking a good one live."""
from __future__ import annotations

import math
import threading

import numpy as np
import pytest
from boom_slope_msgs.msg import ActuatorCommand, BoomRoll, ControllerStatus
from boom_slope_msgs.srv import SetMode
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.parameter import Parameter
from rosgraph_harness import wait_until
from sensor_msgs.msg import JointState

from boom_slope.control.paper_lead import paper_lead_design
from boom_slope.control.params import complete_values, design_parameters, write_param_file
from boom_slope.control.reference import lab_cable_plant

NODE = "/boom/slope_controller"


@pytest.fixture(scope="module")
def design_values():
    lab = lab_cable_plant()
    wp, _ = lab.resonance()
    return complete_values(design_parameters(paper_lead_design(lab, 20.0, 0.35 * wp, 0.5, 8 * wp, 4 * wp,
                                                               name="test_lead")))


@pytest.fixture
def design_file(tmp_path, design_values):
    path = tmp_path / "controller.yaml"
    write_param_file(path, design_values)
    return path


class Machine:
    """The probe's stand-in for the estimator and the actuator driver: publishes roll estimates at 50 Hz
    (while `running`) and an actuator that is where it was last told to be."""

    def __init__(self, probe, roll=0.02, position=0.0, period=0.02):
        n = probe.node
        self.roll, self.valid, self.running = roll, True, True
        self.tips = (math.nan, math.nan)  # tip heights the estimate carries (NaN: unknown)
        self.boom_imu = False  # the estimate carries the boom IMU's rate (the boom held still: 0 rad/s)
        self.position = position
        self.stamps: set[tuple[int, int]] = set()
        self.lock = threading.Lock()
        self.commands = probe.subscribe(ActuatorCommand, "/boom/actuator/command")
        self.status = probe.subscribe(ControllerStatus, "/boom/controller/status")
        self._est = n.create_publisher(BoomRoll, "/boom/roll/estimate", 10)
        self._state = n.create_publisher(JointState, "/boom/actuator/state", 10)
        n.create_subscription(ActuatorCommand, "/boom/actuator/command", self._follow, 10)
        self._clock = n.get_clock()
        n.create_timer(period, self._tick)

    def _follow(self, msg):
        if msg.mode == ActuatorCommand.MODE_POSITION:
            self.position = msg.position

    def _tick(self):
        stamp = self._clock.now().to_msg()
        js = JointState()
        js.header.stamp = stamp
        js.name = ["actuator"]
        js.position = [float(self.position)]
        self._state.publish(js)
        if not self.running:
            return
        msg = BoomRoll()
        msg.header.stamp = stamp
        msg.header.frame_id = "boom_link"
        msg.valid = self.valid
        msg.roll_to_ground = float(self.roll)
        msg.sources = BoomRoll.SOURCE_RANGES | (BoomRoll.SOURCE_BOOM_IMU if self.boom_imu else 0)
        msg.boom_roll_rate = 0.0
        msg.tip_height_left, msg.tip_height_right = (float(h) for h in self.tips)
        with self.lock:
            self.stamps.add((stamp.sec, stamp.nanosec))
        self._est.publish(msg)


def call(probe, srv_type, name, request, timeout=30.0):  # a loaded machine answers late
    return probe.call(srv_type, name, request, timeout)


def set_mode(probe, mode):
    return call(probe, SetMode, "/boom/controller/set_mode", SetMode.Request(mode=mode))


def set_param(probe, name, value):
    req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    return call(probe, SetParameters, f"{NODE}/set_parameters", req).results[0]


def get_param(probe, name, timeout=30.0):
    res = call(probe, GetParameters, f"{NODE}/get_parameters", GetParameters.Request(names=[name]), timeout)
    return Parameter.from_parameter_msg(ParameterMsg(name=name, value=res.values[0])).value


def latest(msgs, pred=lambda m: True):
    for m in reversed(list(msgs)):
        if pred(m):
            return m
    return None


def test_runs_in_auto_on_fresh_estimates_and_echoes_their_stamps(probe, start_node, design_file):
    proc = start_node("slope_controller", "--ros-args", "--params-file", str(design_file))
    probe.wait_for_node(NODE, timeout=20.0)
    machine = Machine(probe, roll=0.02)
    wait_until(lambda: probe.node.get_publishers_info_by_topic("/boom/actuator/command"), 15.0, "a command publisher")
    # the commands below must all be this node's (a node left over on the domain would mix in its own)
    publishers = [f"{p.node_namespace}/{p.node_name}" for p in probe.node.get_publishers_info_by_topic(
        "/boom/actuator/command")]
    assert publishers == [NODE], f"actuator commands from {publishers}"
    wait_until(lambda: latest(machine.status) is not None, 15.0, "controller status")
    assert latest(machine.status).mode == ControllerStatus.MODE_OFF
    assert latest(machine.commands).mode == ActuatorCommand.MODE_HOLD
    reply = set_mode(probe, SetMode.Request.MODE_AUTO)
    assert reply.success and reply.mode == SetMode.Request.MODE_AUTO, reply.message
    wait_until(lambda: len([c for c in list(machine.commands) if c.mode == ActuatorCommand.MODE_POSITION]) > 20,
               15.0, "position commands")
    position = [c for c in list(machine.commands) if c.mode == ActuatorCommand.MODE_POSITION]
    with machine.lock:
        stamps = set(machine.stamps)
    assert all((c.header.stamp.sec, c.header.stamp.nanosec) in stamps for c in position)
    # left tip high (roll > 0): the controller lowers it, i.e. drives the actuator negative
    # (never positive; a stale estimate on a loaded machine may restart it from the actuator, bumpless)
    assert max(c.position for c in position) <= 1e-12 and position[-1].position < 0.0
    assert all(c.max_velocity == pytest.approx(0.8) for c in position)
    s = latest(machine.status)
    assert (s.mode, s.requested_mode, s.design, s.reason) == (ControllerStatus.MODE_AUTO,
                                                              ControllerStatus.MODE_AUTO, "test_lead", "")
    assert s.roll_to_ground == pytest.approx(0.02)
    assert 0.0 <= s.estimate_age < 0.25
    assert proc.alive(), proc.stderr()


def test_holds_on_a_stale_or_invalid_estimate_and_resumes(probe, start_node, design_file):
    start_node("slope_controller", "--ros-args", "--params-file", str(design_file), "-p", "mode_on_start:=AUTO")
    probe.wait_for_node(NODE, timeout=20.0)
    machine = Machine(probe, roll=0.01)
    wait_until(lambda: getattr(latest(machine.status), "mode", None) == ControllerStatus.MODE_AUTO, 15.0, "AUTO")
    machine.running = False
    wait_until(lambda: "stale" in getattr(latest(machine.status), "reason", ""), 10.0, "HOLD on a stale estimate")
    s = latest(machine.status)
    assert s.mode == ControllerStatus.MODE_HOLD and s.requested_mode == ControllerStatus.MODE_AUTO
    wait_until(lambda: latest(machine.commands).mode == ActuatorCommand.MODE_HOLD, 5.0, "a HOLD command")
    machine.valid = False
    machine.running = True
    wait_until(lambda: "invalid" in getattr(latest(machine.status), "reason", ""), 10.0, "HOLD on an invalid estimate")
    machine.valid = True
    wait_until(lambda: getattr(latest(machine.status), "mode", None) == ControllerStatus.MODE_AUTO, 10.0,
               "AUTO again")


def test_a_refused_parameter_changes_nothing_and_a_good_one_is_live(probe, start_node, design_file, design_values):
    start_node("slope_controller", "--ros-args", "--params-file", str(design_file), "-p", "mode_on_start:=AUTO")
    probe.wait_for_node(NODE, timeout=20.0)
    machine = Machine(probe, roll=0.01)
    wait_until(lambda: getattr(latest(machine.status), "mode", None) == ControllerStatus.MODE_AUTO, 15.0, "AUTO")
    wait_until(lambda: len(machine.commands) > 30, 10.0, "commands in AUTO")
    first = len(machine.commands)
    sos = np.array(design_values["design.increment_sos"]).reshape(-1, 6)
    sos[0, :3] *= 20.0
    result = set_param(probe, "design.increment_sos", [float(c) for c in sos.ravel()])
    assert not result.successful and "unstable" in result.reason
    # the running filter was not touched: the commands go on as before, no step larger than twice
    # the largest of the 25 before the refusal (the 20x gain, taken bumplessly, would have made
    # every step 20x larger)
    wait_until(lambda: len(machine.commands) > first + 25, 10.0, "commands after the refusal")
    commands = list(machine.commands)

    def position_steps(cs):
        return np.abs(np.diff([c.position for c in cs if c.mode == ActuatorCommand.MODE_POSITION]))

    before, after = position_steps(commands[first - 26:first]), position_steps(commands[first - 1:])
    assert len(before) >= 10 and len(after) >= 10 and before.max() > 0.0  # moving, not saturated
    assert after.max() <= 2.0 * before.max() + 1e-9, (before.max(), after.max())
    assert get_param(probe, "design.increment_sos") == pytest.approx(design_values["design.increment_sos"])
    result = set_param(probe, "sensitivity", 12.0)
    assert not result.successful and "sensitivity" in result.reason and "10" in result.reason  # rclpy: range
    assert get_param(probe, "sensitivity") == 5.0
    n = len(machine.status)
    wait_until(lambda: len(machine.status) > n + 10, 30.0, "more status")
    assert latest(machine.status).sensitivity == 5.0 and latest(machine.status).design == "test_lead"
    result = set_param(probe, "sensitivity", 6.0)
    assert result.successful, result.reason
    wait_until(lambda: latest(machine.status).sensitivity == 6.0, 30.0, "the new sensitivity live")
    # still in AUTO (a stall of the probe's estimates on a loaded machine is a HOLD for as long as it
    # lasts, as it should be; the controller is back in AUTO with the next fresh estimate)
    wait_until(lambda: latest(machine.status).mode == ControllerStatus.MODE_AUTO, 30.0, "AUTO at sensitivity 6")
    assert latest(machine.status).requested_mode == ControllerStatus.MODE_AUTO


def test_a_new_estimate_is_answered_without_waiting_for_the_tick(probe, start_node, design_file):
    """command_on_estimate: the command an estimate causes leaves as the estimate arrives; switched
    off, it waits for the 50 Hz tick (up to a period more)."""
    import time

    start_node("slope_controller", "--ros-args", "--params-file", str(design_file), "-p", "mode_on_start:=AUTO")
    probe.wait_for_node(NODE, timeout=20.0)
    # estimates every 23 ms against the controller's 20 ms tick: at the same 50 Hz the two clocks keep
    # one phase, and a run whose ticks happened to fall 2 ms after each estimate waited 2 ms, not half
    # a period (seen once); off the tick's rate the wait walks through the whole period
    machine = Machine(probe, roll=0.005, period=0.023)
    arrivals: list[tuple[float, ActuatorCommand]] = []
    probe.node.create_subscription(ActuatorCommand, "/boom/actuator/command",
                                   lambda m: arrivals.append((time.time(), m)), 100)
    wait_until(lambda: getattr(latest(machine.status), "mode", None) == ControllerStatus.MODE_AUTO, 15.0, "AUTO")

    def median_delay(seconds=2.0):
        start = len(arrivals)
        time.sleep(seconds)
        first: dict[tuple[int, int], float] = {}
        for received, m in arrivals[start:]:
            first.setdefault((m.header.stamp.sec, m.header.stamp.nanosec), received)
        with machine.lock:
            delays = [received - (sec + nsec * 1e-9) for (sec, nsec), received in first.items()
                      if (sec, nsec) in machine.stamps]
        assert len(delays) > 30
        return float(np.median(delays))

    on = median_delay()
    assert set_param(probe, "command_on_estimate", False).successful
    off = median_delay()
    # Relative to the same run's tick-bound delay, not an absolute bound (a loaded machine adds its
    # scheduling delay to both): answering on arrival saves the wait for the tick, half a period on
    # the median.
    period = 1.0 / 50.0
    assert on < 0.6 * off and off - on > 0.2 * period, (on, off)


def test_without_a_design_auto_is_refused_and_the_actuator_held(probe, start_node):
    start_node("slope_controller")
    probe.wait_for_node(NODE, timeout=20.0)
    machine = Machine(probe)
    wait_until(lambda: len(machine.commands) > 5, 15.0, "commands")
    reply = set_mode(probe, SetMode.Request.MODE_AUTO)
    assert not reply.success and "design" in reply.message and reply.mode == SetMode.Request.MODE_OFF
    assert all(c.mode == ActuatorCommand.MODE_HOLD for c in list(machine.commands))
    assert set_mode(probe, SetMode.Request.MODE_HOLD).success
    wait_until(lambda: latest(machine.status).mode == ControllerStatus.MODE_HOLD, 5.0, "HOLD")


@pytest.mark.parametrize("change, message", [
    ({"design.increment_sos": "scaled"}, "unstable"),
    ({"sensitivity": 12.0}, "sensitivity"),
    ({"mode_on_start": "AUTO", "design.increment_sos": [0.0]}, "needs a controller design"),
])
def test_a_bad_parameter_file_is_refused_at_start_with_the_reason(tmp_path, start_node, design_values, change,
                                                                   message):
    values = dict(design_values)
    for key, value in change.items():
        if value == "scaled":
            sos = np.array(values[key]).reshape(-1, 6)
            sos[0, :3] *= 20.0
            value = [float(c) for c in sos.ravel()]
        values[key] = value
    path = tmp_path / "bad.yaml"
    write_param_file(path, values)
    proc = start_node("slope_controller", "--ros-args", "--params-file", str(path))
    wait_until(lambda: not proc.alive(), 20.0, "the node to refuse its parameters and exit")
    assert proc.stop() == 2
    err = proc.stderr()
    assert message in err and "Traceback" not in err


def test_limits_come_from_the_design_file_in_the_drivers_positions(probe, start_node, tmp_path):
    """A machine whose actuator rests at 0.7 m (a cylinder's length, as its driver reports it): the
    design file's stroke is the machine's, in those positions, and the node never commands beyond it
    however large the error; the same values read offline give the simulator's controller settings."""
    from dataclasses import replace

    from boom_slope.control.params import read_param_file, settings_from_values

    lab = lab_cable_plant()
    wp, _ = lab.resonance()
    plant = replace(lab, rest_position=0.7, actuator=replace(lab.actuator, position_min=-0.08, position_max=0.1,
                                                           max_velocity=0.05))
    design = paper_lead_design(plant, 20.0, 0.35 * wp, 0.5, 8 * wp, 4 * wp, name="cylinder_lead")
    path = tmp_path / "cylinder.yaml"
    write_param_file(path, complete_values(design_parameters(design)))
    settings = settings_from_values(complete_values(read_param_file(path)))
    assert (settings.position_min, settings.position_max) == pytest.approx((0.62, 0.8))
    start_node("slope_controller", "--ros-args", "--params-file", str(path), "-p", "mode_on_start:=AUTO")
    probe.wait_for_node(NODE, timeout=20.0)
    machine = Machine(probe, roll=-0.3, position=0.7)  # far off the setpoint: the target runs to the end
    assert get_param(probe, "limits.position_max") == pytest.approx(0.8)
    wait_until(lambda: any(c.mode == ActuatorCommand.MODE_POSITION and c.position >= 0.8 - 1e-9
                           for c in list(machine.commands)), 30.0, "the command at the stroke's end")
    position = [c.position for c in list(machine.commands) if c.mode == ActuatorCommand.MODE_POSITION]
    assert min(position) >= 0.7 - 1e-9 and max(position) <= 0.8 + 1e-12
    assert all(c.max_velocity == pytest.approx(0.05) for c in list(machine.commands))


# -- parameters as ROS's YAML reads them (issue 16) ------------------------------------------------

def test_start_up_takes_integers_for_floats_and_mode_names_as_yaml_reads_them(probe, start_node, design_file):
    """`-p sensitivity:=7` is an INTEGER, `-p mode_on_start:=OFF` a boolean (YAML 1.1) to rclpy."""
    proc = start_node("slope_controller", "--ros-args", "--params-file", str(design_file),
                      "-p", "sensitivity:=7", "-p", "deadband:=0", "-p", "mode_on_start:=OFF")
    probe.wait_for_node(NODE, timeout=20.0)
    get_param(probe, "sensitivity", timeout=60.0)  # answered once the node spins (its start-up checks done)
    assert get_param(probe, "sensitivity") == 7.0 and isinstance(get_param(probe, "sensitivity"), float)
    assert get_param(probe, "mode_on_start") == "OFF"
    for value, expected in ((False, "OFF"), ("auto", "AUTO"), (2, "MANUAL"), ("Hold", "HOLD")):
        result = set_param(probe, "mode_on_start", value)
        assert result.successful, (value, result.reason)
        assert get_param(probe, "mode_on_start") == expected
    for bad in (True, 7, "FAST"):
        result = set_param(probe, "mode_on_start", bad)
        assert not result.successful and "mode_on_start" in result.reason, (bad, result.reason)
    assert get_param(probe, "mode_on_start") == "HOLD"
    assert proc.alive(), proc.stderr()


def test_a_design_request_is_applied_as_a_whole_whatever_its_order(probe, start_node, design_values):
    """One SetParameters request (what `ros2 param load FILE` sends) with the filter before the plant
    it is for: set in one pass; and a request with one bad value sets none of it."""
    start_node("slope_controller")
    probe.wait_for_node(NODE, timeout=20.0)
    get_param(probe, "design.name", timeout=60.0)
    machine = Machine(probe)
    design = {k: v for k, v in design_values.items()
              if k.startswith(("design.", "plant.", "limits.")) or k == "loop_rate"}
    ordered = sorted(design.items(), key=lambda kv: (not kv[0].startswith("design."), kv[0]))

    def request(items):
        return SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in items])

    bad = [(k, 1.9 if k == "plant.delay" else v) for k, v in ordered]  # a delay this design cannot hold
    results = call(probe, SetParameters, f"{NODE}/set_parameters", request(bad)).results
    outcome = {k: r for (k, _), r in zip(bad, results)}
    for k, r in outcome.items():  # refused, but for the read-only ones restated unchanged
        assert r.successful == (k in ("loop_rate", "design.from_preset", "design.scenario")), (k, r.reason)
    reason = outcome["design.increment_sos"].reason
    assert "'plant.delay' = 1.9" in reason and "'design.increment_sos' = [" in reason and "none of the" in reason
    assert outcome["plant.delay"].reason == reason
    assert get_param(probe, "design.name") == "" and get_param(probe, "plant.delay") == 0.05

    results = call(probe, SetParameters, f"{NODE}/set_parameters", request(ordered)).results
    assert all(r.successful for r in results), [r.reason for r in results if not r.successful]
    assert get_param(probe, "design.name") == "test_lead"
    wait_until(lambda: getattr(latest(machine.status), "design", "") == "test_lead", 10.0, "the design live")
    assert set_mode(probe, SetMode.Request.MODE_AUTO).success


def test_a_refused_plant_change_names_the_plant_parameter_and_the_sensitivities_held(probe, start_node,
                                                                                     design_file):
    start_node("slope_controller", "--ros-args", "--params-file", str(design_file))
    probe.wait_for_node(NODE, timeout=20.0)
    get_param(probe, "plant.delay", timeout=60.0)
    result = set_param(probe, "plant.delay", 1.9)
    assert not result.successful
    assert result.reason.startswith("parameter 'plant.delay' = 1.9 refused: "), result.reason
    assert "holds no sensitivity at all" in result.reason, result.reason
    result = set_param(probe, "sensitivity", 10.0)
    if not result.successful:  # this design may not hold 10: then the refusal says what it holds
        assert "'sensitivity' = 10.0 refused" in result.reason and "holds sensitivity" in result.reason
    assert get_param(probe, "plant.delay") == 0.05


def test_an_unknown_preset_is_refused_at_start(start_node):
    proc = start_node("slope_controller", "--ros-args", "-p", "preset:=nope")
    wait_until(lambda: not proc.alive(), 30.0, "the node to refuse the preset and exit")
    assert proc.stop() == 2
    assert "parameter 'preset'" in proc.stderr() and "unknown preset 'nope'" in proc.stderr(), proc.stderr()


def test_design_from_preset_designs_the_default_at_start_and_runs_auto(probe, start_node):
    from boom_slope.tuning.default_design import default_design_values

    expected = default_design_values("lab_cable", "slanted_step")
    start_node("slope_controller", "--ros-args", "-p", "preset:=lab_cable", "-p", "design.from_preset:=true",
               "-p", "design.scenario:=slanted_step", "-p", "mode_on_start:=AUTO")
    probe.wait_for_node(NODE, timeout=20.0)
    # the design takes seconds (tens on a loaded machine) before the node answers
    assert get_param(probe, "design.name", timeout=240.0) == expected["design.name"]
    assert list(get_param(probe, "design.increment_sos")) == pytest.approx(expected["design.increment_sos"])
    machine = Machine(probe)
    wait_until(lambda: getattr(latest(machine.status), "mode", None) == ControllerStatus.MODE_AUTO, 30.0, "AUTO")


def test_the_estimate_the_controller_reads_carries_the_frame_roll_and_the_tip_heights():

    from boom_slope.nodes.slope_controller import estimate_from_msg

    msg = BoomRoll()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 500_000_000
    msg.valid, msg.roll_to_ground = True, 0.01
    msg.sources = BoomRoll.SOURCE_RANGES | BoomRoll.SOURCE_FRAME_IMU
    msg.frame_roll, msg.frame_roll_rate = 0.05, -0.2
    msg.tip_height_left, msg.tip_height_right = 0.4, 0.7
    e = estimate_from_msg(msg)
    assert (e.stamp, e.valid, e.roll_to_ground) == (12.5, True, 0.01)
    assert (e.frame_roll, e.frame_roll_rate, e.tip_height_left, e.tip_height_right) == (0.05, -0.2, 0.4, 0.7)


def test_a_low_tip_is_lifted_first_and_said_in_status_and_diagnostics(probe, start_node, design_file):
    start_node("slope_controller", "--ros-args", "--params-file", str(design_file), "-p", "mode_on_start:=AUTO",
               "-p", "min_tip_height:=0.3")
    probe.wait_for_node(NODE, timeout=20.0)
    diagnostics = probe.subscribe(DiagnosticArray, "/diagnostics")
    machine = Machine(probe, roll=0.02)
    machine.tips = (0.1, 1.0)
    wait_until(lambda: (s := latest(machine.status)) is not None and s.tip_guard == ControllerStatus.TIP_GUARD_LIFT_LEFT,
               20.0, "the guard lifting the left tip")
    s = latest(machine.status)
    assert s.min_tip_height == pytest.approx(0.3) and s.tip_height_left == pytest.approx(0.1)
    assert "left" in s.tip_guard_reason
    # roll 0.02 > 0 alone drives the actuator negative (see the first test), lowering the left tip: with
    # the left tip low none of that is applied, the actuator stays where it started
    wait_until(lambda: len([c for c in list(machine.commands) if c.mode == ActuatorCommand.MODE_POSITION]) > 20,
               20.0, "position commands")
    assert min(c.position for c in list(machine.commands) if c.mode == ActuatorCommand.MODE_POSITION) >= -1e-12

    def warned():
        for array in list(diagnostics):
            for st in array.status:
                if st.name.startswith(NODE) and st.level == DiagnosticStatus.WARN and "tip protection" in st.message:
                    return True
        return False

    wait_until(warned, 20.0, "a /diagnostics WARN about the tip")
    machine.tips = (1.0, 1.0)
    wait_until(lambda: latest(machine.status).tip_guard == ControllerStatus.TIP_GUARD_NONE, 20.0, "the guard released")
    assert set_param(probe, "min_tip_height", -0.5).successful is False
    assert set_param(probe, "min_tip_height", 0.5).successful is True


def test_losing_the_boom_imu_runs_the_fallback_in_auto_and_says_so(probe, start_node, tmp_path, design_values):
    """A design made with the rate damping inside and its feedback-only fallback: while the estimates
    carry the boom IMU (SOURCE_BOOM_IMU and a rate) the design runs; when the boom IMU drops out of
    them the controller stays in AUTO on the fallback, and ControllerStatus.design and /diagnostics
    (a WARN, `loop`) say so; when it comes back the design runs again."""
    from boom_slope.control.damping import DampingDesign, damping_gain
    from boom_slope.control.params import validate_values
    from boom_slope.control.reference import lab_cable_plant

    lab = lab_cable_plant()
    wp, zp = lab.resonance()
    k = lab.theta_u.dc_gain()
    damping = DampingDesign(damping_gain(k, wp, zp, 0.2), 0.1 * wp, 50.0, 4.0 * wp)
    values = {**design_values, "design.damping_gain": damping.gain, "design.damping_washout": damping.washout,
              "design.damping_lowpass": damping.lowpass,
              # the fallback: the same lead, gentler (a different filter, so the switch shows)
              "design.fallback_sos": [c * 0.7 if i < 3 else c  # the first section's numerator
                                      for i, c in enumerate(design_values["design.increment_sos"])]}
    assert validate_values(values) is None
    path = tmp_path / "damped.yaml"
    write_param_file(path, values)
    start_node("slope_controller", "--ros-args", "--params-file", str(path), "-p", "mode_on_start:=AUTO")
    probe.wait_for_node(NODE, timeout=20.0)
    diagnostics = probe.subscribe(DiagnosticArray, "/diagnostics")
    machine = Machine(probe, roll=0.02)
    machine.boom_imu = True
    wait_until(lambda: (s := latest(machine.status)) is not None and s.mode == ControllerStatus.MODE_AUTO,
               20.0, "AUTO with the boom IMU")
    assert latest(machine.status).design == "test_lead"

    def diag(pred):
        for array in list(diagnostics)[-20:]:
            for st in array.status:
                if st.name.startswith(NODE) and pred(st):
                    return True
        return False

    machine.boom_imu = False
    wait_until(lambda: "fallback" in latest(machine.status).design, 20.0, "the fallback running")
    s = latest(machine.status)
    assert s.mode == ControllerStatus.MODE_AUTO and s.reason == "" and s.design == "test_lead fallback (no boom rate)"
    wait_until(lambda: diag(lambda st: st.level == DiagnosticStatus.WARN and "fallback" in st.message
                            and any(v.key == "loop" and "fallback" in v.value for v in st.values)),
               20.0, "a /diagnostics WARN naming the fallback")
    n = len(machine.commands)
    wait_until(lambda: len(machine.commands) > n + 10, 20.0, "commands on the fallback")
    assert all(c.mode == ActuatorCommand.MODE_POSITION for c in list(machine.commands)[n:])
    machine.boom_imu = True
    wait_until(lambda: latest(machine.status).design == "test_lead", 20.0, "the design again with the boom IMU")
    assert latest(machine.status).mode == ControllerStatus.MODE_AUTO
    wait_until(lambda: diag(lambda st: st.level == DiagnosticStatus.OK
                            and any(v.key == "loop" and v.value == "design with rate damping" for v in st.values)),
               20.0, "diagnostics back to OK")


def test_in_off_an_outside_command_is_relayed_while_fresh_clipped_and_ignored_in_auto(probe, start_node,
                                                                                      design_file, design_values):
    """commissioning's way to the actuator (controller/external_command): relayed in OFF only, while
    younger than EXTERNAL_COMMAND_TIMEOUT, inside the stroke and the speed limit; then HOLD again."""
    from boom_slope.control.external import EXTERNAL_COMMAND_TIMEOUT

    start_node("slope_controller", "--ros-args", "--params-file", str(design_file))
    probe.wait_for_node(NODE, timeout=20.0)
    machine = Machine(probe, roll=0.0, position=0.0)
    wait_until(lambda: latest(machine.status) is not None, 15.0, "controller status")
    pub = probe.node.create_publisher(ActuatorCommand, "/boom/controller/external_command", 10)
    outside = {"position": 0.05, "velocity": 0.0, "max_velocity": 100.0, "running": True, "age": 0.0}

    def send():
        if outside["running"]:
            msg = ActuatorCommand(mode=ActuatorCommand.MODE_POSITION, position=outside["position"],
                                  velocity=outside["velocity"], max_velocity=outside["max_velocity"])
            now = probe.node.get_clock().now().nanoseconds * 1e-9 - outside["age"]
            msg.header.stamp.sec, msg.header.stamp.nanosec = int(now), int((now % 1.0) * 1e9)
            pub.publish(msg)

    probe.node.create_timer(0.02, send)

    def relayed(position):
        c = latest(machine.commands)
        return c is not None and c.mode == ActuatorCommand.MODE_POSITION and c.position == pytest.approx(position)

    wait_until(lambda: relayed(0.05), 15.0, "the outside command relayed in OFF")
    assert latest(machine.commands).max_velocity == pytest.approx(design_values["limits.max_velocity"])
    # a command made 0.1 s before it arrives, moving at 0.2/s: carried on along its velocity to the tick
    outside.update(velocity=0.2, age=0.1)
    wait_until(lambda: latest(machine.commands).velocity == pytest.approx(0.2), 15.0, "the moving command relayed")
    c = latest(machine.commands)
    assert 0.05 + 0.2 * 0.1 <= c.position <= 0.05 + 0.2 * EXTERNAL_COMMAND_TIMEOUT + 1e-9, c.position
    outside.update(velocity=0.0, age=0.0)
    # beyond the stroke: clipped to it, no velocity towards the stop
    outside["position"] = design_values["limits.position_max"] + 1.0
    wait_until(lambda: relayed(design_values["limits.position_max"]), 15.0, "the outside command clipped to the stroke")
    assert latest(machine.commands).velocity == 0.0
    # in AUTO it is ignored: the controller's own commands (the boom level: it stays near where it was)
    outside["position"] = 0.05
    wait_until(lambda: relayed(0.05), 15.0, "relayed again")
    assert set_mode(probe, SetMode.Request.MODE_AUTO).success
    wait_until(lambda: getattr(latest(machine.status), "mode", None) == ControllerStatus.MODE_AUTO, 15.0, "AUTO")
    outside["position"] = -0.3
    n = len(machine.commands)
    wait_until(lambda: len(machine.commands) > n + 50, 15.0, "commands in AUTO")
    assert all(abs(c.position - 0.05) < 0.02 for c in list(machine.commands)[n + 5:])
    # back in OFF the outside run has the actuator; silent, the controller holds within the timeout
    assert set_mode(probe, SetMode.Request.MODE_OFF).success
    wait_until(lambda: relayed(-0.3), 15.0, "relayed in OFF again")
    outside["running"] = False
    wait_until(lambda: latest(machine.commands).mode == ActuatorCommand.MODE_HOLD, 10.0 + EXTERNAL_COMMAND_TIMEOUT,
               "HOLD once the outside commands stop")
    assert latest(machine.commands).position == pytest.approx(-0.3)


def test_commissioning_loads_a_design_live_atomically_and_reads_it_back(probe, start_node, design_file,
                                                                        design_values, tmp_path):
    """The switch-over (nodes.commission_link.GraphLink.load): a design file's parameters set in one
    atomic SetParameters on the running controller and read back; one the node refuses loads nothing."""
    from boom_slope.control.params import read_param_file
    from boom_slope.nodes.commission_link import GraphLink

    start_node("slope_controller", "--ros-args", "--params-file", str(design_file), "-p", "mode_on_start:=AUTO")
    probe.wait_for_node(NODE, timeout=20.0)
    machine = Machine(probe, roll=0.01)
    wait_until(lambda: getattr(latest(machine.status), "mode", None) == ControllerStatus.MODE_AUTO, 15.0, "AUTO")
    lab = lab_cable_plant()
    wp, _ = lab.resonance()
    new = tmp_path / "new.yaml"
    write_param_file(new, complete_values(design_parameters(
        paper_lead_design(lab, 15.0, 0.3 * wp, 0.5, 8 * wp, 4 * wp, name="test_lead_new"))))
    link = GraphLink(None, connect_timeout=20.0, say=lambda *_: None)
    try:
        values = read_param_file(new)
        assert link.load(values, timeout=30.0) is None
        assert get_param(probe, "design.name") == "test_lead_new"
        assert get_param(probe, "design.increment_sos") == pytest.approx(values["design.increment_sos"])
        wait_until(lambda: latest(machine.status).design == "test_lead_new", 15.0, "the new design running")
        # refused as a whole: a value out of range with the old design's filter -> nothing changes
        bad = dict(read_param_file(design_file), sensitivity=42.0)
        reason = link.load(bad, timeout=30.0)
        assert reason and "sensitivity" in reason
        assert get_param(probe, "design.name") == "test_lead_new"
        assert get_param(probe, "design.increment_sos") == pytest.approx(values["design.increment_sos"])
        # a read-only parameter that differs needs a restart: said, nothing set
        ro = link.load(dict(read_param_file(design_file), loop_rate=100.0), timeout=30.0)
        assert ro and "read-only" in ro and get_param(probe, "design.name") == "test_lead_new"
    finally:
        link.close()
