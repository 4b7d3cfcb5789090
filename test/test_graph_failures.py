"""A graph process that dies: `boom-slope sim` says which and how, keeps the others recorded for a
moment, stops them cleanly, and the bag shows the safety reaction: with the controller dead, the
actuator driver's watchdog holds the actuator."""
from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest
from rosgraph_harness import BIN, kill_group, wait_until

from boom_slope.analysis.bagio import read_topics
from boom_slope.nodes.runtime import SENSOR_QOS, stamp_to_seconds

pytestmark = pytest.mark.slow  # whole graphs or long runs: deselected on CI's second Python

KILL_AT = 6.0  # s of simulated time


def child_pid(parent: int, executable: str) -> int | None:
    """The pid of `parent`'s child process running `executable`."""
    children = Path(f"/proc/{parent}/task/{parent}/children").read_text().split()
    for pid in map(int, children):
        try:
            argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if any(Path(a.decode()).name == executable for a in argv[:2] if a):
            return pid
    return None


def test_a_dead_controller_is_reported_and_the_actuator_is_held(tmp_path, probe):
    from boom_slope_msgs.msg import SuspensionState

    states = probe.subscribe(SuspensionState, "/boom/sim/state", SENSOR_QOS)
    bag = tmp_path / "bag"
    sim = subprocess.Popen([str(BIN / "boom-slope"), "sim", "--scenario", "hill_drive", "--duration", "60",
                            "--record", str(bag), "--grace", "3"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           text=True, cwd=tmp_path, start_new_session=True)
    try:
        # lockstep: the simulation goes at the loop's pace, on a loaded machine below real time
        wait_until(lambda: bool(states) and stamp_to_seconds(states[-1].header.stamp) > KILL_AT, 400.0,
                   f"the simulation past {KILL_AT} s")
        pid = child_pid(sim.pid, "slope_controller")
        assert pid is not None
        os.kill(pid, signal.SIGKILL)
        killed_at = stamp_to_seconds(states[-1].header.stamp)
        _out, err = sim.communicate(timeout=120)
    finally:
        if sim.poll() is None:
            sim.kill()
        kill_group(sim)
    assert sim.returncode == 2, err
    assert "/boom/slope_controller died with exit code -9" in err
    # every other process was stopped cleanly (the recorder closed the bag)
    codes = err.split("exit codes: ")[1].split(";")[0]
    others = dict(item.rsplit(" ", 1) for item in codes.split(", "))
    assert others.pop("slope_controller") == "-9"
    assert set(others.values()) == {"0"}, codes

    series = read_topics(bag, {"/boom/sim/state": ["header.stamp", "actuator_velocity", "actuator_position"],
                               "/boom/actuator/command": ["header.stamp"]})
    state, commands = series["/boom/sim/state"], series["/boom/actuator/command"]
    assert commands.time.max() < killed_at + 0.1  # no command after the controller died
    # the driver's watchdog (command_timeout 0.5 s) and the servo stopping: then the actuator is still
    before = (state.time > 2.0) & (state.time < killed_at)
    assert np.max(np.abs(state["actuator_velocity"][before])) > 0.01  # it was working, so still means held
    after = state.time > killed_at + 1.5
    assert after.sum() > 20, "the bag should hold the aftermath"
    assert np.max(np.abs(state["actuator_velocity"][after])) < 1e-3
    assert np.ptp(state["actuator_position"][after]) < 2e-3
