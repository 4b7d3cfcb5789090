"""`ros2 pkg/run/node/param/lifecycle/service` against the colcon-installed boom_slope (issue 16)."""
from __future__ import annotations

import re

import yaml
from ros2_harness import poll, wait_for_nodes

NODES = ("ultrasonic_driver", "roll_estimator", "slope_controller", "actuator_driver", "suspension_sim")
CONTROLLER = "/boom/slope_controller"


def start_controller(tool, *params: str):
    """`ros2 run` the controller; returns once it answers (a design from the preset takes a while)."""
    proc = tool.start("ros2", "run", "boom_slope", "slope_controller", "--ros-args", *params)
    wait_for_nodes(tool, [CONTROLLER], watch=proc)

    def answers():
        assert proc.alive(), proc.output()
        return tool("ros2", "param", "get", CONTROLLER, "sensitivity", timeout=60).returncode == 0
    poll(answers, 300, "the controller to answer ros2 param get", interval=2.0)
    return proc


def said(result) -> str:
    """What a ros2 command printed (ros2 param prints a refusal on stderr)."""
    return result.stdout + result.stderr


def param_get(tool, node: str, name: str, timeout: float = 60.0) -> str:
    """`ros2 param get` discovers the graph anew on every call: on a loaded machine it can miss a node
    that answered a moment before ('Node not found'), so a miss is asked again; any other failure fails."""
    def ask():
        result = tool("ros2", "param", "get", node, name)
        if result.returncode != 0 and "Node not found" in said(result):
            return None
        if result.returncode != 0:
            raise AssertionError(f"ros2 param get {node} {name} exited {result.returncode}:\n{said(result)}")
        return result.stdout.rstrip("\n")
    out = poll(ask, timeout, f"ros2 param get {node} {name}", interval=1.0)
    assert " value is:" in out, out
    return out.split(" value is:", 1)[1].strip()


def design_file(tmp_path, reverse: bool = False):
    """The default design for lab_cable as `boom-slope design` writes it; `reverse`: the design
    before the plant it is for (each group's parameters in reverse order too)."""
    from boom_slope.control.params import write_param_file
    from boom_slope.tuning.default_design import default_design_values

    values = default_design_values("lab_cable")
    if reverse:
        values = dict(reversed(list(values.items())))
    path = tmp_path / ("design_reversed.yaml" if reverse else "design.yaml")
    write_param_file(path, values)
    return path, values


def test_pkg_executables_lists_every_node(tool):
    out = tool("ros2", "pkg", "executables", "boom_slope", check=True).stdout
    listed = {line.split()[1] for line in out.splitlines() if line.startswith("boom_slope ")}
    assert set(NODES) <= listed, out


def test_ros2_run_of_every_node_and_a_clean_stop(tool):
    sim_time = ["-p", "use_sim_time:=true"]
    procs = {
        "/boom/suspension_sim": tool.start("ros2", "run", "boom_slope", "suspension_sim", "--ros-args",
                                           "-p", "scenario:=slanted_step", "-p", "rate_factor:=2"),  # an int
        "/boom/ultrasonic_left": tool.start("ros2", "run", "boom_slope", "ultrasonic_driver", "--ros-args",
                                            *sim_time, "-p", "side:=left", "-p", "backend:=sim"),
        "/boom/ultrasonic_right": tool.start("ros2", "run", "boom_slope", "ultrasonic_driver", "--ros-args",
                                             *sim_time, "-p", "side:=right", "-p", "backend:=sim"),
        "/boom/actuator_driver": tool.start("ros2", "run", "boom_slope", "actuator_driver", "--ros-args",
                                            *sim_time, "-p", "backend:=sim"),
        "/boom/roll_estimator": tool.start("ros2", "run", "boom_slope", "roll_estimator", "--ros-args", *sim_time),
        CONTROLLER: tool.start("ros2", "run", "boom_slope", "slope_controller", "--ros-args", *sim_time,
                               "-p", "sensitivity:=7", "-p", "mode_on_start:=OFF"),
    }
    wait_for_nodes(tool, list(procs), timeout=120)
    for name, proc in procs.items():
        assert proc.alive(), (name, proc.output())
    assert param_get(tool, "/boom/suspension_sim", "rate_factor") == "2.0"
    assert param_get(tool, CONTROLLER, "sensitivity") == "7.0"
    assert param_get(tool, CONTROLLER, "mode_on_start") == "OFF"
    drivers = {"/boom/ultrasonic_left", "/boom/ultrasonic_right", "/boom/actuator_driver"}
    # Without a daemon the verb discovers the graph in --spin-time (0.5 s by default): too short on a
    # loaded machine for six nodes' services (CI listed none of the drivers in 60 s), so it gets 5 s.
    def lifecycle_nodes():
        listed = set(tool("ros2", "lifecycle", "nodes", "--no-daemon", "--spin-time", "5",
                          check=True).stdout.split())
        return listed if drivers <= listed else None
    poll(lifecycle_nodes, 90, f"ros2 lifecycle nodes listing {sorted(drivers)}", interval=1.0)
    for name, proc in procs.items():
        assert proc.stop() == 0, (name, proc.output())


def test_start_up_integers_for_floats_and_mode_names_in_any_spelling(tool):
    for mode, expected in (("OFF", "OFF"), ("off", "OFF"), ("0", "OFF"), ("Hold", "HOLD"), ("3", "HOLD")):
        proc = start_controller(tool, "-p", "sensitivity:=7", "-p", "deadband:=0", "-p", f"mode_on_start:={mode}")
        assert param_get(tool, CONTROLLER, "mode_on_start") == expected, mode
        assert param_get(tool, CONTROLLER, "deadband") == "0.0"
        assert proc.stop() == 0, proc.output()
    bad = tool("ros2", "run", "boom_slope", "slope_controller", "--ros-args", "-p", "mode_on_start:=FAST",
               timeout=120)
    assert bad.returncode == 2 and "mode_on_start" in bad.stderr and "FAST" in bad.stderr, bad


def test_param_set_get_with_refusals_that_name_the_parameter(tool):
    start_controller(tool, "-p", "preset:=lab_cable", "-p", "design.from_preset:=true")
    assert param_get(tool, CONTROLLER, "design.name")
    for name, value, expected in (("sensitivity", "6", "6.0"), ("mode_on_start", "OFF", "OFF"),
                                  ("mode_on_start", "auto", "AUTO"), ("mode_on_start", "0", "OFF")):
        out = said(tool("ros2", "param", "set", CONTROLLER, name, value))
        assert "Set parameter successful" in out, (name, value, out)
        assert param_get(tool, CONTROLLER, name) == expected
    out = said(tool("ros2", "param", "set", CONTROLLER, "sensitivity", "11"))
    assert "failed" in out and "sensitivity" in out and "10" in out, out
    # at the designed sensitivity: the rate-damped loop would hold a 1.5 s delay, the loop that runs
    # when the boom gyro is lost would not (every loop that can run is checked)
    out = said(tool("ros2", "param", "set", CONTROLLER, "sensitivity", "5"))
    assert "Set parameter successful" in out, out
    out = said(tool("ros2", "param", "set", CONTROLLER, "plant.delay", "1.5"))
    assert "failed" in out and "'plant.delay' = 1.5 refused" in out, out
    assert "without a boom rate" in out and "holds no sensitivity at all" in out, out
    assert "Set parameter successful" in said(tool("ros2", "param", "set", CONTROLLER, "sensitivity", "6"))
    out = said(tool("ros2", "param", "set", CONTROLLER, "sensitivity", "10"))
    if "successful" not in out:  # a design that does not hold all of 1..10 says what it holds
        assert "'sensitivity' = 10.0 refused" in out, out
        assert re.search(r"holds sensitivity [\d.]+\.\.[\d.]+ of the 1\.\.10 range", out), out
    else:
        assert param_get(tool, CONTROLLER, "sensitivity") == "10.0"
        assert "Set parameter successful" in said(tool("ros2", "param", "set", CONTROLLER, "sensitivity", "6"))
    assert param_get(tool, CONTROLLER, "plant.delay") != "1.5"
    assert param_get(tool, CONTROLLER, "sensitivity") == "6.0"


def test_param_load_of_a_design_in_one_pass_in_either_order_and_dump(tool, tmp_path):
    start_controller(tool)
    assert param_get(tool, CONTROLLER, "design.name") == ""
    for reverse in (True, False):
        path, values = design_file(tmp_path, reverse)
        out = said(tool("ros2", "param", "load", CONTROLLER, str(path)))
        assert "failed" not in out, out
        assert out.count("successful") >= len(values) - 1, out  # every line but loop_rate's (unchanged)
        assert param_get(tool, CONTROLLER, "design.name") == values["design.name"]
    # the design is live: AUTO is accepted through the service
    out = tool("ros2", "service", "call", "/boom/controller/set_mode", "boom_slope_msgs/srv/SetMode",
               "{mode: 1}", check=True).stdout
    assert "success=True" in out, out
    dumped = tool("ros2", "param", "dump", CONTROLLER, check=True).stdout
    params = yaml.safe_load(dumped)[CONTROLLER]["ros__parameters"]
    sos = params["design"]["increment_sos"]
    assert [round(float(c), 9) for c in sos] == [round(c, 9) for c in values["design.increment_sos"]]
    assert params["mode_on_start"] == "OFF"
    # the dump loads back: nothing of boom_slope's fails (only rclpy's own read-only ones may)
    dump_file = tmp_path / "dump.yaml"
    dump_file.write_text(dumped)
    out = said(tool("ros2", "param", "load", CONTROLLER, str(dump_file)))
    failed = [line for line in out.splitlines() if "failed" in line]
    assert all("start_type_description_service" in line for line in failed), out


def test_a_refused_design_load_changes_nothing(tool, tmp_path):
    start_controller(tool)
    path, _ = design_file(tmp_path)
    text = path.read_text().replace("delay: ", "delay: 1.9 #", 1)  # a plant this design cannot hold
    path.write_text(text)
    out = said(tool("ros2", "param", "load", CONTROLLER, str(path)))
    assert "failed" in out and "none of the" in out, out
    assert param_get(tool, CONTROLLER, "design.name") == ""
    assert param_get(tool, CONTROLLER, "plant.delay") == "0.05"


def test_lifecycle_get_and_set_of_a_driver(tool):
    proc = tool.start("ros2", "run", "boom_slope", "ultrasonic_driver", "--ros-args", "-p", "side:=left",
                      "-p", "backend:=sim")
    wait_for_nodes(tool, ["/boom/ultrasonic_left"], watch=proc)
    poll(lambda: "active" in tool("ros2", "lifecycle", "get", "/boom/ultrasonic_left").stdout, 30, "active")
    out = tool("ros2", "lifecycle", "set", "/boom/ultrasonic_left", "deactivate", check=True).stdout
    assert "Transitioning successful" in out, out
    assert tool("ros2", "lifecycle", "get", "/boom/ultrasonic_left").stdout.startswith("inactive")
    out = tool("ros2", "lifecycle", "list", "/boom/ultrasonic_left", check=True).stdout
    assert "activate" in out
    assert proc.stop() == 0, proc.output()


def test_service_call_set_mode_without_a_design_is_refused_with_the_reason(tool):
    start_controller(tool)
    out = tool("ros2", "service", "call", "/boom/controller/set_mode", "boom_slope_msgs/srv/SetMode",
               "{mode: 1}", check=True).stdout
    assert "success=False" in out and "design" in out, out
    # `service list` discovers anew too: listed once discovery has seen the node's services
    poll(lambda: "/boom/controller/set_mode [boom_slope_msgs/srv/SetMode]" in tool(
        "ros2", "service", "list", "--no-daemon", "--spin-time", "3", "-t", check=True).stdout,
         60, "set_mode in ros2 service list")
