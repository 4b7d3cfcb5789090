"""The ultrasonic sensors (the outer pair and any inner ones): rate, dropouts (no echo, too close,
invalid) and readings outside their limits."""
from __future__ import annotations

import numpy as np

from boom_slope.analysis import metrics as mx
from boom_slope.analysis.context import RunContext
from boom_slope.analysis.sampled import message_rate


def sensors(ctx: RunContext, out: dict) -> None:
    section: dict = {}
    # the outer pair, then every inner height sensor the bag carries (range_<id>, sensors.inner)
    inner = sorted(role[len("range_"):] for role in ctx.run.series_by_role
                   if role.startswith("range_") and role not in ("range_left", "range_right"))
    for side in ("left", "right", *inner):
        role = f"range_{side}"
        if not ctx.run.has(role):
            ctx.skip(f"sensors.{side}", f"needs {ctx.topic(role)}")
            continue
        r = ctx.run.series(role)
        x = r["range"]
        finite = np.isfinite(x)
        outside = finite & ((x < r["min_range"]) | (x > r["max_range"]))
        section[side] = {"count": len(r), "rate_hz": message_rate(r.time),
                         "dropout_rate": mx.dropout_rate(x),
                         "no_echo": float(np.mean(np.isposinf(x))), "too_close": float(np.mean(np.isneginf(x))),
                         "invalid": float(np.mean(np.isnan(x))), "outside_limits": float(np.mean(outside))}
    if ctx.est is not None:
        section["estimate_valid_share"] = float(np.mean(ctx.est["valid"] > 0.5))
    if section:
        out["sensors"] = section
