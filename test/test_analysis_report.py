"""The report: figures (real PNGs of the runs' data), metrics.json (valid JSON, SI units), one
self-contained index.html with the summary table; two runs side by side; a report directory
written whole or not at all."""
from __future__ import annotations

import base64
import json
import math
import re

import pytest

from boom_slope.analysis.report import (
    MARKER,
    ReportError,
    analyze,
    analyze_bag,
    render_html,
    render_text,
    table_rows,
    write_report,
)
from boom_slope.analysis.synthetic import ALL_TOPICS, SyntheticRun, write_run
from boom_slope.topics import SIM_STATE

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    base = SyntheticRun(duration=22.0, slope_changes=((8.0, 9.0, math.radians(4.0)),), hold=(12.0, 13.0),
                        saturated=(14.0, 14.5), parameter_change=15.0, diagnostic_warn=(16.0, 17.0),
                        frame_roll_std=math.radians(0.3), seed=1)
    a = write_run(root / "a", base)  # labelled by the bag's name: "a", "b"
    b = write_run(root / "b", base.with_(roll_amplitude=math.radians(2.0), seed=2))
    machine = write_run(root / "machine", base.with_(topics=tuple(t for t in ALL_TOPICS if t != SIM_STATE)))
    return a, b, machine


def _images(html: str) -> list[bytes]:
    return [base64.b64decode(m) for m in re.findall(r"src='data:image/png;base64,([A-Za-z0-9+/=]+)'", html)]


def test_one_run_report(tmp_path, bags):
    a = analyze(bags[0])
    index = write_report(tmp_path / "report", [a])
    d = index.parent
    assert index.name == "index.html" and (d / MARKER).is_file()
    pngs = sorted(p.name for p in d.glob("*.png"))
    assert pngs == ["settling.png", "timeseries.png", "timing.png", "tip_height.png", "transmissibility.png"]
    for p in d.glob("*.png"):
        assert p.read_bytes().startswith(PNG) and p.stat().st_size > 20_000
    html = index.read_text()
    images = _images(html)
    assert len(images) == 5 and all(img.startswith(PNG) for img in images)  # self-contained
    assert "src='http" not in html and "<script" not in html
    metrics = json.loads((d / "metrics.json").read_text())
    assert metrics == json.loads(json.dumps(a.metrics))
    # the summary table shows what the metrics say, in the report's units
    rms_deg = metrics["roll_to_ground"]["rms"] * 180 / math.pi
    assert re.search(rf"Roll to ground, RMS</td><td>°</td><td class='num'>{rms_deg:.3g}", html)
    for text in ("sensitivity", "right sensor stale", "roll estimate stale", "Slope changes", "HOLD"):
        assert text in html, text


def test_the_text_summary_lists_values_notes_and_what_was_not_computed(bags):
    a = analyze(bags[2], preset="lab_cable")
    text = render_text([a])
    assert "machine" in text and "Roll to ground, RMS [°]" in text
    assert re.search(r"not computed: transmissibility: needs the frame's roll", text)
    rows = {r["key"]: r for r in table_rows([a])}
    assert "roll_to_field.rms" not in rows and rows["tip_height.f10"]["unit"] == "%"
    assert rows["actuator.travel"]["unit"] == "rad"  # lab_cable's pulley


def test_two_runs_side_by_side(tmp_path, bags):
    metrics = analyze_bag(bags[1], compare=bags[0], report_dir=tmp_path / "cmp")
    first, second = metrics["runs"]
    assert first["label"] == "b" and second["label"] == "a"
    r = metrics["ratio"]["roll_to_ground.rms"]
    assert r == pytest.approx(second["roll_to_ground"]["rms"] / first["roll_to_ground"]["rms"])
    assert r < 1  # a rolls half as much
    html = (tmp_path / "cmp" / "index.html").read_text()
    assert "b vs a" in html and "B/A" in html and "▲ B better" in html
    assert json.loads((tmp_path / "cmp" / "metrics.json").read_text())["ratio"]["roll_to_ground.rms"] == pytest.approx(r)


def test_the_same_bag_twice_gets_two_labels(tmp_path, bags):
    metrics = analyze_bag(bags[0], compare=bags[0])
    assert [m["label"] for m in metrics["runs"]] == ["A: a", "B: a"]
    assert metrics["ratio"]["roll_to_ground.rms"] == 1.0


def test_a_report_of_a_machine_bag_draws_what_it_has(tmp_path, bags):
    a = analyze(bags[2], preset="lab_cable")
    d = write_report(tmp_path / "m", [a]).parent
    assert not (d / "transmissibility.png").exists()  # no frame roll without the simulator
    assert (d / "timeseries.png").exists() and (d / "tip_height.png").exists()
    html = (d / "index.html").read_text()
    assert "needs the frame&#x27;s roll" in html


def test_a_report_replaces_a_report_and_nothing_else(tmp_path, bags):
    a = analyze(bags[0])
    d = tmp_path / "r"
    write_report(d, [a])
    (d / "stale.png").write_bytes(b"old")
    write_report(d, [a])
    assert not (d / "stale.png").exists() and (d / "index.html").exists()
    other = tmp_path / "mine"
    other.mkdir()
    (other / "thesis.tex").write_text("precious")
    with pytest.raises(ReportError, match="is not a boom-slope report"):
        write_report(other, [a])
    assert [p.name for p in other.iterdir()] == ["thesis.tex"]
    with pytest.raises(ReportError, match=r"parent .* does not exist"):
        write_report(tmp_path / "no" / "such" / "dir", [a])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine", "r"]  # no scratch left behind


def test_a_failing_figure_leaves_nothing_behind(tmp_path, bags, monkeypatch):
    from boom_slope.analysis import figures

    a = analyze(bags[0])

    def broken(path, analyses):
        raise RuntimeError("figure failed")

    monkeypatch.setattr(figures, "FIGURES", (*figures.FIGURES[:1], ("tip_height", broken, "x")))
    with pytest.raises(RuntimeError, match="figure failed"):
        write_report(tmp_path / "r", [a])
    assert list(tmp_path.iterdir()) == []


def test_json_holds_no_nan(bags):
    metrics = analyze_bag(bags[2])  # no preset: many figures cannot be computed
    json.dumps(metrics, allow_nan=False)
    assert render_html([analyze(bags[2])], {}).startswith("<!DOCTYPE html>")


def test_a_bag_called_bag_is_labelled_by_its_run(tmp_path):
    from boom_slope.analysis.evaluate import default_label

    assert default_label(tmp_path / "demo" / "bag") == "demo/bag"
    assert default_label(tmp_path / "demo" / "bag" / "bag_0.mcap") == "demo/bag"
    assert default_label(tmp_path / "hill_drive_2026") == "hill_drive_2026"


def test_compare_divides_sizes_and_durations_never_instants_nor_signs(tmp_path):
    """Issue 17: `--compare` divided absolute times, took ratios of signed values and compared
    seconds in a mode of runs of different length."""
    from boom_slope.analysis.report import ROWS, comparison
    from boom_slope.analysis.synthetic import SyntheticRun, write_run

    a = analyze(write_run(tmp_path / "a", SyntheticRun(duration=12.0, hold=(6.0, 6.5))))
    b = analyze(write_run(tmp_path / "b", SyntheticRun(duration=24.0, hold=(6.0, 7.0))))
    ratios = comparison(a, b)["ratio"]
    rows = {row.key: row for row in ROWS}
    # an instant on each run's own clock: shown, never divided
    assert rows["roll_to_ground.settled_after"].compare == "instant"
    assert ratios.get("roll_to_ground.settled_after") is None
    # time in a mode as a share of each record: 0.5 s of 12 s against 1 s of 24 s are the same share
    sa, sb = a.metrics["modes"]["share"]["HOLD"], b.metrics["modes"]["share"]["HOLD"]
    assert ratios["modes.share.HOLD"] == pytest.approx(sb / sa)
    assert "modes.seconds.HOLD" not in ratios
    # a signed value compares by its size
    fa, fb = a.metrics["roll_to_ground"]["final"], b.metrics["roll_to_ground"]["final"]
    assert ratios["roll_to_ground.final"] == pytest.approx(abs(fb) / abs(fa))
    assert all(r is None or r >= 0 for r in ratios.values())
