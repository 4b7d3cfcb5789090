"""`boom-slope design`: from a model to a parameter file the node accepts, a JSON report and figures;
clear one-line failures that write nothing."""
from __future__ import annotations

import json
import subprocess

import pytest
import yaml
from rosgraph_harness import BIN

from boom_slope.control.params import read_param_file, validate_values
from boom_slope.control.reference import paper_pendulum_plant


def boom_slope(*args, timeout=240):
    return subprocess.run([str(BIN / "boom-slope"), *args], capture_output=True, text=True, timeout=timeout)


def test_design_writes_the_parameter_file_report_and_figures(tmp_path):
    out = tmp_path / "lab_controller.yaml"
    plots = tmp_path / "plots"
    r = boom_slope("design", "reference:lab_cable", "-o", str(out), "--json", "--plots", str(plots))
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    # a design that does nothing useful is refused with the reason (issue 14), not reported as a success
    assert set(rep["designs"]) | set(rep["failures"]) == {"paper_lead", "lqg"} and rep["designs"]
    assert rep["chosen"] == rep["default"]
    for kind in rep["designs"]:
        a = rep["designs"][kind]["analysis"]
        for key in ("gain_margin_db", "phase_margin_deg", "delay_margin_s", "sensitivity_peak_db",
                    "dominant_damping", "closed_loop_poles"):
            assert key in a, key
        assert rep["transmissibility"][kind]["peak"] < rep["transmissibility"]["passive"]["peak"]
    values = read_param_file(out)
    assert validate_values(values) is None
    assert values["design.kind"] == rep["chosen"]
    names = sorted(p.name for p in plots.iterdir())
    assert names == sorted(["bode.png", *(f"root_locus_{k}.png" for k in rep["designs"]), "slanted_step.png",
                            "transmissibility.png"])
    assert all((plots / n).stat().st_size > 10_000 for n in names)


def test_unknown_model_fails_in_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "x.yaml"
    r = boom_slope("design", "reference:tractor", "-o", str(out))
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "unknown reference plant" in r.stderr
    assert not out.exists()
    r = boom_slope("design", str(tmp_path / "missing.yaml"), "-o", str(out))
    assert r.returncode == 2 and "missing.yaml" in r.stderr and not out.exists()


def test_identified_model_needs_actuator_limits(tmp_path):
    plant = paper_pendulum_plant()
    model = tmp_path / "identified.yaml"
    model.write_text(yaml.safe_dump({"model": {"kind": "transfer_function", "input": "actuator_position",
                                               "output": "boom_roll", "input_unit": "m",
                                               "num": list(plant.theta_u.num), "den": list(plant.theta_u.den)}}))
    out = tmp_path / "c.yaml"
    r = boom_slope("design", str(model), "-o", str(out))
    assert r.returncode == 2 and "names no preset" in r.stderr and not out.exists()
    r = boom_slope("design", str(model), "--stroke", "-0.15", "0.15", "--max-velocity", "0.05")
    assert r.returncode == 2 and "nothing to do" in r.stderr
    r = boom_slope("design", str(model), "--stroke", "-0.15", "0.15", "--max-velocity", "0.05", "--max-power", "70",
                   "--json")
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["plant"]["actuator"]["max_velocity"] == 0.05 and rep["designs"]
    assert "transmissibility" not in rep  # an identified θ/u says nothing about frame roll


def test_design_puts_an_identified_models_delay_in_the_loop(tmp_path):
    """model.delay_s (what identify found beyond the sensors' known latency) is added to the loop's
    delay the design is made for; --delay still says all."""
    plant = paper_pendulum_plant()
    limits = ("--stroke", "-0.15", "0.15", "--max-velocity", "0.05", "--max-power", "70", "--linear", "--json")

    def design(delay_s, *extra):
        model = tmp_path / f"identified_{delay_s}.yaml"
        model.write_text(yaml.safe_dump({"model": {"kind": "transfer_function", "input": "actuator_position",
                                                   "output": "boom_roll", "input_unit": "m", "delay_s": delay_s,
                                                   "num": list(plant.theta_u.num), "den": list(plant.theta_u.den)}}))
        r = boom_slope("design", str(model), *limits, *extra)
        assert r.returncode == 0, r.stderr
        return json.loads(r.stdout)

    none, delayed = design(0.0), design(0.08)
    assert none["model_delay_s"] == 0.0 and delayed["model_delay_s"] == 0.08
    assert delayed["loop_delay_s"] == pytest.approx(none["loop_delay_s"] + 0.08, abs=1e-12)
    # the design saw it: the same plant with 80 ms more delay leaves it less delay margin to spare
    kind = none["chosen"]
    if kind in delayed["designs"]:
        assert delayed["designs"][kind]["analysis"]["delay_margin_s"] != none["designs"][kind]["analysis"]["delay_margin_s"]
    explicit = design(0.08, "--delay", "0.03")
    assert explicit["loop_delay_s"] == pytest.approx(0.03) and explicit["model_delay_s"] == 0.08
