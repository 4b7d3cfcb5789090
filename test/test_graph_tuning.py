"""Tuning through ROS parameters while the whole graph runs: the operator's sensitivity is changed
on the running slope_controller (`boom-slope param set`, what `ros2 param set` does), the loop
changes at once, and the change is in the bag where the analysis splits the run at it. On the
slanted step the boom has settled well before the change, so before and after are the same
stationary regime (the sensors' noise and the floor's roughness driving the loop) and the loop's
gain is all that differs."""
from __future__ import annotations

import json
import subprocess

import pytest
from rosgraph_harness import BIN, kill_group, wait_until

from boom_slope.nodes.runtime import SENSOR_QOS, stamp_to_seconds

pytestmark = pytest.mark.slow  # whole graphs or long runs: deselected on CI's second Python

CHANGE_AT = 12.0  # s of simulated time


def test_sensitivity_changed_live_changes_the_loop_and_is_recorded(tmp_path, probe):
    from boom_slope_msgs.msg import SuspensionState

    states = probe.subscribe(SuspensionState, "/boom/sim/state", SENSOR_QOS)
    sim = subprocess.Popen([str(BIN / "boom-slope"), "sim", "--scenario", "slanted_step", "--duration", "40",
                            "--record", str(tmp_path / "bag"), "--report", str(tmp_path / "report"), "--json"],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path, start_new_session=True)
    try:
        # lockstep: the simulation goes at the loop's pace, on a loaded machine below real time
        wait_until(lambda: bool(states) and stamp_to_seconds(states[-1].header.stamp) > CHANGE_AT, 300.0,
                   f"the simulation past {CHANGE_AT} s")
        asked = stamp_to_seconds(states[-1].header.stamp)
        out = subprocess.run([str(BIN / "boom-slope"), "param", "set", "slope_controller", "sensitivity", "1"],
                             capture_output=True, text=True, timeout=60)
        assert out.returncode == 0, out.stderr
        answered = stamp_to_seconds(states[-1].header.stamp)
        stdout, stderr = sim.communicate(timeout=270)
    finally:
        if sim.poll() is None:
            sim.kill()
        kill_group(sim)
    assert sim.returncode == 0, stderr[-3000:]
    metrics = json.loads(stdout)

    (change,) = [c for c in metrics["parameter_changes"] if c["name"] == "sensitivity"]
    assert change["node"] == "/boom/slope_controller" and change["value"] == 1.0
    # it lands while the command runs (its start-up and discovery take wall seconds, the simulation
    # goes on meanwhile): recorded at the simulated time it happened, within a state period or two
    assert asked <= change["time"] <= answered + 0.1, (asked, change["time"], answered)
    before, after = metrics["segments"]
    assert before["sensitivity"] == 5.0 and after["sensitivity"] == 1.0
    # sensitivity 1 is 6 dB gentler than 5: the actuator works less from that moment on
    assert after["actuator_travel_per_s"] < 0.8 * before["actuator_travel_per_s"], (before, after)
