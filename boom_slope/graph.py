"""The node graph as processes: which executables, with which names and parameters, and a small
supervisor that starts them, watches them and stops them in a safe order. No rclpy here: it is
subprocess work; `boom-slope sim` adds the ROS-side checks (graph connected, scenario progress).

The same description is what `launch/sim.launch.xml` and `launch/machine.launch.xml` spell out for
ROS 2 installs (a test keeps the two in step).
"""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from boom_slope.topics import DEFAULT_NAMESPACE, NODE_SLOPE_CONTROLLER, NODE_ULTRASONIC


@dataclass(frozen=True)
class NodeLaunch:
    executable: str
    name: str
    params_files: tuple[str, ...] = ()
    parameters: dict = field(default_factory=dict)
    namespace: str = DEFAULT_NAMESPACE

    @property
    def fqn(self) -> str:
        return f"{self.namespace.rstrip('/')}/{self.name}"

    def ros_args(self) -> list[str]:
        args = ["--ros-args", "-r", f"__node:={self.name}", "-r", f"__ns:={self.namespace}"]
        for path in self.params_files:
            args += ["--params-file", str(path)]
        for key, value in self.parameters.items():
            args += ["-p", f"{key}:={_param_text(value)}"]
        return args


def _param_text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


# Stop order: the controller first (the actuator driver's watchdog then holds the actuator), the
# drivers and estimator next, the simulator last, so nothing runs against a dead plant.
STOP_ORDER = ("slope_controller", "roll_estimator", "ultrasonic_driver", "actuator_driver", "suspension_sim")


def sim_graph(preset_file: str | Path, scenario: str, duration: float | None = None, seed: int | None = None,
              rate_factor: float = 1.0, extra_params_files: Iterable[str | Path] = (),
              lockstep: bool = True, inner_sensors: Iterable[str] = ()) -> list[NodeLaunch]:
    """Every node of the graph against the simulator, on simulated time (the simulator in lockstep
    with the loop unless `lockstep` is false); `inner_sensors`: the ids of the preset's height sensors
    between the outer two (sim.compose.preset_inner_sensor_ids), each with its own driver."""
    files = (str(preset_file), *map(str, extra_params_files))
    # the whole loop is started here: the simulator waits for each of its stages from the start
    sim_params: dict = {"preset": str(preset_file), "scenario": scenario, "rate_factor": float(rate_factor),
                        "lockstep": bool(lockstep), "lockstep_expect": "estimator,controller,driver"}
    # the controller's rate as a controller file sets it (a design made for another loop rate, later
    # files overriding earlier ones): the lockstep waits for its ticks from the first one
    from boom_slope.config import node_parameters

    for path in files[1:]:
        rate = node_parameters(path, f"{DEFAULT_NAMESPACE}/{NODE_SLOPE_CONTROLLER}").get("loop_rate")
        if isinstance(rate, (int, float)) and not isinstance(rate, bool) and rate > 0:
            sim_params["lockstep_controller_rate"] = float(rate)  # a bad one: the controller refuses it, named
    if duration is not None:
        sim_params["duration"] = float(duration)
    if seed is not None:
        sim_params["seed"] = int(seed)
    # every node is told its preset (an unknown one stops it with the reason), as the launch files do
    sim_time = {"use_sim_time": True, "preset": str(preset_file)}
    nodes = [NodeLaunch("suspension_sim", "suspension_sim", files, sim_params)]
    for side in ("left", "right"):
        nodes.append(NodeLaunch("ultrasonic_driver", NODE_ULTRASONIC[side], files,
                                {**sim_time, "side": side, "backend": "sim"}))
    nodes += inner_sensor_drivers(files, inner_sensors, "sim", sim_time)
    nodes.append(NodeLaunch("actuator_driver", "actuator_driver", files, {**sim_time, "backend": "sim"}))
    nodes.append(NodeLaunch("roll_estimator", "roll_estimator", files, dict(sim_time)))
    nodes.append(NodeLaunch("slope_controller", "slope_controller", files, dict(sim_time)))
    return nodes


def inner_sensor_drivers(params_files: Iterable[str | Path], inner_sensors: Iterable[str], backend: str,
                         parameters: dict | None = None, devices: dict[str, str] | None = None) -> list[NodeLaunch]:
    """One ultrasonic_driver per height sensor between the outer two (`inner_sensors`, their ids): named
    ultrasonic_<id>, with sensor_id:=<id>, `backend` ('sim' or 'serial', then each its serial port from
    `devices`, a missing one refused, named) and the `parameters` the graph's nodes share. What
    sim_graph and machine_graph start and launch/inner_sensors.launch.py starts for `ros2 launch`."""
    inner = list(inner_sensors)
    missing = [i for i in inner if backend == "serial" and not (devices or {}).get(i)]
    if missing:
        raise ValueError(f"no serial device for the height sensor{'s' * (len(missing) > 1)} {', '.join(missing)} "
                         f"(give each as ID=PORT)")
    files = tuple(map(str, params_files))
    return [NodeLaunch("ultrasonic_driver", f"ultrasonic_{sensor_id}", files,
                       {**(parameters or {}), "sensor_id": sensor_id, "backend": backend,
                        **({"device": devices[sensor_id]} if backend == "serial" and devices else {})})
            for sensor_id in inner]


def launched_inner_drivers(arguments: dict[str, str], inner_sensors: Iterable[str]) -> list[NodeLaunch]:
    """What launch/inner_sensors.launch.py starts from its launch arguments (strings: params, preset,
    backend, use_sim_time, inner_devices): `inner_sensor_drivers` of the parameter file's inner
    sensors (`inner_sensors`, sim.compose.preset_inner_sensor_ids, as for sim_graph). A file that does
    not exist starts none (the graph's other nodes refuse the preset by name)."""
    params = Path(arguments["params"])
    if not params.is_file():
        return []
    shared: dict = {"preset": arguments.get("preset", str(params))}
    backend = arguments.get("backend", "sim")
    if backend == "sim":
        shared["use_sim_time"] = arguments.get("use_sim_time", "false").strip().lower() == "true"
    return inner_sensor_drivers([params], inner_sensors, backend, shared,
                                parse_devices(arguments.get("inner_devices", "")))


def parse_devices(text: str) -> dict[str, str]:
    """'centre=/dev/ttyUSB2,mid=/dev/ttyUSB3' -> {id: port} (the launch files' inner_devices argument);
    empty text: none. A malformed entry is refused, named."""
    devices: dict[str, str] = {}
    for entry in filter(None, (e.strip() for e in text.split(","))):
        sensor_id, sep, port = (part.strip() for part in entry.partition("="))
        if not sep or not sensor_id or not port:
            raise ValueError(f"inner_devices: {entry!r} is not ID=PORT (e.g. centre=/dev/ttyUSB2)")
        devices[sensor_id] = port
    return devices


def machine_graph(preset_file: str | Path, devices: dict[str, str],
                  extra_params_files: Iterable[str | Path] = (), inner_sensors: Iterable[str] = ()) -> list[NodeLaunch]:
    """Every node of the graph on the real machine: serial devices, wall-clock time, no simulator.
    `devices` maps 'left', 'right', each inner height sensor's id (`inner_sensors`, as for sim_graph)
    and 'actuator' to serial device paths (a missing one is refused, named)."""
    files = (str(preset_file), *map(str, extra_params_files))
    preset = {"preset": str(preset_file)}
    inner = list(inner_sensors)
    missing = [name for name in ("left", "right", *inner, "actuator") if not devices.get(name)]
    if missing:
        raise ValueError(f"no serial device for {', '.join(missing)} (the preset '{preset_file}' has the height "
                         f"sensors left, {''.join(f'{i}, ' for i in inner)}right and the actuator)")
    nodes = [NodeLaunch("ultrasonic_driver", NODE_ULTRASONIC[side], files,
                        {**preset, "side": side, "backend": "serial", "device": devices[side]})
             for side in ("left", "right")]
    nodes += inner_sensor_drivers(files, inner, "serial", preset, devices)
    nodes.append(NodeLaunch("actuator_driver", "actuator_driver", files,
                            {**preset, "backend": "serial", "device": devices["actuator"]}))
    nodes.append(NodeLaunch("roll_estimator", "roll_estimator", files, dict(preset)))
    nodes.append(NodeLaunch("slope_controller", "slope_controller", files, {**preset, "design.from_preset": True}))
    return nodes


def executable_path(executable: str) -> str:
    """The executable beside this Python (the venv's bin/), else on PATH, else ROS's lib/boom_slope."""
    here = Path(sys.executable).parent / executable
    if here.exists():
        return str(here)
    found = shutil.which(executable)
    if found:
        return found
    try:
        from ament_index_python.packages import get_package_prefix

        candidate = Path(get_package_prefix("boom_slope")) / "lib" / "boom_slope" / executable
        if candidate.exists():
            return str(candidate)
    except Exception:
        pass
    raise FileNotFoundError(f"executable '{executable}' not found (looked beside {sys.executable}, on PATH "
                            "and in the boom_slope install space)")


def _die_with_parent() -> None:
    """In the child: SIGTERM it when the supervisor dies, however it dies (SIGKILL too), so that no
    orphaned graph keeps running on the domain (Linux; elsewhere a no-op)."""
    if sys.platform.startswith("linux"):
        import ctypes

        PR_SET_PDEATHSIG = 1
        try:
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
        except OSError:
            pass


@dataclass
class Running:
    launch: NodeLaunch
    popen: subprocess.Popen
    log: Path

    def exit_code(self) -> int | None:
        return self.popen.poll()

    def log_tail(self, lines: int = 15) -> str:
        try:
            return "\n".join(self.log.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""


class GraphProcesses:
    """Start, watch and stop a set of processes, each logging to `log_dir/<name>.log`."""

    def __init__(self, log_dir: str | Path, env: dict | None = None):
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = dict(os.environ if env is None else env)
        self.running: list[Running] = []

    def start(self, launch: NodeLaunch, argv: list[str] | None = None) -> Running:
        log = self.log_dir / f"{launch.name}.log"
        cmd = argv if argv is not None else [executable_path(launch.executable), *launch.ros_args()]
        out = open(log, "w")
        popen = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=self.env,
                                 start_new_session=True,  # our Ctrl-C reaches them only through us
                                 preexec_fn=_die_with_parent)
        out.close()
        proc = Running(launch, popen, log)
        self.running.append(proc)
        return proc

    def dead(self) -> list[Running]:
        return [p for p in self.running if p.exit_code() is not None]

    def stop(self, names_in_order: Iterable[str] | None = None, timeout: float = 5.0) -> dict[str, int]:
        """SIGINT in order (by executable), waiting for each group; SIGKILL after `timeout`.
        Returns node name -> exit code."""
        order = list(names_in_order or STOP_ORDER)
        groups: list[list[Running]] = [[p for p in self.running if p.launch.executable == exe] for exe in order]
        rest = [p for p in self.running if p.launch.executable not in order]
        codes: dict[str, int] = {}
        for group in [*groups, rest]:
            for p in group:
                if p.exit_code() is None:
                    p.popen.send_signal(signal.SIGINT)
            deadline = time.monotonic() + timeout
            for p in group:
                try:
                    p.popen.wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    p.popen.kill()
                    p.popen.wait()
                codes[p.launch.name] = p.popen.returncode
        return codes
