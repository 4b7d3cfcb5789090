"""Slope changes and the settling after each: the field's slope from the simulator's truth or a fused
boom IMU, the time until the roll stays in the band, the overshoot."""
from __future__ import annotations

import math

import numpy as np

from boom_slope.analysis import metrics as mx
from boom_slope.analysis.context import RunContext
from boom_slope.analysis.options import DEG
from boom_slope.analysis.sampled import moving_average

SETTLE_HOLD = 1.0  # s the roll must stay in the band before the next slope change to count as settled
MIN_SLOPE_STEP = math.radians(1.0)
IMU_SLOPE_RATE = math.radians(0.1)  # rad/s: a measured slope that moves slower than this is holding


def slope_changes(ctx: RunContext, out: dict) -> None:
    band = ctx.options.settle_band
    if ctx.sim is not None:
        t, slope, err = ctx.sim.time, ctx.sim["field_slope"], ctx.sim["roll_to_field"]
        source = f"field slope and roll to the field from {ctx.sim.topic}"
        events = mx.slope_changes(t, slope, MIN_SLOPE_STEP)
    elif ctx.est is not None and np.any(ctx.est["imu_fused"] > 0.5):
        e = ctx.est
        ok = (e["valid"] > 0.5) & np.isfinite(e["field_slope"]) & np.isfinite(e["roll_to_ground"])
        t, slope, err = e.time[ok], moving_average(e.time[ok], e["field_slope"][ok], 2.0), e["roll_to_ground"][ok]
        source = f"field slope (boom IMU, smoothed over 2 s) and roll to ground from {e.topic}"
        events = mx.slope_changes(t, slope, MIN_SLOPE_STEP, min_rate=IMU_SLOPE_RATE)
    else:
        ctx.skip("settling", f"needs the field's slope: {ctx.topic('sim_state')} or a boom IMU fused in "
                             f"{ctx.topic('estimate')}")
        return
    items = []
    for k, (t0, t1) in enumerate(events):
        nxt = events[k + 1][0] if k + 1 < len(events) else float(t[-1]) + 1e-9
        seg = (t >= t0) & (t < nxt)
        ts, es = t[seg], err[seg]
        step = float(np.interp(t1, t, slope) - np.interp(t0, t, slope))
        settle = mx.settling_time(ts, es, start=t1, band=band, hold=SETTLE_HOLD)
        items.append({"start": t0, "end": t1, "step": step, "settling_time": settle,
                      "overshoot": mx.overshoot(ts, es, start=t1, step=step),
                      "peak_error": float(np.max(np.abs(es))) if es.size else math.nan,
                      "settled": math.isfinite(settle)})
    ctx.slope_events = items
    settled = [i["settling_time"] for i in items if i["settled"]]
    out["slope_changes"] = items
    out["settling"] = {"count": len(items), "settled": len(settled),
                       "median": float(np.median(settled)) if settled else math.nan,
                       "max": float(np.max(settled)) if settled else math.nan,
                       "overshoot_max": max((i["overshoot"] for i in items), default=math.nan),
                       "band": band, "source": source}
    if not items:
        ctx.skip("settling", f"no slope change of {MIN_SLOPE_STEP * DEG:.0f}° or more in the record")
    elif len(settled) < len(items):
        ctx.notes.append(f"{len(items) - len(settled)} of {len(items)} slope changes never settled within "
                         f"±{band * DEG:.2g}° before the next one (or the end)")
