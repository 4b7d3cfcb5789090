"""The transmissibility frame roll -> boom roll measured in the simulator's truth (Welch H1), where the
frame's excitation supports it, beside the preset's passive suspension."""
from __future__ import annotations

from typing import Any

import numpy as np

from boom_slope.analysis import passive_suspension as ps
from boom_slope.analysis.context import RunContext

TRANSMISSIBILITY_FMAX = 5.0  # Hz: above this the boom's roll is the structure's, not the suspension's
# When a transmissibility is supported by the frame's excitation (else it is "not supported: why"):
# unrelated signals reach coherence c on a line with probability (1 − c)^(n − 1) for n averages (one
# average gives exactly 1, whatever the signals): 6 % at c = 0.6 with 4
TRANSMISSIBILITY_MIN_AVERAGES = 4.0  # Welch's equivalent averages (Hann, 50 % overlap: 5 segments give 4.8)
TRANSMISSIBILITY_COHERENCE = 0.6  # a line is coherent from this on
TRANSMISSIBILITY_COHERENT_SHARE = 0.5  # of the band's lines coherent, at least
TRANSMISSIBILITY_EXCITED_DB = 30.0  # a line is excited when the frame roll's spectrum is within this of its peak
TRANSMISSIBILITY_EXCITED_SHARE = 0.5  # of the band's lines excited, at least (a ramp's spectrum falls off fast)


def transmissibility(ctx: RunContext, out: dict) -> None:
    from scipy import signal

    from boom_slope.identification import IdentificationError
    from boom_slope.identification.frf import welch_frf
    from boom_slope.identification.signals import common_grid, resample

    if ctx.sim is None:
        ctx.skip("transmissibility", "needs the frame's roll: only the simulator's truth "
                                     f"({ctx.topic('sim_state')}) has it")
        return
    t = ctx.sim.time
    m = ctx.in_window(t)
    t, phi, theta = t[m], ctx.sim["frame_roll"][m], ctx.sim["boom_roll"][m]
    # a repeated time: its last message (the grid needs steps); an empty window has none
    last = np.append(np.diff(t) > 0, True) if t.size else np.zeros(0, bool)
    t, phi, theta = t[last], phi[last], theta[last]
    if t.size < 64 or np.ptp(phi) == 0:
        ctx.skip("transmissibility", "the frame did not roll in the metrics window: nothing to transmit")
        return
    span = float(t[-1] - t[0])
    # by default segments long enough for 0.1 Hz lines, yet at least 5 of them (4.8 averages)
    segment = ctx.options.segment or min(float(np.clip(span / 4.0, 10.0, 120.0)), span / 3.2)
    segment = min(segment, span / 2.0)
    try:
        grid = common_grid([("frame_roll", t), ("boom_roll", t)])
        u = resample("frame_roll", t, phi, grid)
        y = resample("boom_roll", t, theta, grid)
        nseg = round(float(segment * grid.sample_rate))
        fmax = min(TRANSMISSIBILITY_FMAX, 0.45 * grid.sample_rate)
        band = (0.99 / segment, fmax)
        frf = welch_frf(u.values, y.values, grid.sample_rate, nseg, estimator="H1",
                        frequency_range=band, input_name="frame roll", output_name="boom roll")
    except IdentificationError as exc:
        ctx.skip("transmissibility", str(exc))
        return
    g = np.abs(frf.response)
    coherent = frf.coherence >= TRANSMISSIBILITY_COHERENCE
    # the frame roll's own spectrum on the same lines (Welch's, as welch_frf takes it)
    f_all, puu = signal.welch(u.values, fs=grid.sample_rate, window="hann", nperseg=nseg,
                              noverlap=round(0.5 * nseg), detrend="constant")
    puu = np.interp(frf.frequency_hz, f_all, puu)
    excited = puu >= puu.max() * 10 ** (-TRANSMISSIBILITY_EXCITED_DB / 10)
    support: dict[str, Any] = {"averages": float(frf.averages), "excited_share": float(np.mean(excited)),
               "coherent_share": float(np.mean(coherent)), "band_hz": [float(frf.frequency_hz[0]),
                                                                       float(frf.frequency_hz[-1])]}
    why = []
    if frf.averages < TRANSMISSIBILITY_MIN_AVERAGES:
        why.append(f"only {frf.averages:.2g} Welch averages ({nseg / grid.sample_rate:.3g} s segments in "
                   f"{span:.3g} s), fewer than {TRANSMISSIBILITY_MIN_AVERAGES:g}: with few averages the coherence "
                   "is near 1 whatever the signals; record longer or give a shorter --segment")
    if support["excited_share"] < TRANSMISSIBILITY_EXCITED_SHARE:
        why.append(f"the frame roll's spectrum is within {TRANSMISSIBILITY_EXCITED_DB:g} dB of its peak on only "
                   f"{100 * support['excited_share']:.0f} % of the lines of {band[0]:.3g}..{fmax:.3g} Hz: a ramp "
                   "or a step, not an excitation across the band (drive over rough ground, or roll the frame "
                   "with noise or a multisine)")
    if support["coherent_share"] < TRANSMISSIBILITY_COHERENT_SHARE:
        why.append(f"the coherence is ≥ {TRANSMISSIBILITY_COHERENCE:g} on only "
                   f"{100 * support['coherent_share']:.0f} % of the band's lines (median "
                   f"{float(np.median(frf.coherence)):.2g}): the boom's roll is not the frame's through the "
                   "suspension there")
    if why:
        ctx.skip("transmissibility", "not supported by the frame's excitation: " + "; ".join(why))
        return
    ctx.frf = frf
    coherent &= excited
    section: dict[str, Any] = {"estimator": "Welch H1, Hann, 50 % overlap", "segment": nseg / grid.sample_rate,
               "resolution_hz": frf.resolution_hz, "lines": frf.lines,
               "coherence_median": float(np.median(frf.coherence)),
               "coherent_share": float(np.mean(coherent)), "support": support,
               "warnings": list(frf.warnings)}
    if coherent.any():
        k = int(np.argmax(np.where(coherent, g, -np.inf)))
        section.update(peak_gain=float(g[k]), peak_frequency_hz=float(frf.frequency_hz[k]))
    else:
        ctx.skip("transmissibility.peak_gain", f"no excited line with coherence ≥ {TRANSMISSIBILITY_COHERENCE:g}")
    mc = ctx.machine
    if mc is not None and mc.linear is not None:
        dense = np.geomspace(frf.frequency_hz[0], frf.frequency_hz[-1], 2000)
        model = np.abs(ps.transmissibility(mc, dense))
        fn = ps.natural_frequency_hz(mc)
        section.update(model=f"passive suspension of preset {mc.name}, the frame rolling about the ground "
                             f"{mc.plant.frame_height:g} m below its reference point: θ/φ − h s² θ/a_y",
                       model_natural_frequency_hz=fn, model_damping_ratio=ps.damping_ratio(mc),
                       model_peak_gain=float(model.max()), model_peak_frequency_hz=float(dense[np.argmax(model)]))
        if fn:
            above = coherent & (frf.frequency_hz >= 2 * fn)
            if above.any():
                ratio = g[above] / np.abs(ps.transmissibility(mc, frf.frequency_hz[above]))
                section["above_resonance_vs_model_db"] = float(np.median(20 * np.log10(ratio)))
            section["warnings"] += ps.resolution_warning(frf, mc)
    else:
        ctx.skip("transmissibility.model", "give --preset to draw the passive suspension's θ/φ beside it")
    out["transmissibility"] = section
    ctx.notes.extend(f"transmissibility: {w}" for w in section["warnings"])
