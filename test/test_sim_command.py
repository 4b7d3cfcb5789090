"""`boom-slope simulate`: text, JSON and a plot for good input; one clear line and nothing written
for bad input."""
from __future__ import annotations

import json
import os
import subprocess

import pytest
from rosgraph_harness import BIN


def simulate(*args, timeout=300, cwd=None):
    return subprocess.run([str(BIN / "boom-slope"), "simulate", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd)


def test_json_and_plot(tmp_path):
    png = tmp_path / "figs" / "bench.png"
    out = simulate("two_plate_bench", "--preset", "lab_cable", "--duration", "20", "--json", "--plot", str(png))
    assert out.returncode == 0, out.stderr
    results = json.loads(out.stdout)
    assert [r["variant"] for r in results] == ["controller", "passive"]
    for r in results:
        assert r["scenario"] == "two_plate_bench" and r["preset"] == "lab_cable" and r["duration"] == 20.0
        assert r["metrics"]["pings_left"] > 100
        assert r["integrator"]["steps"] == 2000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not [p for p in png.parent.iterdir() if p != png], "no temporary files left behind"
    from boom_slope.files import umask

    assert png.stat().st_mode & 0o777 == 0o666 & ~umask(), "the umask's permissions, not tempfile's 0600"


def test_list_names_every_scenario():
    out = simulate("--list")
    assert out.returncode == 0, out.stderr
    for name in ("hill_drive", "shaker_sweep", "slanted_step", "turn_on_slope", "two_plate_bench"):
        assert name in out.stdout
    out = simulate("hill_drive")
    assert out.returncode == 2 and "--preset" in out.stderr


def test_text_report_names_the_variants_and_the_parts():
    out = simulate("slanted_step", "--preset", "lab_cable", "--duration", "10", "--variants", "passive")
    assert out.returncode == 0, out.stderr
    assert "roll to ground RMS" in out.stdout and "passive" in out.stdout and "parts:" in out.stdout
    assert "transport delays as simulated at 100 Hz: ping to estimator 20 ms, commands 10 ms" in out.stdout


@pytest.mark.parametrize("args, words", [
    (["no_such_scenario", "--preset", "lab_cable"], ["unknown scenario 'no_such_scenario'", "hill_drive"]),
    (["hill_drive", "--preset", "no_such_machine"], ["unknown preset 'no_such_machine'", "lab_cable"]),
    (["hill_drive", "--preset", "lab_cable", "--duration", "-1"], ["duration", "0.1"]),
    (["hill_drive", "--preset", "lab_cable", "--variants", "turbo"], ["unknown variant", "passive"]),
    (["hill_drive", "--preset", "lab_cable", "--controller", "nope.yaml"], ["controller file", "does not exist"]),
    (["hill_drive", "--preset", "lab_cable", "--plot", "out.pdf"], [".png"]),
])
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, args, words):
    png = tmp_path / "never.png"
    # run in tmp_path: a relative output (out.pdf) would land there
    out = simulate(*args, "--plot", str(png), cwd=tmp_path) if "--plot" not in args else simulate(*args, cwd=tmp_path)
    assert out.returncode == 2, out.stdout + out.stderr
    assert out.stderr.startswith("boom-slope simulate: error:") and out.stderr.count("\n") == 1, out.stderr
    for word in words:
        assert word in out.stderr
    assert "Traceback" not in out.stderr
    assert not png.exists() and not any(tmp_path.iterdir())


def test_a_scenario_file_of_ones_own(tmp_path):
    mine = tmp_path / "mine.yaml"
    mine.write_text("description: a short release\nkind: slant\nduration: 5.0\nvariants: [passive]\n"
                    "slant: {slope: 0.05}\n")
    out = simulate(str(mine), "--preset", "paper_pendulum", "--json")
    assert out.returncode == 0, out.stderr
    (result,) = json.loads(out.stdout)
    assert result["scenario"] == "mine" and result["preset"] == "paper_pendulum"
    bad = tmp_path / "bad.yaml"
    bad.write_text("kind: slant\nslant: {slope: 0.05, spin: 3}\n")
    out = simulate(str(bad), "--preset", "paper_pendulum")
    assert out.returncode == 2 and "slant.spin" in out.stderr and "unknown key" in out.stderr


def test_a_controller_file_from_boom_slope_design(tmp_path):
    from boom_slope.control.paper_lead import design_paper_lead
    from boom_slope.control.params import design_parameters, write_param_file
    from boom_slope.sim.compose import load_machine, loop_timing, make_sensors
    from boom_slope.sim.scenario import load_scenario
    from boom_slope.tuning.plant import control_plant

    machine = load_machine("lab_cable")
    scenario = load_scenario("slanted_step")
    plant = control_plant(machine, make_sensors(machine, scenario), loop_timing(machine, scenario))
    design = design_paper_lead(plant).design
    path = tmp_path / "controller.yaml"
    write_param_file(path, design_parameters(design))
    out = simulate("slanted_step", "--preset", "lab_cable", "--controller", str(path), "--variants", "controller",
                   "--duration", "30", "--json")
    assert out.returncode == 0, out.stderr
    (result,) = json.loads(out.stdout)
    assert str(path) in result["parts"]["controller"] and design.name in result["parts"]["controller"]
    assert result["metrics"]["actuator_travel"] > 0.05  # the design drove the actuator
    bad = tmp_path / "empty.yaml"
    bad.write_text("/**/slope_controller:\n  ros__parameters:\n    loop_rate: 50.0\n")
    out = simulate("slanted_step", "--preset", "lab_cable", "--controller", str(bad), "--variants", "controller")
    assert out.returncode == 2 and "holds no controller design" in out.stderr


def test_a_failure_while_writing_leaves_nothing(tmp_path, monkeypatch, capsys):
    """The bags are written, then the plot fails (a full disk): no bag, no plot, no temporary, no
    folder made for them is left, and the error is one line."""
    import errno

    from boom_slope import cli
    from boom_slope.sim import result

    def full_disk(results, path):
        with open(path, "wb") as f:
            f.write(b"\x89PNG half")
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(result, "plot", full_disk)
    out = tmp_path / "out"
    rc = cli.main(["simulate", "slanted_step", "--preset", "lab_cable", "--duration", "2", "--variants",
                   "passive,dampers", "--record", str(out / "bags"), "--plot", str(out / "figs" / "fig.png")])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.startswith(f"boom-slope simulate: error: could not write '{out / 'figs' / 'fig.png'}'")
    assert "No space left" in err and "nothing was written" in err
    assert err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == [], sorted(str(p) for p in tmp_path.rglob("*"))


def test_a_failure_moving_the_outputs_into_place_takes_back_what_moved(tmp_path, monkeypatch, capsys):
    """The bags are in place when the plot's rename fails: they are moved back out, nothing stays."""
    from boom_slope import cli
    from boom_slope.commands import simulate as command

    real = os.rename

    def rename(src, dst):
        if str(dst).endswith(".png"):
            raise PermissionError(13, "Permission denied", str(dst))
        return real(src, dst)

    monkeypatch.setattr(command.os, "rename", rename)
    out = tmp_path / "out"
    rc = cli.main(["simulate", "slanted_step", "--preset", "lab_cable", "--duration", "2", "--variants",
                   "passive,dampers", "--record", str(out / "bags"), "--plot", str(out / "fig.png")])
    err = capsys.readouterr().err
    assert rc == 2 and f"could not write '{out / 'fig.png'}': Permission denied; nothing was written" in err, err
    assert list(tmp_path.iterdir()) == [], sorted(str(p) for p in tmp_path.rglob("*"))


def test_an_output_under_a_file_is_refused_before_the_run(tmp_path):
    (tmp_path / "notes.txt").write_text("mine\n")
    out = simulate("slanted_step", "--preset", "lab_cable", "--duration", "2", "--variants", "passive,dampers",
                   "--record", str(tmp_path / "bags"), "--plot", str(tmp_path / "notes.txt" / "fig.png"))
    assert out.returncode == 2 and "is not a directory" in out.stderr and "--plot" in out.stderr, out.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]
    assert (tmp_path / "notes.txt").read_text() == "mine\n"
    # several variants go to --record/<variant>: a --record that is a file is refused as well
    out = simulate("slanted_step", "--preset", "lab_cable", "--duration", "2", "--variants", "passive,dampers",
                   "--record", str(tmp_path / "notes.txt"))
    assert out.returncode == 2 and "--record" in out.stderr and "is not a directory" in out.stderr, out.stderr
    (tmp_path / "figs.png").mkdir()
    out = simulate("slanted_step", "--preset", "lab_cable", "--duration", "2", "--plot", str(tmp_path / "figs.png"))
    assert out.returncode == 2 and "is a directory" in out.stderr, out.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["figs.png", "notes.txt"]
    assert (tmp_path / "notes.txt").read_text() == "mine\n"
