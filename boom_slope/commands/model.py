"""Model a machine's suspension: the linear model about rest, from the exact mechanism.

Prints θ/u (u: the actuator coordinate, pulley angle in rad or cylinder length in m) and θ/φ
(φ: the tractor frame's roll) as transfer functions, their poles and zeros, the natural and
anti-resonance frequencies (Hz and rad/s), the damping ratio and the DC gains. PRESET is a preset
name (see `boom-slope info`) or the path of your own parameter file in the same format.

`--slopes` adds what following a cross-slope β takes, on the nonlinear model: the frame rolls with
the ground (φ = β), the actuator position that rests the boom parallel to it (θ = β), the stroke
and the boom roll the end stops still leave each way, the local gain and the actuator's static
load, for β = 0, ±2.5°, ±5°, ... and the steepest slopes the machine follows
(`boom_slope.models.slopes`). `--slopes-plot FILE.png` draws the static maps u -> θ_eq on sloped
frames and the actuator position against the slope.

  boom-slope model paper_pendulum --bode fig4.png
  boom-slope model my_machine.yaml --json
  boom-slope model curved_profile_example --slopes --slopes-plot slopes.png
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from boom_slope.commands import CommandError
from boom_slope.files import replacing

NAME = "model"
HELP = "suspension -> transfer functions, poles, zeros, resonance, Bode plot"
ORDER = 10


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("preset", metavar="PRESET", help="preset name or parameter file (.yaml)")
    parser.add_argument("--json", action="store_true", help="print the model as JSON")
    parser.add_argument("--bode", metavar="FILE.png", type=Path, help="draw the Bode plots of θ/u and θ/φ")
    parser.add_argument("--slopes", action="store_true",
                        help="the actuator position each cross-slope needs and the margins to the end stops")
    parser.add_argument("--slopes-plot", metavar="FILE.png", type=Path,
                        help="draw the static maps on sloped frames and the actuator position per slope")
    parser.add_argument("--roll-margin", metavar="DEG", type=float, default=2.0,
                        help="boom roll the end stops must leave each way on a followable slope (default 2)")


def _fmt_hz(w):
    return "none" if w is None else f"{w / (2 * math.pi):.4g} Hz ({w:.4g} rad/s)"


def _roots(values) -> str:
    if len(values) == 0:
        return "none"
    return ", ".join(f"{v.real + 0.0:.4g}{v.imag + 0.0:+.4g}j" for v in values)


def report(susp, lin) -> str:
    u_unit = lin.actuator_unit
    lines = [
        f"machine            {susp.name} ({susp.kind} suspension)",
        f"actuator           {lin.actuator} [{u_unit}], rest {lin.rest_u:.6g} {u_unit}, "
        f"range {susp.actuator_range[0]:.6g} .. {susp.actuator_range[1]:.6g} {u_unit}",
        f"rest roll          {lin.rest_theta:.3g} rad, actuator load {lin.static_force:.4g} {lin.force_unit}",
        f"θ/u                {lin.describe_tf(lin.num_u)}   [rad/{u_unit}]",
        f"θ/φ                {lin.describe_tf(lin.num_phi)}   [rad/rad]",
        f"poles              {_roots(lin.poles)}",
        f"zeros (θ/u)        {_roots(lin.zeros)}",
        f"natural frequency  {_fmt_hz(lin.natural_frequency)}",
        f"damping ratio      {lin.damping_ratio:.4g}",
        f"anti-resonance     {_fmt_hz(lin.anti_resonance)}",
        f"DC gain θ/u        {lin.dc_gain:.6g} rad/{u_unit}",
        f"DC gain θ/φ        {lin.dc_gain_phi:.6g}",
        f"structure          {lin.structure}",
    ]
    return "\n".join(lines)


def bode_figure(susp, lin):
    """Magnitude and phase of θ/u (left) and θ/φ (right) against frequency in Hz."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    marks = [w for w in (lin.natural_frequency, lin.anti_resonance) if w]
    lo = min(marks) / 30.0
    hi = max(marks) * 30.0
    w = np.logspace(math.log10(lo), math.log10(hi), 800)
    s = 1j * w
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True, constrained_layout=True)
    for col, (num, title, unit) in enumerate((
            (lin.num_u, f"θ/u (u: {lin.actuator.replace('_', ' ')})", f"rad/{lin.actuator_unit}"),
            (lin.num_phi, "θ/φ (φ: frame roll)", "rad/rad"))):
        ax_m, ax_p = axes[0, col], axes[1, col]
        if not any(num):
            ax_m.set_title(title)
            for ax in (ax_m, ax_p):
                ax.text(0.5, 0.5, "identically zero: frame roll does not reach the boom\n"
                        "(pivot at the frame's reference point, no joint damping)",
                        ha="center", va="center", transform=ax.transAxes)
                ax.set_xscale("log")
                ax.set_yticks([])
            ax_p.set_xlabel("frequency [Hz]")
            continue
        h = np.polyval(num, s) / np.polyval(lin.den, s)
        mag = 20.0 * np.log10(np.maximum(np.abs(h), 1e-300))
        phase = np.degrees(np.unwrap(np.angle(h)))
        ax_m.semilogx(w / (2 * math.pi), mag, color="C0")
        ax_p.semilogx(w / (2 * math.pi), phase, color="C0")
        ax_m.set_title(title)
        ax_m.set_ylabel(f"magnitude [dB re 1 {unit}]")
        ax_p.set_ylabel("phase [deg]")
        ax_p.set_xlabel("frequency [Hz]")
        finite = mag[np.isfinite(mag) & (mag > -250)]
        if finite.size:
            ax_m.set_ylim(max(finite.min(), finite.max() - 120) - 5, finite.max() + 10)
        for ax in (ax_m, ax_p):
            ax.grid(True, which="both", alpha=0.3)
            ax.axvline(lin.natural_frequency / (2 * math.pi), color="C3", ls="--", lw=1)
            if lin.anti_resonance and col == 0:
                ax.axvline(lin.anti_resonance / (2 * math.pi), color="C2", ls=":", lw=1.2)
    handles = [plt.Line2D([], [], color="C3", ls="--", label=f"resonance {_fmt_hz(lin.natural_frequency)}")]
    if lin.anti_resonance:
        handles.append(plt.Line2D([], [], color="C2", ls=":", label=f"anti-resonance {_fmt_hz(lin.anti_resonance)}"))
    axes[0, 0].legend(handles=handles, loc="lower left", fontsize=8)
    fig.suptitle(f"{susp.name}: {susp.kind} suspension, ζ = {lin.damping_ratio:.3g}, "
                 f"DC gain θ/u = {lin.dc_gain:.4g} rad/{lin.actuator_unit}")
    return fig


def _deg(x, signed=False) -> str:
    if x is None:
        return "-"
    return f"{math.degrees(x) + 0.0:+.2f}" if signed else f"{math.degrees(x) + 0.0:.2f}"


def _follows(cap) -> str:
    if cap.slope_max - cap.slope_min <= 0.0:
        return "follows no cross-slope"
    return (f"follows cross-slopes from {math.degrees(cap.slope_min) + 0.0:+.2f} to "
            f"{math.degrees(cap.slope_max) + 0.0:+.2f} deg")


def slopes_report(susp, cap) -> str:
    """The slope table: one line per slope of `cap.points`."""
    from boom_slope.models.slopes import why_not_followable

    u_unit, f_unit = cap.unit, cap.force_unit
    lo, hi = susp.actuator_range
    lines = [
        f"slope following    {_follows(cap)} (the frame rolls with the ground, the boom rests parallel to it)",
        f"                   each way the end stops ({lo:.6g}, {hi:.6g} {u_unit}) leave at least "
        f"{math.degrees(cap.roll_margin):.3g} deg of boom roll, and the static load is at most "
        f"{cap.load_limit:.0%} of the stall force {cap.stall_force:.5g} {f_unit}",
        *((f"                   at 0 deg: {cap.limit_max}",) if cap.slope_max - cap.slope_min <= 0.0 else
          (f"                   beyond {_deg(cap.slope_max, True)} deg: {cap.limit_max}",
           f"                   beyond {_deg(cap.slope_min, True)} deg: {cap.limit_min}")),
        "                   (slope > 0: the ground rises to the left; roll > 0: left tip up)",
        "",
        "   slope  actuator   to u_min   to u_max   roll to u_min / u_max      gain      load",
        f"   [deg]  {'[' + u_unit + ']':>8}  {'[' + u_unit + ']':>9}  {'[' + u_unit + ']':>9}  {'[deg]':>22}  "
        f"{'[rad/' + u_unit + ']':>8}  {'[' + f_unit + ']':>8}",
    ]
    for p in cap.points:
        why = why_not_followable(p, cap.roll_margin, cap.load_limit, cap.stall_force)
        status = "ok" if why is None else why[0]
        if p.u is None:
            lines.append(f"  {math.degrees(p.slope):+6.1f}  {'-':>8}  {'-':>9}  {'-':>9}  {'-':>22}  {'-':>8}  "
                         f"{'-':>8}  {status}")
            continue
        roll = f"{_deg(p.roll_to_min, True)} / {_deg(p.roll_to_max, True)}"
        load = 0.0 if abs(p.load) < 1e-9 * cap.stall_force else p.load  # rounding noise of a load-free actuator
        lines.append(f"  {math.degrees(p.slope):+6.1f}  {p.u:8.4f}  {p.to_min:9.4f}  {p.to_max:9.4f}  {roll:>22}  "
                     f"{p.gain:8.4g}  {load:8.4g}  {status}")
    return "\n".join(lines)


def slopes_figure(susp, cap):
    """Left: the static maps u -> θ_eq on frames rolled by β, the slope-following positions marked.
    Right: the actuator position each slope needs, the stroke and the followable range."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from boom_slope.models.slopes import slope_point, static_map

    lin = susp.linearize()
    lo, hi = susp.actuator_range
    unit = cap.unit
    fig, (ax_map, ax_u) = plt.subplots(1, 2, figsize=(12, 5.2), constrained_layout=True)
    reach = max(abs(cap.slope_min), abs(cap.slope_max), math.radians(15.0))
    step = math.radians(5.0)
    k = max(1, math.ceil(reach / step))
    slopes = [i * step for i in range(-k, k + 1)]
    cmap = plt.get_cmap("coolwarm")
    for i, beta in enumerate(slopes):
        point = slope_point(susp, beta)
        smap = static_map(susp, beta)
        pairs = [(u, t) for u, t in zip(smap.u, smap.theta) if t is not None]
        colour = cmap(i / max(1, len(slopes) - 1))
        if pairs:
            us, ts = zip(*pairs)
            ax_map.plot(us, np.degrees(ts), color=colour, lw=1.6, label=f"β = {math.degrees(beta):+.0f}°")
        ax_map.axhline(math.degrees(beta), color=colour, lw=0.6, ls=":")
        if point.u is not None:
            ax_map.plot([point.u], [math.degrees(beta)], "o", color=colour, mec="k", ms=5, zorder=3)
    ax_map.plot([], [], "o", color="0.8", mec="k", ms=5, label="θ = β: boom parallel to the slope")
    follow = [p for p in cap.points if p.u is not None]
    for ax in (ax_map, ax_u):
        for end in (lo, hi):
            ax.axvline(end, color="0.3", lw=1.2) if ax is ax_map else ax.axhline(end, color="0.3", lw=1.2)
        ax.grid(True, alpha=0.3)
    ax_map.set_xlabel(f"actuator position u [{unit}] (end stops: grey lines)")
    ax_map.set_ylabel("boom rest angle θ_eq [deg]")
    ax_map.set_title("static maps on a frame rolled by the slope β")
    ax_map.legend(fontsize=7, ncol=2, loc="lower right" if lin.dc_gain > 0 else "lower left")  # the free corner
    betas = np.linspace(-reach - step, reach + step, 200)
    linear = susp.rest_u + betas * (1.0 - lin.dc_gain_phi) / lin.dc_gain
    ax_u.plot(np.degrees(betas), linear, color="C1", ls="--", lw=1.2, label="linear: u_rest + β (1 − G_φ)/G")
    ax_u.plot([math.degrees(p.slope) for p in follow], [p.u for p in follow], "C0o-", ms=4, lw=1.5,
              label="nonlinear model")
    if cap.slope_max > cap.slope_min:
        ax_u.axvspan(math.degrees(cap.slope_min), math.degrees(cap.slope_max), color="C2", alpha=0.12,
                     label=f"followable ({math.degrees(cap.roll_margin):.3g}° of roll left at the end stops)")
    span = hi - lo
    ax_u.set_ylim(lo - 0.15 * span, hi + 0.15 * span)
    ax_u.set_xlabel("cross-slope β [deg]")
    ax_u.set_ylabel(f"actuator position for θ = β [{unit}] (end stops: grey lines)")
    ax_u.set_title("actuator position each slope needs")
    ax_u.legend(fontsize=8, loc="best")
    fig.suptitle(f"{susp.name}: {susp.kind} suspension, {_follows(cap)}")
    return fig


def _save_png(fig, target: Path) -> None:
    with replacing(target, ".png") as tmp:
        fig.savefig(tmp, dpi=110)


def _check_png(option: str, target: Path) -> None:
    if target.suffix.lower() != ".png":
        raise CommandError(f"{option} {target}: the file name must end in .png")
    if not target.parent.exists():
        raise CommandError(f"{option} {target}: directory '{target.parent}' does not exist")


def run(args: argparse.Namespace) -> int:
    from boom_slope.config import ConfigError
    from boom_slope.models import ClosureError, ModelError, load_suspension

    for option, target in (("--bode", args.bode), ("--slopes-plot", args.slopes_plot)):
        if target is not None:
            _check_png(option, target)
    if not (math.isfinite(args.roll_margin) and args.roll_margin >= 0.0):
        raise CommandError(f"--roll-margin {args.roll_margin}: must be a finite number of degrees >= 0")
    try:
        susp = load_suspension(args.preset)
        lin = susp.linearize()
    except (ConfigError, ModelError, ClosureError) as exc:
        raise CommandError(str(exc)) from None
    cap = None
    if args.slopes or args.slopes_plot is not None:
        from boom_slope.models.slopes import slope_capability

        cap = slope_capability(susp, roll_margin=math.radians(args.roll_margin))
    # figures first: output files only when everything succeeded
    figures = [(args.bode, lambda: bode_figure(susp, lin)),
               (args.slopes_plot, lambda: slopes_figure(susp, cap))]
    for target, draw in figures:
        if target is not None:
            _save_png(draw(), target)
    if args.json:
        data = susp.to_dict()
        if cap is not None:
            data["slopes"] = cap.to_dict()
        print(json.dumps(data, indent=2))
    else:
        print(report(susp, lin))
        if args.bode is not None:
            print(f"bode plot          {args.bode}")
        if args.slopes:
            print(slopes_report(susp, cap))
        if args.slopes_plot is not None:
            print(f"slopes plot        {args.slopes_plot}")
    return 0
