"""A design set as plain data (for `boom-slope design --json`) and as a short text summary."""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from boom_slope.control.analyzer import Analyzer, bounds, feedforward_effect, transmissibility
from boom_slope.control.controller_design import integral_gain
from boom_slope.control.damping_design import running_plant
from boom_slope.control.design import DesignSet


def _finite(x: float) -> float | str:
    x = float(x)
    return x if math.isfinite(x) else ("inf" if x > 0 else "-inf") if not math.isnan(x) else "nan"


def _clean(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _finite(float(obj))
    return obj


def _transmissibility_summary(ds: DesignSet, design, ground_follows_frame: bool = False) -> dict[str, float]:
    plant = ds.plant
    wp, _ = plant.resonance()
    omega = np.geomspace(wp / 20, 0.5 * math.pi / plant.period, 1500)
    # a design made with the rate damping closed inside runs on that plant (design.plant)
    loop_plant = design.plant if design is not None else plant
    mag = transmissibility(design, loop_plant, omega, ground_follows_frame=ground_follows_frame)
    k = int(np.argmax(mag))
    above = omega >= ds.options.above_resonance * wp
    return {"peak": float(mag[k]), "peak_hz": float(omega[k] / (2 * math.pi)),
            "at_resonance": float(np.interp(wp, omega, mag)),
            f"max_above_{ds.options.above_resonance:g}x_resonance": float(np.max(mag[above])) if np.any(above)
            else math.nan}


def report(ds: DesignSet) -> dict[str, Any]:
    plant = ds.plant
    wp, zp = plant.resonance()
    zeros = plant.theta_u.zeros()
    step = ds.step or ds.options.scenario
    analyzer = Analyzer(plant, ds.options)
    o = ds.options
    out: dict[str, Any] = {
        "plant": {
            "name": plant.name, "source": plant.source, "loop_rate_hz": plant.loop_rate, "delay_s": plant.delay,
            "delay_samples": plant.delay_samples, "noise_std_rad": plant.noise_std,
            "measurement_rate_hz": plant.measurement_rate, "rest_position": plant.rest_position,
            "resonance_hz": wp / (2 * math.pi), "resonance_damping": zp,
            "zeros_hz": sorted({round(float(abs(z)) / (2 * math.pi), 9) for z in zeros}),
            "static_gain": plant.theta_u.dc_gain(),
            "actuator": plant.to_dict()["actuator"],
            "notes": list(plant.notes),
        },
        "design_step": {"amplitude_deg": math.degrees(step.amplitude),
                        "asked_deg": math.degrees(o.scenario.amplitude), "bound": ds.step_bound,
                        "ramp_s": step.ramp_time, "tolerance_deg": math.degrees(step.tolerance),
                        "horizon_s": ds.horizon, "actuator_change": analyzer.step_change},
        "requirements": {
            "noise_travel_per_minute_over_step_change": o.noise_travel_per_minute,
            "above_resonance_from_x": o.above_resonance, "tilt_follow": o.tilt_follow,
            "sensitivity_allowance": o.sensitivity_allowance, "min_gain_margin_db": o.min_gain_margin_db,
            "min_phase_margin_deg": o.min_phase_margin_deg, "damping_floor": o.damping_floor(plant),
            "lqg_target_damping": o.target_damping, "noise_speed_budget_rms": analyzer.noise_budget,
        },
        "noise_bandwidth_hz": o.bandwidth(plant) / (2 * math.pi),
        "evaluator": ds.evaluator,
        "default": ds.default,
        "choice": ds.choice,
        "designs": {},
        "failures": ds.failures,
        "feedforward_note": ds.feedforward_note,
        "damping_note": ds.damping_note,
        "measured": {k: v.metrics.as_dict() | _travel(v) for k, v in ds.measured.items()},
    }
    if plant.theta_phi is not None:
        out["transmissibility"] = {"passive": _transmissibility_summary(ds, None)}
        out["shaker_transmissibility"] = {"passive": _transmissibility_summary(ds, None)}
    for kind, result in ds.results.items():
        d = result.design
        # a design made on the plant with the rate damping closed inside is analysed on that plant
        on = analyzer if d.plant is plant else Analyzer(d.plant, ds.options)
        entry = {
            "name": d.name, "parameters": d.parameters, "integral_gain": integral_gain(d),
            "increment_sections": len(d.sections()), "analysis": result.analysis.as_dict(),
            "bounds": bounds(on, result), "considered": result.considered, "refused": result.refused,
        }
        if d.feedforward is not None:
            # measured as it runs: with the design's rate damping closed inside (design._feedforward's check)
            runs_on = running_plant(d.plant, d.damping)
            entry["feedforward"] = feedforward_effect(on if runs_on is d.plant else Analyzer(runs_on, ds.options), d)
        if result.robustness is not None:
            entry["robustness"] = result.robustness.as_dict()
        entry["supported_sensitivity"] = supported_range(d)
        if d.fallback is not None:
            fb = d.fallback
            entry["fallback"] = {"name": fb.name, "kind": fb.kind, "why": "runs when the boom rate is lost "
                                 "(designed on the plant without the rate damping)",
                                 "supported_sensitivity": supported_range(fb)}
        if d.continuous is not None:
            entry["continuous"] = d.continuous.as_dict()
            entry["prewarp_rad_s"] = d.prewarp
        out["designs"][kind] = entry
        if plant.theta_phi is not None:
            out["transmissibility"][kind] = _transmissibility_summary(ds, d)
            out["shaker_transmissibility"][kind] = _transmissibility_summary(ds, d, ground_follows_frame=True)
    return _clean(out)


def supported_range(design) -> dict[str, Any]:
    """The operator sensitivities (1..10) the node accepts with this design at its default floors."""
    from boom_slope.control.params import SPECS
    from boom_slope.control.robustness import supported_sensitivity

    floors = {s.name: s.default for s in SPECS if s.name in ("min_gain_margin_db", "min_phase_margin_deg")}
    lo, hi, refused = supported_sensitivity(design.increment_filter(), design.plant, floors["min_gain_margin_db"],
                                            floors["min_phase_margin_deg"])
    return {"min": lo, "max": hi, "refused": {f"{k:g}": v for k, v in refused.items()}}


def _travel(response) -> dict[str, float]:
    extra = getattr(response, "extra", None) or {}
    return {k: float(extra[k]) for k in ("travel", "actuator_travel", "travel_needed") if k in extra}


def _fmt(x: Any, spec: str, unit: str = "") -> str:
    return f"{x:{spec}}{unit}" if isinstance(x, (int, float)) else str(x)


def robustness_lines(entry: dict, *, ascii: bool = False, refused: bool = False) -> list[str]:
    """A design's report entry over the plant set and its supported sensitivity, one line each: for the
    text summary, and (`ascii`, with the `refused` settings' reasons) for the parameter file's header."""
    pm, deg = ("+-", " deg") if ascii else ("±", "°")
    lines = []
    rob = entry.get("robustness")
    if rob:
        w, of = rob["worst"], rob["worst_of"]
        lines.append(f"over the plant set (resonance {pm}15/30 %, damping x0.5/x2, delay +50 %): worst GM "
                     f"{_fmt(w['gain_margin_db'], '.1f', ' dB')} ({of['gain_margin_db']}), PM "
                     f"{_fmt(w['phase_margin_deg'], '.0f', deg)} ({of['phase_margin_deg']}), damping "
                     f"{_fmt(w['min_damping'], '.3f')} ({of['min_damping']})")
    sens = entry.get("supported_sensitivity")
    if sens:
        lines.append(f"supported sensitivity {sens['min']:g}..{sens['max']:g}"
                     + ("" if not (refused and sens["refused"]) else "; the node refuses the others: " + "; ".join(
                         f"{k}: {v}" for k, v in list(sens["refused"].items())[:2])))
    return lines


def summary(ds: DesignSet, rep: dict[str, Any] | None = None) -> str:
    """The text summary of `report(ds)` (pass the report when it is already made: it is not cheap)."""
    rep = report(ds) if rep is None else rep
    p = rep["plant"]
    lines = [f"plant {p['name']}: resonance {p['resonance_hz']:.3f} Hz, damping {p['resonance_damping']:.3f}, "
             f"loop {p['loop_rate_hz']:g} Hz, {p['delay_samples']} samples of delay "
             f"({p['delay_s'] * 1e3:.0f} ms), roll noise {p['noise_std_rad'] * 1e3:.2f} mrad"]
    step = rep["design_step"]
    lines.append(f"  design step {step['amplitude_deg']:.2f}° (measured by the {rep['evaluator']})"
                 + (f"; {step['bound']}" if step["bound"] else ""))
    for key, m in rep["measured"].items():
        a = rep["designs"].get(key, {}).get("analysis", {})
        line = (f"  {key:22s} settling {_fmt(m['settling_time'], '.1f', ' s'):>8s}  overshoot "
                f"{100 * m['overshoot']:5.1f} %  peak power {_fmt(m['peak_power'], '.1f', ' W')}")
        if "travel" in m and m.get("travel_needed"):
            line += f"  travel {m['travel'] / m['travel_needed']:.1f}x"
        if a:
            line += (f"  damping {a['dominant_damping']:.2f}  GM {_fmt(a['gain_margin_db'], '.1f', ' dB')}  "
                     f"PM {_fmt(a['phase_margin_deg'], '.0f', '°')}  Ms {_fmt(a['sensitivity_peak_db'], '.1f', ' dB')}")
        lines.append(line)
    for kind, entry in rep["designs"].items():
        b = entry["bounds"]
        more = next(v for k, v in b.items() if k.startswith("refused_at"))
        lines.append(f"  {kind} bound by {b['binding']} ({b['used'][b['binding']]:.2f} of its limit)"
                     + (f"; more gain refused: {more}" if more else ""))
    for kind, entry in rep["designs"].items():
        ff = entry.get("feedforward")
        if ff:
            st = ff["design_step"]
            lines.append(f"  {kind} + frame-roll feedforward ({ff['bandwidth_hz']:.2f} Hz): design step peak roll to "
                         f"ground {st['passive']['peak_deg']:.2f}° passive, {st['feedback']['peak_deg']:.2f}° feedback, "
                         f"{st['feedback_and_feedforward']['peak_deg']:.2f}° with the feedforward (linear model); "
                         "tractor roll at 1 Hz " + "{:.2f} -> {:.2f}".format(
                             ff["flat_field_transmissibility_1hz_2hz"]["without"][0],
                             ff["flat_field_transmissibility_1hz_2hz"]["with"][0]))
    for kind, entry in rep["designs"].items():
        lines += [f"  {kind} {line}" for line in robustness_lines(entry)]
    if rep.get("feedforward_note"):
        lines.append(f"  feedforward: {rep['feedforward_note']}")
    if rep.get("damping_note"):
        lines.append(f"  rate damping (boom gyro): {rep['damping_note']}")
    trans = rep.get("transmissibility", {})
    if trans:
        lines.append("  tractor-roll transmissibility peak: " + ", ".join(
            f"{k} {v['peak']:.2f} at {v['peak_hz']:.2f} Hz" for k, v in trans.items()))
    lines.append(f"  default: {rep['default']} ({rep['choice']})")
    for kind, why in rep["failures"].items():
        lines.append(f"  {kind} failed: {why}")
    return "\n".join(lines)
