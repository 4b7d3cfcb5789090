"""The FRF figure (the paper's Fig. 9): the measured FRF with its per-line 1σ, the fitted model and
its ±2σ band from the parameter covariance, magnitude and phase; the noise level of the FRF and the
misfit |measured − model| beside them, so that a fit down to the noise is visible at a glance."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from boom_slope.identification.frf import FrequencyResponse
from boom_slope.identification.rational import RationalFit

DB = 20 / np.log(10)  # dB per neper: σ_dB ≈ DB · σ_G / |G|


def plot_frf_fit(path: str | Path, frf: FrequencyResponse, fit: RationalFit, *, title: str | None = None,
                 input_unit: str = "rad", output_unit: str = "rad", validation=()) -> Path:
    """Draw the figure to `path` (PNG, Agg backend) and return the path: magnitude and phase, the
    coherence (when the estimator gives one), and the time-domain validation of each record
    (`validation.Validation`: the model driven by the measured input against the measured output)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    f = frf.frequency_hz
    g = frf.response
    lo, hi = f[f > 0].min() if (f > 0).any() else 1e-3, f.max()
    dense = np.geomspace(lo / 1.5, hi * 1.5, 800)
    model = fit.response(dense)
    mag_std, phase_std, _ = fit.response_uncertainty(dense)
    has_coh = frf.coherence is not None
    validation = tuple(validation or ())
    ratios = [3, 2] + ([1.2] if has_coh else []) + ([2] if validation else [])
    fig = plt.figure(figsize=(8.5, 7.5 + 1.6 * has_coh + 2.6 * bool(validation)))
    grid = fig.add_gridspec(len(ratios), 1, height_ratios=ratios)
    ax_m = fig.add_subplot(grid[0])
    ax_p = fig.add_subplot(grid[1], sharex=ax_m)
    row = 2
    if has_coh:
        ax_c = fig.add_subplot(grid[row], sharex=ax_m)
        row += 1
        ax_c.semilogx(f, frf.coherence, ".", ms=3, color="tab:green")
        ax_c.axhline(0.6, color="0.5", lw=0.8, ls=":")
        ax_c.set_ylim(-0.02, 1.02)
        ax_c.set_ylabel("coherence γ²")
        ax_c.grid(True, which="both", alpha=0.3)
    if validation:
        ax_t = fig.add_subplot(grid[row])
        v = validation[0]
        ax_t.plot(v.time_s, v.measured, color="tab:blue", lw=0.8, label=f"measured ({v.name})")
        ax_t.plot(v.time_s, v.simulated, color="tab:orange", lw=0.9, label="model driven by the measured input")
        ax_t.plot(v.time_s, v.measured - v.simulated, color="tab:red", lw=0.6, alpha=0.7, label="residual")
        ax_t.axvline(v.used_from_s, color="0.5", lw=0.8, ls=":")
        fits = ", ".join(f"{x.fit_percent:.1f} %" for x in validation)
        white = ", ".join("white" if x.white else "not white" for x in validation)
        ax_t.set_title(f"time-domain validation: fit {fits}; residual {white} (lags 1..{v.autocorrelation.size}, "
                       f"±{v.bound:.2g})", fontsize=9)
        ax_t.set_xlabel("time [s]")
        ax_t.set_ylabel(f"{frf.output_name} [{output_unit}]")
        ax_t.grid(True, alpha=0.3)
        ax_t.legend(loc="upper right", fontsize=7.5)
    mag_db = DB * np.log(np.abs(g))
    model_db = DB * np.log(np.abs(model))
    top = max(np.max(mag_db), np.max(model_db)) + 22  # room for the legend above the curves
    floor = min(np.min(mag_db), np.min(model_db)) - 35

    def db_band(centre, half_width):
        """20 log10 of |centre| ± half_width: asymmetric and honest when the width nears |centre|."""
        upper = DB * np.log(np.abs(centre) + half_width)
        lower = DB * np.log(np.maximum(np.abs(centre) - half_width, 10 ** (floor / 20)))
        return lower, upper

    lo_m, hi_m = db_band(model, 2 * mag_std)
    ax_m.fill_between(dense, lo_m, hi_m, color="tab:orange", alpha=0.3, lw=0,
                      label="model ±2σ (parameter covariance)")
    lo_g, hi_g = db_band(g, frf.std)
    ax_m.errorbar(f, mag_db, yerr=np.vstack([mag_db - lo_g, hi_g - mag_db]), fmt="o", ms=3, color="tab:blue",
                  ecolor="tab:blue", elinewidth=0.8, alpha=0.85,
                  label=f"measured FRF ±1σ ({frf.method}, {frf.lines} lines)")
    ax_m.plot(dense, model_db, color="tab:orange", lw=1.8, label=f"{fit.method.upper()} fit ({fit.orders[0]}, {fit.orders[1]})")
    ax_m.plot(f, DB * np.log(frf.std), color="0.45", lw=1, ls="--", label="FRF noise level σ")
    misfit = np.abs(g - fit.response(f))
    ax_m.plot(f, DB * np.log(np.maximum(misfit, 1e-300)), "x", ms=3.5, color="tab:red", alpha=0.7,
              label="|measured − model|")
    ax_m.set_ylabel(f"|G| [dB re 1 {output_unit}/{input_unit}]")
    ax_m.set_xscale("log")
    ax_m.grid(True, which="both", alpha=0.3)
    ax_m.set_ylim(floor, top)
    ax_m.legend(loc="upper left", fontsize=8, framealpha=0.9)
    phase_model = np.unwrap(np.angle(model))
    # each measured phase on the branch of the model's phase at its line: no unwrapping of noisy data
    at_lines = np.interp(f, dense, phase_model)
    phase_meas = at_lines + np.angle(g / fit.response(f))
    # the phase of G ± σ: ± arcsin(σ/|G|), the whole half-turn once the noise reaches |G|
    rel = frf.std / np.abs(g)
    phase_err = np.where(rel < 1, np.arcsin(np.minimum(rel, 1.0)), np.pi)
    ax_p.fill_between(dense, np.degrees(phase_model - 2 * phase_std), np.degrees(phase_model + 2 * phase_std),
                      color="tab:orange", alpha=0.3, lw=0)
    ax_p.errorbar(f, np.degrees(phase_meas), yerr=np.degrees(phase_err), fmt="o", ms=3,
                  color="tab:blue", elinewidth=0.8, alpha=0.85)
    ax_p.plot(dense, np.degrees(phase_model), color="tab:orange", lw=1.8)
    ax_p.set_ylabel("phase [deg]")
    (ax_c if has_coh else ax_p).set_xlabel("frequency [Hz]")
    ax_p.grid(True, which="both", alpha=0.3)
    lines = []
    res = fit.resonance
    if res is not None:
        std_f = f" ± {res.frequency_std_hz:.2g}" if res.frequency_std_hz is not None else ""
        std_z = f" ± {res.damping_std:.2g}" if res.damping_std is not None else ""
        lines.append(f"resonance {res.frequency_hz:.5g}{std_f} Hz, ζ = {res.damping_ratio:.3g}{std_z}")
    anti = fit.antiresonance
    if anti is not None:
        std_f = f" ± {anti.frequency_std_hz:.2g}" if anti.frequency_std_hz is not None else ""
        std_z = f" ± {anti.damping_std:.2g}" if anti.damping_std is not None else ""
        lines.append(f"anti-resonance {anti.frequency_hz:.4g}{std_f} Hz, ζ = {anti.damping_ratio:.3g}{std_z}")
    if fit.delay_std_s is not None:
        lines.append(f"delay {1000 * fit.delay_s:.4g} ± {1000 * fit.delay_std_s:.2g} ms")
    elif fit.delay_s:
        lines.append(f"delay {1000 * fit.delay_s:.4g} ms (given)")
    if fit.dc_gain is not None:
        lines.append(f"DC gain {fit.dc_gain:.4g} ± {fit.dc_gain_sigma:.2g} {output_unit}/{input_unit}")
    if fit.covariance_scale != 1.0:
        lines.append(f"model rejected: σ widened ×{np.sqrt(fit.covariance_scale):.3g}")
    if fit.cost_std is not None:
        lines.append(f"cost {fit.cost:.4g}, expected {fit.expected_cost:.4g} ± {fit.cost_std:.2g}")
    elif np.isfinite(fit.expected_cost):
        lines.append(f"cost {fit.cost:.4g}, expected {fit.expected_cost:.4g}")
    else:
        lines.append(f"cost {fit.cost:.4g} (too few periods for an expected value)")
    ax_m.text(0.99, 0.98, "\n".join(lines), transform=ax_m.transAxes, ha="right", va="top", fontsize=8.5,
              bbox={"boxstyle": "round", "fc": "white", "ec": "0.7", "alpha": 0.9})
    ax_m.set_title(title or f"FRF {frf.output_name} / {frf.input_name} and the fitted model")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_excitation(path: str | Path, ms, *, unit: str = "rad", position_range: tuple[float, float] | None = None,
                    speed_limit: float | None = None, prior=None, max_roll: float | None = None,
                    title: str | None = None) -> Path:
    """The excitation before it is played: one period of the actuator's position (with its end
    stops) and speed (with its limit), the boom's roll the prior model predicts (with its limit),
    and the line amplitudes against frequency beside the prior's |G|. PNG, Agg backend."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    t = np.linspace(0.0, ms.period_s, max(4000, 40 * int(ms.harmonics.max())), endpoint=False)
    rows = 4 if prior is not None else 3
    fig, axes = plt.subplots(rows, 1, figsize=(9, 2.4 * rows + 0.6), constrained_layout=True)
    ax = axes[0]
    ax.plot(t, ms.position(t), lw=0.8, color="tab:blue", label="position")
    if position_range is not None:
        for i, v in enumerate(position_range):
            ax.axhline(v, color="tab:red", ls="--", lw=0.8, label="end stops" if i == 0 else None)
    ax.axhline(ms.offset, color="0.5", lw=0.6, ls=":", label="centre (rest)")
    ax.set_ylabel(f"actuator [{unit}]")
    ax.legend(loc="upper right", fontsize=8, ncol=3, framealpha=0.85)
    ax.set_title(title or f"excitation: {ms.harmonics.size} lines {ms.frequencies_hz[0]:.3g}..{ms.frequencies_hz[-1]:.3g} Hz, "
                 f"period {ms.period_s:g} s, crest factor {ms.crest_factor():.2f}")
    ax = axes[1]
    ax.plot(t, ms.velocity(t), lw=0.8, color="tab:green", label="speed")
    if speed_limit is not None:
        ax.axhline(speed_limit, color="tab:red", ls="--", lw=0.8, label="speed limit")
        ax.axhline(-speed_limit, color="tab:red", ls="--", lw=0.8)
    ax.set_ylabel(f"speed [{unit}/s]")
    ax.legend(loc="upper right", fontsize=8, ncol=2, framealpha=0.85)
    f = ms.frequencies_hz
    if prior is not None:
        g = np.asarray(prior(f))
        arg = np.multiply.outer(t, 2 * np.pi * f) + ms.phases + np.angle(g)
        roll = np.cos(arg) @ (ms.amplitudes * np.abs(g))
        ax = axes[2]
        ax.plot(t, np.degrees(roll), lw=0.8, color="tab:purple", label="boom roll by the prior model")
        if max_roll:
            ax.axhline(np.degrees(max_roll), color="tab:red", ls="--", lw=0.8, label="limit")
            ax.axhline(-np.degrees(max_roll), color="tab:red", ls="--", lw=0.8)
        ax.set_ylabel("boom roll [°]")
        ax.legend(loc="upper right", fontsize=8, ncol=2, framealpha=0.85)
    axes[-2 if prior is None else 2].set_xlabel("time in the period [s]")
    ax = axes[-1]
    ax.semilogx(f, ms.amplitudes, "o", ms=3, color="tab:blue", label=f"line amplitude [{unit}]")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel(f"amplitude [{unit}]")
    ax.grid(True, which="both", alpha=0.3)
    if prior is not None:
        dense = np.geomspace(f[0], f[-1], 600)
        twin = ax.twinx()
        twin.semilogx(dense, np.abs(np.asarray(prior(dense))), color="tab:purple", lw=1.0, label="prior |G| (θ/u)")
        twin.set_ylabel("prior |G| [rad/unit]")
        lines = ax.get_legend_handles_labels()
        more = twin.get_legend_handles_labels()
        ax.legend(lines[0] + more[0], lines[1] + more[1], loc="upper right", fontsize=8, framealpha=0.85)
    else:
        ax.legend(loc="upper right", fontsize=8)
    path = Path(path)
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)
    return path
