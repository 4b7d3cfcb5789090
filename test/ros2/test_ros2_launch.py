"""`ros2 launch` of both launch files, `ros2 topic echo/hz` on the launched graph (issue 16)."""
from __future__ import annotations

import json
import math
import os
import re
import signal
import time

from ros2_harness import poll, wait_for_nodes

GRAPH = ["/boom/suspension_sim", "/boom/ultrasonic_left", "/boom/ultrasonic_right", "/boom/actuator_driver",
         "/boom/roll_estimator", "/boom/slope_controller"]
# A short run: the slanted step and the boom's settling after it, at twice real time.
SCENARIO, DURATION, RATE = "slanted_step", 30.0, 2


def roll_to_ground_rms(metrics: dict) -> float:
    """metrics["roll_to_ground"]["rms"] of `boom-slope analyze --json` / `boom-slope sim --json`."""
    if "roll_to_ground" in metrics:
        return float(metrics["roll_to_ground"]["rms"])
    for value in metrics.values():
        if isinstance(value, dict):
            try:
                return roll_to_ground_rms(value)
            except KeyError:
                pass
    raise KeyError("roll_to_ground")


def children_of(pid: int) -> list[tuple[int, str]]:
    """(pid, command line) of every process below `pid`."""
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                cmd = f.read().replace(b"\0", b" ").decode(errors="replace")
        except (OSError, ValueError, IndexError):
            continue
        if ppid == pid:
            out.append((int(entry), cmd))
            out.extend(children_of(int(entry)))
    return out


def test_sim_launch_closes_the_loop_in_auto_like_boom_slope_sim(tool, tmp_path):
    launch = tool.start("ros2", "launch", "boom_slope", "sim.launch.xml", f"scenario:={SCENARIO}",
                        f"duration:={DURATION}", f"rate_factor:={RATE}", "autostart:=false")
    wait_for_nodes(tool, GRAPH, timeout=120, watch=launch)
    bag = tmp_path / "launch_bag"
    recorder = tool.start("boom-slope", "record", "-o", str(bag), "--use-sim-time")
    poll(lambda: "AUTO" in tool("ros2", "param", "get", "/boom/slope_controller", "mode_on_start").stdout, 30,
         "mode_on_start AUTO")
    # the recorder on the simulator's truth (nothing else reads it): the bag holds the run from its start
    poll(lambda: re.search(r"Subscription count: [1-9]", tool("ros2", "topic", "info", "/boom/sim/state").stdout),
         60, "the recorder subscribed to /boom/sim/state")
    time.sleep(2.0)  # the recorder's subscriptions matched (it records what it sees from here on)
    # echo and hz subscribed before the run (they take seconds to start on a loaded machine)
    echo = tool.start("ros2", "topic", "echo", "--once", "/boom/controller/status")
    hz = tool.start("ros2", "topic", "hz", "/boom/controller/status")
    time.sleep(5.0)
    out = tool("ros2", "service", "call", "/boom/suspension_sim/start", "std_srvs/srv/Trigger", check=True).stdout
    assert "success=True" in out, out
    poll(lambda: "scenario finished at" in launch.output(), DURATION / RATE * 4 + 120, f"{DURATION:g} s simulated")
    assert echo.wait(30) == 0, echo.output()
    status = echo.output()
    assert re.search(r"^design: .+", status, re.M) and "requested_mode: 1" in status, status
    hz.stop()
    rates = [float(r) for r in re.findall(r"average rate: ([\d.]+)", hz.output())]
    assert rates and max(rates) > 0, hz.output()
    time.sleep(2.0)
    assert recorder.stop() == 0, recorder.output()
    assert launch.alive(), launch.output()[-3000:]
    assert launch.stop() == 0, launch.output()[-3000:]
    log = launch.output()
    assert "design '" in log and "(design.from_preset)" in log, log[-3000:]

    analyzed = json.loads(tool("boom-slope", "analyze", str(bag), "--json", "--preset", "lab_cable", check=True,
                               timeout=300).stdout)
    launched = roll_to_ground_rms(analyzed)
    reference = json.loads(tool("boom-slope", "sim", "--scenario", SCENARIO, "--duration", str(DURATION),
                                "--rate-factor", str(RATE), "--record", str(tmp_path / "sim" / "bag"), "--json",
                                check=True, timeout=600).stdout)
    expected = roll_to_ground_rms(reference)
    print(f"roll to ground RMS: ros2 launch {launched:.5f} rad, boom-slope sim {expected:.5f} rad")
    # Both bags hold the step: a recorder that joined late leaves the transient out (0.027 -> 0.019 rad
    # with the first 4 s missing), and boom-slope sim starts the scenario only once it records the truth.
    for name, metrics in (("ros2 launch", analyzed), ("boom-slope sim", reference)):
        assert not [n for n in metrics["notes"] if "joined late" in n], (name, metrics["notes"])
    # Two runs of the same graph on a loaded machine differ by their timing only.
    assert abs(launched - expected) <= 0.2 * expected + 2e-4, (launched, expected)


def test_sim_launch_starts_a_driver_for_each_height_sensor_of_the_preset(tool):
    """trailed_24m has a third height sensor at the centre (sensors.inner): inner_sensors.launch.py,
    included by sim.launch.xml, starts its driver from the preset, and its ranges reach the estimator."""
    launch = tool.start("ros2", "launch", "boom_slope", "sim.launch.xml", "preset:=trailed_24m",
                        f"scenario:={SCENARIO}", "autostart:=false")
    wait_for_nodes(tool, [*GRAPH, "/boom/ultrasonic_centre"], timeout=180, watch=launch)
    poll(lambda: "centre" in tool("ros2", "param", "get", "/boom/ultrasonic_centre", "sensor_id").stdout, 30,
         "ultrasonic_centre's sensor_id")
    echo = tool.start("ros2", "topic", "echo", "--once", "/boom/ultrasonic/centre/range")
    estimate = tool.start("ros2", "topic", "echo", "--field", "sensor_ids", "/boom/roll/estimate")
    time.sleep(5.0)  # both subscribed before the scenario starts
    out = tool("ros2", "service", "call", "/boom/suspension_sim/start", "std_srvs/srv/Trigger", check=True).stdout
    assert "success=True" in out, out
    assert echo.wait(120) == 0, echo.output()
    assert re.search(r"^range: \d", echo.output(), re.M) and "centre" in echo.output(), echo.output()
    # the estimate's sensors, left to right, once it has ranges (before, a NO_DATA estimate lists none)
    poll(lambda: re.search(r"\[.*left.*centre.*right.*\]", estimate.output()), 120,
         f"the estimate with the centre sensor: {estimate.output()[-500:]}")
    estimate.stop()
    assert launch.alive(), launch.output()[-3000:]
    assert launch.stop() == 0, launch.output()[-3000:]


def test_sim_launch_shuts_down_when_the_simulator_dies(tool):
    launch = tool.start("ros2", "launch", "boom_slope", "sim.launch.xml", f"scenario:={SCENARIO}",
                        "autostart:=false")
    wait_for_nodes(tool, GRAPH, timeout=120, watch=launch)
    sims = [pid for pid, cmd in children_of(launch.popen.pid) if "suspension_sim" in cmd and "__node:=" in cmd]
    assert sims, children_of(launch.popen.pid)
    os.kill(sims[-1], signal.SIGKILL)
    code = launch.wait(90)
    assert code is not None, f"launch still running after its simulator died:\n{launch.output()[-3000:]}"
    left = children_of(launch.popen.pid)
    assert not left, left


def test_an_unknown_preset_is_refused_by_every_node(tool):
    launch = tool.start("ros2", "launch", "boom_slope", "sim.launch.xml", "preset:=nope")
    code = launch.wait(180)
    log = launch.output()
    assert code is not None, f"launch still running with preset:=nope:\n{log[-3000:]}"
    refusing = {n for n in re.findall(r"\[(\w+)-\d+\].*unknown preset 'nope'", log)}
    assert {"suspension_sim", "ultrasonic_driver", "actuator_driver", "roll_estimator",
            "slope_controller"} <= refusing, log[-4000:]


def test_machine_launch_without_devices_says_so_on_the_console(tool, tmp_path):
    devices = {side: str(tmp_path / f"no-{side}") for side in ("left", "right", "actuator")}
    launch = tool.start("ros2", "launch", "boom_slope", "machine.launch.xml",
                        *(f"{k}:={v}" for k, v in devices.items()))
    for path in devices.values():
        poll(lambda path=path: re.search(rf"ERROR.*{re.escape(path)}", launch.output()), 120,
             f"a console error naming {path}")
    assert launch.stop() == 0, launch.output()[-3000:]


def test_machine_launch_of_a_preset_with_a_centre_sensor_wants_its_device(tool, tmp_path):
    """trailed_24m's centre height sensor needs inner_devices:=centre=PORT: without it the launch
    stops at once, naming the sensor, before any node touches a device."""
    devices = {side: str(tmp_path / f"no-{side}") for side in ("left", "right", "actuator")}
    launch = tool.start("ros2", "launch", "boom_slope", "machine.launch.xml", "preset:=trailed_24m",
                        *(f"{k}:={v}" for k, v in devices.items()))
    code = launch.wait(120)
    log = launch.output()
    assert code not in (None, 0), log[-3000:]
    assert "no serial device for the height sensor centre" in log, log[-3000:]
    assert not re.search(r"\[ultrasonic_driver-\d+\]", log), log[-3000:]  # nothing started



def test_machine_launch_runs_three_serial_height_sensors_into_one_estimate(tool, tmp_path):
    """The real-machine launch of trailed_24m with its three height sensors on serial lines (MaxSonar
    emulators on pseudo-terminals: the tips and the centre over a ground line of slope 0.02) and no
    motor controller: inner_devices:=centre=PORT gives the centre its port, every driver reads its
    line, and the estimate fits the line through all three."""
    from boom_slope.drivers.maxsonar_emulator import MaxSonarEmulator

    y = {"left": 10.2, "centre": 0.0, "right": -10.2}  # trailed_24m's sensors.left_y, inner, right_y
    ranges = {sid: round(1.0 + 0.02 * y[sid], 3) for sid in y}  # 1.204, 1.000, 0.796 m
    emulators = {sid: MaxSonarEmulator(lambda t, h=ranges[sid]: h, link=tmp_path / f"sonar_{sid}", rate=10.0)
                 for sid in y}
    for emulator in emulators.values():
        emulator.start()
    try:
        launch = tool.start("ros2", "launch", "boom_slope", "machine.launch.xml", "preset:=trailed_24m",
                            f"left:={emulators['left'].path}", f"right:={emulators['right'].path}",
                            f"inner_devices:=centre={emulators['centre'].path}",
                            f"actuator:={tmp_path / 'no-actuator'}")
        wait_for_nodes(tool, ["/boom/ultrasonic_left", "/boom/ultrasonic_centre", "/boom/ultrasonic_right",
                              "/boom/roll_estimator"], timeout=180, watch=launch)
        used = tool.start("ros2", "topic", "echo", "--field", "sensor_used", "/boom/roll/estimate")
        poll(lambda: re.search(r"\[\s*True,\s*True,\s*True\s*\]", used.output()), 120,
             f"an estimate using all three sensors: {used.output()[-500:]}")
        used.stop()
        roll = tool("ros2", "topic", "echo", "--once", "--field", "roll_to_ground", "/boom/roll/estimate",
                    "boom_slope_msgs/msg/BoomRoll", timeout=60, check=True).stdout
        # the line through the three (mm ranges over the 20 m between the tips)
        assert abs(float(roll.split()[0]) - math.atan(0.02)) < 2e-4, roll
        assert launch.alive(), launch.output()[-3000:]
        assert launch.stop() == 0, launch.output()[-3000:]
    finally:
        for emulator in emulators.values():
            emulator.stop()
