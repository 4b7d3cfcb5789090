"""`boom-slope analyze` as a library: a bag -> metrics (a JSON-ready dict), figures and an HTML
report, for one run or two side by side.

    from boom_slope.analysis.report import analyze_bag
    metrics = analyze_bag("runs/demo/bag", preset="lab_cable", report_dir="runs/demo/report")
    metrics["roll_to_ground"]["rms"], metrics["tip_height"]["f10"], metrics["latency"]["end_to_end"]["p99"]

    from boom_slope.analysis.report import analyze, write_report, comparison, simulator_metrics
    a, b = analyze("runs/old/bag"), analyze("runs/new/bag")
    write_report("runs/compare", [a, b]); comparison(a, b)["ratio"]
    simulator_metrics(a.metrics)   # the names and definitions of boom-slope simulate's metrics

Errors: `BagError` (bag missing, unreadable, none of the graph's topics), `AnalysisError` (bad
options or preset), `ReportError` (report directory); each message names what was wrong.

The report directory holds `index.html` (one self-contained file: the figures are embedded, the
PNGs lie beside it too), `metrics.json` and the PNGs. It is built in a scratch directory next to
it and moved into place only when complete; an existing report there is replaced, any other
existing non-empty directory is refused.
"""
from __future__ import annotations

import base64
import html
import json
import math
import os
import shutil
import tempfile
from collections.abc import Set
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from boom_slope.analysis import figures
from boom_slope.analysis.bagio import BagError
from boom_slope.analysis.evaluate import DEG, SETTLE_BAND, Analysis, AnalysisError, Options, evaluate, lookup
from boom_slope.analysis.rundata import load_run
from boom_slope.files import staged_dir

MARKER = ".boom-slope-report"


class ReportError(ValueError):
    """The report cannot be written where asked; the message says why. Nothing was written."""


@dataclass(frozen=True)
class Row:
    key: str
    label: str
    unit: str
    scale: float = 1.0
    sense: str | None = None  # 'lower', 'higher' or 'zero' is better; None: neither
    # how two runs compare: 'ratio' of magnitudes (|B|/|A|: durations, sizes, rates, and signed values
    # by their size), or 'instant': a time on the run's own clock, never divided (runs start apart)
    compare: str = "ratio"


ROWS = (
    Row("tip_strikes.count", "Tip strikes (a tip entering the ground)", "", 1.0, "lower"),
    Row("tip_strikes.time", "Time with a tip in the ground", "s", 1.0, "lower"),
    Row("tip_strikes.deepest", "Deepest tip strike", "cm", 100.0, "lower"),
    Row("roll_to_ground.rms", "Roll to ground, RMS", "°", DEG, "lower"),
    Row("roll_to_ground.max", "Roll to ground, largest", "°", DEG, "lower"),
    Row("roll_to_ground.final", "Roll to ground at the end (mean of the last 5 s)", "°", DEG, "zero"),
    Row("roll_to_ground.settled_after", "Parallel to the ground (within the band) from", "s", 1.0, None,
        "instant"),
    Row("roll_to_ground.settling_duration", "Parallel to the ground within, after the record's start", "s", 1.0,
        "lower"),
    Row("roll_to_field.rms", "Roll to the field, RMS", "°", DEG, "lower"),
    Row("roll_to_field.max", "Roll to the field, largest", "°", DEG, "lower"),
    Row("estimator.error_rms", "Roll estimate's error, RMS", "°", DEG, "lower"),
    Row("estimator.valid_share", "Roll estimate valid", "%", 100.0, "higher"),
    Row("tip_height.rmsd", "Tip height error, RMSD", "cm", 100.0, "lower"),
    Row("tip_height.mean_error", "Tip height error, mean", "cm", 100.0, "zero"),
    Row("tip_height.f10", "Time within 10 cm of the target height", "%", 100.0, "higher"),
    Row("tip_height.f25", "Time within 25 cm of the target height", "%", 100.0, "higher"),
    Row("tip_height.hockley", "Hockley-style index (0–100)", "", 1.0, "higher"),
    Row("tip_height.target", "Target height", "m", 1.0, None),
    Row("settling.count", "Slope changes", "", 1.0, None),
    Row("settling.median", "Settling after a slope change, median", "s", 1.0, "lower"),
    Row("settling.max", "Settling after a slope change, longest", "s", 1.0, "lower"),
    Row("settling.overshoot_max", "Overshoot after a slope change, largest", "%", 100.0, "lower"),
    Row("actuator.travel", "Actuator travel", "{unit}", 1.0, "lower"),
    Row("actuator.speed_max", "Actuator speed, largest", "{unit}/s", 1.0, "lower"),
    Row("actuator.power_mean", "Actuator power, mean |P|", "W", 1.0, "lower"),
    Row("actuator.power_peak", "Actuator power, peak |P|", "W", 1.0, "lower"),
    Row("actuator.time_saturated", "Time saturated (stroke or speed)", "%", 100.0, "lower"),
    # shares of the record, not seconds: two runs of different length compare
    Row("modes.share.AUTO", "Time in AUTO", "%", 100.0, None),
    Row("modes.share.HOLD", "Time in HOLD", "%", 100.0, "lower"),
    Row("modes.share.OFF", "Time OFF", "%", 100.0, None),
    Row("modes.share.MANUAL", "Time in MANUAL", "%", 100.0, None),
    Row("controller.loop_period.p50", "Controller loop period, p50", "ms", 1000.0, None),
    Row("controller.loop_period.p99", "Controller loop period, p99", "ms", 1000.0, "lower"),
    Row("sensors.left.dropout_rate", "Left sensor: samples without a distance", "%", 100.0, "lower"),
    Row("sensors.right.dropout_rate", "Right sensor: samples without a distance", "%", 100.0, "lower"),
    # from the messages' own stamps and ages (the controller's estimate_age at each step), never receive times
    Row("latency.end_to_end.p50", "Latency range sample → command, p50", "ms", 1000.0, "lower"),
    Row("latency.end_to_end.p99", "Latency range sample → command, p99", "ms", 1000.0, "lower"),
    Row("latency.first_command.p50", "Latency range sample → first command on it, p50", "ms", 1000.0, "lower"),
    Row("latency.range_to_estimate.p99", "Older range sample's age in the estimate, p99", "ms", 1000.0, "lower"),
    Row("transmissibility.peak_gain", "Transmissibility frame → boom roll, peak", "", 1.0, "lower"),
    Row("transmissibility.peak_frequency_hz", "Transmissibility peak at", "Hz", 1.0, None),
    Row("transmissibility.above_resonance_vs_model_db", "Transmissibility above 2 f_n against the passive model",
        "dB", 1.0, "lower"),
)


# ---- analysis ----------------------------------------------------------------------------------
def analyze(bag: str | Path, *, preset: str | Path | None = None, target_height: float | None = None,
            warmup: float = 2.0, start: float | None = None, end: float | None = None,
            settle_band: float = SETTLE_BAND, segment: float | None = None, namespace: str = "/boom",
            label: str | None = None) -> Analysis:
    """Read and evaluate one bag. Raises BagError (bag missing, unreadable, without any of the
    topics) or AnalysisError (bad options or preset), each naming what was wrong."""
    options = Options(preset=preset, target_height=target_height, warmup=warmup, start=start, end=end,
                      settle_band=settle_band, segment=segment, namespace=namespace)
    options.check()
    run = load_run(bag, namespace=namespace)
    return evaluate(run, options, label=label)


def analyze_bag(bag: str | Path, *, report_dir: str | Path | None = None, compare: str | Path | None = None,
                **options) -> dict:
    """The metrics dict of `bag` (with `compare`: `comparison()` of the two), writing the report
    to `report_dir` when given. Options as for `analyze` (preset, target_height, warmup, ...)."""
    analyses = [analyze(bag, **options)]
    if compare is not None:
        other = dict(options)
        other.pop("label", None)
        analyses.append(analyze(compare, **other))
        _distinct_labels(analyses)
    if report_dir is not None:
        write_report(report_dir, analyses)
    return to_json(analyses)


def _distinct_labels(analyses: list[Analysis]) -> None:
    if len(analyses) == 2 and analyses[0].label == analyses[1].label:
        for tag, a in zip("AB", analyses):
            a.label = f"{tag}: {a.label}"
            a.metrics["label"] = a.label


GROUPS = (("tip_strikes.", "Tip strikes"), ("roll_to_", "Boom roll"), ("estimator.", "Boom roll"), ("tip_height.", "Boom-tip height"),
          ("settling.", "Slope changes"), ("actuator.", "Actuator"), ("modes.", "Controller"),
          ("controller.", "Controller"), ("sensors.", "Sensors and latency"), ("latency.", "Sensors and latency"),
          ("transmissibility.", "Transmissibility"))


def group_of(key: str) -> str:
    return next((name for prefix, name in GROUPS if key.startswith(prefix)), "")


SIMULATOR_NAMES = {
    "tip_strikes": "tip_strikes.count", "tip_strike_time": "tip_strikes.time",
    "tip_strike_deepest": "tip_strikes.deepest",
    "roll_to_ground_rms": "roll_to_ground.rms", "roll_to_ground_max": "roll_to_ground.max",
    "roll_to_field_rms": "roll_to_field.rms", "final_roll_to_ground": "roll_to_ground.final",
    "settling_time": "roll_to_ground.settled_after", "tip_height_error_rms": "tip_height.rmsd",
    "tip_within_0_10_m": "tip_height.f10", "tip_within_0_25_m": "tip_height.f25",
    "actuator_travel": "actuator.record.travel", "actuator_speed_max": "actuator.record.speed_max",
    "delivered_power_max": "actuator.record.power_delivered_max", "estimate_valid_share": "estimator.valid_share_window",
}


def simulator_metrics(metrics: dict) -> dict:
    """The analysed metrics under the names `boom-slope simulate` gives them (`SimResult.metrics()`),
    computed the same way (roll and tips over the window after the warm-up, travel, speed and power
    over the whole record), so that a graph run and the in-process loop can be compared key by key.
    A value the bag could not give is None."""
    return {name: lookup(metrics, path) for name, path in SIMULATOR_NAMES.items()}


def value(a: Analysis, row: Row) -> float | None:
    v = lookup(a.metrics, row.key)
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def ratio(a: float | None, b: float | None, row: Row | None = None) -> float | None:
    """|B| / |A|: a size against a size (a signed value by its size), None for a time instant."""
    if a is None or b is None or a == 0 or (row is not None and row.compare == "instant"):
        return None
    if not (math.isfinite(a) and math.isfinite(b)):
        return None
    return abs(b) / abs(a)


def rows_for(analyses: list[Analysis]) -> tuple[Row, ...]:
    """ROWS, with an inner height sensor's dropout row beside the outer pair's for every inner sensor
    (sensors.inner) a run has."""
    inner = sorted({sid for a in analyses for sid in (a.metrics.get("sensors") or {})
                    if isinstance(a.metrics["sensors"][sid], dict) and sid not in ("left", "right")})
    extra = tuple(Row(f"sensors.{sid}.dropout_rate", f"Sensor {sid}: samples without a distance", "%", 100.0, "lower")
                  for sid in inner)
    # with more than two sensors, how long each stayed out of the ground fit (all of them: a tip's too)
    fitted = sorted({sid for a in analyses for sid, v in (a.metrics.get("sensors") or {}).items()
                     if isinstance(v, dict) and "longest_out_of_fit_s" in v},
                    key=lambda sid: (sid != "left", sid == "right", sid))
    extra += tuple(Row(f"sensors.{sid}.longest_out_of_fit_s", f"Sensor {sid}: longest out of the ground fit", "s",
                       1.0, "lower") for sid in fitted)
    at = next(i for i, row in enumerate(ROWS) if row.key == "sensors.right.dropout_rate") + 1
    return ROWS[:at] + extra + ROWS[at:]


def comparison(a: Analysis, b: Analysis) -> dict:
    """Both runs' metrics and, per summary row, |B|/|A| (none for a time instant: see `Row.compare`)."""
    ratios = {row.key: ratio(value(a, row), value(b, row), row) for row in rows_for([a, b])
              if value(a, row) is not None or value(b, row) is not None}
    return {"runs": [a.metrics, b.metrics], "ratio": ratios}


def to_json(analyses: list[Analysis]) -> dict:
    return analyses[0].metrics if len(analyses) == 1 else comparison(*analyses)


def _unit(row: Row, analyses: list[Analysis]) -> str:
    unit = next((a.machine.plant.actuator_unit for a in analyses if a.machine is not None), "u")
    return row.unit.replace("{unit}", unit)


def _fmt(v: float | None, row: Row) -> str:
    if v is None:
        return "—"
    x = v * row.scale
    if row.unit == "%":
        return f"{x:.1f}"
    if row.key.endswith(".count") or row.key == "settling.count":
        return f"{x:.0f}"
    if x == 0:
        return "0"
    digits = max(0, 2 - math.floor(math.log10(abs(x)))) if abs(x) < 1000 else 0
    return f"{x:.{min(digits, 3)}f}"  # three significant digits, no finer than 0.001 of the unit


def _better(row: Row, a: float | None, b: float | None) -> int:
    """+1 when B is better than A, -1 when worse, 0 when equal or no sense."""
    if row.sense is None or a is None or b is None or a == b:
        return 0
    if row.sense == "lower":
        return 1 if b < a else -1
    if row.sense == "higher":
        return 1 if b > a else -1
    return 1 if abs(b) < abs(a) else (-1 if abs(b) > abs(a) else 0)


def _why(a: Analysis, key: str) -> str | None:
    """The reason a row's value is missing: the deepest not_computed entry that covers it."""
    parts = key.split(".")
    for n in range(len(parts), 0, -1):
        reason = a.not_computed.get(".".join(parts[:n]))
        if reason:
            return reason
    return None


def table_rows(analyses: list[Analysis]) -> list[dict]:
    out = []
    for row in rows_for(analyses):
        values = [value(a, row) for a in analyses]
        if all(v is None for v in values):
            continue
        entry: dict[str, Any] = {"key": row.key, "group": group_of(row.key), "label": row.label, "unit": _unit(row, analyses),
                 "values": [_fmt(v, row) for v in values], "raw": values,
                 "why": [None if v is not None else _why(a, row.key) for a, v in zip(analyses, values)]}
        if len(analyses) == 2:
            shown = entry["values"]
            # both zero at the display's resolution: a ratio of rounding noise would mean nothing
            negligible = all(x != "—" and x.strip("-0.") == "" for x in shown)
            r = None if negligible else ratio(values[0], values[1], row)
            entry["ratio"] = "—" if r is None else f"{r:.3g}"
            entry["better"] = 0 if negligible or shown[0] == shown[1] else _better(row, values[0], values[1])
        out.append(entry)
    return out


def render_text(analyses: list[Analysis]) -> str:
    """The summary table as plain text (what `boom-slope analyze` prints)."""
    rows = table_rows(analyses)
    lines = []
    for a in analyses:
        m = a.metrics
        lines.append(f"{a.label}: {m['source']}" + (f", scenario {m['scenario']}" if m["scenario"] else "")
                     + (f", preset {m['preset']}" if m["preset"] else "")
                     + f", {m['bag']['duration']:.1f} s ({m['bag']['storage']}); metrics over "
                       f"{m['window']['start']:.1f}..{m['window']['end']:.1f} s")
    width = max((len(r["label"]) + len(r["unit"]) + 5 for r in rows), default=20)
    head = f"{'':{width}}" + "".join(f"{a.label[:16]:>18}" for a in analyses)
    if len(analyses) == 2:
        head += f"{'B/A':>10}"
    lines.append(head)
    group = None
    for r in rows:
        if r["group"] != group:
            group = r["group"]
            lines.append(f"-- {group}")
        name = "  " + r["label"] + (f" [{r['unit']}]" if r["unit"] else "")
        line = f"{name:{width}}" + "".join(f"{v:>18}" for v in r["values"])
        if len(analyses) == 2:
            line += f"{r['ratio']:>10}"
        lines.append(line)
    for a in analyses:
        tag = f"{a.label}: " if len(analyses) > 1 else ""
        for note in a.notes:
            lines.append(f"note: {tag}{note}")
        by_reason: dict[str, list[str]] = {}
        for key, why in a.not_computed.items():
            by_reason.setdefault(why, []).append(key)
        for why, keys in by_reason.items():
            lines.append(f"not computed: {tag}{', '.join(keys)}: {why}")
    return "\n".join(lines)


# ---- HTML -------------------------------------------------------------------------------------
CSS = """
body { font-family: system-ui, -apple-system, 'Segoe UI', sans-serif; margin: 1.5em auto; max-width: 1180px;
       color: #222; padding: 0 1em; }
h1 { font-size: 1.5em; margin-bottom: 0.2em; } h2 { font-size: 1.25em; margin-top: 1.6em;
     border-bottom: 1px solid #ddd; padding-bottom: 0.2em; } h3 { font-size: 1.0em; margin: 1.2em 0 0.3em; }
.sub { color: #555; margin-top: 0; }
table { border-collapse: collapse; margin: 0.5em 0; font-size: 0.92em; }
th, td { border-bottom: 1px solid #e4e4e4; padding: 0.25em 0.7em; text-align: left; vertical-align: top; }
th { background: #f4f4f4; } td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
td.none { color: #999; text-align: right; }
.better { color: #1a7f37; font-weight: 600; } .worse { color: #c62828; font-weight: 600; }
.notes { background: #fff8e1; border-left: 4px solid #f5b700; padding: 0.5em 1em; margin: 1em 0; }
.notes li { margin: 0.2em 0; } .nc { color: #666; font-size: 0.9em; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { color: #555; font-size: 0.9em; } code { background: #f4f4f4; padding: 0 0.2em; }
.grid { display: grid; grid-template-columns: 1fr 1fr; gap: 0 2em; }
tr.group td { background: #eef3f8; font-weight: 600; padding-top: 0.45em; }
"""


def _e(x) -> str:
    return html.escape(str(x))


def _t(x: float | None, digits: int = 2) -> str:
    return "—" if x is None else f"{x:.{digits}f}"


def _table(head: list[str], rows: list[list[str]], numeric: Set[int] = frozenset()) -> str:
    if not rows:
        return "<p class='nc'>none</p>"
    out = ["<table><tr>" + "".join(f"<th>{_e(h)}</th>" for h in head) + "</tr>"]
    for r in rows:
        out.append("<tr>" + "".join(f"<td class='num'>{c}</td>" if i in numeric else f"<td>{c}</td>"
                                    for i, c in enumerate(r)) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def _summary_html(analyses: list[Analysis]) -> str:
    rows = table_rows(analyses)
    many = len(analyses) == 2
    head = ["metric", "unit", *[a.label for a in analyses]] + (["B/A"] if many else [])
    out = ["<table class='summary'><tr>" + "".join(f"<th>{_e(h)}</th>" for h in head) + "</tr>"]
    group = None
    for r in rows:
        if r["group"] != group:
            group = r["group"]
            out.append(f"<tr class='group'><td colspan='{len(head)}'>{_e(group)}</td></tr>")
        cells = [f"<td>{_e(r['label'])}</td>", f"<td>{_e(r['unit'])}</td>"]
        for v, why in zip(r["values"], r["why"]):
            if why:
                cells.append(f"<td class='none' title='{_e(why)}'>— <span class='nc'>({_e(why)})</span></td>")
            else:
                cells.append(f"<td class='num'>{_e(v)}</td>")
        if many:
            cls = {1: "better", -1: "worse"}.get(r["better"], "")
            mark = {1: " ▲ B better", -1: " ▼ B worse"}.get(r["better"], "")
            cells.append(f"<td class='num {cls}'>{_e(r['ratio'])}{mark}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def _run_html(a: Analysis) -> str:
    m, bag = a.metrics, a.metrics["bag"]
    info = [["bag", f"<code>{_e(bag['path'])}</code> ({_e(bag['storage'])})"],
            ["source", _e(m["source"]) + ("" if bag["ground_truth"] else " (no ground truth: the machine's own measurements)")],
            ["scenario", _e(m["scenario"] or "—")], ["preset", _e(m["preset"] or "— (none given or found)")],
            ["record", f"{bag['record'][0]:.2f} … {bag['record'][1]:.2f} s ({bag['duration']:.1f} s); time: {_e(bag['time_base'])}"],
            ["metrics window", f"{m['window']['start']:.2f} … {m['window']['end']:.2f} s"]]
    if bag["recovered"]:
        info.append(["recovered", _e(bag["recovered"])])
    if bag["missing_topics"]:
        info.append(["missing topics", _e(", ".join(bag["missing_topics"]))])
    topics = [[f"<code>{_e(name)}</code>", _e(t.get("type", "")), str(t.get("count", "")),
               _t(t.get("rate_hz"), 1), _t(t.get("longest_gap"), 3) + (f" at {t['longest_gap_at']:.1f} s"
                                                                       if t.get("longest_gap_at") is not None else "")]
              for name, t in bag["topics"].items()]
    topics += [[f"<code>{_e(name)}</code>", _e(t["type"]), str(t["count"]), "", "(not used)"]
               for name, t in bag["other_topics"].items()]
    return (f"<h3>{_e(a.label)}</h3>" + _table(["", ""], info)
            + _table(["topic", "type", "messages", "rate [Hz]", "longest gap [s]"], topics, {2, 3, 4}))


def _events_html(a: Analysis) -> str:
    m = a.metrics
    parts = []
    sc = m.get("slope_changes") or []
    if sc:
        rows = [[f"{e['start']:.1f} – {e['end']:.1f}", f"{e['step'] * DEG:+.2f}", f"{(e['peak_error'] or 0) * DEG:.2f}",
                 _t(e["settling_time"], 1) if e["settled"] else "not settled", _t((e["overshoot"] or 0) * 100, 0)]
                for e in sc]
        parts.append("<h3>Slope changes</h3>" + _table(
            ["time [s]", "slope step [°]", "largest error [°]",
             f"settled within ±{m['settling']['band'] * DEG:.2g}° after [s]", "overshoot [%]"], rows, {1, 2, 3, 4}))
    modes = m.get("modes")
    if modes:
        rows = [[_e(k), f"{v:.1f}", f"{100 * modes['share'][k]:.1f}"] for k, v in modes["seconds"].items() if v > 0]
        reasons = [[_e(k), f"{v:.1f}"] for k, v in modes["not_as_requested"].items()]
        parts.append("<h3>Controller modes</h3><div class='grid'><div>"
                     + _table(["mode", "seconds", "share [%]"], rows, {1, 2}) + f"<p class='nc'>{modes['transitions']} "
                     f"mode changes; design <code>{_e(modes['design'] or '—')}</code></p></div><div>"
                     + ("<p>Mode differed from the one requested:</p>" + _table(["reason", "seconds"], reasons, {1})
                        if reasons else "") + "</div></div>")
    segs = m.get("segments") or []
    if segs:
        def deg(x):
            return "—" if x is None else f"{x * DEG:.3g}"

        def pct(x):
            return "—" if x is None else f"{100 * x:.1f}"

        rows = [[f"{g['start']:.1f} – {g['end']:.1f}", _e("; ".join(g["changes"]) or "(start)"),
                 deg(g.get("roll_to_ground_rms")), deg(g.get("roll_to_ground_max")), pct(g.get("tip_f10")),
                 pct(g.get("time_saturated")), _t(g.get("actuator_travel_per_s"), 4), _t(g.get("sensitivity"), 1)]
                for g in segs]
        parts.append("<h3>Between parameter changes</h3>" + _table(
            ["time [s]", "after", "roll to ground RMS [°]", "largest [°]", "within 10 cm [%]", "saturated [%]",
             "actuator travel per s", "sensitivity"], rows, {2, 3, 4, 5, 6, 7}))
    changes = [[f"{p['time']:.2f}", f"<code>{_e(p['node'])}</code>", f"<code>{_e(p['name'])}</code>", _e(p["value"]),
                _e(p["kind"])] for p in m.get("parameter_changes", [])]
    declared = m.get("parameters_declared", {})
    decl = [[f"<code>{_e(node)}</code>", f"<code>{_e(name)}</code>", _e(value)]
            for node, values in declared.items() for name, value in values.items()]
    parts.append("<h3>Parameter changes</h3>" + _table(["time [s]", "node", "parameter", "value", ""], changes, {0})
                 + (f"<details><summary>{len(decl)} parameters declared at start-up (the run's configuration)"
                    "</summary>" + _table(["node", "parameter", "value"], decl) + "</details>" if decl else ""))
    diag = m.get("diagnostics", {}).get("episodes", [])
    rows = [[f"{d['start']:.1f}", "…" if d["end"] is None else f"{d['end']:.1f}", _e(d["level"]), _e(d["name"]),
             _e(d["message"])] for d in diag]
    parts.append("<h3>Diagnostics that were not OK</h3>"
                 + _table(["from [s]", "to [s]", "level", "status", "message"], rows, {0, 1}))
    return "\n".join(parts)


def _notes_html(analyses: list[Analysis]) -> str:
    items = []
    for a in analyses:
        tag = f"<b>{_e(a.label)}</b>: " if len(analyses) > 1 else ""
        items += [f"<li>{tag}{_e(n)}</li>" for n in a.notes]
    nc = []
    for a in analyses:
        tag = f"<b>{_e(a.label)}</b>: " if len(analyses) > 1 else ""
        nc += [f"<li>{tag}<code>{_e(k)}</code>: {_e(v)}</li>" for k, v in a.not_computed.items()]
    out = ""
    if items:
        out += "<div class='notes'><b>Notes</b><ul>" + "".join(items) + "</ul></div>"
    if nc:
        out += "<details><summary>Not computed, and why</summary><ul class='nc'>" + "".join(nc) + "</ul></details>"
    return out


def render_html(analyses: list[Analysis], figure_files: dict[str, Path]) -> str:
    import boom_slope

    title = (f"boom_slope run: {analyses[0].label}" if len(analyses) == 1
             else f"boom_slope runs: {analyses[0].label} vs {analyses[1].label}")
    m0 = analyses[0].metrics
    sub = (f"{m0['source']}" + (f", scenario <b>{_e(m0['scenario'])}</b>" if m0["scenario"] else "")
           + (f", preset <b>{_e(m0['preset'])}</b>" if m0["preset"] else "") + f", {m0['bag']['duration']:.1f} s")
    figs = []
    captions = {name: caption for name, _, caption in figures.FIGURES}
    for name, path in figure_files.items():
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        figs.append(f"<figure><img alt='{_e(captions[name])}' src='data:image/png;base64,{data}'>"
                    f"<figcaption>{_e(captions[name])} (<a href='{_e(path.name)}'>{_e(path.name)}</a>)</figcaption></figure>")
    runs = "".join(_run_html(a) for a in analyses)
    events = "".join((f"<h2>What happened: {_e(a.label)}</h2>" if len(analyses) > 1 else "<h2>What happened</h2>")
                     + _events_html(a) for a in analyses)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{_e(title)}</title>
<meta name="viewport" content="width=device-width, initial-scale=1"><style>{CSS}</style></head>
<body>
<h1>{_e(title)}</h1>
<p class="sub">{sub} · <code>boom-slope analyze</code> {boom_slope.__version__}</p>
{_notes_html(analyses)}
<h2>Summary</h2>
<p class="nc">Performance over the metrics window; modes, sensors, latency and events over the whole record.
Angles in degrees here, radians in <a href="metrics.json">metrics.json</a>.</p>
{_summary_html(analyses)}
<h2>Figures</h2>
{''.join(figs)}
{events}
<h2>The bag</h2>
{runs}
</body></html>
"""


def write_report(directory: str | Path, analyses: list[Analysis]) -> Path:
    """Figures, metrics.json and index.html into `directory` (see the module docstring); returns
    the path of index.html."""
    directory = Path(directory)
    parent = directory.parent if str(directory.parent) else Path(".")
    if not parent.is_dir():
        raise ReportError(f"report directory's parent '{parent}' does not exist")
    if directory.exists():
        if not directory.is_dir():
            raise ReportError(f"report path '{directory}' exists and is not a directory")
        if any(directory.iterdir()) and not (directory / MARKER).exists():
            raise ReportError(f"'{directory}' exists and is not a boom-slope report; choose a new directory")
    _distinct_labels(analyses)
    tmp = staged_dir(directory)
    try:
        files: dict[str, Path] = {}
        for name, draw, _ in figures.FIGURES:
            out = draw(tmp / f"{name}.png", analyses)
            if out is not None:
                files[name] = out
        (tmp / "metrics.json").write_text(json.dumps(to_json(analyses), indent=2, allow_nan=False) + "\n")
        (tmp / "index.html").write_text(render_html(analyses, files))
        (tmp / MARKER).write_text("written by boom-slope analyze; the whole directory is replaced on rewrite\n")
        if directory.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{directory.name}.old.", dir=parent))
            os.rmdir(old)
            directory.rename(old)
            tmp.rename(directory)
            shutil.rmtree(old, ignore_errors=True)
        else:
            tmp.rename(directory)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return directory / "index.html"


__all__ = ["ROWS", "AnalysisError", "BagError", "ReportError", "analyze", "analyze_bag", "comparison",
           "render_text", "simulator_metrics", "table_rows", "to_json", "write_report"]
