"""Identify the suspension's θ/u transfer function from a measurement: a rosbag2 (the actuator
position and the boom roll topics) or a CSV (a header row names the columns; the first column is time
in seconds). Estimates the FRF (periodic excitation with --period or --excitation, else Welch H1),
fits a rational model by maximum likelihood, writes the model YAML that `boom-slope design` reads,
and draws the FRF with the fit and its uncertainty band (the paper's Fig. 9).

The workflow, on the simulator or on the machine (config/scenarios/identification.yaml says what
the machine needs):

 1. design the excitation for the machine's actuator: within a quarter of its stroke, half its DC
    motor's no-load speed, and (--max-roll) the boom's roll that the preset's linear model predicts;
    lines held down where that model amplifies (--shape prior)
      boom-slope identify --design-excitation ms.yaml --preset lab_cable --scenario identification
 2. run it with the slope controller OFF, the motor controller following the excitation:
      boom-slope simulate identification --preset lab_cable --record runs/ident/bag
      boom-slope sim --scenario identification --preset lab_cable --mode off --record runs/graph/bag
    (on the machine: the Jrk's input from a signal source playing ms.yaml, `boom-slope record`)
 3. identify: actuator/state (the potentiometer) -> roll/estimate (the two ultrasonic sensors); the
    estimator's pairing of left and right samples of different ages is undone from the ages it
    publishes, --output-delay removes the sensors' latency, --preset adds the potentiometer's
    resolution to the input's noise
      boom-slope identify runs/ident/bag --excitation ms.yaml --preset lab_cable --output-delay 0.01375
          -o lab_model.yaml
 4. design the controller from the model file (boom_slope.control.plant.plant_from_model_file reads
    it, with the actuator of the preset the file names):
      boom-slope design lab_model.yaml -o controller.yaml
 5. simulate with it:
      boom-slope simulate hill_drive --preset lab_cable --controller controller.yaml

examples:
  boom-slope identify --design-excitation ms.yaml --preset lab_cable --period 100 --fmin 0.02 --fmax 2
  boom-slope identify runs/lab/bag --period 100 --preset lab_cable -o lab_model.yaml
  boom-slope identify runs/sim/bag --sim-truth --excitation multisine.yaml --json
  boom-slope identify sweep.csv --input gamma --output theta --period 50 --fmax 3
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

from boom_slope.commands import CommandError
from boom_slope.files import replacing, staged_file

NAME = "identify"
HELP = "bag or CSV -> FRF -> maximum-likelihood transfer function -> model YAML and FRF figure"
ORDER = 20

ACTUATOR_STATE = "/boom/actuator/state"
ROLL_ESTIMATE = "/boom/roll/estimate"
SIM_STATE = "/boom/sim/state"
BOOM_ROLL_TYPE = "boom_slope_msgs/msg/BoomRoll"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("source", metavar="INPUT", nargs="?",
                        help="rosbag2 directory (or its .mcap/.db3 file) or a CSV file")
    design = parser.add_argument_group("excitation design (instead of identifying)")
    design.add_argument("--design-excitation", metavar="FILE",
                        help="write a multisine for --preset's actuator (needs --period, --fmin, --fmax)")
    design.add_argument("--lines", type=int, default=60, help="excited lines, log-spaced (default: %(default)s)")
    design.add_argument("--amplitude-fraction", type=float, default=0.25,
                        help="share of the distance to the nearer end stop (default: %(default)s)")
    design.add_argument("--seed", type=int, default=0, help="random phases' seed (default: %(default)s)")
    design.add_argument("--shape", choices=("flat", "flat_velocity", "prior"), default="flat",
                        help="line amplitudes: flat, flat_velocity, or prior: held down where the preset's "
                        "linear model amplifies (default: %(default)s)")
    design.add_argument("--max-roll", type=float, metavar="RAD",
                        help="the boom's peak roll that the preset's linear model predicts (default: no limit)")
    design.add_argument("--trials", type=int, default=1, help="random starts of the crest-factor optimisation "
                        "(default: %(default)s)")
    design.add_argument("--scenario", metavar="NAME",
                        help="take the excitation from this scenario's 'excitation:' section (e.g. identification): "
                        "the very multisine the simulator plays on --preset")
    design.add_argument("--waveform", metavar="FILE.csv",
                        help="also write one period sampled at --waveform-rate (t, position) for a signal source")
    design.add_argument("--waveform-rate", type=float, default=100.0, metavar="HZ",
                        help="sample rate of --waveform (default: %(default)s)")
    out = parser.add_argument_group("output")
    out.add_argument("-o", "--out", default="model.yaml", metavar="FILE",
                     help="model file to write (default: %(default)s)")
    out.add_argument("--plot", metavar="FILE.png", help="FRF figure (default: the model file's name with _frf.png); "
                     "with --design-excitation, the excitation's figure (none unless asked)")
    out.add_argument("--no-plot", action="store_true", help="do not draw the figure")
    out.add_argument("--json", action="store_true", help="print the fitted parameters and their 1σ as JSON")
    bag = parser.add_argument_group("signals from a bag")
    bag.add_argument("--input-topic", default=ACTUATOR_STATE, help="actuator topic (default: %(default)s)")
    bag.add_argument("--input-field", default="position[0]", help="field of it (default: %(default)s)")
    bag.add_argument("--output-topic", default=ROLL_ESTIMATE, help="boom roll topic (default: %(default)s)")
    bag.add_argument("--output-field", default="roll_to_ground",
                     help="field of it (default: %(default)s; boom_roll when an IMU is fused)")
    bag.add_argument("--sim-truth", action="store_true",
                     help=f"use the simulator's ground truth {SIM_STATE} (actuator_position, boom_roll)")
    bag.add_argument("--time", choices=("auto", "header", "receive"), default="auto",
                     help="time axis: header stamps or bag receive time (default: %(default)s)")
    bag.add_argument("--keep-invalid", action="store_true",
                     help="keep BoomRoll samples flagged invalid (dropped by default)")
    bag.add_argument("--no-pairing-correction", action="store_true",
                     help="take each BoomRoll as the roll at its stamp; by default it is the left and right "
                     "samples at their own times (its age_left, age_right), weighted by the sensors' positions")
    csv_group = parser.add_argument_group("signals from a CSV")
    csv_group.add_argument("--input", dest="input_column", metavar="COL", help="input column (default: the second)")
    csv_group.add_argument("--output", dest="output_column", metavar="COL", help="output column (default: the third)")
    exp = parser.add_argument_group("experiment and FRF")
    exp.add_argument("--start", type=float, metavar="S", help="use data from this time on (s)")
    exp.add_argument("--end", type=float, metavar="S", help="use data up to this time (s)")
    exp.add_argument("--period", type=float, metavar="S", help="excitation period (periodic FRF)")
    exp.add_argument("--excitation", metavar="FILE",
                     help="multisine description (YAML 'excitation:'): its period and excited lines")
    exp.add_argument("--skip-periods", type=int, default=1, metavar="N",
                     help="leading periods dropped as transient (default: %(default)s)")
    exp.add_argument("--estimator", choices=("auto", "periodic", "H1", "H2"), default="auto",
                     help="FRF estimator (default: periodic with a period, else H1)")
    exp.add_argument("--segment", type=float, metavar="S", help="Welch segment length (s)")
    exp.add_argument("--sample-rate", type=float, metavar="HZ", help="rate of the common uniform grid")
    exp.add_argument("--max-gap", type=float, metavar="S", help="longest sampling gap to interpolate across")
    exp.add_argument("--input-delay", type=float, default=0.0, metavar="S",
                     help="the input's known delay from the quantity to its stamps (default: 0)")
    exp.add_argument("--output-delay", type=float, default=0.0, metavar="S",
                     help="the output's known delay, e.g. the ultrasonic sensors' latency from the ping to "
                     "the stamp (default: 0)")
    exp.add_argument("--input-resolution", type=float, metavar="UNIT",
                     help="the input converter's step, added to its noise (default: the potentiometer's, "
                     "range / 2^bits, or the cylinder's position_resolution, from --preset; else 0)")
    exp.add_argument("--fmin", type=float, metavar="HZ", help="lowest line to fit")
    exp.add_argument("--fmax", type=float, metavar="HZ", help="highest line to fit")
    fit = parser.add_argument_group("model")
    fit.add_argument("--orders", type=int, nargs=2, default=(2, 2), metavar=("NUM", "DEN"),
                     help="numerator and denominator orders (default: 2 2)")
    fit.add_argument("--method", choices=("ml", "sk", "levy"), default="ml", help="estimator (default: %(default)s)")
    fit.add_argument("--noise-model", choices=("auto", "eiv", "frf"), default="auto",
                     help="eiv: noise on input and output (periodic data); frf: noise on the FRF")
    fit.add_argument("--no-stable", action="store_true", help="allow unstable poles")
    fit.add_argument("--preset", help="machine preset (or parameter file) whose actuator limits apply")
    fit.add_argument("--input-unit", choices=("rad", "m"), default="rad",
                     help="unit of the actuator coordinate: rad (pulley) or m (cylinder)")


def _read_csv(path: Path, input_column: str | None, output_column: str | None):
    import csv

    import numpy as np

    try:
        with path.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError) as exc:
        raise CommandError(f"cannot read CSV '{path}': {exc}") from exc
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if len(rows) < 2:
        raise CommandError(f"CSV '{path}' needs a header row and data rows")
    header = [h.strip() for h in rows[0]]
    if len(header) < 2:
        raise CommandError(f"CSV '{path}' has {len(header)} column(s); need time and at least one signal")

    def column(name: str | None, default_index: int, what: str) -> int:
        if name is None:
            if default_index >= len(header):
                raise CommandError(f"CSV '{path}' has no column {default_index + 1} for the {what}; "
                                   f"columns: {', '.join(header)}")
            return default_index
        if name not in header:
            raise CommandError(f"CSV '{path}' has no column '{name}' for the {what}; columns: {', '.join(header)}")
        return header.index(name)

    iu = column(input_column, 1, "input")
    iy = column(output_column, 2, "output")
    data = np.empty((len(rows) - 1, 3))
    for r, row in enumerate(rows[1:], start=2):
        for j, c in enumerate((0, iu, iy)):
            try:
                data[r - 2, j] = float(row[c])
            except (IndexError, ValueError):
                cell = row[c] if c < len(row) else ""
                raise CommandError(f"CSV '{path}' row {r}, column '{header[c]}': {cell!r} is not a number") from None
    return data[:, 0], data[:, 1], data[:, 2], header[iu], header[iy]


def _last_of_equal_stamps(t):
    """Which samples to keep for strictly increasing time: of equal stamps the last (a node that
    republishes its latest estimate at a minimum rate repeats its stamp)."""
    import numpy as np

    t = np.asarray(t, dtype=float)
    return np.concatenate([np.diff(t) > 0, [True]]) if t.size else np.ones(0, dtype=bool)


def _sensor_weights(preset: str | None) -> tuple[float, float, str]:
    """Weights of the left and right samples in a roll estimate: y_left / b and -y_right / b, from the
    preset's sensors section (b = y_left - y_right), else a symmetric pair."""
    if preset is None:
        return 0.5, 0.5, "sensors assumed symmetric (no --preset)"
    from boom_slope.config import ConfigError, preset_path, shared_section

    try:
        sensors = shared_section(preset_path(preset), "sensors")
        y_left, y_right = float(sensors["left_y"]), float(sensors["right_y"])
    except (ConfigError, KeyError, TypeError, ValueError) as exc:
        raise CommandError(f"--preset {preset}: cannot read sensors.left_y / right_y ({exc})") from exc
    if not y_left > y_right:
        raise CommandError(f"--preset {preset}: sensors.left_y {y_left} must be left of right_y {y_right}")
    b = y_left - y_right
    return y_left / b, -y_right / b, f"sensors at y = {y_left:g}, {y_right:g} m ({preset})"


def _read_bag(path: Path, args):
    import numpy as np

    from boom_slope.analysis.bagio import BagError, list_topics, read_topics
    from boom_slope.identification.signals import SampleComposition

    if args.sim_truth:
        in_topic, in_field, out_topic, out_field = SIM_STATE, "actuator_position", SIM_STATE, "boom_roll"
    else:
        in_topic, in_field = args.input_topic, args.input_field
        out_topic, out_field = args.output_topic, args.output_field
    requests: dict[str, list[str]] = {in_topic: [in_field]}
    requests.setdefault(out_topic, [])
    if out_field not in requests[out_topic]:
        requests[out_topic].append(out_field)
    try:
        types = {name: info.msgtype for name, info in list_topics(path).items()}
        is_roll = types.get(out_topic) == BOOM_ROLL_TYPE
        drop_invalid = is_roll and not args.keep_invalid
        pairs = is_roll and out_field == "roll_to_ground" and not args.no_pairing_correction
        if drop_invalid:
            requests[out_topic].append("valid")
        if pairs:
            requests[out_topic] += ["age_left", "age_right"]
        data = read_topics(path, requests, time=args.time, start=args.start, end=args.end)
    except BagError as exc:
        raise CommandError(str(exc)) from exc
    su, sy = data[in_topic], data[out_topic]
    t_y, y = sy.time, sy[out_field]
    if is_roll and out_field in ("boom_roll", "field_slope") and np.isnan(y).all():
        raise CommandError(f"'{out_topic}:{out_field}' is NaN throughout: it is set only when a boom IMU is "
                           "fused; use --output-field roll_to_ground")
    keep_y = np.ones(t_y.size, dtype=bool)
    dropped = 0
    if drop_invalid:
        keep_y = sy["valid"] > 0.5
        dropped = int((~keep_y).sum())
        if not keep_y.any():
            raise CommandError(f"every sample on '{out_topic}' is flagged invalid; nothing to identify")
    index_y = np.flatnonzero(keep_y)
    index_y = index_y[_last_of_equal_stamps(t_y[index_y])]
    keep_u = _last_of_equal_stamps(su.time)
    t_u, u = su.time[keep_u], su[in_field][keep_u]
    info = {"input": f"{in_topic}:{in_field}", "output": f"{out_topic}:{out_field}",
            "time": su.time_source if su.time_source == sy.time_source else f"{su.time_source}/{sy.time_source}",
            "input_samples": int(t_u.size), "output_samples": int(index_y.size)}
    repeated = (su.time.size - t_u.size, int(keep_y.sum()) - index_y.size)
    if any(repeated):
        info["repeated_stamps_dropped"] = list(repeated)
    if drop_invalid:
        info["invalid_dropped"] = dropped
    composition = None
    if pairs:
        w_left, w_right, how = _sensor_weights(args.preset)
        ages = np.column_stack([sy["age_left"][index_y], sy["age_right"][index_y]])
        if not np.all(np.isfinite(ages)):
            raise CommandError(f"'{out_topic}' has non-finite age_left/age_right on valid samples; give "
                               "--no-pairing-correction to take each estimate at its stamp")
        composition = SampleComposition(ages, [w_left, w_right], "left and right samples at their ages")
        info["pairing"] = (f"each estimate the left and right samples at their ages (mean {1000 * ages[:, 0].mean():.0f} "
                           f"and {1000 * ages[:, 1].mean():.0f} ms), weights {w_left:.3g}/{w_right:.3g}: {how}")
    return t_u, u, t_y[index_y], y[index_y], info, composition


def _window(t, x, start, end):
    import numpy as np

    keep = np.ones(len(t), dtype=bool)
    if start is not None:
        keep &= t >= start
    if end is not None:
        keep &= t <= end
    return t[keep], x[keep]


def _excitation_spec(args):
    """The excitation to design: a scenario's `excitation:` section (--scenario), else the options."""
    from boom_slope.params import ParameterError
    from boom_slope.sim.excitation import Excitation

    if args.scenario is not None:
        from boom_slope.sim.scenario import ScenarioError, load_scenario

        given = [name for name in ("period", "fmin", "fmax", "max_roll") if getattr(args, name) is not None]
        if given:
            raise CommandError(f"--scenario takes the excitation from the scenario; give no "
                               f"{', '.join('--' + g.replace('_', '-') for g in given)} with it")
        try:
            scenario = load_scenario(args.scenario)
        except (ScenarioError, ParameterError) as exc:
            raise CommandError(str(exc)) from exc
        if scenario.excitation is None:
            raise CommandError(f"scenario '{scenario.name}' has no 'excitation:' section")
        return scenario.excitation
    missing = [name for name in ("preset", "period", "fmin", "fmax") if getattr(args, name) is None]
    if missing:
        raise CommandError(f"--design-excitation needs {', '.join('--' + m for m in missing)} (or --scenario "
                           "for the last)")
    values = {"period": args.period, "frequency_min": args.fmin, "frequency_max": args.fmax, "lines": args.lines,
              "amplitude_fraction": args.amplitude_fraction, "shape": args.shape, "seed": args.seed,
              "trials": args.trials, "max_roll": args.max_roll or 0.0, "settle_periods": 0, "periods": 1}
    for name, value in values.items():
        if isinstance(value, float) and not math.isfinite(value):
            raise CommandError(f"--{name} must be finite, got {value!r}")
    try:
        return Excitation.from_mapping(values, "excitation")
    except ParameterError as exc:
        flag = {"period": "--period", "frequency_min": "--fmin", "frequency_max": "--fmax", "lines": "--lines",
                "amplitude_fraction": "--amplitude-fraction", "seed": "--seed", "trials": "--trials",
                "max_roll": "--max-roll"}.get(exc.name.rsplit(".", 1)[-1], exc.name)
        raise CommandError(f"{flag}: {exc.reason}") from None


def _write_atomically(out: Path, write) -> None:
    if not out.parent.exists():
        raise CommandError(f"directory '{out.parent}' for '{out}' does not exist")
    with replacing(out, out.suffix) as tmp:
        write(str(tmp))


def _design_excitation(args) -> int:
    import numpy as np

    from boom_slope.config import ConfigError
    from boom_slope.params import ParameterError

    if args.source is not None:
        raise CommandError("--design-excitation designs an experiment; give no INPUT with it")
    if args.preset is None and args.scenario is not None:
        raise CommandError("--design-excitation needs --preset: the machine whose actuator plays it")
    if args.max_roll is not None and not (math.isfinite(args.max_roll) and args.max_roll > 0):
        raise CommandError(f"--max-roll must be positive, got {args.max_roll!r}")
    if args.waveform is not None and not (math.isfinite(args.waveform_rate) and args.waveform_rate > 0):
        raise CommandError(f"--waveform-rate must be positive, got {args.waveform_rate!r}")
    spec = _excitation_spec(args)
    from boom_slope.config import load_param_file, preset_path, shared_section
    from boom_slope.identification import IdentificationError
    from boom_slope.identification.excitation import actuator_limits
    from boom_slope.sim.excitation import actuator_limits_of, prior_response

    prior = None
    try:
        path = preset_path(args.preset)
        if load_param_file(path).get("/**", {}).get("machine") is None:
            # an actuator alone: its stroke and speed, centred on its middle, no model of the boom
            limits = actuator_limits(shared_section(path, "actuator"))
            ms = spec.design(limits, None, None, str(args.preset))
        else:
            from boom_slope.sim.compose import load_machine

            machine = load_machine(path)
            limits = actuator_limits_of(machine)
            prior = prior_response(machine)
            ms = spec.multisine(machine)
    except (ConfigError, ParameterError, IdentificationError) as exc:
        raise CommandError(str(exc)) from exc
    outputs = [Path(args.design_excitation)] + ([Path(args.waveform)] if args.waveform else [])
    for out in outputs:
        if not out.parent.exists():
            raise CommandError(f"directory '{out.parent}' for '{out}' does not exist")
    plot_path = Path(args.plot) if args.plot and not args.no_plot else None
    if plot_path is not None:  # the figure first: a failure leaves no file behind
        from boom_slope.identification.plot import plot_excitation

        if not plot_path.parent.exists():
            raise CommandError(f"directory '{plot_path.parent}' for '{plot_path}' does not exist")
        _write_atomically(plot_path, lambda tmp: plot_excitation(
            tmp, ms, unit=limits.unit, position_range=(limits.position_min, limits.position_max),
            speed_limit=limits.speed, prior=prior, max_roll=spec.max_roll or None))
    _write_atomically(outputs[0], ms.write)
    if args.waveform:
        t, x = ms.sample(args.waveform_rate, 1)

        def write_csv(tmp):
            with open(tmp, "w") as fh:
                fh.write(f"t,position_{limits.unit}\n")
                for ti, xi in zip(t, x):
                    fh.write(f"{ti:.6f},{xi:.9g}\n")
        _write_atomically(outputs[1], write_csv)
    roll = None
    if prior is not None:
        g = prior(ms.frequencies_hz)
        from boom_slope.identification.excitation import Constraint

        roll = Constraint("roll", np.abs(g), np.angle(g), 1.0).peak(ms.harmonics, ms.amplitudes, ms.phases,
                                                                     max(256, 32 * int(ms.harmonics.max())))
    info = {"file": str(outputs[0]), "period_s": ms.period_s, "lines": int(ms.harmonics.size),
            "frequency_range_hz": [float(ms.frequencies_hz[0]), float(ms.frequencies_hz[-1])],
            "centre": ms.offset, "peak_deviation": ms.peak(0), "peak_speed": ms.peak(1),
            "crest_factor": ms.crest_factor(), "unit": limits.unit, "speed_limit": limits.speed,
            "predicted_peak_roll": roll, "shape": spec.shape, "max_roll": spec.max_roll or None,
            "waveform": str(outputs[1]) if args.waveform else None,
            "plot": str(plot_path) if plot_path is not None else None}
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        print(f"wrote {outputs[0]}: {info['lines']} lines {info['frequency_range_hz'][0]:.4g}..{info['frequency_range_hz'][1]:.4g} Hz, "
              f"period {ms.period_s:g} s, {ms.offset:.4g} ± {info['peak_deviation']:.4g} {limits.unit}, peak speed "
              f"{info['peak_speed']:.4g} {limits.unit}/s (limit {limits.speed:.4g}), crest factor {info['crest_factor']:.2f}"
              + (f", boom roll up to {roll:.3g} rad by the preset's linear model" if roll is not None else ""))
        if args.waveform:
            print(f"wrote {outputs[1]}: one period at {args.waveform_rate:g} Hz")
        if plot_path is not None:
            print(f"wrote {plot_path}")
    return 0


def _input_resolution(args) -> float:
    """--input-resolution, else the preset's potentiometer step (range / 2^bits) or the cylinder's
    position_resolution, else 0."""
    if args.input_resolution is not None:
        if not (math.isfinite(args.input_resolution) and args.input_resolution >= 0):
            raise CommandError(f"--input-resolution must be ≥ 0, got {args.input_resolution!r}")
        return float(args.input_resolution)
    if args.preset is None or args.sim_truth:
        return 0.0
    from boom_slope.models import load_suspension

    try:
        act = load_suspension(args.preset).actuator
    except ValueError as exc:
        raise CommandError(f"--preset {args.preset}: {exc}") from exc
    if act.get("type", "dc_motor_pulley") == "dc_motor_pulley":
        return float(act["potentiometer_range"]) / 2 ** int(act["potentiometer_bits"])
    return float(act.get("position_resolution", 0.0))


def run(args: argparse.Namespace) -> int:
    if args.design_excitation:
        return _design_excitation(args)
    if args.source is None:
        raise CommandError("give INPUT (a bag or CSV), or --design-excitation FILE")

    from boom_slope.identification import IdentificationError
    from boom_slope.identification.excitation import Multisine
    from boom_slope.identification.modelfile import write_model_file
    from boom_slope.identification.pipeline import identify

    source = Path(args.source)
    if not source.exists():
        raise CommandError(f"input '{source}' does not exist")
    for name in ("period", "segment", "sample_rate", "max_gap", "fmin", "fmax"):
        value = getattr(args, name)
        if value is not None and not (math.isfinite(value) and value > 0):
            raise CommandError(f"--{name.replace('_', '-')} must be positive, got {value!r}")
    if args.skip_periods < 0:
        raise CommandError(f"--skip-periods must be 0 or more, got {args.skip_periods}")
    for name in ("input_delay", "output_delay"):
        value = getattr(args, name)
        if not (math.isfinite(value) and -1.0 <= value <= 10.0):
            raise CommandError(f"--{name.replace('_', '-')} must be a delay within -1..10 s, got {value!r}")
    unused = [flag for flag, given in (("--scenario", args.scenario), ("--shape", args.shape != "flat"),
                                       ("--max-roll", args.max_roll), ("--waveform", args.waveform)) if given]
    if unused:
        raise CommandError(f"{', '.join(unused)} belong(s) to --design-excitation")
    if args.preset is not None:
        from boom_slope.config import ConfigError, preset_path

        try:
            preset_path(args.preset)
        except ConfigError as exc:
            raise CommandError(str(exc)) from exc
    period, harmonics = args.period, None
    if args.excitation:
        try:
            ms = Multisine.read(args.excitation)
        except IdentificationError as exc:
            raise CommandError(str(exc)) from exc
        if period is not None and abs(period - ms.period_s) > 1e-9 * ms.period_s:
            raise CommandError(f"--period {period} disagrees with the excitation file's period {ms.period_s}")
        period, harmonics = ms.period_s, ms.harmonics
    if args.estimator == "periodic" and period is None:
        raise CommandError("--estimator periodic needs --period or --excitation")
    if args.estimator in ("H1", "H2"):
        period, harmonics = None, None

    if source.suffix.lower() == ".csv":
        t, u, y, in_name, out_name = _read_csv(source, args.input_column, args.output_column)
        t_u, u = _window(t, u, args.start, args.end)
        t_y, y = _window(t, y, args.start, args.end)
        info = {"input": f"csv column '{in_name}'", "output": f"csv column '{out_name}'",
                "input_samples": int(t_u.size), "output_samples": int(t_y.size)}
        composition = None
    else:
        t_u, u, t_y, y, info, composition = _read_bag(source, args)
    resolution = _input_resolution(args)
    if resolution:
        info["input_resolution"] = resolution
    if args.input_delay or args.output_delay:
        info["delays_s"] = [args.input_delay, args.output_delay]
    frequency_range = None
    if args.fmin is not None or args.fmax is not None:
        frequency_range = (args.fmin or 0.0, args.fmax or math.inf)
    try:
        result = identify(
            t_u, u, t_y, y, orders=tuple(args.orders), stable=not args.no_stable, method=args.method,
            noise_model=args.noise_model, period=period, harmonics=harmonics, skip_periods=args.skip_periods,
            estimator=args.estimator, segment_s=args.segment, sample_rate=args.sample_rate,
            frequency_range=frequency_range, max_gap=args.max_gap, output_composition=composition,
            input_delay=args.input_delay, output_delay=args.output_delay, input_resolution=resolution,
            input_name="actuator_position", output_name="boom_roll")
    except IdentificationError as exc:
        raise CommandError(str(exc)) from exc
    fit, frf = result.fit, result.frf
    out_path = Path(args.out)
    plot_path = None if args.no_plot else Path(args.plot) if args.plot else out_path.with_name(out_path.stem + "_frf.png")
    for p in (out_path, plot_path):
        if p is not None and not p.parent.exists():
            raise CommandError(f"directory '{p.parent}' for '{p}' does not exist")
    source_info = {"file": str(source), **info, "excitation": result.excitation}
    fit_extra = {"estimator": frf.method, "averages": None if frf.averages is None else float(frf.averages),
                 "resolution_hz": None if frf.resolution_hz is None else float(frf.resolution_hz),
                 "warnings": list(result.warnings)}
    tmp_plot = None
    try:
        if plot_path is not None:
            from boom_slope.identification.plot import plot_frf_fit

            tmp_plot = staged_file(plot_path, ".png")
            plot_frf_fit(tmp_plot, frf, fit, input_unit=args.input_unit,
                         title=f"FRF boom roll / actuator position: "
                               f"{source.parent.name + '/' if source.name == 'bag' else ''}{source.name}")
        write_model_file(out_path, fit, input_name="actuator_position", output_name="boom_roll",
                         input_unit=args.input_unit, source=source_info, preset=args.preset, fit_extra=fit_extra)
        if tmp_plot is not None:
            os.replace(tmp_plot, plot_path)
            tmp_plot = None
    finally:
        if tmp_plot is not None:
            tmp_plot.unlink(missing_ok=True)
    for w in result.warnings:
        print(f"boom-slope identify: warning: {w}", file=sys.stderr)
    res = fit.resonance
    anti = fit.antiresonance
    if args.json:
        doc = {
            "parameters": {name: {"value": float(v), "std": float(s)}
                           for name, v, s in zip(fit.parameters, fit.values, fit.std)},
            "num": [float(v) for v in fit.num], "den": [float(v) for v in fit.den],
            "natural_frequency_hz": None if res is None else res.frequency_hz,
            "natural_frequency_std_hz": None if res is None else res.frequency_std_hz,
            "damping_ratio": None if res is None else res.damping_ratio,
            "damping_ratio_std": None if res is None else res.damping_std,
            "antiresonance_hz": None if anti is None else anti.frequency_hz,
            "antiresonance_std_hz": None if anti is None else anti.frequency_std_hz,
            "antiresonance_damping": None if anti is None else anti.damping_ratio,
            "antiresonance_damping_std": None if anti is None else anti.damping_std,
            "method": fit.method, "noise_model": fit.noise_model, "cost": fit.cost,
            "expected_cost": fit.expected_cost if math.isfinite(fit.expected_cost) else None,
            "cost_std": fit.cost_std, "lines": fit.lines, "frequency_range_hz": list(fit.frequency_range_hz),
            "excitation": result.excitation, "model_file": str(out_path),
            "plot": None if plot_path is None else str(plot_path), "warnings": list(result.warnings),
        }
        print(json.dumps(doc, indent=2))
    else:
        print(f"{result.excitation}; fitted {fit.lines} lines, {fit.frequency_range_hz[0]:.4g}.."
              f"{fit.frequency_range_hz[1]:.4g} Hz ({fit.method}, {fit.noise_model} noise model)")
        for name, v, s in zip(fit.parameters, fit.values, fit.std):
            print(f"  {name:4s} = {v: .6g} ± {s:.2g}")
        if res is not None:
            print(f"  resonance      {res.frequency_hz:.5g} ± {res.frequency_std_hz:.2g} Hz, "
                  f"ζ = {res.damping_ratio:.4g} ± {res.damping_std:.2g}")
        if anti is not None:
            print(f"  anti-resonance {anti.frequency_hz:.5g} ± {anti.frequency_std_hz:.2g} Hz, "
                  f"ζ = {anti.damping_ratio:.4g} ± {anti.damping_std:.2g}")
        std = f" ± {fit.cost_std:.2g}" if fit.cost_std is not None else ""
        expected = f"expected {fit.expected_cost:.5g}{std}" if math.isfinite(fit.expected_cost) else \
            "no expected value with so few periods"
        print(f"  cost {fit.cost:.5g}, {expected}")
        print(f"wrote {out_path}" + (f" and {plot_path}" if plot_path is not None else ""))
    return 0
