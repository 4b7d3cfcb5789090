"""Every executable starts a real node and leaves on SIGINT and on SIGTERM with exit code 0 within
2 s, with no traceback (no ExternalShutdownException or KeyboardInterrupt leaking)."""
from __future__ import annotations

import ast
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rosgraph_harness import BIN

REPO = Path(__file__).resolve().parent.parent

NODES = {
    "ultrasonic_driver": "/boom/ultrasonic_left",
    "roll_estimator": "/boom/roll_estimator",
    "slope_controller": "/boom/slope_controller",
    "actuator_driver": "/boom/actuator_driver",
    "suspension_sim": "/boom/suspension_sim",
}


def setup_py_console_scripts() -> set[str]:
    tree = ast.parse((REPO / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == "NODES" for t in node.targets):
            return {elt.value for elt in node.value.elts}
    raise AssertionError("setup.py has no NODES list")


def test_setup_py_declares_every_node():
    assert setup_py_console_scripts() == set(NODES)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.parametrize("executable", sorted(NODES))
def test_node_starts_and_stops_cleanly(executable, sig, probe, start_node):
    proc = start_node(executable)
    probe.wait_for_node(NODES[executable], timeout=15.0)
    assert proc.alive(), proc.stderr()
    t0 = time.monotonic()
    code = proc.stop(sig, timeout=5.0)
    elapsed = time.monotonic() - t0
    err = proc.stderr()
    assert code == 0, f"exit code {code}; stderr:\n{err}"
    assert elapsed < 2.0, f"took {elapsed:.2f} s to exit"
    assert "Traceback" not in err and "Exception" not in err, err


@pytest.mark.parametrize("executable", sorted(NODES))
def test_node_help_prints_usage_and_parameters_without_starting(executable):
    out = subprocess.run([str(BIN / executable), "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith(f"usage: {executable}") and "--ros-args" in out.stdout
    assert "parameters (set with --ros-args" in out.stdout and "(default " in out.stdout
    assert "Traceback" not in out.stderr


def test_ultrasonic_driver_takes_its_name_from_the_side(probe, start_node):
    start_node("ultrasonic_driver", "--ros-args", "-p", "side:=right")
    probe.wait_for_node("/boom/ultrasonic_right", timeout=15.0)


def test_boom_slope_command_lists_its_subcommands():
    out = subprocess.run([str(BIN / "boom-slope"), "--help"], capture_output=True, text=True, timeout=30)
    assert out.returncode == 0, out.stderr
    from boom_slope.cli import command_modules

    for module in command_modules():
        assert module.NAME in out.stdout


def test_boom_slope_info_reports_the_message_definitions():
    out = subprocess.run([str(BIN / "boom-slope"), "info", "--json"], capture_output=True, text=True,
                         timeout=30)
    assert out.returncode == 0, out.stderr
    import json

    info = json.loads(out.stdout)
    assert Path(info["msg_defs_dir"], "msg", "BoomRoll.msg").is_file()
    assert info["versions"]["python"] == sys.version.split()[0]
