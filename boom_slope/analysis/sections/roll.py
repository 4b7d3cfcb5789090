"""Roll to ground (and to the field, with the simulator's truth) and the roll estimator: its validity,
status and, against the truth, its error."""
from __future__ import annotations

import math

import numpy as np

from boom_slope.analysis import metrics as mx
from boom_slope.analysis.context import RunContext
from boom_slope.analysis.options import DEG
from boom_slope.analysis.sampled import weighted_rms
from boom_slope.core.types import STATUS_NAMES

# the shared vocabulary's table (BoomRoll.status), not numbers copied here
ESTIMATE_STATUS = {code: name.upper().replace(" ", "_") for code, name in STATUS_NAMES.items()}


def roll(ctx: RunContext, out: dict) -> None:
    band = ctx.options.settle_band
    weights = None
    if ctx.sim is not None:
        t, rtg = ctx.sim.time, ctx.sim["roll_to_ground"]
        source = f"simulation truth ({ctx.sim.topic})"
        rtf = ctx.sim["roll_to_field"]
        m = ctx.in_window(t)
        if m.any():
            out["roll_to_field"] = {"rms": mx.rms(t[m], rtf[m]), "max": float(np.max(np.abs(rtf[m]))),
                                    "source": source}
        else:
            ctx.skip("roll_to_field", "no sample in the metrics window")
    elif ctx.est is not None:
        valid = (ctx.est["valid"] > 0.5) & np.isfinite(ctx.est["roll_to_ground"])
        # an invalid span is a gap: a valid sample stands for its own step of the full time axis,
        # never for the span after it (that would fill the gap with the last valid value)
        weights = mx.sample_weights(ctx.est.time)[valid]
        t, rtg = ctx.est.time[valid], ctx.est["roll_to_ground"][valid]
        source = f"roll estimate, valid samples ({ctx.est.topic})"
        ctx.skip("roll_to_field", f"needs the field's slope: {ctx.topic('sim_state')} (simulation) is not "
                                  "in the bag, and the estimate holds no field slope without a boom IMU")
        if not t.size:
            ctx.skip("roll_to_ground", f"every sample of {ctx.est.topic} is invalid")
            return
    elif ctx.ranges is not None:
        pairs = ctx.ranges
        tr, hl, hr, paired, config, source = (pairs.time, pairs.height_left, pairs.height_right, pairs.paired,
                                              pairs.config, pairs.source)
        # a span without a pair is a gap, as an invalid estimate's (see above)
        weights = mx.sample_weights(tr)[paired]
        t = tr[paired]
        rtg = np.arctan2(hl[paired] - hr[paired], config.y_left - config.y_right)
        ctx.ranges_roll = (tr, pairs.roll_to_ground())
        ctx.skip("roll_to_field", f"needs the field's slope: {ctx.topic('sim_state')} (simulation) is not "
                                  "in the bag, and ranges alone see only the ground under the boom")
    else:
        ctx.skip("roll_to_ground", f"needs {ctx.topic('sim_state')} or {ctx.topic('estimate')} (or both "
                                   "sensors' ranges and --preset)")
        ctx.skip("roll_to_field", f"needs {ctx.topic('sim_state')}")
        return
    if weights is None:
        weights = mx.sample_weights(t)
    ctx.roll_series = (t, rtg, weights)
    m = ctx.in_window(t)
    if not m.any():
        ctx.skip("roll_to_ground", "no sample in the metrics window")
        return
    tail = t >= t[-1] - min(5.0, 0.25 * (t[-1] - t[0]))
    settled = mx.settling_time(t, rtg, start=float(t[0]), band=band)
    if not math.isfinite(settled):
        ctx.skip("roll_to_ground.settled_after", f"|roll to ground| is outside ±{band * DEG:.2g}° at the end")
    out["roll_to_ground"] = {
        "rms": weighted_rms(weights[m], rtg[m]), "max": float(np.max(np.abs(rtg[m]))),
        "mean": float(np.mean(rtg[m])),
        "final": float(np.mean(rtg[tail])), "settled_after": float(t[0]) + settled,
        "settling_duration": settled, "band": band,
        "source": source}


def estimator(ctx: RunContext, out: dict) -> None:
    if ctx.est is None:
        ctx.skip("estimator", f"needs {ctx.topic('estimate')}")
        return
    e = ctx.est
    valid = e["valid"] > 0.5
    status = e["status"]
    counts = {name: float(np.mean(status == code)) for code, name in ESTIMATE_STATUS.items()}
    in_w = ctx.in_window(e.time)
    section = {"valid_share": float(np.mean(valid)),
               "valid_share_window": float(np.mean(valid[in_w])) if in_w.any() else math.nan,
               "status_share": counts,
               "imu_fused": bool(np.any(e["imu_fused"] > 0.5))}
    if ctx.sim is not None:
        m = valid & ctx.in_window(e.time) & np.isfinite(e["roll_to_ground"])
        if m.any():
            truth = np.interp(e.time[m], ctx.sim.time, ctx.sim["roll_to_ground"])
            err = e["roll_to_ground"][m] - truth
            section.update(error_rms=mx.rms(e.time[m], err), error_mean=float(np.mean(err)),
                           error_max=float(np.max(np.abs(err))))
    else:
        ctx.skip("estimator.error_rms", "needs the simulator's truth to compare with")
    out["estimator"] = section
