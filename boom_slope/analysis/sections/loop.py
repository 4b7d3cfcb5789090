"""The slope controller's loop: time per mode and why a mode was not the one asked for, the loop period
and its jitter, the sensitivity, the estimate's age."""
from __future__ import annotations

import math

import numpy as np

from boom_slope.analysis import metrics as mx
from boom_slope.analysis.context import RunContext
from boom_slope.analysis.jsonable import json_float
from boom_slope.analysis.sampled import spans, stats
from boom_slope.core.types import MODE_AUTO
from boom_slope.core.types import MODE_NAMES as CONTROL_MODE_NAMES

# the shared vocabulary's table (ControllerStatus.mode), not numbers copied here
MODE_NAMES = dict(CONTROL_MODE_NAMES)


def modes(ctx: RunContext, out: dict) -> None:
    if not ctx.run.has("status"):
        ctx.skip("modes", f"needs {ctx.topic('status')}")
        return
    s = ctx.run.series("status")
    t, mode, requested = s.time, s["mode"].astype(int), s["requested_mode"].astype(int)
    seconds = mx.mode_times(t, mode, MODE_NAMES)
    total = float(np.sum(mx.sample_weights(t)))
    w = mx.sample_weights(t)
    reasons: dict[str, float] = {}
    for k in np.flatnonzero(mode != requested):
        reason = s.labels["reason"][k] or "(no reason given)"
        reasons[reason] = reasons.get(reason, 0.0) + float(w[k])
    out["modes"] = {"seconds": seconds, "share": {k: v / total for k, v in seconds.items()},
                    "transitions": int(np.count_nonzero(np.diff(mode))),
                    "not_as_requested": reasons,
                    "spans": ctx.capped("mode spans", sorted(
                        ({"mode": MODE_NAMES.get(int(code), str(code)), "start": a, "end": b}
                         for code in np.unique(mode) if int(code) != MODE_AUTO for a, b in spans(t, mode == code)),
                        key=lambda x: x["start"])),
                    "design": s.labels["design"][-1] if s.labels.get("design") else None}


def controller(ctx: RunContext, out: dict) -> None:
    if not ctx.run.has("status"):
        ctx.skip("controller", f"needs {ctx.topic('status')}")
        return
    s = ctx.run.series("status")
    period = s["loop_period"]
    period = period[np.isfinite(period) & (period > 0)]
    loop_period = stats(period)
    if period.size:
        loop_period["jitter_std"] = float(np.std(period))
        loop_period["rate_hz"] = 1.0 / loop_period["p50"]
    sens = s["sensitivity"][np.isfinite(s["sensitivity"])]
    if not sens.size:
        sens = np.array([math.nan])
    out["controller"] = {"loop_period": loop_period, "status_interval": stats(np.diff(s.time)),
                         "sensitivity": {"first": json_float(sens[0]), "last": json_float(sens[-1]),
                                         "min": json_float(np.min(sens)), "max": json_float(np.max(sens))},
                         "estimate_age": stats(s["estimate_age"])}
