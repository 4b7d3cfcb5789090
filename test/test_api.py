"""The scripting API: `from boom_slope import simulate, design, identify, analyze, load_machine` names
the functions the commands run, `import boom_slope` loads none of them (nor numpy) until one is used,
and the README's example script runs as written."""
from __future__ import annotations

import contextlib
import io
import re
import subprocess
import sys
from pathlib import Path

import pytest

import boom_slope

README = Path(__file__).resolve().parent.parent / "README.md"


def test_import_boom_slope_loads_no_area_and_no_numpy():
    code = ("import sys, boom_slope; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('numpy', 'scipy', 'rclpy', 'yaml') "
            "or m.startswith('boom_slope.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    assert out.stdout.strip() == "[]"


def test_every_name_of_the_api_is_the_function_the_commands_run():
    from boom_slope.analysis.report import analyze
    from boom_slope.identification.measurement import identify_files
    from boom_slope.sim.compose import load_machine
    from boom_slope.sim.record import write_bag
    from boom_slope.sim.scenario import load_scenario
    from boom_slope.tuning.controllers import run_variant, simulate
    from boom_slope.tuning.design import design

    expected = {"analyze": analyze, "design": design, "identify": identify_files, "load_machine": load_machine,
                "load_scenario": load_scenario, "run_variant": run_variant, "simulate": simulate,
                "write_bag": write_bag}
    assert set(boom_slope.__all__) == set(expected) | {"__version__"}
    for name, function in expected.items():
        assert getattr(boom_slope, name) is function, name
    namespace: dict = {}
    exec("from boom_slope import simulate, design, identify, analyze, load_machine", namespace)
    assert namespace["identify"] is identify_files
    assert set(expected) <= set(dir(boom_slope))


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match=r"boom_slope.*simulat"):
        boom_slope.simulat  # noqa: B018
    assert not hasattr(boom_slope, "nope")


def readme_example() -> str:
    text = README.read_text()
    match = re.search(r"<!-- scripting example: test/test_api.py runs it -->\s*```python\n(.*?)```", text, re.S)
    assert match, "README.md lost its scripting example"
    return match.group(1)


def test_the_readme_example_is_short():
    lines = [line for line in readme_example().splitlines() if line.strip()]
    assert len(lines) <= 12, lines


@pytest.mark.slow
def test_the_readme_example_runs_as_written(tmp_path, monkeypatch):
    """The example, run in a fresh directory: a design, two runs, a bag analysed, a bag identified;
    what it prints is what it says (the controller beats the passive boom; the identified resonance
    is the lab boom's, near 0.2 Hz)."""
    monkeypatch.chdir(tmp_path)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(readme_example(), "README.md example", "exec"), {"__name__": "__main__"})
    printed = out.getvalue()
    rms = dict(re.findall(r"^(passive|controller)\s+roll to ground ([0-9.]+) rad rms$", printed, re.M))
    assert set(rms) == {"passive", "controller"}, printed
    assert float(rms["controller"]) < float(rms["passive"]), printed
    assert re.search(r"^default design: \S+", printed, re.M), printed
    assert re.search(r"^analysed: roll to ground [0-9.]+ rad rms$", printed, re.M), printed
    resonance = re.search(r"^resonance ([0-9.]+) Hz$", printed, re.M)
    assert resonance and 0.1 < float(resonance.group(1)) < 0.4, printed
    assert (tmp_path / "runs" / "hill").is_dir() and (tmp_path / "runs" / "ident").is_dir()
