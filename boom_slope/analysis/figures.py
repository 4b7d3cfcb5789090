"""The report's figures (matplotlib, Agg), each for one run or two overlaid (`--compare`).

* `timeseries`: field slope, frame and boom roll; roll to ground with the ±band and the controller's
  modes; the actuator with its command, end stops and saturation; its power (or speed);
* `transmissibility`: frame roll -> boom roll (Welch H1) with its coherence, beside the passive
  suspension's θ/φ of the preset;
* `tip_height`: the tips' heights against the target, and the share of time within any error;
* `settling`: the roll to the field after each slope change (the paper's Fig. 11 view);
* `timing`: latency from a range sample to the estimate and the command it caused (the messages' own
  stamps and ages), and the controller's loop period.

Each function draws to `path` and returns it, or returns None when the runs hold nothing to draw.
"""
from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from boom_slope.analysis import (
    passive_suspension as passive,  # θ/φ and transmissibility of a preset's machine
)
from boom_slope.analysis.evaluate import DEG, Analysis
from boom_slope.analysis.sampled import spans

RUN_COLOURS = ("tab:blue", "tab:red")
MODE_COLOURS = {"OFF": "tab:cyan", "HOLD": "tab:red", "MANUAL": "tab:purple"}
MAX_POINTS = 20000  # per line: longer series are drawn through their min/max envelope


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _decimate(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS):
    """Min and max of each of max_points/2 buckets, in time order: peaks survive."""
    if t.size <= max_points:
        return t, y
    buckets = max_points // 2
    edges = np.linspace(0, t.size, buckets + 1).astype(int)
    tt, yy = [], []
    for a, b in itertools.pairwise(edges):
        if b <= a:
            continue
        seg = y[a:b]
        i, j = int(np.nanargmin(seg)) if np.isfinite(seg).any() else 0, int(np.nanargmax(seg)) if np.isfinite(seg).any() else 0
        for k in sorted((i, j)):
            tt.append(t[a + k])
            yy.append(seg[k])
    return np.asarray(tt), np.asarray(yy)


def _line(ax, t, y, **kw):
    t, y = _decimate(np.asarray(t, dtype=float), np.asarray(y, dtype=float))
    return ax.plot(t, y, **kw)


def _save(fig, path: str | Path) -> Path:
    path = Path(path)
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path


def _label(a: Analysis, many: bool) -> str:
    return f" ({a.label})" if many else ""


def _mark_window(ax, a: Analysis, label: bool = False) -> None:
    """Hatch what lies outside the metrics window (the warm-up, and past --end)."""
    first, last = a.run.span
    for lo, hi in ((first, a.window[0]), (a.window[1], last)):
        if hi > lo:
            ax.axvspan(lo, hi, facecolor="0.96", edgecolor="0.82", hatch="//", lw=0, zorder=0,
                       label="outside the metrics window" if label and lo == first else None)


def timeseries(path: str | Path, analyses: list[Analysis]) -> Path | None:
    plt = _plt()
    many = len(analyses) > 1

    def has_angles(a: Analysis) -> bool:
        run = a.run
        return run.has("sim_state") or (run.has("estimate") and bool(np.any(run.series("estimate")["imu_fused"] > 0.5)))

    angles = any(has_angles(a) for a in analyses)  # a machine without a boom IMU has no absolute angle
    fig, axes = plt.subplots(4 if angles else 3, 1, figsize=(13, 10.5 if angles else 8.2), sharex=True,
                             constrained_layout=True)
    if angles:
        ax_ang, ax_rtg, ax_act, ax_pow = axes
    else:
        ax_rtg, ax_act, ax_pow = axes
        ax_ang = ax_rtg
    titles = []
    for n, a in enumerate(analyses):
        run, colour, tag = a.run, RUN_COLOURS[n], _label(a, many)
        ls = "-" if n == 0 else "--"
        m = a.metrics
        titles.append(f"{a.label}: {m['scenario'] or 'machine run'}" + (f" on {m['preset']}" if m["preset"] else ""))
        if n == 0:
            for ax in axes:
                _mark_window(ax, a, label=ax is ax_ang)
        sim = run.series_by_role.get("sim_state") if run.has("sim_state") else None
        est = run.series_by_role.get("estimate") if run.has("estimate") else None
        # angles
        if sim is not None:
            _line(ax_ang, sim.time, sim["field_slope"] * DEG, color="0.25" if n == 0 else "0.5", lw=2.0, ls=ls,
                  label=f"field slope{tag}")
            _line(ax_ang, sim.time, sim["frame_roll"] * DEG, color="tab:orange" if n == 0 else "tab:brown", lw=0.6,
                  alpha=0.7, ls=ls, label=f"frame roll{tag}")
            _line(ax_ang, sim.time, sim["boom_roll"] * DEG, color=colour, lw=1.1, ls=ls, label=f"boom roll{tag}")
        elif est is not None and np.any(est["imu_fused"] > 0.5):
            _line(ax_ang, est.time, est["field_slope"] * DEG, color="0.25", lw=1.5, ls=ls,
                  label=f"field slope (IMU){tag}")
            _line(ax_ang, est.time, est["boom_roll"] * DEG, color=colour, lw=1.0, ls=ls, label=f"boom roll (IMU){tag}")
        if n == 0 and angles:
            for i, ev in enumerate(a.slope_events):
                ax_ang.axvspan(ev["start"], ev["end"], color="gold", alpha=0.25, lw=0,
                               label="slope change" if i == 0 else None)
        # roll to ground
        if sim is not None:
            _line(ax_rtg, sim.time, sim["roll_to_ground"] * DEG, color=colour, lw=0.9, ls=ls,
                  label=f"roll to ground, true{tag}")
        if est is not None and (not many or sim is None):
            ok = est["valid"] > 0.5
            # invalid spans are gaps (NaN breaks the line), not a line drawn across them
            _line(ax_rtg, est.time, np.where(ok, est["roll_to_ground"], np.nan) * DEG,
                  color="k" if sim is not None else colour,
                  lw=0.6, alpha=0.55 if sim is not None else 1.0, ls=ls, label=f"estimate (valid){tag}")
        if sim is None and est is None and a.ranges_roll is not None:
            t_r, roll_r = a.ranges_roll  # unpaired spans are NaN: gaps in the line
            _line(ax_rtg, t_r, roll_r * DEG, color=colour, lw=0.7, ls=ls, label=f"from the two ranges{tag}")
        if n == 0:
            band = a.options.settle_band * DEG
            ax_rtg.axhspan(-band, band, color="tab:green", alpha=0.15, lw=0, label=f"±{band:.2g}°")
        if not many and run.has("status"):
            seen = set()
            for span in a.metrics.get("modes", {}).get("spans", []):
                name = span["mode"]
                ax_rtg.axvspan(span["start"], span["end"], color=MODE_COLOURS.get(name, "0.5"), alpha=0.15, lw=0,
                               label=f"mode {name}" if name not in seen else None)
                seen.add(name)
        # actuator
        act = None
        if sim is not None:
            act = (sim.time, sim["actuator_position"], "actuator (true)")
        elif run.has("actuator_state"):
            s = run.series("actuator_state")
            act = (s.time, s["position"], "actuator (measured)")
        if act is not None:
            _line(ax_act, act[0], act[1], color=colour if many else "tab:green", lw=1.1, ls=ls, label=f"{act[2]}{tag}")
        if run.has("command") and not many:
            c = run.series("command")
            _line(ax_act, c.time, c["position"], color="k", lw=0.6, alpha=0.6, label="command")
        if n == 0 and a.machine is not None:
            lo, hi = a.machine.plant.actuator_range
            ax_act.axhline(lo, color="0.4", ls=":", lw=0.9)
            ax_act.axhline(hi, color="0.4", ls=":", lw=0.9, label="end stops")
        if run.has("status") and not many:
            s = run.series("status")
            sat = (s["saturated_position"] > 0.5) | (s["saturated_velocity"] > 0.5)
            for i, (t0, t1) in enumerate(spans(s.time, sat)):
                ax_act.axvspan(t0, t1, ymin=0.0, ymax=0.07, color="tab:orange", alpha=0.9, lw=0,
                               label="saturated" if i == 0 else None)
        # power or speed
        if sim is not None:
            _line(ax_pow, sim.time, sim["actuator_power"], color=colour if many else "tab:purple", lw=0.8, ls=ls,
                  label=f"actuator power{tag}")
            ax_pow.set_ylabel("power [W]")
        elif act is not None and run.has("actuator_state"):
            s = run.series("actuator_state")
            _line(ax_pow, s.time, s["velocity"], color=colour if many else "tab:purple", lw=0.8, ls=ls,
                  label=f"actuator speed{tag}")
            unit = a.machine.plant.actuator_unit if a.machine else "unit"
            ax_pow.set_ylabel(f"speed [{unit}/s]")
        if not many:
            for p in a.metrics.get("parameter_changes", []):
                for ax in axes:
                    ax.axvline(p["time"], color="tab:purple", ls="--", lw=0.8, alpha=0.8)
                ax_ang.annotate(f"{p['name']} = {p['value']}", (p["time"], 1.0), xycoords=("data", "axes fraction"),
                                xytext=(3, -3), textcoords="offset points", va="top", fontsize=7, color="tab:purple")
    unit = analyses[0].machine.plant.actuator_unit if analyses[0].machine else "unit"
    if angles:
        ax_ang.set_ylabel("angle [°]")
    ax_rtg.set_ylabel("roll to ground [°]")
    ax_act.set_ylabel(f"actuator [{unit}]")
    simulated = all(a.run.has("sim_state") for a in analyses)
    ax_pow.set_xlabel("time [s]" + (" (simulated)" if simulated else ""))
    ax_ang.set_title(" vs ".join(titles), fontsize=10)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:  # beside the panel: never over the data
            ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=8, framealpha=0.9)
    return _save(fig, path)


def transmissibility(path: str | Path, analyses: list[Analysis]) -> Path | None:
    have = [a for a in analyses if a.frf is not None]
    if not have:
        return None
    plt = _plt()
    many = len(analyses) > 1
    fig, (ax_g, ax_c) = plt.subplots(2, 1, figsize=(9, 7), sharex=True, constrained_layout=True,
                                     gridspec_kw={"height_ratios": [3, 1.3]})
    models_drawn = set()
    for n, a in enumerate(analyses):
        if a.frf is None:
            continue
        frf, colour, tag = a.frf, RUN_COLOURS[n], _label(a, many)
        f, g, coh = frf.frequency_hz, np.abs(frf.response), frf.coherence
        ok = coh >= 0.6
        ax_g.plot(f, g, color=colour, lw=1.0, alpha=0.6)
        ax_g.plot(f[ok], g[ok], "o", ms=3, color=colour, label=f"measured |boom roll / frame roll|{tag}")
        ax_g.plot(f[~ok], g[~ok], "o", ms=3, mfc="none", color=colour, alpha=0.6,
                  label=f"coherence < 0.6{tag}" if (~ok).any() else None)
        ax_c.plot(f, coh, color=colour, lw=1.0, label=f"coherence{tag}")
        mc = a.machine
        if mc is not None and mc.linear is not None and mc.name not in models_drawn:
            models_drawn.add(mc.name)
            dense = np.geomspace(f[0], f[-1], 1500)
            first = len(models_drawn) == 1
            ax_g.plot(dense, np.abs(passive.transmissibility(mc, dense)), "--", color="k" if first else "0.4", lw=1.4,
                      label=f"passive {mc.name}, frame rolling about the ground (θ/φ − h s² θ/a_y)")
            ax_g.plot(dense, np.abs(passive.theta_phi(mc, dense)), ":", color="0.35" if first else "0.6", lw=1.1,
                      label=f"passive {mc.name}, frame rolling about its pivot (θ/φ)")
            fn = passive.natural_frequency_hz(mc)
            if fn:
                ax_g.axvline(fn, color="0.5", ls=":", lw=0.9)
                ax_g.annotate(f"f_n {fn:.3g} Hz", (fn, 0.98),
                              xycoords=("data", "axes fraction"), xytext=(3, 0), textcoords="offset points",
                              fontsize=8, color="0.35", va="top")
    ax_g.axhline(1.0, color="0.6", lw=0.8)
    ax_g.set_xscale("log")
    ax_g.set_yscale("log")
    ax_g.set_ylabel("transmissibility |θ/φ| [rad/rad]")
    res = have[0].frf.resolution_hz
    ax_g.set_title("frame roll → boom roll (Welch H1, closed loop as run); "
                   f"resolution {res:.3g} Hz", fontsize=10)
    ax_g.grid(True, which="both", alpha=0.3)
    ax_g.legend(loc="lower left", fontsize=8, framealpha=0.9)
    ax_c.axhline(0.6, color="0.5", ls=":", lw=0.8)
    ax_c.set_ylim(0, 1.05)
    ax_c.set_ylabel("coherence γ²")
    ax_c.set_xlabel("frequency [Hz]")
    ax_c.grid(True, which="both", alpha=0.3)
    if many:
        ax_c.legend(loc="lower left", fontsize=8)
    return _save(fig, path)


def tip_height(path: str | Path, analyses: list[Analysis]) -> Path | None:
    have = [a for a in analyses if "tip_height" in a.metrics]
    if not have:
        return None
    plt = _plt()
    many = len(analyses) > 1
    fig, (ax_t, ax_c) = plt.subplots(1, 2, figsize=(12, 4.8), constrained_layout=True,
                                     gridspec_kw={"width_ratios": [2.2, 1]})
    xmax = 0.0
    for n, a in enumerate(analyses):
        if "tip_height" not in a.metrics:
            continue
        hm = a.metrics["tip_height"]
        if a.tip_series is None:
            continue
        t, h, kind = a.tip_series
        target, colour, tag = hm["target"], RUN_COLOURS[n], _label(a, many)
        if n == 0:
            ax_t.axhspan(target - 0.25, target + 0.25, color="gold", alpha=0.18, lw=0, label="±25 cm")
            ax_t.axhspan(target - 0.10, target + 0.10, color="tab:green", alpha=0.18, lw=0, label="±10 cm")
            ax_t.axhline(target, color="k", lw=0.9, label=f"target {target:.2f} m")
            _mark_window(ax_t, a)
        names = ("left", "right")
        for j in range(2):
            _line(ax_t, t, h[:, j], lw=0.8, ls="-" if j == 0 else "--",
                  color=colour if many else ("tab:blue", "tab:orange")[j], label=f"{names[j]} {kind}{tag}")
        m = (t >= a.window[0]) & (t <= a.window[1])
        err = np.abs(h[m] - target)
        w = np.repeat(np.append(np.diff(t[m]), np.median(np.diff(t[m])))[:, None], 2, axis=1)
        ok = np.isfinite(err)
        order = np.argsort(err[ok])
        cum = np.cumsum(w[ok][order]) / np.sum(w[ok])
        x = np.append(err[ok][order] * 100, 1e9)  # flat at 100 % to the right edge
        ax_c.plot(x, np.append(cum, 1.0) * 100, color=colour, lw=1.4, label=f"both tips{tag}")
        xmax = max(xmax, 1.1 * float(err[ok].max()) * 100, 30.0)
        for limit, key in ((10, "f10"), (25, "f25")):
            ax_c.plot([limit], [hm[key] * 100], "o", color=colour, ms=5)
            ax_c.annotate(f"{hm[key] * 100:.0f} %", (limit, hm[key] * 100), xytext=(4, -10 - 10 * n),
                          textcoords="offset points", fontsize=8, color=colour)
    for limit in (10, 25):
        ax_c.axvline(limit, color="0.5", ls=":", lw=0.9)
    ax_t.set_xlabel("time [s]")
    ax_t.set_ylabel("height above ground [m]")
    ax_t.set_title("boom-tip heights against the target", fontsize=10)
    ax_t.grid(True, alpha=0.3)
    ax_t.legend(loc="upper right", fontsize=7, ncol=3)
    ax_c.set_xlabel("|height error| [cm]")
    ax_c.set_ylabel("share of time within [%]")
    ax_c.set_title("time within a height error (metrics window)", fontsize=10)
    ax_c.set_ylim(0, 102)
    ax_c.set_xlim(0, xmax)
    ax_c.grid(True, alpha=0.3)
    ax_c.legend(loc="lower right", fontsize=8)
    return _save(fig, path)


MAX_SETTLING_PANELS = 9


def settling(path: str | Path, analyses: list[Analysis]) -> Path | None:
    """One panel per slope change (the runs' k-th changes side by side), the error against the time
    since the change ended, as in the paper's Fig. 11."""
    count = max(len(a.slope_events) for a in analyses)
    if count == 0:
        return None
    plt = _plt()
    many = len(analyses) > 1
    panels = min(count, MAX_SETTLING_PANELS)
    cols = min(3, panels)
    rows = -(-panels // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols + 0.8, 3.4 * rows + 0.6), squeeze=False,
                             constrained_layout=True, sharey=True)
    band = analyses[0].options.settle_band * DEG
    for k in range(panels):
        ax = axes[k // cols][k % cols]
        titles = []
        for n, a in enumerate(analyses):
            if k >= len(a.slope_events):
                continue
            sim = a.run.series_by_role.get("sim_state") if a.run.has("sim_state") else None
            if sim is not None:
                t, err = sim.time, sim["roll_to_field"]
            else:
                e = a.run.series("estimate")
                ok = e["valid"] > 0.5
                t, err = e.time[ok], e["roll_to_ground"][ok]
            events = a.slope_events
            ev = events[k]
            nxt = events[k + 1]["start"] if k + 1 < len(events) else t[-1]
            seg = (t >= ev["start"]) & (t <= nxt)
            settle = f"settled in {ev['settling_time']:.1f} s" if ev["settled"] else "not settled"
            ax.plot(t[seg] - ev["end"], err[seg] * DEG, color=RUN_COLOURS[n], lw=1.1, ls="-" if n == 0 else "--",
                    label=f"{a.label}: {settle}" if many else settle)
            titles.append(f"t = {ev['start']:.0f} s, {ev['step'] * DEG:+.1f}°")
        ax.axhspan(-band, band, color="tab:green", alpha=0.15, lw=0)
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.axvline(0.0, color="0.4", lw=0.8)
        ax.set_title(" / ".join(dict.fromkeys(titles)), fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=7)
        if k // cols == rows - 1:
            ax.set_xlabel("time since the change ended [s]")
        if k % cols == 0:
            ax.set_ylabel("roll to the field [°]" if analyses[0].run.has("sim_state") else "roll to ground [°]")
    for k in range(panels, rows * cols):
        axes[k // cols][k % cols].set_visible(False)
    more = f" (the first {panels} of {count})" if count > panels else ""
    fig.suptitle(f"settling after each slope change{more}; green: ±{band:.2g}°", fontsize=10)
    return _save(fig, path)


def timing(path: str | Path, analyses: list[Analysis]) -> Path | None:
    have_lat = [a for a in analyses if a.latency_series]
    have_loop = [a for a in analyses if a.run.has("status")]
    if not have_lat and not have_loop:
        return None
    plt = _plt()
    many = len(analyses) > 1
    fig, (ax_l, ax_p) = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
    # the messages' own stamps and ages (evaluate's latency section), never the recorder's receive times
    hops = (("range_to_estimate", "older range sample's age in the estimate"),
            ("first_command", "range sample → first command on its estimate"),
            ("end_to_end", "estimate age at each step (controller)"))
    delays = {}
    for n, a in enumerate(analyses):
        for key, _ in hops:
            d = np.asarray(a.latency_series.get(key, []), dtype=float) * 1000
            if d.size and np.isfinite(d).any():
                delays[n, key] = d[np.isfinite(d)]
    top = max((float(np.percentile(d, 99.9)) for d in delays.values() if d.size), default=1.0)
    bins = np.linspace(0.0, max(top * 1.25, 1e-3), 90)  # one set of bins: hops comparable at a glance
    for n, a in enumerate(analyses):
        lat = a.metrics.get("latency", {})
        for j, (key, name) in enumerate(hops):
            if (n, key) not in delays:
                continue
            colour = RUN_COLOURS[n] if many else ("0.5", "tab:green", "tab:blue")[j]
            ax_l.hist(delays[n, key], bins=bins, histtype="step", color=colour,
                      lw=1.3 if key == "end_to_end" else 0.9, ls="-" if key == "end_to_end" else ":",
                      label=f"{name}{_label(a, many)}")
        if "end_to_end" in lat:
            e2e = lat["end_to_end"]
            for q, ls in (("p50", "-"), ("p99", "--")):
                ax_l.axvline(e2e[q] * 1000, color=RUN_COLOURS[n], ls=ls, lw=0.9)
                ax_l.annotate(f"{q} {e2e[q] * 1000:.1f} ms", (e2e[q] * 1000, 0.95 - 0.08 * n - (0.04 if q == "p99" else 0)),
                              xycoords=("data", "axes fraction"), xytext=(3, 0), textcoords="offset points",
                              fontsize=8, color=RUN_COLOURS[n])
        if a.run.has("status"):
            p = a.run.series("status")["loop_period"] * 1000
            p = p[np.isfinite(p) & (p > 0)]
            if p.size:
                ax_p.hist(p, bins=80, histtype="step", color=RUN_COLOURS[n], lw=1.2, label=f"loop period{_label(a, many)}")
    ax_l.set_xlabel("from the range sample's stamp, on the nodes' clock [ms]")
    ax_l.set_ylabel("messages")
    ax_l.set_yscale("log")
    ax_l.set_title("latency from a range sample to what it caused", fontsize=10)
    ax_l.grid(True, alpha=0.3)
    if ax_l.get_legend_handles_labels()[0]:
        ax_l.legend(loc="upper right", fontsize=8, bbox_to_anchor=(1.0, 0.85))
    else:
        ax_l.text(0.5, 0.5, "no latency: needs the estimate's ages or the controller's status",
                  transform=ax_l.transAxes, ha="center", fontsize=9, color="0.4")
    ax_p.set_xlabel("controller loop period [ms]")
    ax_p.set_ylabel("steps")
    ax_p.set_yscale("log")
    ax_p.set_title("controller loop period (status.loop_period)", fontsize=10)
    ax_p.grid(True, alpha=0.3)
    if ax_p.get_legend_handles_labels()[0]:
        ax_p.legend(loc="upper right", fontsize=8)
    return _save(fig, path)


FIGURES = (("timeseries", timeseries, "Field slope, boom roll and actuator over time"),
           ("transmissibility", transmissibility, "Transmissibility: frame roll → boom roll"),
           ("tip_height", tip_height, "Boom-tip height"),
           ("settling", settling, "Settling after slope changes"),
           ("timing", timing, "Latency and loop timing"))
