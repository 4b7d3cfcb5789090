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
        for sid, figures in fit_shares(ctx.est).items():
            section.setdefault(sid, {}).update(figures)
    if section:
        out["sensors"] = section


def fit_shares(est) -> dict[str, dict[str, float]]:
    """With more than two height sensors, each one's share of the valid estimates whose ground fit it
    entered (`in_fit_share`) and the longest time it stayed out of the fit while the estimate went on
    (`longest_out_of_fit_s`: a dead driver, a stalled sensor, an outlier); {} with two sensors or a
    bag recorded before the estimate said (BoomRoll.sensor_used)."""
    texts = est.labels.get("sensor_used")
    if not texts:
        return {}
    valid = np.asarray(est["valid"]) > 0.5
    time = np.asarray(est.time, float)
    rows = [dict(item.split("=", 1) for item in text.split()) for text in texts]
    ids = list(dict.fromkeys(sid for row in rows for sid in row))
    if len(ids) <= 2 or not valid.any():
        return {}
    out = {}
    for sid in ids:
        used = np.array([row.get(sid) == "1" for row in rows])
        out_of_fit = valid & ~used
        longest, start = 0.0, None
        for k in np.flatnonzero(valid):  # the valid estimates in order: a stretch ends at the next one using it
            if out_of_fit[k] and start is None:
                start = time[k]
            elif not out_of_fit[k] and start is not None:
                longest, start = max(longest, time[k] - start), None
        if start is not None:
            longest = max(longest, time[np.flatnonzero(valid)[-1]] - start)
        out[sid] = {"in_fit_share": float(np.mean(used[valid])), "longest_out_of_fit_s": float(longest)}
    return out
