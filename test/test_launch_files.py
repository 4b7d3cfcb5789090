"""The launch files for ROS 2 installs name only packages, executables and parameter files that
exist, and describe the same graph as boom_slope.graph (what `boom-slope sim` starts)."""
from __future__ import annotations

import ast
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from boom_slope.graph import machine_graph, sim_graph

REPO = Path(__file__).resolve().parent.parent
LAUNCH = sorted((REPO / "launch").glob("*.launch.xml"))


def executables() -> set[str]:
    tree = ast.parse((REPO / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == "NODES" for t in node.targets):
            return {elt.value for elt in node.value.elts}
    raise AssertionError("setup.py has no NODES list")


def resolve(text: str, args: dict[str, str], lets: dict[str, str]) -> str:
    """Substitute $(var ...) and $(find-pkg-share boom_slope) (the share dir mirrors the repository:
    config/ and launch/ are installed there by setup.py)."""
    def sub(m):
        kind, _, name = m.group(1).partition(" ")
        if kind == "var":
            return lets.get(name, args.get(name, m.group(0)))
        if kind == "find-pkg-share":
            assert name == "boom_slope", f"unknown package {name}"
            return str(REPO)
        raise AssertionError(f"unhandled substitution $({m.group(1)})")

    for _ in range(3):
        text = re.sub(r"\$\(([^()]*)\)", sub, text)
    return text


def parse(path: Path):
    root = ET.parse(path).getroot()
    args = {a.get("name"): a.get("default") for a in root.findall("arg")}  # its own, not an include's
    lets: dict[str, str] = {}
    for let in root.iter("let"):
        lets[let.get("name")] = resolve(let.get("value"), args, lets)
    nodes = []
    for n in root.iter("node"):
        files = [resolve(p.get("from"), args, lets) for p in n.findall("param") if p.get("from")]
        params = {p.get("name"): resolve(p.get("value"), args, lets) for p in n.findall("param") if p.get("name")}
        nodes.append({"pkg": n.get("pkg"), "exec": n.get("exec"), "name": n.get("name"),
                      "files": files, "params": params})
    return nodes


@pytest.mark.parametrize("path", LAUNCH, ids=[p.name for p in LAUNCH])
def test_every_package_executable_and_parameter_file_exists(path):
    nodes = parse(path)
    assert nodes, f"{path.name} starts no node"
    for n in nodes:
        assert n["pkg"] == "boom_slope"
        assert n["exec"] in executables(), f"{path.name}: unknown executable {n['exec']}"
        for f in n["files"]:
            assert Path(f).is_file(), f"{path.name}: {n['name']} names a missing parameter file {f}"
    assert (REPO / "setup.py").read_text().count('glob("launch/*.launch.xml")') == 1  # installed


def _as_graph(nodes):
    return {n["name"]: (n["exec"], {k: v for k, v in n["params"].items() if k not in ("preset", "scenario")})
            for n in nodes}


def test_sim_launch_starts_the_graph_that_boom_slope_sim_starts():
    launched = _as_graph(parse(REPO / "launch" / "sim.launch.xml"))
    graph = sim_graph("config/lab_cable.yaml", "hill_drive")
    assert set(launched) == {n.name for n in graph}
    for n in graph:
        exe, params = launched[n.name]
        assert exe == n.executable
        for key in ("side", "backend", "use_sim_time", "lockstep_expect"):
            if key in n.parameters:
                assert params[key] == str(n.parameters[key]).lower(), (n.name, key)


def test_boom_slope_sim_tells_the_simulator_the_controller_files_loop_rate(tmp_path):
    # a design made for another loop (boom-slope design --loop-rate 25): the lockstep waits for the
    # controller's ticks at its rate from the first one (at the preset's 50 Hz it waited a
    # lockstep_timeout for a tick at 0.02 s that came at 0.04 s)
    def design(name: str, rate: float) -> Path:
        path = tmp_path / name
        path.write_text(f"/boom/slope_controller:\n  ros__parameters:\n    loop_rate: {rate}\n")
        return path

    def sim_params(*files):
        nodes = sim_graph("config/lab_cable.yaml", "hill_drive", extra_params_files=files)
        return next(n.parameters for n in nodes if n.name == "suspension_sim")

    assert "lockstep_controller_rate" not in sim_params()
    assert sim_params(design("a.yaml", 25.0))["lockstep_controller_rate"] == 25.0
    assert sim_params(design("b.yaml", 25.0), design("c.yaml", 20.0))["lockstep_controller_rate"] == 20.0
    # a bad value is the controller's to refuse, by name, not a traceback here
    assert "lockstep_controller_rate" not in sim_params(design("d.yaml", "fast"))


def test_machine_launch_starts_the_machine_graph():
    launched = _as_graph(parse(REPO / "launch" / "machine.launch.xml"))
    graph = machine_graph("config/lab_cable.yaml", {"left": "/dev/a", "right": "/dev/b", "actuator": "/dev/c"})
    assert set(launched) == {n.name for n in graph}
    assert "suspension_sim" not in launched
    for n in graph:
        exe, params = launched[n.name]
        assert exe == n.executable and params.get("backend", "serial") == "serial"
        assert "use_sim_time" not in params


def _with_inner_sensor(tmp_path) -> Path:
    """lab_cable's preset with a third height sensor at the centre (sensors.inner)."""
    text = (REPO / "config" / "lab_cable.yaml").read_text()
    marker = "      left_y:"
    assert text.count(marker) == 1
    path = tmp_path / "lab_three.yaml"
    path.write_text(text.replace(marker, '      inner: "centre:0.0"\n' + marker))
    return path


def test_boom_slope_sim_starts_a_driver_per_height_sensor(tmp_path):
    from boom_slope.sim.compose import preset_inner_sensor_ids

    preset = _with_inner_sensor(tmp_path)
    inner = preset_inner_sensor_ids(preset)
    assert inner == ["centre"] and preset_inner_sensor_ids("lab_cable") == []
    drivers = {n.name: n.parameters for n in sim_graph(preset, "hill_drive", inner_sensors=inner)
               if n.executable == "ultrasonic_driver"}
    assert set(drivers) == {"ultrasonic_left", "ultrasonic_right", "ultrasonic_centre"}
    assert drivers["ultrasonic_centre"]["sensor_id"] == "centre" and drivers["ultrasonic_centre"]["backend"] == "sim"
    # on the machine every sensor needs its device; a missing one is refused by name
    with pytest.raises(ValueError, match="no serial device for centre"):
        machine_graph(preset, {"left": "/dev/a", "right": "/dev/b", "actuator": "/dev/c"}, inner_sensors=inner)
    graph = machine_graph(preset, {"left": "/dev/a", "right": "/dev/b", "centre": "/dev/d", "actuator": "/dev/c"},
                          inner_sensors=inner)
    centre = next(n for n in graph if n.name == "ultrasonic_centre")
    assert centre.parameters["device"] == "/dev/d" and centre.parameters["sensor_id"] == "centre"


def _inner_include(path: Path) -> dict[str, str]:
    """The launch arguments the file gives inner_sensors.launch.py (which must exist and be installed)."""
    root = ET.parse(path).getroot()
    args = {a.get("name"): a.get("default") for a in root.findall("arg")}  # its own, not an include's
    lets = {let.get("name"): resolve(let.get("value"), args, {}) for let in root.iter("let")}
    (include,) = root.iter("include")
    file = Path(resolve(include.get("file"), args, lets))
    assert file.name == "inner_sensors.launch.py" and file.is_file()
    assert 'glob("launch/*.launch.py")' in (REPO / "setup.py").read_text()  # installed
    given = {a.get("name"): a.get("value") for a in include.findall("arg")}
    declared = set(re.findall(r'^    "(\w+)": "', file.read_text(), re.M))  # its ARGUMENTS
    assert set(given) <= declared, set(given) - declared
    assert given["params"] == "$(var params)" and given["preset"] == "$(var preset)"
    return given


def test_the_launch_files_start_a_driver_per_height_sensor_of_the_preset(tmp_path):
    """Both launch files include inner_sensors.launch.py, which starts from the preset the inner
    drivers that boom_slope.graph starts (`graph.launched_inner_drivers` of the preset's
    `preset_inner_sensor_ids` is what it runs)."""
    from boom_slope.graph import launched_inner_drivers
    from boom_slope.sim.compose import preset_inner_sensor_ids

    preset = _with_inner_sensor(tmp_path)
    inner = preset_inner_sensor_ids(preset)
    sim_args = _inner_include(REPO / "launch" / "sim.launch.xml")
    assert sim_args["backend"] == "sim" and sim_args["use_sim_time"] == "true"
    launched = launched_inner_drivers({**sim_args, "params": str(preset), "preset": str(preset)}, inner)
    expected = [n for n in sim_graph(preset, "hill_drive", inner_sensors=inner) if n.name == "ultrasonic_centre"]
    assert launched == expected
    # none for a preset without, and none for a file that does not exist (the nodes refuse it, named)
    lab = REPO / "config" / "lab_cable.yaml"
    assert launched_inner_drivers({**sim_args, "params": str(lab)}, preset_inner_sensor_ids(lab)) == []
    assert launched_inner_drivers({**sim_args, "params": str(tmp_path / "nope.yaml")}, inner) == []
    machine_args = _inner_include(REPO / "launch" / "machine.launch.xml")
    assert machine_args["backend"] == "serial" and machine_args["inner_devices"] == "$(var inner_devices)"
    devices = {"left": "/dev/a", "right": "/dev/b", "centre": "/dev/d", "actuator": "/dev/c"}
    expected = [n for n in machine_graph(preset, devices, inner_sensors=inner) if n.name == "ultrasonic_centre"]
    launched = launched_inner_drivers({**machine_args, "params": str(preset), "preset": str(preset),
                                       "inner_devices": "centre=/dev/d"}, inner)
    assert launched == expected
    with pytest.raises(ValueError, match="no serial device for the height sensor centre"):
        launched_inner_drivers({**machine_args, "params": str(preset), "inner_devices": ""}, inner)
    with pytest.raises(ValueError, match="'centre' is not ID=PORT"):
        launched_inner_drivers({**machine_args, "params": str(preset), "inner_devices": "centre"}, inner)


def _controller_params(path: Path):
    root = ET.parse(path).getroot()
    node = next(n for n in root.iter("node") if n.get("exec") == "slope_controller")
    return root, node, node.findall("param")


@pytest.mark.parametrize("path, mode", [(REPO / "launch" / "sim.launch.xml", "AUTO"),
                                        (REPO / "launch" / "machine.launch.xml", "OFF")])
def test_the_controller_designs_from_the_preset_unless_controller_gives_a_design(path, mode):
    """boom-slope sim's controller: the preset's default design, or the design file given, which
    comes last so that it wins; the mode from the `mode` argument."""
    root, _, params = _controller_params(path)
    args = {a.get("name"): a.get("default") for a in root.findall("arg")}  # its own, not an include's
    assert args["mode"] == mode and args["controller"].endswith("/config/$(var preset).yaml")
    named = {p.get("name"): p.get("value") for p in params if p.get("name")}
    assert named["design.from_preset"] == "true" and named["mode_on_start"] == "$(var mode)"
    assert named["preset"] == "$(var preset)"
    assert params[-1].get("from") == "$(var controller)"
    if path.name == "sim.launch.xml":
        assert named["design.scenario"] == "$(var scenario)"
        sim = next(n for n in root.iter("node") if n.get("exec") == "suspension_sim")
        assert sim.get("on_exit") == "shutdown"  # the graph goes down with the simulator
    assert all(n.get("output") == "screen" for n in root.iter("node"))  # errors on the console
    assert all(any(p.get("name") == "preset" for p in n.findall("param")) for n in root.iter("node"))
