"""Commissioning against a running graph (the ROS shell of boom_slope.commission; here beside
graph_probe because rclpy lives only in nodes and commands) (`boom-slope sim`, i.e. suspension_sim and the nodes, or the
real machine): the thin shell that puts the same `Sequencer` (boom_slope.commission.core) the
in-process link drives on the graph's topics.

How the actuator is driven: the slope_controller is asked to OFF (controller/set_mode) and relays,
in OFF only, the commands published on controller/external_command while they are fresh (its
EXTERNAL_COMMAND_TIMEOUT), clipped to the stroke and its speed limit. MANUAL is not used: in this
product it is the closed loop holding the operator's tilt, and an excitation played through it
would be closed-loop data (the actuator following the roll), which identification refuses. The
relay keeps one publisher on actuator/command, and a run that dies or falls silent leaves the
actuator held by the controller within that timeout (a dead controller: the actuator driver's
watchdog).

The sequencer is stepped on every controller/status (the controller's tick, its stamp the time),
with the newest roll/estimate (none when older than the limits' `max_estimate_age`) and the newest
actuator/state position. The excitation is recorded as a rosbag2 bag by `boom-slope record` (every
topic) while the run lasts. At the end (done, aborted, Ctrl-C or an error) the outside commands stop
and the controller is asked back to the mode it was in before; a Ctrl-C or a timeout during the
moves first aborts the sequencer, so the actuator goes back to rest at the safe speed (a second
Ctrl-C leaves it held where it is).
"""
from __future__ import annotations

import math
import os
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any


class GraphLinkError(RuntimeError):
    """The graph is not there or not answering (the run did not start or could not go on)."""


@dataclass
class Estimate:
    """What the sequencer reads of a BoomRoll."""

    stamp: float
    valid: bool
    roll_to_ground: float
    height_left: float
    height_right: float
    tip_height_left: float
    tip_height_right: float


def estimate_of(msg) -> Estimate:
    from boom_slope.nodes.runtime import stamp_to_seconds

    known = msg.sources != 0
    return Estimate(stamp_to_seconds(msg.header.stamp), bool(msg.valid), float(msg.roll_to_ground),
                    float(msg.height_left), float(msg.height_right),
                    float(msg.tip_height_left) if known else math.nan,
                    float(msg.tip_height_right) if known else math.nan)


def fresh(estimate: Estimate | None, t: float, max_age: float) -> Estimate | None:
    """The estimate, or None when it is older than `max_age` at t (a silent estimator is lost sensors)."""
    if estimate is None or t - estimate.stamp > max_age:
        return None
    return estimate


def parameter_values_for(spec_kinds: dict[str, type], values: dict) -> dict:
    """The file's values as the node's declared types (a YAML 1 for a float parameter is 1.0)."""
    out = {}
    for name, value in values.items():
        kind = spec_kinds.get(name)
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        elif kind is list and isinstance(value, (list, tuple)):
            value = [float(v) if isinstance(v, int) and not isinstance(v, bool) else v for v in value]
        out[name] = value
    return out


def same_value(a, b) -> bool:
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(same_value(x, y) for x, y in zip(a, b))
    if isinstance(a, float) or isinstance(b, float):
        try:
            return math.isclose(float(a), float(b), rel_tol=1e-12, abs_tol=1e-15)
        except (TypeError, ValueError):
            return False
    return a == b


class CountedInterrupts:
    """Within it, a Ctrl-C (SIGINT) is counted, not raised: the caller looks at `count` between its
    executor's turns. A KeyboardInterrupt raised asynchronously inside rclpy's executor can land after
    it has marked a subscription as being taken and before it has taken it; rclpy then never waits on
    that subscription again and its callback group stays busy (seen once in CI: no controller/status for
    10 s after the Ctrl-C, the run failed instead of going back to rest). Outside the main thread (where
    no signal handler can be installed) it does nothing and a Ctrl-C raises as before."""

    def __init__(self) -> None:
        self.count = 0
        self._installed = False
        self._previous: Any = None  # the handler to restore

    def _on_sigint(self, signum, frame) -> None:
        self.count += 1

    def __enter__(self) -> CountedInterrupts:
        import threading

        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._on_sigint)
            self._installed = True
        return self

    def __exit__(self, *exc) -> None:
        if self._installed:
            # None: the handler before was not Python's (set from C); Python's default is the nearest
            signal.signal(signal.SIGINT, signal.default_int_handler if self._previous is None else self._previous)
            self._installed = False


class GraphLink:
    """Runs a Sequencer on the running graph in `namespace`; `load(values)` puts a design live on its
    slope_controller. `use_sim_time` (the recorder's; None: when /clock is published) says how the
    bag is stamped; the run itself goes by the controller's status stamps."""

    kind = "running graph"
    # s the commands are sent ahead of the controller's clock (below its EXTERNAL_COMMAND_HORIZON):
    # more than this process lags behind the loop on a loaded 2-core machine. 0.3 s measured at one
    # stop; at load 14 a commissioning run's commands reached the relay up to 0.8 s after their stamps
    # (0.5 s ahead was too little: 68 ticks held mid-excitation, the boom rang past the 6 deg limit and
    # the run aborted). An abort does not wait for the lead: it holds at once (a HOLD stamped now
    # replaces the plan sent ahead) and starts its way back to rest a lead later
    LEAD = 1.0
    # controller/status and controller/external_command queued this deep (ticks), not the graph's usual
    # 10: the sequencer must answer every tick. With 10, a stall of this process longer than 10 ticks of
    # a 50 Hz loop lost the oldest statuses, so no command was stamped for them: on a graph run at load
    # 14 the run answered 12268 of 12600 ticks, gaps up to 0.3 s that the relay bridged along the last
    # velocity (and past 0.25 s held), 11 % RMS of the excitation off its plan. Queued, the ticks of a
    # stall are answered when it ends, still ahead of the controller's clock while the stall is shorter
    # than LEAD. 2 s of ticks
    QUEUE_DEPTH = 100

    def __init__(self, machine, *, namespace: str | None = None, use_sim_time: bool | None = None,
                 connect_timeout: float = 30.0, silence_timeout: float = 10.0, record: bool = True,
                 say=print):
        from boom_slope.topics import DEFAULT_NAMESPACE

        self.machine = machine
        self.namespace = (namespace or DEFAULT_NAMESPACE).rstrip("/")
        self.use_sim_time = use_sim_time
        self.lead = self.LEAD
        self.connect_timeout = connect_timeout
        self.silence_timeout = silence_timeout
        self.record = record
        self.say = say
        self.result = None
        self.previous_mode: int | None = None
        self.restored: str | None = None
        self.loaded_names: list[str] = []
        self._driver_limits: dict | None = None
        self._ros = None

    # -- ROS plumbing -------------------------------------------------------------------------
    def _name(self, relative: str) -> str:
        return relative if relative.startswith("/") else f"{self.namespace}/{relative}"

    def _open(self):
        if self._ros is not None:
            return self._ros
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        context = rclpy.Context()
        # no rclpy signal handlers: a Ctrl-C is Python's KeyboardInterrupt, the context stays up to
        # bring the actuator back to rest and the controller back to its mode
        rclpy.init(args=[], context=context, signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node("boom_slope_commission", context=context, start_parameter_services=False,
                                 enable_rosout=False)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        if self.use_sim_time is None:
            # the run's time is the controller's (its status stamps): /clock only tells the recorder
            deadline = time.monotonic() + min(5.0, self.connect_timeout)
            while time.monotonic() < deadline and not node.count_publishers("/clock"):
                executor.spin_once(timeout_sec=0.1)
            self.use_sim_time = bool(node.count_publishers("/clock"))
        self._ros = SimpleNamespace(rclpy=rclpy, context=context, node=node, executor=executor)
        return self._ros

    def close(self) -> None:
        if self._ros is None:
            return
        ros, self._ros = self._ros, None
        ros.executor.shutdown()
        ros.node.destroy_node()
        ros.rclpy.shutdown(context=ros.context)

    def _call(self, future, timeout: float, what: str):
        ros = self._open()
        ros.executor.spin_until_future_complete(future, timeout_sec=timeout)
        if not future.done():
            raise GraphLinkError(f"{what} did not answer within {timeout:g} s")
        return future.result()

    def set_mode(self, mode: int, timeout: float = 10.0) -> tuple[bool, str]:
        from boom_slope_msgs.srv import SetMode

        from boom_slope.topics import SET_MODE_SERVICE

        ros = self._open()
        service = self._name(SET_MODE_SERVICE)
        client = ros.node.create_client(SetMode, service)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                raise GraphLinkError(f"service {service} not found within {timeout:g} s: is the slope_controller running?")
            response = self._call(client.call_async(SetMode.Request(mode=int(mode))), timeout, service)
            return bool(response.success), str(response.message)
        finally:
            ros.node.destroy_client(client)

    # -- the run ------------------------------------------------------------------------------
    def run(self, sequencer, bag: Path | None = None):
        """Run the whole plan on the graph (recording `bag`); returns the series it kept."""
        from boom_slope_msgs.msg import ActuatorCommand, BoomRoll, ControllerStatus
        from rclpy.qos import QoSProfile
        from sensor_msgs.msg import JointState

        from boom_slope.control.runtime import COMMAND_HOLD, MODE_NAMES, MODE_OFF
        from boom_slope.nodes.runtime import RELIABLE_QOS, SENSOR_QOS, seconds_to_stamp, stamp_to_seconds
        from boom_slope.topics import (
            ACTUATOR_STATE,
            CONTROLLER_EXTERNAL_COMMAND,
            CONTROLLER_STATUS,
            FRAME_BOOM,
            ROLL_ESTIMATE,
        )

        ros = self._open()
        node, executor = ros.node, ros.executor
        latest: dict = {"estimate": None, "position": None, "statuses": []}
        every_tick = QoSProfile(depth=self.QUEUE_DEPTH, history=RELIABLE_QOS.history,
                                reliability=RELIABLE_QOS.reliability, durability=RELIABLE_QOS.durability)

        def on_estimate(msg):
            latest["estimate"] = estimate_of(msg)

        history: list[tuple[float, float]] = []  # (stamp, position) of actuator/state, the last 2 s

        def on_state(msg):
            if len(msg.position) and math.isfinite(msg.position[0]):
                latest["position"] = float(msg.position[0])
                history.append((stamp_to_seconds(msg.header.stamp), latest["position"]))
                if len(history) > 200 and history[-1][0] - history[0][0] > 2.0:
                    del history[:100]

        def position_at(t: float):
            """The actuator's position as of the tick at t (the newest stamped at or before it): a tick
            answered late, from the queue after a stall, is not paired with a newer position."""
            for stamp, position in reversed(history):
                if stamp <= t:
                    return position
            return latest["position"]

        state: dict = {"active": False, "t_start": None, "abort_sent": False}

        def on_status(msg):
            latest["statuses"].append(msg)
            latest["last_status_wall"] = time.monotonic()
            if state["active"]:
                answer(msg)

        def answer(status):
            """The sequencer's command for this tick, published at once (the controller relays it on its next)."""
            if state["t_start"] is None and int(status.requested_mode) != MODE_OFF:
                return  # a tick from before OFF took effect
            t = stamp_to_seconds(status.header.stamp)
            if state["t_start"] is None:
                state["t_start"] = t
            if t - state["t_start"] > sequencer.duration() + 30.0 and sequencer.abort_reason is None:
                sequencer._abort(t + self.lead, f"the run took longer than its plan ({sequencer.duration():.0f} s)")
            if int(status.requested_mode) != MODE_OFF and sequencer.abort_reason is None:
                sequencer._abort(t + self.lead, f"the controller left OFF (asked for "
                                 f"{MODE_NAMES.get(int(status.requested_mode))} by someone else)")
            est = fresh(latest["estimate"], t, sequencer.limits.max_estimate_age)
            # the command for `lead` s ahead, stamped so: the controller relays it when its clock gets
            # there, however late this process is within the lead (the sequencer's time is the bag's;
            # what it measures is `lead` older, which its tracking check allows for: Plan.feedback_delay)
            position = position_at(t)
            command = sequencer.step(t + self.lead, est, position)
            msg = ActuatorCommand()
            msg.header.stamp = seconds_to_stamp(t + self.lead)
            msg.header.frame_id = FRAME_BOOM
            msg.mode = ActuatorCommand.MODE_HOLD if command.mode == COMMAND_HOLD else ActuatorCommand.MODE_POSITION
            msg.position = float(command.position)
            msg.velocity = float(command.velocity)
            msg.max_velocity = float(command.max_velocity)
            if sequencer.abort_reason is not None and not state["abort_sent"]:
                # the plan already sent ahead is dropped at once: a HOLD where the actuator is, stamped
                # now, replaces every command stamped at or after it; the way back follows a lead later
                state["abort_sent"] = True
                hold = ActuatorCommand()
                hold.header.stamp = seconds_to_stamp(t)
                hold.header.frame_id = FRAME_BOOM
                hold.mode = ActuatorCommand.MODE_HOLD
                hold.position = float(latest["position"] if latest["position"] is not None else command.position)
                hold.max_velocity = float(command.max_velocity)
                pub.publish(hold)
            pub.publish(msg)
            nan = math.nan
            rows.append((t, position if position is not None else nan,
                         float(command.position), 1.0 if command.mode == COMMAND_HOLD else 0.0,
                         est.roll_to_ground if est is not None else nan,
                         est.tip_height_left if est is not None else nan,
                         est.tip_height_right if est is not None else nan))

        subs = [node.create_subscription(BoomRoll, self._name(ROLL_ESTIMATE), on_estimate, SENSOR_QOS),
                node.create_subscription(JointState, self._name(ACTUATOR_STATE), on_state, SENSOR_QOS),
                node.create_subscription(ControllerStatus, self._name(CONTROLLER_STATUS), on_status, every_tick)]
        pub = node.create_publisher(ActuatorCommand, self._name(CONTROLLER_EXTERNAL_COMMAND), every_tick)
        recorder = None
        rows: list[tuple] = []
        # a Ctrl-C is acted on between the executor's turns, never raised inside rclpy
        with CountedInterrupts() as interrupts:
            try:
                # the graph is there: the controller ticking, estimates and the actuator's position coming
                deadline = time.monotonic() + self.connect_timeout
                while time.monotonic() < deadline and not (latest["statuses"] and latest["estimate"] is not None
                                                           and latest["position"] is not None
                                                           and pub.get_subscription_count() > 0):
                    executor.spin_once(timeout_sec=0.1)
                    if interrupts.count:
                        raise KeyboardInterrupt
                missing = [what for what, ok in (("controller/status", latest["statuses"]),
                                                 ("roll/estimate", latest["estimate"] is not None),
                                                 ("actuator/state", latest["position"] is not None),
                                                 ("a slope_controller taking controller/external_command",
                                                  pub.get_subscription_count() > 0)) if not ok]
                if missing:
                    raise GraphLinkError(f"no {', '.join(missing)} in {self.namespace} within {self.connect_timeout:g} s: "
                                         "is the graph running (boom-slope sim, or the machine's launch) on this "
                                         "ROS_DOMAIN_ID?")
                self.previous_mode = int(latest["statuses"][-1].requested_mode)
                if bag is not None and self.record:
                    recorder = self._start_recorder(bag)
                ok, message = self.set_mode(MODE_OFF)
                if not ok:
                    raise GraphLinkError(f"the slope_controller refused OFF: {message}")
                self.say(f"[commission] controller {MODE_NAMES.get(self.previous_mode, self.previous_mode)} -> OFF; "
                         f"driving the actuator through controller/external_command ({'simulated' if self.use_sim_time else 'wall'} time)")
                latest["last_status_wall"] = time.monotonic()
                state["active"] = True
                t_finished = None
                handled = 0  # the Ctrl-Cs acted on
                # until the sequencer is finished (back at rest, held) and a second more is recorded
                while t_finished is None or not rows or rows[-1][0] - t_finished < 1.0:
                    if t_finished is None and sequencer.finished and rows:
                        t_finished = rows[-1][0]
                    latest["statuses"].clear()
                    executor.spin_once(timeout_sec=0.1)
                    if interrupts.count > handled:
                        handled = interrupts.count
                        if handled > 1 or not rows:
                            raise KeyboardInterrupt
                        self.say("[commission] Ctrl-C: back to rest at the safe speed (Ctrl-C again: hold where it is)")
                        sequencer._abort(rows[-1][0] + self.lead, "interrupted (Ctrl-C)")
                    if time.monotonic() - latest["last_status_wall"] > self.silence_timeout:
                        raise GraphLinkError(f"no controller/status for {self.silence_timeout:g} s: the slope_controller "
                                             "(or the simulated clock) stopped; the actuator driver's watchdog holds "
                                             "the actuator")
            finally:
                state["active"] = False
                for sub in subs:
                    node.destroy_subscription(sub)
                node.destroy_publisher(pub)
                self.restored = self._restore()
                if recorder is not None:
                    self._stop_recorder(recorder, bag)
                self.result = self._series(rows)
        return self.result

    def _restore(self) -> str:
        """The controller back to the mode it was in (the outside commands have stopped: in OFF it holds)."""
        from boom_slope.control.runtime import MODE_NAMES, MODE_OFF

        mode = self.previous_mode if self.previous_mode is not None else MODE_OFF
        try:
            ok, message = self.set_mode(mode)
        except GraphLinkError as exc:
            return f"could not ask the controller back to {MODE_NAMES.get(mode, mode)}: {exc}"
        text = f"controller back to {MODE_NAMES.get(mode, mode)}" + ("" if ok else f" REFUSED: {message}")
        self.say(f"[commission] {text}")
        return text

    def _start_recorder(self, bag: Path):
        from boom_slope.graph import executable_path

        bag = Path(bag)
        log = open(bag.parent / "recorder.log", "w")
        argv = [executable_path("boom-slope"), "record", "-o", str(bag)] + (["--use-sim-time"] if self.use_sim_time else [])
        proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, env=dict(os.environ))
        proc.log = log  # type: ignore[attr-defined]
        # it records from the moment it is subscribed: wait for its node before anything moves
        ros = self._open()
        deadline = time.monotonic() + self.connect_timeout
        while time.monotonic() < deadline:
            if proc.poll() is not None:
                raise GraphLinkError(f"the recorder exited {proc.returncode} (log: {bag.parent / 'recorder.log'})")
            if any(n.startswith("boom_slope_recorder") for n in ros.node.get_node_names()) and bag.exists():
                return proc
            ros.executor.spin_once(timeout_sec=0.1)
        self._stop_recorder(proc, bag)
        raise GraphLinkError(f"the recorder did not start within {self.connect_timeout:g} s")

    @staticmethod
    def _stop_recorder(proc, bag: Path) -> None:
        # SIGINT as Ctrl-C would; SIGTERM (which it takes the same way) where SIGINT is ignored (a
        # run started in the background of a shell without job control); killed last: the bag's last
        # flush stays readable (boom-slope record --recover finishes it)
        for sig, wait in ((signal.SIGINT, 10.0), (signal.SIGTERM, 20.0)):
            if proc.poll() is not None:
                break
            proc.send_signal(sig)
            try:
                proc.wait(wait)
            except subprocess.TimeoutExpired:
                pass
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.log.close()

    def _series(self, rows):
        import numpy as np

        a = np.array(rows, dtype=float).reshape(-1, 7)
        series = {"t": a[:, 0], "actuator_position": a[:, 1], "command_position": a[:, 2], "command_hold": a[:, 3],
                  "estimate_roll": a[:, 4], "tip_height_left": a[:, 5], "tip_height_right": a[:, 6]}
        return SimpleNamespace(series=series, truth=False,
                               machine={"actuator_unit": self.machine.plant.actuator_unit})

    def write_bag(self, path: Path) -> Path:
        """The bag was recorded while the run lasted."""
        if not Path(path).exists():
            raise GraphLinkError(f"no bag was recorded at {path}")
        return Path(path)

    def driver_limits(self, timeout: float | None = None) -> dict:
        """The running actuator driver's stroke and speed limits (its parameters; asked once)."""
        if self._driver_limits is not None:
            return self._driver_limits
        timeout = self.connect_timeout if timeout is None else timeout
        from rclpy.parameter import parameter_value_to_python
        from rclpy.parameter_client import AsyncParameterClient

        from boom_slope.topics import NODE_ACTUATOR_DRIVER

        ros = self._open()
        target = self._name(NODE_ACTUATOR_DRIVER)
        client = AsyncParameterClient(ros.node, target)
        if not client.wait_for_services(timeout_sec=timeout):
            raise GraphLinkError(f"no running graph: {target} has no parameter services within {timeout:g} s on "
                                 f"ROS_DOMAIN_ID {os.environ.get('ROS_DOMAIN_ID', '0')} (start one: boom-slope sim "
                                 "--scenario commissioning --mode off, or the machine's launch; or give --sim)")
        names = ["position_min", "position_max", "max_velocity"]
        values = self._call(client.get_parameters(names), timeout, f"{target}/get_parameters").values
        self._driver_limits = {n: float(parameter_value_to_python(v)) for n, v in zip(names, values)}
        return self._driver_limits

    # -- the switch-over ----------------------------------------------------------------------
    def load(self, values: dict, timeout: float = 10.0) -> str | None:
        """Set the design's parameters on the running slope_controller in one atomic SetParameters
        (the node validates them as any change: a refusal changes nothing), then read them back.
        Returns None, or why nothing was loaded. Read-only parameters must already have the file's value."""
        from rclpy.parameter import Parameter, parameter_value_to_python
        from rclpy.parameter_client import AsyncParameterClient

        from boom_slope.control.params import SPECS
        from boom_slope.topics import NODE_SLOPE_CONTROLLER

        ros = self._open()
        target = self._name(NODE_SLOPE_CONTROLLER)
        client = AsyncParameterClient(ros.node, target)
        if not client.wait_for_services(timeout_sec=timeout):
            return f"{target} has no parameter services (not running?)"
        kinds = {s.name: s.kind for s in SPECS}
        read_only = {s.name for s in SPECS if s.read_only}
        values = parameter_values_for(kinds, values)
        names = sorted(values)
        before = self._call(client.get_parameters(names), timeout, f"{target}/get_parameters").values
        current = {n: parameter_value_to_python(v) for n, v in zip(names, before)}
        # design.from_preset and design.scenario only choose a design at start-up when none is given:
        # with the file's design set they change nothing, and stay as they are; loop_rate must match
        startup_only = {"design.from_preset", "design.scenario"}
        fixed = [n for n in names if n in read_only - startup_only and not same_value(current[n], values[n])]
        if fixed:
            return "read-only parameters differ (a restart with the file is needed): " + ", ".join(
                f"{n} {current[n]!r} -> {values[n]!r}" for n in fixed)
        settable = [n for n in names if n not in read_only]  # the start-up-only ones kept as they are
        result = self._call(client.set_parameters_atomically([Parameter(n, value=values[n]) for n in settable]),
                            timeout, f"{target}/set_parameters_atomically").result
        if not result.successful:
            return result.reason or "refused (no reason given)"
        after = self._call(client.get_parameters(settable), timeout, f"{target}/get_parameters").values
        wrong = [n for n, v in zip(settable, after) if not same_value(parameter_value_to_python(v), values[n])]
        if wrong:
            return f"accepted but read back different: {', '.join(wrong)}"
        self.loaded_names = settable
        return None
