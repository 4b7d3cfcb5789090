"""Commissioning against the running graph (issue 20): `boom-slope sim` runs every node as its own
process on the commissioning scenario with a suspension that differs from the preset (resonance x0.7,
damping x1.2: a preset file of its own given to the simulated graph), and `boom-slope commission
--preset lab_cable` (no --sim) drives it through the slope_controller's relay in OFF, records the bag,
identifies, designs and loads the design live through the controller's parameters. And an abort: a
boom damped far less than its preset crosses the roll limit while the run drives it; the actuator goes
back to rest and is held, the controller is asked back to the mode it was in (AUTO), nothing is loaded, and
the report says why."""
from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosgraph_harness import BIN, kill_group, wait_until

from boom_slope.nodes.runtime import RELIABLE_QOS

pytestmark = [pytest.mark.slow, pytest.mark.timeout(2400)]  # whole graphs, long runs: deselected on CI's second Python

# The excitation as short as the identification allows: one settling period and four averaged ones of
# 50 s (lines every 0.02 Hz). Four, not two: with variances from 2 periods the order scan's misfit test
# passes nearly any model, and the graph's bag of 2 periods was fitted short of its zeros, its resonance
# 5.6 % low (it now gives way to MDL: that bag's resonance +0.2 %, but its uncertainty still rests on 1
# degree of freedom); 4 periods give the cost test and the uncertainty their say
PERIOD, PERIODS = "50", "4"


def truth_preset(tmp_path: Path, resonance: float, damping: float) -> tuple[Path, float, float]:
    """lab_cable with the boom's inertia and damping changed (commission.simlink.scaled_machine) as a
    preset file of its own: what the simulated graph's suspension is."""
    from boom_slope.commission.simlink import scaled_machine
    from boom_slope.config import preset_path

    _machine, fn, zeta, changed = scaled_machine("lab_cable", resonance, damping)
    doc = yaml.safe_load(preset_path("lab_cable").read_text())
    doc["/**"]["ros__parameters"]["machine"].update(changed)
    path = tmp_path / "lab_cable_truth.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path, fn, zeta


def start_graph(tmp_path: Path, preset: Path, mode: str) -> subprocess.Popen:
    return subprocess.Popen([str(BIN / "boom-slope"), "sim", "--scenario", "commissioning", "--preset", str(preset),
                             "--mode", mode, "--duration", "1500", "--record", str(tmp_path / "graph_bag"),
                             "--no-analyze"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                            start_new_session=True)


def stop_graph(sim: subprocess.Popen) -> str:
    import signal

    for sig in (signal.SIGINT, signal.SIGTERM):
        if sim.poll() is None:
            sim.send_signal(sig)
            try:
                err = sim.communicate(timeout=60)[1]
                kill_group(sim)
                return err
            except subprocess.TimeoutExpired:
                pass
    if sim.poll() is None:
        sim.kill()
    err = sim.communicate()[1]
    kill_group(sim)  # none of its nodes left on the domain
    return err


def commission(tmp_path: Path, *extra: str) -> tuple[subprocess.CompletedProcess, dict]:
    out = tmp_path / "commission"
    r = subprocess.run([str(BIN / "boom-slope"), "commission", "--preset", "lab_cable", "-o", str(out),
                        "--period", PERIOD, "--periods", PERIODS, "--connect-timeout", "120", "--json", *extra],
                       capture_output=True, text=True, timeout=3000, cwd=tmp_path)
    return r, json.loads(r.stdout) if r.stdout.strip().startswith("{") else {}


def param(name: str) -> object:
    r = subprocess.run([str(BIN / "boom-slope"), "param", "get", "slope_controller", name, "--timeout", "30"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return yaml.safe_load(r.stdout)


def wait_for_graph(probe, what: str) -> list:
    from boom_slope_msgs.msg import ControllerStatus

    statuses = probe.subscribe(ControllerStatus, "/boom/controller/status", RELIABLE_QOS)
    wait_until(lambda: len(statuses) > 5, 300.0, what)
    return statuses


# an acceptance run of about 20 minutes (`make test-acceptance`), not in `make test`
@pytest.mark.acceptance
def test_commissioning_the_running_graph_finds_its_machine_and_loads_the_design_live(tmp_path, probe):
    from boom_slope.commission.run import robustness_floors
    from boom_slope.control.params import read_param_file
    from boom_slope.sim.compose import load_machine

    preset, fn, zeta = truth_preset(tmp_path, 0.7, 1.2)  # x0.7: see test_commission's (x0.8 keeps the preset's design)
    sim = start_graph(tmp_path, preset, "off")
    try:
        statuses = wait_for_graph(probe, "the graph's controller ticking")
        before = param("design.name")
        r, outcome = commission(tmp_path, "--yes", "--scenarios", "hill_drive", "--scenario-duration", "30")
        assert r.returncode == 0, r.stderr[-3000:]
        assert outcome["ok"], outcome.get("stopped")
        ident = outcome["identification"]
        preset_hz = load_machine("lab_cable").linear.natural_frequency / (2 * math.pi)
        assert abs(ident["natural_frequency_hz"] - preset_hz) > 0.15 * preset_hz  # the machine, not the preset
        gm, pm = robustness_floors()
        gated = outcome["design"]["gated_worst"]
        assert gated["stable"] and gated["gain_margin_db"] >= gm and gated["phase_margin_deg"] >= pm
        # loaded live: the running controller reads back the file's design, and it was another before
        written = read_param_file(Path(outcome["parameter_file"]))
        assert outcome["loaded"] and param("design.name") == written["design.name"] != before
        assert param("design.increment_sos") == pytest.approx(written["design.increment_sos"], rel=1e-12)
        # and the report says so: the switch-over step names what was read back from the running node
        switch = outcome["steps"][-1]
        assert switch["step"] == "switch-over" and switch["ok"] and "design.increment_sos" in switch["read_back"]
        assert "read back equal from the running slope_controller" in switch["detail"]
        assert "loaded live on the running slope_controller" in (tmp_path / "commission" / "index.html").read_text()
        # the controller was asked back to the mode it was in (OFF here)
        assert statuses[-1].requested_mode == 0
        assert "controller back to OFF" in outcome["sequencer"]["controller_restored"]
    finally:
        stop_graph(sim)
    # the commissioning bag is a real rosbag2 bag of the graph: the relayed commands drove the actuator
    from boom_slope.analysis.bagio import read_topics

    series = read_topics(tmp_path / "commission" / "bag",
                         {"/boom/controller/external_command": ["header.stamp", "position"],
                          "/boom/actuator/command": ["header.stamp", "position"]})
    ext, cmd = series["/boom/controller/external_command"], series["/boom/actuator/command"]
    assert len(ext.time) > 1000 and np.ptp(ext["position"]) > 0.1
    # the resonance within 3 % of the graph's suspension, identified from what was measured (actuator/state
    # and roll/estimate in the bag), over 4 periods: the order scan's cost test had its say
    assert "4 periods averaged" in ident["excitation"], ident["excitation"]
    assert not any("passes nearly any model" in w for w in ident["warnings"]), ident["warnings"]
    error = ident["natural_frequency_hz"] / fn - 1.0
    assert abs(error) <= 0.03, (f"resonance {ident['natural_frequency_hz']:.4g} Hz for {fn:.4g} ({100 * error:+.1f} %), "
                                f"damping {ident['damping_ratio']:.3g} for {zeta:.3g}")
    # what the controller sent is what the run asked for that tick (by the stamps: carried on along
    # the velocity, the relay adds no lag)
    asked = np.interp(cmd.time, ext.time, ext["position"])
    excite = (cmd.time > ext.time[0] + 100.0) & (cmd.time < ext.time[-1] - 20.0)
    relay_error = np.sqrt(np.mean((cmd["position"][excite] - asked[excite]) ** 2)) / np.std(asked[excite])
    assert relay_error < 0.1, f"the relayed commands off the run's by {100 * relay_error:.1f} % RMS"


def test_an_abort_on_the_graph_returns_to_rest_restores_the_mode_and_loads_nothing(tmp_path, probe):
    from boom_slope.analysis.bagio import read_topics

    preset, _fn, _zeta = truth_preset(tmp_path, 1.0, 0.3)
    sim = start_graph(tmp_path, preset, "auto")
    try:
        statuses = wait_for_graph(probe, "the graph's controller ticking")
        wait_until(lambda: statuses[-1].requested_mode == 1, 120.0, "the controller in AUTO")
        before = param("design.increment_sos")
        r, outcome = commission(tmp_path, "--yes", "--max-roll-deg", "2.5")
        assert r.returncode == 1, r.stderr[-3000:]
        seq = outcome["sequencer"]
        assert seq["phase"] == "aborted" and "roll to ground" in seq["abort_reason"]
        # crossed while the run drove the actuator: on the graph the boom damped x0.3 rings past 2.5 deg
        # already in the test moves (in-process, in the excitation: test_commission.py)
        first_move = next(e["t"] for e in seq["events"] if e["event"].startswith("move_plus"))
        assert seq["abort_time"] > first_move and seq["checks"][0]["ok"]
        assert not outcome["loaded"] and outcome["parameter_file"] is None
        assert param("design.increment_sos") == before  # nothing loaded
        # back to AUTO, as it was before the run
        assert "controller back to AUTO" in seq["controller_restored"]
        wait_until(lambda: statuses[-1].requested_mode == 1, 60.0, "the controller back in AUTO")
    finally:
        stop_graph(sim)
    out = tmp_path / "commission"
    assert not (out / "controller.yaml").exists() and not (out / "model.yaml").exists()
    html = (out / "index.html").read_text()
    assert "Stopped" in html and "roll to ground" in html and "Nothing was loaded" in html
    # the actuator went back to rest and was held there until the run handed back (the graph's truth)
    series = read_topics(out / "bag", {"/boom/sim/state": ["header.stamp", "actuator_position"],
                                       "/boom/controller/external_command": ["header.stamp", "mode"]})
    state, ext = series["/boom/sim/state"], series["/boom/controller/external_command"]
    from boom_slope.nodes.commission_link import GraphLink

    t_abort = seq["abort_time"]
    last = ext.time[-1] - GraphLink.LEAD  # the last tick the run answered (its commands are stamped a lead ahead)
    held = (state.time > last - 1.0) & (state.time <= last)
    assert held.sum() > 10 and np.max(np.abs(state["actuator_position"][held])) < 0.01
    assert np.any(ext.time > t_abort) and ext["mode"][-1] == 1  # the run's last commands: HOLD at rest


def test_ctrl_c_mid_run_returns_to_rest_and_restores_the_mode(tmp_path, probe):
    """A Ctrl-C during the test moves: the run aborts (the actuator back to rest at the safe speed,
    held), the controller back to AUTO as it was, nothing loaded, exit 1 with the reason."""
    import signal

    from boom_slope_msgs.msg import ActuatorCommand, SuspensionState

    from boom_slope.nodes.runtime import SENSOR_QOS

    sim = start_graph(tmp_path, Path("lab_cable"), "auto")
    try:
        statuses = wait_for_graph(probe, "the graph's controller ticking")
        wait_until(lambda: statuses[-1].requested_mode == 1, 120.0, "the controller in AUTO")
        outside = probe.subscribe(ActuatorCommand, "/boom/controller/external_command", RELIABLE_QOS)
        states = probe.subscribe(SuspensionState, "/boom/sim/state", SENSOR_QOS)
        out = tmp_path / "commission"
        run = subprocess.Popen([str(BIN / "boom-slope"), "commission", "--preset", "lab_cable", "-o", str(out),
                                "--period", PERIOD, "--periods", PERIODS, "--connect-timeout", "120", "--yes"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        try:
            # interrupted half-way through the first test move (5 % of the stroke: 0.09)
            wait_until(lambda: bool(outside) and outside[-1].position > 0.04, 600.0, "the first test move")
            run.send_signal(signal.SIGINT)
            stdout, stderr = run.communicate(timeout=300)
        finally:
            if run.poll() is None:
                run.kill()
        assert run.returncode == 1, stderr[-3000:]
        assert "interrupted (Ctrl-C)" in stderr and "nothing loaded" in stderr
        assert "back to rest" in stdout and "controller back to AUTO" in stdout
        wait_until(lambda: statuses[-1].requested_mode == 1, 60.0, "the controller back in AUTO")
        # the run's last commands held the actuator at rest
        assert outside[-1].mode == ActuatorCommand.MODE_HOLD and abs(outside[-1].position) < 0.01
        assert abs(states[-1].actuator_position) < 0.02
        assert not (out / "controller.yaml").exists()
    finally:
        stop_graph(sim)
