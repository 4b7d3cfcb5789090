"""The figures of a run, from its data (`rundata.RunData`): pure numpy, no ROS, no plotting.

    analysis = evaluate(load_run(bag), Options(preset="lab_cable"))
    analysis.metrics["roll_to_ground"]["rms"]          # rad

`metrics` is a nested dict ready for JSON (SI units, radians; a figure that could not be computed
is None, and `metrics["not_computed"]` says why). Two kinds of window:

* performance (roll, tip heights, actuator, estimator error, transmissibility) over the metrics
  window: from `start` (default: `warmup` after t = 0, the simulation's start or the first sample;
  2 s as in `boom-slope simulate`: the estimator needs a few pings) to `end` (default: the last
  sample); `segments` splits it at each parameter change (live tuning: before and after);
* what happened (modes, sensor dropouts, latency, loop timing, parameter changes, diagnostics,
  settling after slope changes, when the boom became parallel) over the whole record.

A bag with the simulator's ground truth (sim/state) is judged on the truth; a bag from the machine
on what the machine measured: roll to ground from the estimate, tip heights extrapolated from the
two sensor heights (with the preset's geometry); a bag of ranges only on the two distances paired
as the estimator pairs them, with the preset's geometry and its roll_estimator offsets. An invalid
span (an invalid estimate, an unpaired range) is a gap, never the last value held over it.

Latency (`latency`) is from the messages' own stamps and ages, on the nodes' clock: the older side's
sample age in each estimate (age_left/age_right), the controller's estimate_age at each step in
AUTO/MANUAL (range sample -> command), and at the first step on each estimate. How far behind the
recorder received each topic is `recorder_lag`, the recorder's and not the loop's.
What cannot be computed from a bag is said.

This module runs an evaluation; the concepts live apart: `options` (what is asked), `context` (one
evaluation's shared state), `sections/` (one part of the metrics each), `passive_suspension` (the
preset's machine a run is judged against), `ranges_only` (a bag of ranges paired as the estimator
pairs them), `sampled` (statistics of sampled series), `jsonable` (the metrics as JSON takes them).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from boom_slope.analysis.context import RunContext
from boom_slope.analysis.jsonable import clean
from boom_slope.analysis.jsonable import lookup as lookup
from boom_slope.analysis.options import DEG as DEG
from boom_slope.analysis.options import SETTLE_BAND as SETTLE_BAND
from boom_slope.analysis.options import AnalysisError, Options
from boom_slope.analysis.passive_suspension import load_preset
from boom_slope.analysis.rundata import RunData
from boom_slope.analysis.sections import SECTIONS, record

if TYPE_CHECKING:  # the machine is the simulator's; sim is imported only when a preset is loaded
    from boom_slope.identification.frf import FrequencyResponse
    from boom_slope.sim.compose import Machine


@dataclass
class Analysis:
    """A run's metrics and what the figures draw."""

    label: str
    run: RunData
    options: Options
    machine: Machine | None
    window: tuple[float, float]
    metrics: dict
    slope_events: list[dict] = field(default_factory=list)
    frf: FrequencyResponse | None = None  # the measured transmissibility
    tip_series: tuple | None = None  # (t, heights n×2, 'tip' or 'sensor') the height metrics judged
    latency_series: dict = field(default_factory=dict)  # latency name -> the values its statistics are of (s)
    ranges_roll: tuple | None = None  # (t, roll to ground, NaN where unpaired) of a bag of ranges only
    notes: list[str] = field(default_factory=list)
    not_computed: dict[str, str] = field(default_factory=dict)


def default_label(bag: str | Path) -> str:
    """The bag's name, with its parent's when the name says nothing (runs/demo/bag -> demo/bag)."""
    p = Path(bag).resolve()
    if p.suffix in (".mcap", ".db3"):
        p = p.parent
    return f"{p.parent.name}/{p.name}" if p.name in ("bag", "rosbag", "record", "recording") and p.parent.name \
        else p.name


def infer_preset(run: RunData) -> str | None:
    """The simulator's preset, from its declared parameters or its diagnostics in the bag."""
    for p in run.parameters:
        if p.name == "preset" and p.node.rsplit("/", 1)[-1] == "suspension_sim" and isinstance(p.value, str):
            return p.value
    for d in run.diagnostics:
        if d.name.split(":")[0].endswith("suspension_sim") and d.values.get("preset"):
            return d.values["preset"]
    return None


def evaluate(run: RunData, options: Options | None = None, label: str | None = None) -> Analysis:
    """The metrics of a run (module docstring), with the series its figures draw."""
    options = options or Options()
    options.check()
    notes: list[str] = []
    machine = None
    if options.preset is not None:
        machine = load_preset(options.preset)
    else:
        guess = infer_preset(run)
        if guess is not None:
            try:
                machine = load_preset(guess)
                notes.append(f"preset '{guess}' taken from the simulator's parameters in the bag")
            except AnalysisError as exc:
                notes.append(f"the bag names preset '{guess}', which cannot be loaded here ({exc}); give --preset")
    ev = RunContext(run, options, machine, label or default_label(run.bag))
    ev.notes.extend(notes)
    out: dict = {"label": ev.label}
    record.identity(ev, out)
    out["bag"] = record.bag(ev)
    out["window"] = {"start": ev.window[0], "end": ev.window[1]}
    for section in SECTIONS:
        section(ev, out)
    out["notes"] = ev.notes
    out["not_computed"] = ev.not_computed
    return Analysis(label=ev.label, run=run, options=options, machine=machine, window=ev.window,
                    metrics=clean(out), slope_events=ev.slope_events, frf=ev.frf, tip_series=ev.tip_series,
                    latency_series=ev.latency_series, ranges_roll=ev.ranges_roll, notes=ev.notes,
                    not_computed=ev.not_computed)
