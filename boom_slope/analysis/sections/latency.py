"""Latency range sample -> estimate -> command from the messages' own stamps and ages, and apart from it
the recorder's lag behind the stamps."""
from __future__ import annotations

import math

import numpy as np

from boom_slope.analysis.context import RunContext
from boom_slope.analysis.rundata import SIM_TIME_LIMIT
from boom_slope.analysis.sampled import stats
from boom_slope.core.types import MODE_AUTO, MODE_MANUAL

RUNNING_MODES = (MODE_AUTO, MODE_MANUAL)  # the loop commands on the estimate
STAMP_MATCH = 1e-4  # s: two stamps this close are the same sample's (float seconds of an epoch: ~0.2 µs apart)
CLOCK_LATENCY_MAX = 5.0  # s: a stamp-to-receive delay above this is a recorder on another clock


def latency(ctx: RunContext, out: dict) -> None:
    """Range sample → estimate → command from the messages' own stamps and ages, on the nodes'
    clock. The estimate carries its newest range sample's stamp and each side's age at it; the
    controller's status, the age of the estimate it stepped on. The recorder's receive times
    never enter (how far the recorder lagged is `recorder_lag`)."""
    section: dict = {}
    older = None  # per estimate: the older side's sample age at the estimate's stamp
    if ctx.est is not None:
        e = ctx.est
        ages = np.column_stack([e["age_left"], e["age_right"]])
        ok = (e["valid"] > 0.5) & np.all(np.isfinite(ages), axis=1)
        if ok.any():
            older = np.where(ok, np.max(ages, axis=1), math.nan)
            section["range_to_estimate"] = stats(older[ok])
            ctx.latency_series["range_to_estimate"] = older[ok]
        else:
            ctx.skip("latency.range_to_estimate", f"no valid estimate on {e.topic} with finite age_left/age_right")
    else:
        ctx.skip("latency.range_to_estimate", f"needs {ctx.topic('estimate')}")
    if not ctx.run.has("status"):
        ctx.skip("latency.end_to_end", f"needs {ctx.topic('status')}: a command carries its estimate's stamp, "
                                       "not the time it was sent; the controller's status has the estimate's age "
                                       "(estimate_age) at each step")
    else:
        s = ctx.run.series("status")
        age_all = s["estimate_age"]
        running = np.isin(s["mode"].astype(int), RUNNING_MODES) & np.isfinite(age_all)
        if not running.any():
            ctx.skip("latency.end_to_end", f"the loop never ran (AUTO or MANUAL in {s.topic}): no command "
                                           "answered an estimate")
        else:
            age = age_all[running]
            used = s.stamp[running] - age  # the stamp of the estimate each step used
            # the first step on each estimate (steps in time order; a new stamp starts a new estimate)
            first = np.concatenate([[True], np.abs(np.diff(used)) > STAMP_MATCH])
            section["end_to_end"] = stats(age)
            section["first_command"] = stats(age[first])
            ctx.latency_series["end_to_end"] = age
            ctx.latency_series["first_command"] = age[first]
            if older is not None:
                order = np.argsort(ctx.est.stamp, kind="stable")
                stamps, older_sorted = ctx.est.stamp[order], older[order]
                i = np.clip(np.searchsorted(stamps, used), 1, max(stamps.size - 1, 1)) if stamps.size > 1 \
                    else np.zeros(used.size, dtype=int)
                j = np.where(np.abs(stamps[i] - used) <= np.abs(stamps[i - 1] - used), i, i - 1)
                matched = np.abs(stamps[j] - used) <= STAMP_MATCH
                oldest = age + np.where(matched, older_sorted[j], math.nan)
                if np.isfinite(oldest).any():
                    section["oldest_sample_to_command"] = stats(oldest)
                    section["oldest_sample_to_command"]["matched_share"] = float(np.mean(np.isfinite(oldest)))
                else:
                    ctx.skip("latency.oldest_sample_to_command",
                             f"no step's estimate (status stamp − estimate_age) is among {ctx.est.topic}'s stamps")
    if ctx.run.has("command") and any(ctx.run.has(r) for r in ("range_left", "range_right")):
        ranges = np.sort(np.concatenate([ctx.run.series(r).stamp for r in ("range_left", "range_right")
                                         if ctx.run.has(r)]))
        command = ctx.run.series("command")
        cmd = command.stamp
        if command.placed_by_receive:
            ctx.skip("latency.commands_traced_to_a_range_sample",
                     f"{command.topic}'s stamps are unset or on another clock: not the range samples' stamps")
        elif ranges.size > 1:
            i = np.clip(np.searchsorted(ranges, cmd), 1, ranges.size - 1)
            near = np.minimum(np.abs(ranges[i] - cmd), np.abs(ranges[i - 1] - cmd))
        else:
            near = np.abs(ranges[0] - cmd)
        matched_share = None if command.placed_by_receive else float(np.mean(near <= STAMP_MATCH))
        if matched_share is not None:
            section["commands_traced_to_a_range_sample"] = matched_share
        if matched_share is not None and matched_share < 0.9:
            ctx.notes.append(f"only {100 * matched_share:.0f} % of the commands carry the stamp of a range sample: "
                             "they cannot be traced to the sample they answer")
    if section:
        section["clock"] = ("the nodes' own: range_to_estimate is the older side's sample age at the estimate's "
                            "stamp (age_left/age_right; the newer sample's is 0), end_to_end the controller's "
                            "estimate_age at each step in AUTO/MANUAL (from the newest range sample to the step's "
                            "command), first_command the same at the first step on each estimate, "
                            "oldest_sample_to_command the two added; with command_on_estimate the command left "
                            "on the estimate's arrival, before the step reported it: these are upper bounds. "
                            "Never the recorder's receive times")
        out["latency"] = section
    recorder_lag(ctx, out)


def recorder_lag(ctx: RunContext, out: dict) -> None:
    """How far behind the stamps the recorder received each topic: the recorder's lag (its
    backlog on a busy machine), not the loop's latency."""
    section: dict = {}
    for role in ("range_left", "range_right", "estimate", "command", "status", "sim_state"):
        if not ctx.run.has(role):
            continue
        s = ctx.run.series(role)
        delay = s.receive - s.stamp
        med = float(np.median(delay))
        if s.placed_by_receive or not (-1e-3 <= med <= CLOCK_LATENCY_MAX) or np.all(s.stamp == 0):
            sim_stamps = bool(np.all(s.stamp < SIM_TIME_LIMIT))
            sim_receive = bool(np.all(s.receive < SIM_TIME_LIMIT))
            advice = ("record on the nodes' clock (boom-slope record --use-sim-time with the simulator)"
                      if sim_stamps and not sim_receive else
                      "both are on simulated time: the recorder fell that far behind, or the stamps are not "
                      "the nodes' own" if sim_stamps else "record on the machine's clock")
            ctx.skip(f"recorder_lag.{role}", f"{s.topic}: its stamps and the recorder's receive times are on "
                                             f"different clocks (median receive − stamp {med:.6g} s); {advice}")
            continue
        section[role] = stats(delay)
    if section:
        section["clock"] = "the recorder's receive time minus each message's stamp: the recorder's lag, not the loop's"
        out["recorder_lag"] = section
