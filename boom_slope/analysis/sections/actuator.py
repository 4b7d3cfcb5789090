"""The actuator: travel, speed, power and end-stop margin (simulator truth or the driver's measurement),
and the share of time the controller saturated it."""
from __future__ import annotations

import math

import numpy as np

from boom_slope.analysis import metrics as mx
from boom_slope.analysis.context import RunContext


def actuator(ctx: RunContext, out: dict) -> None:
    section: dict = {}
    if ctx.sim is not None:
        t, pos, vel = ctx.sim.time, ctx.sim["actuator_position"], ctx.sim["actuator_velocity"]
        power = ctx.sim["actuator_power"]
        section["source"] = f"simulation truth ({ctx.sim.topic})"
    elif ctx.run.has("actuator_state"):
        a = ctx.run.series("actuator_state")
        ok = np.isfinite(a["position"])
        t, pos, vel, power = a.time[ok], a["position"][ok], a["velocity"][ok], None
        section["source"] = f"{a.topic} (the driver's measurement)"
        ctx.skip("actuator.power_mean", "the power is known only in simulation (sim/state)")
    else:
        ctx.skip("actuator", f"needs {ctx.topic('sim_state')} or {ctx.topic('actuator_state')}")
        t = None
    if t is not None:
        ctx.actuator_series = (t, pos)
        whole = {"travel": float(np.sum(np.abs(np.diff(pos)))) if pos.size > 1 else 0.0,
                 "speed_max": float(np.nanmax(np.abs(vel))) if np.isfinite(vel).any() else math.nan}
        if power is not None:
            whole["power_delivered_max"] = float(np.max(power))
        section["record"] = whole  # over the whole record, as boom-slope simulate counts them
        m = ctx.in_window(t)
        if m.any():
            section.update(mx.actuator_metrics(t[m], pos[m], power=None if power is None else power[m]))
            v = vel[m][np.isfinite(vel[m])]
            section["speed_max"] = float(np.max(np.abs(v))) if v.size else math.nan
            if power is not None:
                section["power_delivered_max"] = float(np.max(power[m]))
            if ctx.machine is not None:
                lo, hi = ctx.machine.plant.actuator_range
                section["end_stop_margin"] = float(min(np.min(pos[m]) - lo, hi - np.max(pos[m])))
                section["stroke"] = [lo, hi]
    if ctx.machine is not None:
        section["unit"] = ctx.machine.plant.actuator_unit
    if ctx.run.has("status"):
        s = ctx.run.series("status")
        m = ctx.in_window(s.time)
        if m.any():
            sp, sv = s["saturated_position"][m] > 0.5, s["saturated_velocity"][m] > 0.5
            section["time_saturated"] = mx.weighted_share(s.time[m], sp | sv)
            section["time_saturated_position"] = mx.weighted_share(s.time[m], sp)
            section["time_saturated_velocity"] = mx.weighted_share(s.time[m], sv)
    else:
        ctx.skip("actuator.time_saturated", f"needs {ctx.topic('status')}")
    if section:
        out["actuator"] = section
