"""Boom height: the heights judged (true tips, tips extrapolated from the sensors' heights or from paired
ranges, or the sensors themselves), their error against the target, and tip strikes."""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from boom_slope.analysis import metrics as mx
from boom_slope.analysis.context import RunContext
from boom_slope.analysis.passive_suspension import rest_heights

if TYPE_CHECKING:
    from boom_slope.estimation.roll import RollEstimatorConfig


def tips_over_ground_line(config: RollEstimatorConfig, height_left: np.ndarray,
                          height_right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The estimator's own extrapolation to the tips (estimation.roll.tip_heights), on whole series."""
    from boom_slope.estimation.roll import tip_heights

    # tip_heights is annotated for one pair of floats; its arithmetic is numpy's and broadcasts
    return tip_heights(config, height_left, height_right)  # type: ignore[arg-type,return-value]


def judged_heights(ctx: RunContext):
    """(t, heights n×2, source, kind) for the height metrics, or None with the reason skipped."""
    if ctx.sim is not None:
        h = np.column_stack([ctx.sim["tip_height_left"], ctx.sim["tip_height_right"]])
        return ctx.sim.time, h, f"true tip heights ({ctx.sim.topic})", "tip"
    if ctx.est is None and ctx.ranges is not None:
        pairs = ctx.ranges
        tr, hl, hr, paired, config, source = (pairs.time, pairs.height_left, pairs.height_right, pairs.paired,
                                              pairs.config, pairs.source)
        left, right = tips_over_ground_line(config, hl, hr)
        # the full time axis, NaN where unpaired: a gap, not the last pair held over it
        tips = np.where(paired[:, None], np.column_stack([left, right]), math.nan)
        return tr, tips, "tip heights over the ground line through " + source, "tip"
    if ctx.est is None:
        ctx.skip("tip_height", f"needs {ctx.topic('sim_state')} or {ctx.topic('estimate')} (or both sensors' "
                               "ranges and --preset)")
        return None
    e = ctx.est
    hl, hr = e["height_left"], e["height_right"]
    ok = (e["valid"] > 0.5) & np.isfinite(hl) & np.isfinite(hr)
    if not ok.any():
        ctx.skip("tip_height", f"no valid heights in {e.topic}")
        return None
    # the full time axis, NaN where invalid: an invalid span is a gap, not the last valid height held
    t, hl, hr = e.time, np.where(ok, hl, math.nan), np.where(ok, hr, math.nan)
    config = ctx.estimator_config()
    if config is None:
        if ctx.machine is None:
            ctx.notes.append("no preset: the boom height is judged at the two sensors, not at the tips")
        return t, np.column_stack([hl, hr]), f"sensor heights from {e.topic} (no preset: tips unknown)", "sensor"
    left, right = tips_over_ground_line(config, hl, hr)
    return t, np.column_stack([left, right]), (f"tip heights extrapolated from {e.topic}'s sensor heights (ground assumed plane "
                     "between the sensors; a crop's top is the ground the sensors see)"), "tip"


def tip_height(ctx: RunContext, out: dict) -> None:
    got = judged_heights(ctx)
    if got is None:
        return
    t, h, source, kind = got
    ctx.tip_series = (t, h, kind)
    m = ctx.in_window(t)
    if not m.any():
        ctx.skip("tip_height", "no sample in the metrics window")
        return
    t, h = t[m], h[m]
    if not np.isfinite(h).any():
        ctx.skip("tip_height", "no valid height in the metrics window")
        return
    if ctx.options.target_height is not None:
        target, target_source = float(ctx.options.target_height), "given"
    elif ctx.machine is not None:
        tips, sensors = rest_heights(ctx.machine)
        target = tips if kind == "tip" else sensors
        target_source = f"preset {ctx.machine.name}: rest height above level ground"
    else:
        target = float(np.median(h[np.isfinite(h)]))
        target_source = "median of the heights (no preset and no target height given)"
        ctx.notes.append(f"tip-height target is the median height, {target:.3f} m: give --target-height or "
                         "--preset to judge against the intended height")
    hm = mx.height_metrics(t, h, target)
    out["tip_height"] = {**hm.to_dict(), "target": target, "target_source": target_source,
                         "source": source, "at": kind}


def tip_strikes(ctx: RunContext, out: dict) -> None:
    """Tips at or below the ground: from the simulator's true tip heights only (a real machine's
    estimate cannot see a tip in the soil)."""
    if ctx.sim is None:
        ctx.skip("tip_strikes", f"needs {ctx.topic('sim_state')} (the true tip heights)")
        return
    t = ctx.sim.time
    m = ctx.in_window(t)
    if not m.any():
        ctx.skip("tip_strikes", "no sample in the metrics window")
        return
    out["tip_strikes"] = mx.tip_strikes(t[m], ctx.sim["tip_height_left"][m],
                                        ctx.sim["tip_height_right"][m]).to_dict()
