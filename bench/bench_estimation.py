"""Benchmark of the roll estimator per source set, against the simulator's ground truth.

On hill_drive (lab_cable by default; the passive suspension, so that every source set sees the same
boom motion), the estimate is sampled every plant step (the loop's controller and record rates set to
the plant's) and compared with the true roll to ground:

* `<set>.error_rms_mrad`: RMS of estimate - truth over the run after a 5 s lead-in;
* `<set>.delay_ms`: the lag that maximises the cross-correlation of the estimate with the truth
  (parabolic interpolation between plant steps);
* `<set>.aligned_error_rms_mrad`: the error RMS once shifted by that delay (the estimate's noise);
* the canopy under each echo mode (`<set>_soil`, `<set>_hybrid`; the default 'crop' is `<set>`);
* 3 and 5 height sensors (`s3_*`, `s5_*`: the preset's left and right one and 1 or 3 evenly spaced
  between, `boom_slope.sim.compose.with_inner_sensors`), ranges only and with both IMUs, against the
  roll to the least-squares line through the soil under every sensor (`fitted_truth`; against the
  left and right sensors' line: `lr_error_rms_mrad`);
* 5 sensors with 20 % dropouts on the one at +0.9 m (`s5_dropouts_*`), against the same run without
  them (same seed, same boom): `max_step_mrad` the largest change from one plant step to the next of
  what the dropouts add to the estimate, `max_deviation_mrad` the largest of what they add, and
  `step_to_noise` the step over the estimate's noise (`aligned_error_rms_mrad` of the run without);
  the same over the samples where every sensor has seen the canopy above its minimum range for the
  last second (`in_range_*`;
  the passive boom on the 8-degree slope takes its low side's sensor below it, `in_range_share`);
  `own_max_step_mrad` the run without dropouts' own largest step (each new range moves the fit: the
  steps the estimate makes anyway) and `step_to_own_step` the dropouts' largest over it;
* the same with that sensor's false echoes off in both runs (`s5_dropouts_isolated_*`): the
  simulator draws one uniform number per ping (a dropout below `dropout_probability`, a false echo
  in the next `false_echo_probability`), so raising one sensor's dropout probability from the
  default 0.01 to 0.2 moves its false echoes from the pings drawn in [0.01, 0.015) to those in
  [0.2, 0.205): the plain comparison's difference holds false echoes the run without dropouts does
  not have, next to what the dropouts add. With them off in both runs, the runs differ by the
  dropouts alone (a superset of pings lost), which is what "a dropout makes no step" asks;
* where the error comes from (`where_*`): the same runs without canopy echoes (the soil only), and
  the error against the canopy top instead of the soil (what a first-echo sensor over the crop sees);
* goals as ratios against ranges-only measured in the same run: with both IMUs error RMS <= 0.5x
  (`both_imus.error_ratio`) and delay <= 0.25x (`both_imus.delay_ratio`); with 5 sensors and 20 %
  dropouts on one, no step larger than the noise (`goal.dropout_step_le_noise.s5_dropouts_<sources>`
  the plain comparison, `.in_range` where every sensor is in range, and
  `goal.dropout_step_le_noise.s5_dropouts_isolated_<sources>` the dropouts alone); beside it
  `goal.dropout_step_le_own_step.*`: no step larger than the estimate's own largest without them.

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
# hill_drive's young cereal canopy under each echo mode ('crop', the default, is the sets above)
ECHO_SETS = {"both_imus_soil": "soil", "both_imus_hybrid": "hybrid", "ranges_only_soil": "soil",
             "ranges_only_hybrid": "hybrid"}
SENSOR_COUNTS = (3, 5)
DROPOUT_SENSOR = "inner1"  # the one between the left and the centre (the centre has no leverage on the slope)
DROPOUT_PROBABILITY = 0.2
IN_RANGE_MARGIN = 0.05  # m above a sensor's minimum range
IN_RANGE_HOLD = 1.0  # s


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


def canopy_truth(scenario, machine, result) -> np.ndarray:
    """Roll of the canopy top's line under the left and the right sensor (what a first-echo sensor
    over the crop sees), from the same open-loop signals the run had."""
    from boom_slope.sim.compose import make_sensors, open_loop, streams_for

    ol = open_loop(scenario, machine, make_sensors(machine, scenario), result.h, streams_for(machine, result.seed))
    s = result.series
    n = len(s["t"])
    y_left, y_right = machine.plant.sensor_y
    left = s["height_left"] - ol.steps["canopy_left"][:n]
    right = s["height_right"] - ol.steps["canopy_right"][:n]
    return np.arctan2(left - right, y_left - y_right)


def fitted_truth(scenario, machine, result) -> np.ndarray:
    """With more than two sensors: the roll to the least-squares ground line through the soil under
    every sensor (what the estimator's fit estimates; with two it is `roll_to_ground`). A sensor
    between the outer two is on the line through them (a rigid boom), so its height is theirs
    interpolated, less its ground line's rise over theirs interpolated."""
    from boom_slope.sim.compose import inner_sensors, make_sensors, open_loop, streams_for

    ol = open_loop(scenario, machine, make_sensors(machine, scenario), result.h, streams_for(machine, result.seed))
    s = result.series
    n = len(s["t"])
    y_left, y_right = machine.plant.sensor_y
    ys, heights = [y_left, y_right], [s["height_left"], s["height_right"]]
    z_left, z_right = ol.steps["sensor_left_z"][:n], ol.steps["sensor_right_z"][:n]
    for sensor_id, y in inner_sensors(machine):
        w = (y - y_right) / (y_left - y_right)
        rise = ol.steps[f"sensor_{sensor_id}_z"][:n] - (z_right + w * (z_left - z_right))
        ys.append(y)
        heights.append(s["height_right"] + w * (s["height_left"] - s["height_right"]) - rise)
    y = np.array(ys)
    h = np.vstack(heights)
    dy = y - y.mean()
    return np.arctan((dy @ (h - h.mean(axis=0))) / (dy @ dy))


def measure(scenario, machine, imus: dict, truth: str = "soil", keep_series: bool = False,
            **estimator_overrides) -> dict:
    import dataclasses

    from boom_slope.estimation.roll import RollEstimator
    from boom_slope.sim.compose import make_estimator, run_variant

    estimator = make_estimator(machine)
    if estimator_overrides:
        estimator = RollEstimator(dataclasses.replace(estimator.config, **estimator_overrides))
    result = run_variant(scenario, machine, "passive", imus=imus, estimator=estimator)
    s = result.series
    keep = (s["t"] > LEAD_IN) & (s["estimate_valid"] > 0.5) & np.isfinite(s["estimate_roll"])
    est = s["estimate_roll"]
    lr_truth = s["roll_to_ground"]
    if truth == "canopy":
        truth = canopy_truth(scenario, machine, result)
    elif len(result.pings) > 2:  # the ground line through every sensor
        truth = fitted_truth(scenario, machine, result)
    else:
        truth = lr_truth
    error = est[keep] - truth[keep]
    h = result.h
    # the delay over the whole valid stretch (invalid samples held at their neighbours' value)
    valid = np.where(keep, est, np.nan)
    filled = np.interp(np.arange(len(valid)), np.flatnonzero(~np.isnan(valid)), valid[~np.isnan(valid)])
    window = s["t"] > LEAD_IN
    delay = delay_of(filled[window], truth[window], h)
    lag = max(0, round(delay / h))
    aligned = filled[window][lag:] - truth[window][: len(truth[window]) - lag]
    out = {"error_rms_mrad": 1e3 * float(np.sqrt(np.mean(error ** 2))), "delay_ms": 1e3 * delay,
           "aligned_error_rms_mrad": 1e3 * float(np.sqrt(np.mean(aligned ** 2))),
           "valid_fraction": float(np.mean(keep[window])), "gyro_faults": estimator.fusion.faults}
    if len(result.pings) > 2:  # against the line through the left and the right sensor's soil only
        out["lr_error_rms_mrad"] = 1e3 * float(np.sqrt(np.mean((est[keep] - lr_truth[keep]) ** 2)))
    # the samples where every sensor sees the canopy within its range (the outer two are the
    # extremes: the inner ones are on the line between them) and has for IN_RANGE_HOLD (the
    # estimator's per-sensor filters remember a clipped range): a passive boom on hill_drive's
    # 8-degree slope brings its low side's sensor down to its minimum range, where it reports that
    crop = getattr(scenario.setup, "canopy", None)
    canopy = crop.height if crop is not None and crop.present and crop.echo_probability > 0.0 else 0.0
    lowest = np.minimum(s["height_left"], s["height_right"]) - canopy
    in_range = lowest > machine.sensor.get("min_range", 0.3) + IN_RANGE_MARGIN
    hold = max(1, round(IN_RANGE_HOLD / result.h))
    outside = np.concatenate([[0], np.cumsum(~in_range)])
    in_range = outside[1:] - outside[np.maximum(np.arange(1, len(in_range) + 1) - hold, 0)] == 0
    inside = keep & in_range
    out["in_range_share"] = float(np.mean(in_range[window]))
    out["in_range_error_rms_mrad"] = 1e3 * float(np.sqrt(np.mean((est[inside] - truth[inside]) ** 2)))
    if keep_series:
        out["_series"] = (s["t"], np.where(keep, est, np.nan), in_range)
    return out


def with_sensor(scenario, sensor_id: str, **values):
    """The scenario with one sensor's own values (`sensor: {<id>: {...}}`)."""
    from boom_slope.sim.scenario import scenario_from_mapping

    raw = dict(scenario.raw)
    sensor = dict(raw.get("sensor") or {})
    sensor[sensor_id] = {**(sensor.get(sensor_id) or {}), **values}
    raw["sensor"] = sensor
    return scenario_from_mapping(raw, scenario.name, scenario.source)


def without_canopy_echoes(scenario):
    from boom_slope.sim.scenario import scenario_from_mapping

    raw = dict(scenario.raw)
    field = {k: (dict(v) if isinstance(v, dict) else v) for k, v in (raw.get("field") or {}).items()}
    field.setdefault("canopy", {})["echo_probability"] = 0.0
    raw["field"] = field
    return scenario_from_mapping(raw, scenario.name, scenario.source)


def dropout_steps(clean: dict, dropping: dict) -> dict:
    """What the dropouts add to the estimate: its largest value and its largest step between plant
    steps (over the samples valid in both runs), and that step over the clean run's noise."""
    _, a, in_range = clean.pop("_series")
    _, b, _ = dropping.pop("_series")
    added = b - a
    both = np.isfinite(added)
    noise = clean["aligned_error_rms_mrad"]
    own = np.abs(np.diff(a))
    own = own[np.isfinite(own)]
    out = {}
    for label, mask in (("", both), ("in_range_", both & in_range)):
        steps = np.abs(np.diff(added))[mask[1:] & mask[:-1]]
        max_step = 1e3 * float(np.max(steps)) if steps.size else float("nan")
        out |= {f"{label}max_step_mrad": max_step,
                f"{label}max_deviation_mrad": 1e3 * float(np.max(np.abs(added[mask]))) if mask.any() else float("nan"),
                f"{label}step_to_noise": max_step / noise}
    out["in_range_share"] = float(np.mean(in_range[both]))
    out["noise_mrad"] = noise
    out["own_max_step_mrad"] = 1e3 * float(np.max(own)) if own.size else float("nan")
    out["step_to_own_step"] = out["max_step_mrad"] / out["own_max_step_mrad"]
    return out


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
    def show(name: str) -> None:
        for key, value in figures[name].items():
            if not key.startswith("_"):
                print(f"{name}.{key}: {value:.3f}", flush=True)

    for name, mode in ECHO_SETS.items():
        imus = SETS["ranges_only" if name.startswith("ranges_only") else "both_imus"]
        figures[name] = measure(scenario, machine, imus, echo_mode=mode)
        show(name)
    from boom_slope.sim.compose import with_inner_sensors

    for count in SENSOR_COUNTS:
        more = with_inner_sensors(machine, count)
        for set_name in ("ranges_only", "both_imus"):
            name = f"s{count}_{set_name}"
            figures[name] = measure(scenario, more, SETS[set_name], keep_series=count == 5)
            show(name)
    five = with_inner_sensors(machine, 5)
    dropping = with_sensor(scenario, DROPOUT_SENSOR, dropout_probability=DROPOUT_PROBABILITY)
    steps = {}
    for set_name in ("ranges_only", "both_imus"):
        name = f"s5_dropouts_{set_name}"
        figures[name] = measure(dropping, five, SETS[set_name], keep_series=True)
        steps[name] = dropout_steps(figures[f"s5_{set_name}"], figures[name])
        show(name)
        for key, value in steps[name].items():
            print(f"{name}.{key}: {value:.3f}", flush=True)
    # the dropouts alone: the sensor's false echoes off in both runs (see the docstring)
    quiet = with_sensor(scenario, DROPOUT_SENSOR, false_echo_probability=0.0)
    quiet_dropping = with_sensor(quiet, DROPOUT_SENSOR, dropout_probability=DROPOUT_PROBABILITY)
    for set_name in ("ranges_only", "both_imus"):
        name = f"s5_dropouts_isolated_{set_name}"
        reference = measure(quiet, five, SETS[set_name], keep_series=True)
        figures[name] = measure(quiet_dropping, five, SETS[set_name], keep_series=True)
        steps[name] = dropout_steps(reference, figures[name])
        show(name)
        for key, value in steps[name].items():
            print(f"{name}.{key}: {value:.3f}", flush=True)
    # where the error comes from: the soil alone (no canopy echoes), and the canopy top as the truth
    bare = without_canopy_echoes(scenario)
    for set_name in ("ranges_only", "both_imus"):
        figures[f"where_no_canopy_echoes_{set_name}"] = measure(bare, machine, SETS[set_name])
        show(f"where_no_canopy_echoes_{set_name}")
        figures[f"where_canopy_truth_{set_name}"] = measure(scenario, machine, SETS[set_name], truth="canopy")
        show(f"where_canopy_truth_{set_name}")
    base_fig = figures["ranges_only"]
    for name in figures:
        if name == "ranges_only" or name.startswith("where_"):
            continue
        f = figures[name]
        print(f"{name}.error_ratio: {f['error_rms_mrad'] / base_fig['error_rms_mrad']:.3f}")
        print(f"{name}.delay_ratio: {f['delay_ms'] / max(base_fig['delay_ms'], 1e-9):.3f}")
    both = figures["both_imus"]
    print(f"goal.error_ratio_le_0.5: {both['error_rms_mrad'] / base_fig['error_rms_mrad'] <= 0.5}")
    print(f"goal.delay_ratio_le_0.25: {both['delay_ms'] / max(base_fig['delay_ms'], 1e-9) <= 0.25}")
    for name, value in steps.items():
        print(f"goal.dropout_step_le_noise.{name}: {value['step_to_noise'] <= 1.0}")
        print(f"goal.dropout_step_le_noise.{name}.in_range: {value['in_range_step_to_noise'] <= 1.0}")
        print(f"goal.dropout_step_le_own_step.{name}: {value['step_to_own_step'] <= 1.0}")
    # the same ratios within each part of the error (the soil alone; the canopy top as the truth)
    for where in ("where_no_canopy_echoes", "where_canopy_truth"):
        a, b = figures[f"{where}_ranges_only"], figures[f"{where}_both_imus"]
        print(f"{where}.error_ratio: {b['error_rms_mrad'] / a['error_rms_mrad']:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
