"""The record itself: which run it is, the bag's topics (counts, rates, gaps), the parameters declared and
changed, and the metrics window split at each change (live tuning: before and after)."""
from __future__ import annotations

import itertools

import numpy as np

from boom_slope.analysis import metrics as mx
from boom_slope.analysis.context import RunContext
from boom_slope.analysis.jsonable import json_float
from boom_slope.analysis.sampled import message_rate, weighted_rms


def identity(ctx: RunContext, out: dict) -> None:
    scenario = None
    if ctx.sim is not None and ctx.sim.labels.get("scenario"):
        scenario = ctx.sim.labels["scenario"][0]
    out["scenario"] = scenario
    out["source"] = "simulation" if ctx.sim is not None else "machine"
    out["preset"] = ctx.machine.name if ctx.machine is not None else None


def bag(ctx: RunContext) -> dict:
    run = ctx.run
    topics = {}
    for role, series in run.series_by_role.items():
        t = series.time
        dt = np.diff(t) if t.size > 1 else np.array([])
        gap_i = int(np.argmax(dt)) if dt.size else 0
        topics[series.topic] = {
            "role": role, "type": series.msgtype, "count": len(series),
            "rate_hz": message_rate(t), "repeated_times": int(np.count_nonzero(dt == 0)),
            "first": json_float(t[0]), "last": json_float(t[-1]),
            "longest_gap": json_float(dt[gap_i]) if dt.size else None,
            "longest_gap_at": json_float(t[gap_i]) if dt.size else None,
            "placed_by_receive_time": series.placed_by_receive,
        }
    for role, key in (("parameter_events", "parameter_events"), ("diagnostics", "diagnostics")):
        topic = ctx.topic(role)
        if topic in run.topics and role not in run.missing:
            topics[topic] = {"role": key, "type": run.topics[topic][0], "count": run.topics[topic][1]}
    expected_missing = sorted(t for r, t in run.missing.items() if r != "sim_state")
    other = {name: {"type": typ, "count": count} for name, (typ, count) in run.topics.items()
             if name not in topics}
    if expected_missing:
        ctx.notes.append("topics missing from the bag: " + ", ".join(expected_missing))
    return {"path": str(run.bag), "storage": run.storage, "recovered": run.recovered,
            "time_base": run.time_base, "origin": run.origin,
            "record": list(ctx.record), "duration": ctx.record[1] - ctx.record[0],
            "topics": topics, "other_topics": other, "missing_topics": expected_missing,
            "ground_truth": ctx.sim is not None}


def parameters(ctx: RunContext, out: dict) -> None:
    run = ctx.run
    if "parameter_events" in run.missing and not run.parameters:
        ctx.skip("parameter_changes", f"{ctx.topic('parameter_events')} is not in the bag")
    declared: dict[str, dict] = {}
    changes = []
    for p in run.parameters:
        if p.kind == "declared":
            declared.setdefault(p.node, {})[p.name] = p.value
        else:
            changes.append({"time": p.time, "node": p.node, "name": p.name, "value": p.value, "kind": p.kind})
    out["parameter_changes"] = changes
    out["parameters_declared"] = declared


def segments(ctx: RunContext, out: dict) -> None:
    """The metrics window split at each parameter change: what the loop did before and after."""
    w0, w1 = ctx.window
    changes = out.get("parameter_changes", [])
    edges = sorted({c["time"] for c in changes if w0 < c["time"] < w1})
    if not edges:
        return
    status = ctx.run.series("status") if ctx.run.has("status") else None
    items = []
    for a, b in itertools.pairwise([w0, *edges, w1]):
        seg: dict = {"start": a, "end": b,
                     "changes": [f"{c['node']}: {c['name']} = {c['value']}" for c in changes if c["time"] == a]}
        if ctx.roll_series is not None:
            t, r, w = ctx.roll_series
            m = (t >= a) & (t < b)
            if m.sum() > 1:
                seg["roll_to_ground_rms"] = weighted_rms(w[m], r[m])
                seg["roll_to_ground_max"] = float(np.max(np.abs(r[m])))
        if ctx.tip_series is not None and "tip_height" in out:
            t, h, _ = ctx.tip_series
            m = (t >= a) & (t < b)
            if m.sum() > 1:
                seg["tip_f10"] = mx.height_metrics(t[m], h[m], out["tip_height"]["target"]).f10
        if ctx.actuator_series is not None:
            t, u = ctx.actuator_series
            m = (t >= a) & (t < b)
            if m.sum() > 1:
                seg["actuator_travel_per_s"] = float(np.sum(np.abs(np.diff(u[m]))) / (t[m][-1] - t[m][0]))
        if status is not None:
            m = (status.time >= a) & (status.time < b)
            if m.any():
                sat = (status["saturated_position"][m] > 0.5) | (status["saturated_velocity"][m] > 0.5)
                seg["time_saturated"] = mx.weighted_share(status.time[m], sat)
                # the value that held over the segment: its median (the status that reports a
                # change can reach the bag a step before the parameter event does)
                seg["sensitivity"] = float(np.median(status["sensitivity"][m]))
        items.append(seg)
    out["segments"] = items
