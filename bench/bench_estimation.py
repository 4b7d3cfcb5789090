"""Benchmark of the roll estimator per source set, against the simulator's ground truth.

On hill_drive (lab_cable by default; the passive suspension, so that every source set sees the same
boom motion), the estimate is sampled every plant step (the loop's controller and record rates set to
the plant's) and compared with the true roll to ground:

* `<set>.error_rms_mrad`: RMS of estimate - truth over the run after a 5 s lead-in;
* `<set>.delay_ms`: the lag that maximises the cross-correlation of the estimate with the truth
  (parabolic interpolation between plant steps);
* `<set>.aligned_error_rms_mrad`: the error RMS once shifted by that delay (the estimate's noise);
* the canopy under each echo mode (`<set>_soil`, `<set>_hybrid`; the default 'crop' is `<set>`);
* goals as ratios against ranges-only measured in the same run: with both IMUs error RMS <= 0.5x
  (`both_imus.error_ratio`) and delay <= 0.25x (`both_imus.delay_ratio`).

    python bench/bench_estimation.py [--preset lab_cable] [--duration 120]

Prints `name: value` lines.
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

LEAD_IN = 5.0  # s: the settled start and the filters' own start-up
MAX_LAG = 0.5  # s searched for the delay

SETS = {
    "ranges_only": {"frame": False, "boom": False},
    "boom_imu": {"frame": False, "boom": True},
    "both_imus": {"frame": True, "boom": True},
}
# hill_drive's young cereal canopy under each echo mode (both IMUs; 'crop' is both_imus above)
ECHO_SETS = {"both_imus_soil": "soil", "both_imus_hybrid": "hybrid", "ranges_only_soil": "soil"}


def delay_of(estimate: np.ndarray, truth: np.ndarray, h: float) -> float:
    """The lag [s] (estimate behind truth > 0) maximising their cross-correlation."""
    e = estimate - estimate.mean()
    x = truth - truth.mean()
    n = len(e)
    m = int(MAX_LAG / h)
    lags = np.arange(-m, m + 1)
    corr = np.array([np.dot(e[lag:], x[:n - lag]) / (n - lag) if lag >= 0 else
                     np.dot(e[:n + lag], x[-lag:]) / (n + lag) for lag in lags])
    i = int(np.argmax(corr))
    shift = 0.0
    if 0 < i < len(corr) - 1:  # parabola through the peak and its neighbours
        a, b, c = corr[i - 1], corr[i], corr[i + 1]
        shift = 0.5 * (a - c) / (a - 2 * b + c) if (a - 2 * b + c) != 0 else 0.0
    return (lags[i] + shift) * h


def measure(scenario, machine, imus: dict, **estimator_overrides) -> dict:
    import dataclasses

    from boom_slope.estimation.roll import RollEstimator
    from boom_slope.sim.compose import make_estimator, run_variant

    estimator = make_estimator(machine)
    if estimator_overrides:
        estimator = RollEstimator(dataclasses.replace(estimator.config, **estimator_overrides))
    result = run_variant(scenario, machine, "passive", imus=imus, estimator=estimator)
    s = result.series
    keep = (s["t"] > LEAD_IN) & (s["estimate_valid"] > 0.5) & np.isfinite(s["estimate_roll"])
    est, truth = s["estimate_roll"], s["roll_to_ground"]
    error = est[keep] - truth[keep]
    h = result.h
    # the delay over the whole valid stretch (invalid samples held at their neighbours' value)
    valid = np.where(keep, est, np.nan)
    filled = np.interp(np.arange(len(valid)), np.flatnonzero(~np.isnan(valid)), valid[~np.isnan(valid)])
    window = s["t"] > LEAD_IN
    delay = delay_of(filled[window], truth[window], h)
    lag = max(0, round(delay / h))
    aligned = filled[window][lag:] - truth[window][: len(truth[window]) - lag]
    return {"error_rms_mrad": 1e3 * float(np.sqrt(np.mean(error ** 2))), "delay_ms": 1e3 * delay,
            "aligned_error_rms_mrad": 1e3 * float(np.sqrt(np.mean(aligned ** 2))),
            "valid_fraction": float(np.mean(keep[window])), "gyro_faults": estimator.fusion.faults}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="lab_cable")
    parser.add_argument("--scenario", default="hill_drive")
    parser.add_argument("--duration", type=float, default=120.0)
    args, _ = parser.parse_known_args(argv)
    from boom_slope.sim.compose import load_machine
    from boom_slope.sim.scenario import load_scenario, scenario_from_mapping

    base = load_scenario(args.scenario).with_(duration=args.duration)
    raw = dict(base.raw)
    raw["timing"] = {**(raw.get("timing") or {}), "controller_rate": 100.0, "record_rate": 100.0}
    scenario = scenario_from_mapping(raw, base.name, base.source)
    machine = load_machine(args.preset)
    print(f"scenario: {scenario.name} on {args.preset}, {args.duration:g} s, passive suspension")
    figures = {}
    for name, imus in SETS.items():
        figures[name] = measure(scenario, machine, imus)
        for key, value in figures[name].items():
            print(f"{name}.{key}: {value:.3f}", flush=True)
    for name, mode in ECHO_SETS.items():
        imus = SETS["ranges_only" if name.startswith("ranges_only") else "both_imus"]
        figures[name] = measure(scenario, machine, imus, echo_mode=mode)
        for key, value in figures[name].items():
            print(f"{name}.{key}: {value:.3f}", flush=True)
    base_fig = figures["ranges_only"]
    for name in figures:
        if name == "ranges_only":
            continue
        f = figures[name]
        print(f"{name}.error_ratio: {f['error_rms_mrad'] / base_fig['error_rms_mrad']:.3f}")
        print(f"{name}.delay_ratio: {f['delay_ms'] / max(base_fig['delay_ms'], 1e-9):.3f}")
    both = figures["both_imus"]
    print(f"goal.error_ratio_le_0.5: {both['error_rms_mrad'] / base_fig['error_rms_mrad'] <= 0.5}")
    print(f"goal.delay_ratio_le_0.25: {both['delay_ms'] / max(base_fig['delay_ms'], 1e-9) <= 0.25}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
