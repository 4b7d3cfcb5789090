"""Figures of a controller design (matplotlib, Agg): root locus, loop Bode plot, the slanted step
with the actuator's limits, and the tractor-roll transmissibility beside the passive suspension's."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from boom_slope.control.analyzer import Analyzer, transmissibility
from boom_slope.control.design import DesignSet
from boom_slope.control.lti import loop_response, sample_plant

COLORS = {"passive": "0.55", "passive_with_dampers": "tab:brown", "paper_lead": "tab:blue", "lqg": "tab:red"}
LABELS = {"passive": "passive", "passive_with_dampers": "passive + dampers", "paper_lead": "paper-style lead",
          "lqg": "LQG"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def root_locus(ds: DesignSet, kind: str, path: Path) -> Path:
    plt = _pyplot()
    design = ds.results[kind].design
    analyzer = Analyzer(design.plant, ds.options)  # with the rate damping inside when designed so
    controller = design.controller()
    gains = np.geomspace(0.05, 8.0, 160)
    limit = 1.6 * analyzer.bandwidth
    fig, ax = plt.subplots(figsize=(7.5, 6.0))
    pts = []
    for g in gains:
        _, ps, _ = analyzer.poles(controller, g)
        ps = ps[np.isfinite(ps.real) & (np.abs(ps) < 3 * limit)]
        pts.append(np.column_stack([np.full(len(ps), g), ps.real, ps.imag]))
    locus = np.vstack(pts)
    sc = ax.scatter(locus[:, 1], locus[:, 2], c=np.log10(locus[:, 0]), s=4, cmap="viridis", vmin=math.log10(gains[0]),
                    vmax=math.log10(gains[-1]))
    cbar = fig.colorbar(sc, ax=ax)
    cbar.set_label("log10 of the loop gain / designed gain")
    _, ps, _ = analyzer.poles(controller)
    keep = np.isfinite(ps.real) & (np.abs(ps) < 3 * limit)
    ax.plot(ps[keep].real, ps[keep].imag, "o", ms=9, mfc="none", mec="k", mew=1.6, label="designed closed loop")
    op = ds.plant.theta_u.poles()
    oz = ds.plant.theta_u.zeros()
    ax.plot(op.real, op.imag, "x", color="tab:red", ms=10, mew=2, label="suspension poles (θ/u)")
    if oz.size:
        inside = np.abs(oz) < limit
        label = "suspension zeros" if np.all(inside) else \
            f"suspension zeros (|s| = {np.max(np.abs(oz)):.2f} rad/s, off the plot)"
        ax.plot(oz.real, oz.imag, "o", color="tab:green", ms=8, mfc="none", mew=2, label=label)
    r = np.linspace(0, 3 * limit, 2)
    for z in (0.4,):
        ang = math.acos(z)
        ax.plot(-r * math.cos(ang), r * math.sin(ang), "--", color="0.6", lw=1)
        ax.plot(-r * math.cos(ang), -r * math.sin(ang), "--", color="0.6", lw=1, label=f"damping {z}")
    ax.axvline(0, color="k", lw=0.8)
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlim(-limit, 0.25 * limit)
    ax.set_ylim(-limit, limit)
    ax.set_aspect("equal")
    ax.set_xlabel("Re s [1/s]")
    ax.set_ylabel("Im s [rad/s]")
    a = ds.results[kind].analysis
    ax.set_title(f"Root locus, {LABELS[kind]} on {ds.plant.name}\n(sampled loop at {ds.plant.loop_rate:g} Hz "
                 f"with {ds.plant.delay_samples} samples of delay; dominant damping {a.dominant_damping:.2f})",
                 fontsize=10)
    ax.legend(loc="lower left", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def bode(ds: DesignSet, path: Path) -> Path:
    plt = _pyplot()
    sampled = sample_plant(ds.plant)
    wp, _ = ds.plant.resonance()
    omega = np.geomspace(wp / 30, math.pi / ds.plant.period * 0.999, 800)
    f = omega / (2 * math.pi)
    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(7.5, 8.5), sharex=True)
    for kind, result in ds.results.items():
        on = sampled if result.design.plant is ds.plant else sample_plant(result.design.plant)
        L = loop_response(result.design.controller(), on, omega)
        m = result.analysis.margins
        c = COLORS[kind]
        a1.semilogx(f, 20 * np.log10(np.abs(L)), color=c, label=f"{LABELS[kind]}: GM {m.gain_margin_db:.1f} dB, "
                    f"PM {m.phase_margin_deg:.0f}°, delay margin {m.delay_margin * 1e3:.0f} ms")
        a2.semilogx(f, np.degrees(np.unwrap(np.angle(L))), color=c)
        a3.semilogx(f, 20 * np.log10(np.abs(1 / (1 + L))), color=c,
                    label=f"{LABELS[kind]}: peak {m.sensitivity_peak_db:.1f} dB")
        if math.isfinite(m.crossover):
            a1.axvline(m.crossover / (2 * math.pi), color=c, ls=":", lw=1)
    a1.axhline(0, color="k", lw=0.8)
    a2.axhline(-180, color="k", lw=0.8)
    a3.axhline(0, color="k", lw=0.8)
    a1.axvline(wp / (2 * math.pi), color="0.5", ls="--", lw=1, label="suspension resonance")
    a1.set_ylabel("|L| [dB]")
    a2.set_ylabel("∠L [deg]")
    a3.set_ylabel("|S| = |1/(1+L)| [dB]")
    a3.set_xlabel("frequency [Hz]")
    a1.set_title(f"Loop gain L = controller × sampled plant × delay, {ds.plant.name}", fontsize=10)
    a1.legend(fontsize=8)
    a3.legend(fontsize=8)
    for a in (a1, a2, a3):
        a.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def slanted_step(ds: DesignSet, path: Path) -> Path:
    plt = _pyplot()
    sc = ds.step or ds.options.scenario
    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(7.5, 8.5), sharex=True)
    for key, resp in ds.measured.items():
        c = COLORS.get(key, "k")
        m = resp.metrics
        settle = f"settles in {m.settling_time:.1f} s" if math.isfinite(m.settling_time) else "never settles"
        a1.plot(resp.t, np.degrees(resp.roll_to_ground), color=c, label=f"{LABELS.get(key, key)}: {settle}")
        a2.plot(resp.t, resp.actuator_position, color=c)
        if resp.power is not None:
            a3.plot(resp.t, resp.power, color=c, label=f"{LABELS.get(key, key)}: peak {m.peak_power:.2g} W"
                    if math.isfinite(m.peak_power) else LABELS.get(key, key))
    tol = math.degrees(sc.tolerance)
    a1.axhspan(-tol, tol, color="tab:green", alpha=0.15, label=f"±{tol:.1f}° of the slope")
    act = ds.plant.actuator
    a2.axhline(act.position_max, color="k", ls=":", lw=1)
    a2.axhline(act.position_min, color="k", ls=":", lw=1)
    if act.max_power is not None:
        a3.axhline(act.max_power, color="k", ls=":", lw=1, label=f"rated {act.max_power:.0f} W")
        a3.axhline(-act.max_power, color="k", ls=":", lw=1)
    a1.set_ylabel("roll to ground [deg]")
    a2.set_ylabel(f"actuator [{act.unit}]")
    a3.set_ylabel("actuator power [W]")
    a3.set_xlabel("time [s]")
    a1.set_title(f"Slanted step: frame and field roll {math.degrees(sc.amplitude):.2f}° over {sc.ramp_time:g} s, "
                 f"{ds.plant.name}\n(measured by the {ds.evaluator or 'linear plant'})", fontsize=10)
    a1.legend(fontsize=8, loc="lower right")
    a3.legend(fontsize=8, loc="upper right")
    for a in (a1, a2, a3):
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def transmissibility_plot(ds: DesignSet, path: Path) -> Path:
    """Tractor-roll transmissibility (the frame rolling about the ground): on a flat field (S θ/φ) and on
    the shaker of the paper's Fig. 10 (the ground rolling with the frame: S θ/φ + T), beside the passive
    suspension's; the band where the passive suspension is to filter shaded."""
    plt = _pyplot()
    plant = ds.plant
    wp, _ = plant.resonance()
    omega = np.geomspace(wp / 20, 0.5 * math.pi / plant.period, 800)
    f = omega / (2 * math.pi)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11.0, 4.8), sharey=True)
    for ax, shaker in ((a1, False), (a2, True)):
        ax.loglog(f, transmissibility(None, plant, omega), color=COLORS["passive"], lw=2, label=LABELS["passive"])
        if plant.theta_phi_with_dampers is not None:
            ax.loglog(f, transmissibility(None, plant, omega, dampers=True), color=COLORS["passive_with_dampers"],
                      label=LABELS["passive_with_dampers"])
        for kind, result in ds.results.items():
            ax.loglog(f, transmissibility(result.design, result.design.plant, omega, ground_follows_frame=shaker),
                      color=COLORS[kind], label=LABELS[kind] + (" (default)" if kind == ds.default else ""))
        ax.axvline(wp / (2 * math.pi), color="0.5", ls="--", lw=1, label="suspension resonance")
        ax.axvspan(ds.options.above_resonance * wp / (2 * math.pi), f[-1], color="0.9", zorder=0,
                   label="left to the passive suspension")
        ax.set_xlabel("frequency [Hz]")
        ax.set_title("flat field: |S θ/φ|" if not shaker else "shaker, ground rolling with the frame: |S θ/φ + T|",
                     fontsize=10)
        ax.grid(alpha=0.3, which="both")
    a1.set_ylabel("|boom roll / tractor frame roll|")
    a2.legend(fontsize=8, loc="lower left")
    fig.suptitle(f"Tractor-roll transmissibility, {plant.name} (frame rolling about the ground)", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def all_plots(ds: DesignSet, directory: str | Path) -> list[Path]:
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    out = [root_locus(ds, kind, directory / f"root_locus_{kind}.png") for kind in ds.results]
    out.append(bode(ds, directory / "bode.png"))
    out.append(slanted_step(ds, directory / "slanted_step.png"))
    if ds.plant.theta_phi is not None:
        out.append(transmissibility_plot(ds, directory / "transmissibility.png"))
    return out
