"""What every boom_slope node shares: start-up, a clean stop on SIGINT/SIGTERM, diagnostics,
validated parameters and QoS profiles.

`run()` installs its own signal handlers instead of rclpy's, so that on a signal the node can still
publish (the actuator driver sends its stop) before the context goes down, and so that no
ExternalShutdownException or KeyboardInterrupt traceback ever leaks: exit code 0, within 2 s.
"""
from __future__ import annotations

import os
import signal
import sys
import threading
import traceback
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rcl_interfaces.srv import SetParameters
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from rclpy.signals import SignalHandlerOptions

from boom_slope.config import ConfigError
from boom_slope.params import ParameterError, ParamSpec
from boom_slope.topics import DIAGNOSTICS

# Sensor streams (ranges, raw device bytes, IMU, ground truth): best effort, keep the newest few.
SENSOR_QOS = qos_profile_sensor_data
# Commands and status: reliable, so a command is never silently lost on a healthy link.
RELIABLE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
)

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
STALE = DiagnosticStatus.STALE


def stamp_to_seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def seconds_to_stamp(seconds: float):
    from builtin_interfaces.msg import Time

    sec = int(seconds // 1)
    nanosec = round((seconds - sec) * 1e9)
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return Time(sec=sec, nanosec=nanosec)


def now_seconds(node: Node) -> float:
    """The node's clock (simulated time under use_sim_time) in seconds."""
    return node.get_clock().now().nanoseconds * 1e-9


class Diagnostics:
    """Publishes one DiagnosticStatus per task on /diagnostics at a fixed period.

    A task returns (level, message, {key: value}); an exception in a task is reported as ERROR
    rather than taking the node down."""

    def __init__(self, node: Node, hardware_id: str = "", period: float = 1.0):
        self._node = node
        self._hardware_id = hardware_id
        self._tasks: list[tuple[str, Callable[[], tuple[int, str, Mapping[str, Any]]]]] = []
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS, RELIABLE_QOS)
        self._timer = node.create_timer(period, self.publish)

    def add(self, task: str, fn: Callable[[], tuple[int, str, Mapping[str, Any]]]) -> None:
        self._tasks.append((task, fn))

    def publish(self) -> None:
        msg = DiagnosticArray()
        msg.header.stamp = self._node.get_clock().now().to_msg()
        for task, fn in self._tasks:
            try:
                level, message, values = fn()
            except Exception as exc:  # a broken task is itself a diagnostic
                level, message, values = ERROR, f"diagnostic task failed: {exc!r}", {}
            msg.status.append(DiagnosticStatus(
                level=bytes([level]) if isinstance(level, int) else level,
                name=f"{self._node.get_fully_qualified_name()}: {task}",
                message=message,
                hardware_id=self._hardware_id,
                values=[KeyValue(key=str(k), value=str(v)) for k, v in values.items()],
            ))
        self._pub.publish(msg)


def _descriptor(spec: ParamSpec) -> ParameterDescriptor:
    d = ParameterDescriptor(description=spec.full_description(), read_only=spec.read_only)
    if spec.kind is float and (spec.minimum is not None or spec.maximum is not None):
        d.floating_point_range = [FloatingPointRange(
            from_value=float(spec.minimum if spec.minimum is not None else -sys.float_info.max),
            to_value=float(spec.maximum if spec.maximum is not None else sys.float_info.max),
            step=0.0,
        )]
    elif spec.kind is int and (spec.minimum is not None or spec.maximum is not None):
        d.integer_range = [IntegerRange(
            from_value=int(spec.minimum if spec.minimum is not None else -(2**63)),
            to_value=int(spec.maximum if spec.maximum is not None else 2**63 - 1),
            step=1,
        )]
    return d


def _known_preset(value: str) -> str | None:
    if not value:
        return None
    from boom_slope.config import preset_path

    try:
        preset_path(value)
    except ConfigError as exc:
        return str(exc)
    return None


# Every node takes the machine preset its parameter file came from (launch files pass it), so that
# a misspelt one stops every node with the reason instead of leaving it on built-in defaults.
PRESET_SPEC = ParamSpec("preset", "", "machine preset (a name in config/ or a parameter file) the node's "
                        "parameters come from; an unknown one is refused at start-up ('' none given)",
                        read_only=True, constraint=_known_preset)


def _short(value: Any) -> str:
    text = repr(value)
    if isinstance(value, (list, tuple)) and len(text) > 40:
        return f"[{len(value)} values]"
    return text


def _parameter_type(value: Any):
    try:
        return Parameter.Type.from_parameter_value(value)
    except TypeError:
        return None


class ValidatedParameters:
    """Declares `specs` on `node` and guards every later change.

    A change is checked against its spec (type, range, choices) and then, together with the other
    current values, by `validate(values) -> reason | None` (cross-parameter checks, e.g. "this gain
    makes the loop unstable"). A refusal returns the reason, naming the parameters changed, and
    changes nothing; an accepted change reaches `apply(values)` after it is set.

    Values are taken as ROS's YAML reads the text given, at start-up (`-p`, --params-file) as on
    every change: ParamSpec.coerce turns them into the declared type (7 for a float, OFF read as
    false for a mode name). One `ros2 param load` (one SetParameters request, which rclpy would
    apply one parameter at a time) is checked and applied as a whole: every value of the request
    that is ours is checked together, whatever their order, and either all are set or none."""

    def __init__(self, node: Node, specs: Iterable[ParamSpec],
                 validate: Callable[[dict[str, Any]], str | None] | None = None,
                 apply: Callable[[dict[str, Any]], None] | None = None,
                 complete: Callable[[dict[str, Any]], Mapping[str, Any]] | None = None):
        """`complete(values)`, at start-up, returns values for parameters not given (e.g. the
        controller's default design for its preset); it raises ConfigError to refuse the start."""
        self._node = node
        self._specs = {s.name: s for s in specs}
        self._added = set() if PRESET_SPEC.name in self._specs else {PRESET_SPEC.name}
        self._specs.setdefault(PRESET_SPEC.name, PRESET_SPEC)
        self._validate = validate
        self._apply = apply
        self._batch: dict[str, Any] | None = None      # the final values of a SetParameters request
        self._batch_reason: str | None = None
        # rclpy reads start-up values (-p, --params-file) into overrides, which must have the declared
        # type already: coerce them first (read only; declared below with the coerced value).
        overrides = getattr(node, "_parameter_overrides", {})
        given = {name: spec.coerce(overrides[name].value) for name, spec in self._specs.items() if name in overrides}
        if complete is not None:
            for name, value in given.items():
                reason = self._specs[name].check(value)
                if reason is not None:
                    raise ConfigError(f"parameter '{name}': {reason}")
            start = {name: given.get(name, spec.default) for name, spec in self._specs.items()}  # with preset
            for name, value in complete(start).items():
                given.setdefault(name, self._specs[name].coerce(value))
        for spec in self._specs.values():
            try:
                value = given.get(spec.name, spec.default)
                if spec.name in given and _parameter_type(value) == _parameter_type(spec.default):
                    node.declare_parameter(spec.name, value, _descriptor(spec), ignore_override=True)
                else:  # the default, or a value of another type: rclpy says what it expected
                    node.declare_parameter(spec.name, spec.default, _descriptor(spec))
            except Exception as exc:
                raise ConfigError(f"parameter '{spec.name}': {exc}") from exc
            reason = spec.check(node.get_parameter(spec.name).value)
            if reason is not None:
                raise ConfigError(f"parameter '{spec.name}': {reason}")
        initial = self.values()
        if validate is not None:
            reason = validate(initial)
            if reason is not None:
                raise ConfigError(f"parameters refused at start-up: {reason}")
        node.add_pre_set_parameters_callback(self._coerce)
        node.add_on_set_parameters_callback(self._check)
        node.add_post_set_parameters_callback(self._after_set)
        self._take_set_parameters_service()

    def values(self) -> dict[str, Any]:
        """The node's own parameters (not `preset`, unless the node declares it itself)."""
        return {name: spec.coerce(self._node.get_parameter(name).value) for name, spec in self._specs.items()
                if name not in self._added}

    def __getitem__(self, name: str) -> Any:
        return self._specs[name].coerce(self._node.get_parameter(name).value)

    def _coerce(self, parameters: list[Parameter]) -> list[Parameter]:
        out = []
        for p in parameters:
            spec = self._specs.get(p.name)
            if spec is not None and p.type_ != Parameter.Type.NOT_SET:
                value = spec.coerce(p.value)
                if (type(value) is not type(p.value) or (isinstance(value, str) and value != p.value)
                        or (isinstance(value, list) and _parameter_type(value) != p.type_)):  # [0, 1] -> [0.0, 1.0]
                    try:
                        p = Parameter(p.name, value=value)
                    except TypeError:
                        pass  # not a parameter type: the spec check refuses it with the reason
            out.append(p)
        return out

    def _proposal_reason(self, proposed: dict[str, Any], changed: list[str]) -> str | None:
        """Why the complete set `proposed` (after changing `changed`) is refused, naming them."""
        if self._validate is None:
            return None
        try:
            reason = self._validate({k: v for k, v in proposed.items() if k not in self._added})
        except ParameterError as exc:
            reason = str(exc)
        if reason is None:
            return None
        names = ", ".join(f"'{n}' = {_short(proposed[n])}" for n in changed)
        return f"parameter{'s' if len(changed) > 1 else ''} {names} refused: {reason}"

    def _check(self, parameters: list[Parameter]) -> SetParametersResult:
        if self._batch is not None:  # one parameter of a SetParameters request checked as a whole
            if self._batch_reason is not None and any(p.name in self._specs for p in parameters):
                return SetParametersResult(successful=False, reason=self._batch_reason)
            return SetParametersResult(successful=True)
        proposed = self.values()
        changed = []
        for p in parameters:
            spec = self._specs.get(p.name)
            if spec is None:
                continue  # e.g. use_sim_time: rclpy's own
            reason = spec.check(p.value)
            if reason is not None:
                return SetParametersResult(successful=False, reason=str(ParameterError(p.name, reason)))
            proposed[p.name] = spec.coerce(p.value)
            changed.append(p.name)
        reason = self._proposal_reason(proposed, changed) if changed else None
        if reason is not None:
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _after_set(self, parameters: list[Parameter]) -> None:
        if self._batch is not None:
            return  # applied once, when the whole request is set
        if self._apply is not None and any(p.name in self._specs for p in parameters):
            self._apply(self.values())

    # -- SetParameters as one change ------------------------------------------------------------
    def _take_set_parameters_service(self) -> None:
        """rclpy's SetParameters service sets a request's parameters one by one, each checked alone:
        a design file (filter, plant, limits) could then never load in one pass. Serve it here."""
        names = {f"{self._node.get_fully_qualified_name().rstrip('/')}/set_parameters",
                 f"{self._node.get_name()}/set_parameters"}
        for service in self._node.services:
            if service.srv_name in names and service.srv_type is SetParameters:
                service.callback = self._on_set_parameters
                return
        raise RuntimeError(f"{self._node.get_fully_qualified_name()} has no set_parameters service to serve")

    def _on_set_parameters(self, request, response):
        params = [Parameter.from_parameter_msg(p) for p in request.parameters]
        ours = self._coerce([p for p in params if p.name in self._specs])
        current = {name: spec.coerce(self._node.get_parameter(name).value) for name, spec in self._specs.items()}
        proposed = dict(current)
        unchanged: set[int] = set()
        reason = None
        for p in ours:
            spec = self._specs[p.name]
            value = spec.coerce(p.value)
            if spec.read_only and value == current[p.name] and type(value) is type(current[p.name]):
                unchanged.add(id(p))  # a design file restating the loop rate: nothing to set
                continue
            why = spec.check(p.value)
            if why is None and spec.read_only:
                why = f"read-only, stays {current[p.name]!r}"
            if why is not None and reason is None:
                reason = str(ParameterError(p.name, why))
            if why is None:
                proposed[p.name] = value
        changed = [p.name for p in ours if id(p) not in unchanged]
        if reason is None and changed:
            reason = self._proposal_reason(proposed, changed)
        if reason is not None and len(changed) > 1:
            reason += f" (none of the {len(changed)} parameters of this request was set)"
        coerced = {p.name: p for p in ours}
        self._batch, self._batch_reason = proposed, reason
        try:
            for raw in params:
                p = coerced.get(raw.name, raw)
                if id(p) in unchanged:
                    response.results.append(SetParametersResult(successful=True))
                    continue
                if reason is not None and p.name in self._specs:  # refused as a whole, with our reason
                    response.results.append(SetParametersResult(successful=False, reason=reason))
                    continue
                try:
                    result = self._node.set_parameters_atomically([p])
                except Exception as exc:  # e.g. ParameterNotDeclaredException
                    result = SetParametersResult(successful=False, reason=str(exc))
                response.results.append(result)
        finally:
            self._batch, self._batch_reason = None, None
        if reason is None and changed and self._apply is not None:
            self._apply(self.values())
        return response


def take_pending(subscription, callback) -> int:
    """Run `callback(msg)` for every message `subscription` has received but its executor has not
    handed over yet; returns how many. For a timer callback that must see what arrived before its
    tick: rclpy's executor serves ready timers before ready subscriptions, so a message that arrived
    just after the clock that fired the timer would otherwise reach the node only after the tick
    (on the simulated graph: an estimate sent before the clock, seen by the next tick only, as the
    machine's load decides).

    rclpy (Jazzy) has no public take: this is the call its own executor and `wait_for_message` make
    (Subscription.handle.take_message), kept here, in one place; test/test_take_pending.py fails if
    an rclpy release changes it."""
    taken = 0
    with subscription.handle:
        while True:
            msg_info = subscription.handle.take_message(subscription.msg_type, subscription.raw)
            if msg_info is None:
                return taken
            callback(msg_info[0])
            taken += 1


def side_from_args(args: list[str], default: str = "left", key: str = "side") -> str:
    """The `side` (or another `key`) parameter given on the command line (`-p side:=right`), so that
    the driver's default node name can be `ultrasonic_<side>`; a `__node:=` remap still wins."""
    for i, arg in enumerate(args):
        if arg.startswith(f"{key}:=") and i > 0 and args[i - 1] in ("-p", "--param"):
            return arg.split(":=", 1)[1]
    return default


class _StopDuringStartup(BaseException):
    """SIGINT/SIGTERM before the node spins: leave at once, cleanly (not an error)."""


def log_notices(node: Node, notices) -> None:
    """A driver core's console lines (boom_slope.drivers.session.Notice) on the node's logger; one
    call site per severity, as rclpy's logger requires."""
    logger = node.get_logger()
    for notice in notices:
        level = notice.level if isinstance(notice.level, int) else notice.level[0]
        if level < 0:
            logger.info(notice.text)
        elif level == WARN[0]:
            logger.warning(notice.text)
        else:
            logger.error(notice.text)


def wants_help(args: list[str]) -> bool:
    """-h/--help among the program's own arguments (those before --ros-args, which stay ROS's)."""
    own = args[1:args.index("--ros-args")] if "--ros-args" in args else args[1:]
    return "-h" in own or "--help" in own


def help_text(make_node: Callable[[], Node], program: str) -> str:
    """The node module's docstring and its parameters (every ParamSpec tuple the module holds)."""
    module = sys.modules.get(getattr(make_node, "__module__", ""), None)
    specs: dict[str, ParamSpec] = {}
    for value in vars(module).values() if module is not None else ():
        if isinstance(value, tuple) and value and all(isinstance(v, ParamSpec) for v in value):
            for spec in value:
                specs.setdefault(spec.name, spec)
    lines = [f"usage: {program} [-h] [--ros-args -p name:=value ...]", ""]
    lines += [(module.__doc__ or "").strip(), ""] if module is not None else []
    if specs:
        lines.append("parameters (set with --ros-args -p name:=value, or a --params-file):")
        for spec in specs.values():
            lines.append(f"  {spec.name} (default {spec.default!r}): {spec.full_description()}")
    return "\n".join(lines).rstrip() + "\n"


def run(make_node: Callable[[], Node], args: list[str] | None = None, exit_process: bool = True) -> int:
    """Start rclpy, build the node, spin until SIGINT/SIGTERM, stop it safely.

    With `exit_process` (the node executables) the process ends right here: after the node has
    stopped safely and rclpy has shut down, the interpreter's own teardown of the DDS library adds
    nothing but about half a second (seconds on a loaded machine), and a node must be gone within
    2 s of SIGINT/SIGTERM. Otherwise the exit code is returned to the caller."""
    argv = sys.argv if args is None else args
    if wants_help(argv):
        sys.stdout.write(help_text(make_node, os.path.basename(argv[0]) if argv else "node"))
        sys.stdout.flush()
        return 0
    stop = threading.Event()
    building = False

    def on_signal(signum, frame):
        stop.set()
        if building:  # still building the node (a simulator precomputes its field): give up now
            raise _StopDuringStartup


    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    args = sys.argv if args is None else args
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    code = 0
    try:
        building = True
        if stop.is_set():  # signalled during rclpy.init
            raise _StopDuringStartup
        node = make_node()
        # Not while the executor is made: a signal raised inside its constructor left a half-made
        # SignalHandlerGuardCondition whose __del__ printed an exception at exit (seen once in the
        # suite). A signal from here on only sets `stop`, which the loop sees at once.
        building = False
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException, _StopDuringStartup):
        pass
    except (ConfigError, ParameterError) as exc:
        print(f"[{getattr(node, 'get_name', lambda: 'boom_slope')()}] error: {exc}", file=sys.stderr)
        code = 2
    except Exception:
        traceback.print_exc()
        code = 1
    finally:
        if node is not None:
            stop_safely = getattr(node, "stop_safely", None)
            if stop_safely is not None:
                try:
                    stop_safely()
                except Exception:
                    traceback.print_exc()
                    code = code or 1
            node.destroy_node()
        rclpy.try_shutdown()
    if exit_process:
        import logging

        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code
