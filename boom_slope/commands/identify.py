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
 4. design the controller from the model file (boom_slope.tuning.plant.plant_from_model_file reads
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

from boom_slope import topics
from boom_slope.commands import CommandError
from boom_slope.files import replacing, staged_file

NAME = "identify"
HELP = "bag or CSV -> FRF -> maximum-likelihood transfer function -> model YAML and FRF figure"
ORDER = 20

ACTUATOR_STATE = topics.absolute(topics.ACTUATOR_STATE)
ROLL_ESTIMATE = topics.absolute(topics.ROLL_ESTIMATE)
SIM_STATE = topics.absolute(topics.SIM_STATE)
BOOM_ROLL_TYPE = "boom_slope_msgs/msg/BoomRoll"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("source", metavar="INPUT", nargs="*",
                        help="rosbag2 directory (or its .mcap/.db3 file) or a table (CSV, .txt: commas, tabs or "
                        "spaces, # comments); several are records of one plant (repeats of a sweep, other "
                        "experiments), combined")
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
    out.add_argument("--frf-csv", metavar="FILE.csv", help="the measured FRF with its 1σ and coherence, and the "
                     "model at the same lines (default: the model file's name with _frf.csv)")
    out.add_argument("--no-frf-csv", action="store_true", help="do not write the FRF table")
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
    bag.add_argument("--reference", metavar="TOPIC:FIELD",
                     help="closed loop: the excitation added inside the loop (e.g. /boom/controller/status:setpoint "
                     "in MANUAL); the FRF is estimated through it (default: closed-loop bags are refused)")
    bag.add_argument("--allow-closed-loop", action="store_true",
                     help="take a closed-loop bag without a reference (the estimate is biased towards -1/C)")
    bag.add_argument("--no-pairing-correction", action="store_true",
                     help="take each BoomRoll as the roll at its stamp; by default it is the left and right "
                     "samples at their own times (its age_left, age_right), weighted by the sensors' positions")
    csv_group = parser.add_argument_group("signals from a table (CSV or text)")
    csv_group.add_argument("--input", dest="input_column", metavar="COL",
                           help="input column, by name or number (default: one named like the actuator, e.g. "
                           "actuator_position, position, gamma, u; else the first that is not time or a counter)")
    csv_group.add_argument("--output", dest="output_column", metavar="COL",
                           help="output column (default: one named like the roll, e.g. boom_roll, roll, theta, y)")
    csv_group.add_argument("--time-column", metavar="COL", help="time column (default: t/time/stamp, else the first)")
    csv_group.add_argument("--no-header", action="store_true",
                           help="the table has no header row (columns 1, 2, 3, ...); refused without this flag")
    exp = parser.add_argument_group("experiment and FRF")
    exp.add_argument("--start", type=float, metavar="S", help="use data from this time on (s)")
    exp.add_argument("--end", type=float, metavar="S", help="use data up to this time (s)")
    exp.add_argument("--period", type=float, metavar="S", help="excitation period (periodic FRF)")
    exp.add_argument("--excitation", metavar="FILE",
                     help="multisine description (YAML 'excitation:'): its period and excited lines")
    exp.add_argument("--skip-periods", type=int, default=1, metavar="N",
                     help="leading periods dropped as transient (default: %(default)s)")
    exp.add_argument("--estimator", choices=("auto", "periodic", "LPM", "H1", "H2"), default="auto",
                     help="FRF estimator: periodic (a multisine's whole periods), LPM (the local polynomial method: "
                     "sweeps, steps, noise, operating data, one record or several), H1/H2 (Welch) (default: "
                     "periodic with a period, else LPM)")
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
    fit.add_argument("--orders", type=int, nargs=2, metavar=("NUM", "DEN"),
                     help="numerator and denominator orders (default: found by the order scan)")
    fit.add_argument("--max-order", type=int, default=4, metavar="N",
                     help="highest denominator order of the scan (default: %(default)s)")
    fit.add_argument("--criterion", choices=("cost", "mdl", "aic"), default="cost",
                     help="order criterion: cost (the fewest parameters whose ML cost passes the misfit test), or "
                     "the lowest MDL or AIC among those that pass (default: %(default)s)")
    fit.add_argument("--delay", default="auto", metavar="S|auto",
                     help="the model's pure delay e^(-s tau) in seconds, or auto: estimated in the ML fit and kept "
                     "when the criterion says it is worth its parameter (default: %(default)s)")
    fit.add_argument("--max-delay", type=float, metavar="S",
                     help="longest delay the estimate's starts scan (default: 0.1 s)")
    fit.add_argument("--method", choices=("ml", "sk", "levy"), default="ml", help="estimator (default: %(default)s)")
    fit.add_argument("--noise-model", choices=("auto", "eiv", "frf"), default="auto",
                     help="eiv: noise on input and output (periodic data); frf: noise on the FRF")
    fit.add_argument("--no-stable", action="store_true", help="allow unstable poles")
    fit.add_argument("--preset", help="machine preset (or parameter file) whose actuator limits apply")
    fit.add_argument("--input-unit", choices=("rad", "m"),
                     help="unit of the actuator coordinate: rad (pulley) or m (cylinder) (default: the signal's "
                     "unit when the table names it, else --preset's actuator's, else rad)")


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

    if args.source:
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
    from boom_slope.identification import IdentificationError
    from boom_slope.identification.measurement import preset_input_resolution

    try:
        return preset_input_resolution(args.preset)
    except IdentificationError as exc:
        raise CommandError(f"--{exc}") from exc


def _delay_option(text: str) -> float | str:
    if text == "auto":
        return "scan"
    try:
        value = float(text)
    except ValueError:
        raise CommandError(f"--delay must be seconds or auto, got {text!r}") from None
    if not (math.isfinite(value) and 0.0 <= value <= 10.0):
        raise CommandError(f"--delay must be within 0..10 s, got {value!r}")
    return value


def write_frf_csv(path, frf, fit, *, input_unit: str, output_unit: str, excitation: str) -> None:
    """The measured FRF line by line with its 1σ (of G, circular complex) and coherence, and the
    model at the same lines: a table with # comments that spreadsheets and numpy.loadtxt read."""
    import numpy as np

    model = fit.response(frf.frequency_hz)
    coh = frf.coherence if frf.coherence is not None else np.full(frf.lines, np.nan)
    g = frf.response
    unit = f"{output_unit}/{input_unit}"
    with open(path, "w") as fh:
        fh.write(f"# boom_slope identify: measured FRF ({frf.method}) {frf.output_name} / {frf.input_name}, {unit}\n")
        fh.write(f"# {excitation}\n")
        fh.write("# std: 1 sigma of the complex estimate (E|G_hat - G|^2)^0.5; coherence: NaN when the estimator has none\n")
        fh.write("frequency_hz,re,im,magnitude,phase_rad,std,coherence,model_re,model_im\n")
        for i in range(frf.lines):
            fh.write(f"{frf.frequency_hz[i]:.9g},{g[i].real:.9g},{g[i].imag:.9g},{abs(g[i]):.9g},{np.angle(g[i]):.9g},"
                     f"{frf.std[i]:.6g},{coh[i]:.6g},{model[i].real:.9g},{model[i].imag:.9g}\n")


def run(args: argparse.Namespace) -> int:
    if args.design_excitation:
        return _design_excitation(args)
    if not args.source:
        raise CommandError("give INPUT (one or more bags or tables), or --design-excitation FILE")

    from boom_slope.identification import IdentificationError
    from boom_slope.identification.excitation import Multisine
    from boom_slope.identification.measurement import read_measurement
    from boom_slope.identification.modelfile import write_model_file
    from boom_slope.identification.pipeline import identify_records
    from boom_slope.identification.sources import BagSelection

    sources = [Path(p) for p in args.source]
    for source in sources:
        if not source.exists():
            raise CommandError(f"input '{source}' does not exist")
    for name in ("period", "segment", "sample_rate", "max_gap", "fmin", "fmax", "max_delay"):
        value = getattr(args, name)
        if value is not None and not (math.isfinite(value) and value > 0):
            raise CommandError(f"--{name.replace('_', '-')} must be positive, got {value!r}")
    if args.skip_periods < 0:
        raise CommandError(f"--skip-periods must be 0 or more, got {args.skip_periods}")
    for name in ("input_delay", "output_delay"):
        value = getattr(args, name)
        if not (math.isfinite(value) and -1.0 <= value <= 10.0):
            raise CommandError(f"--{name.replace('_', '-')} must be a delay within -1..10 s, got {value!r}")
    if not 1 <= args.max_order <= 8:
        raise CommandError(f"--max-order must be 1..8, got {args.max_order}")
    delay = _delay_option(args.delay)
    unused = [flag for flag, given in (("--scenario", args.scenario), ("--shape", args.shape != "flat"),
                                       ("--max-roll", args.max_roll), ("--waveform", args.waveform)) if given]
    if unused:
        raise CommandError(f"{', '.join(unused)} belong(s) to --design-excitation")
    # the actuator coordinate's unit where the records do not name it: the preset's actuator's (a
    # hydraulic cylinder's m; before, rad, which made commissioning a cylinder machine fail at its design)
    default_unit = "rad"
    if args.preset is not None:
        from boom_slope.config import ConfigError, preset_path, shared_section
        from boom_slope.identification.excitation import actuator_limits
        from boom_slope.params import ParameterError

        try:
            default_unit = actuator_limits(shared_section(preset_path(args.preset), "actuator")).unit
        except (ConfigError, ParameterError, IdentificationError) as exc:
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
    if args.estimator in ("H1", "H2", "LPM"):
        period, harmonics = None, None
    estimator = args.estimator
    if estimator == "auto" and period is None and args.segment is not None:
        estimator = "H1"  # a Welch segment asks for Welch
    selection = BagSelection(
        input_topic=args.input_topic, input_field=args.input_field, output_topic=args.output_topic,
        output_field=args.output_field, reference=args.reference, sim_truth=args.sim_truth, time=args.time,
        start=args.start, end=args.end, keep_invalid=args.keep_invalid,
        pairing_correction=not args.no_pairing_correction, preset=args.preset,
        allow_closed_loop=args.allow_closed_loop)
    try:
        measurement = read_measurement(sources, selection, input_unit=args.input_unit, default_unit=default_unit,
                                       input_column=args.input_column,
                             output_column=args.output_column, time_column=args.time_column,
                             header=False if args.no_header else None)
    except IdentificationError as exc:
        raise CommandError(str(exc)) from exc
    measured, records = measurement.signals, list(measurement.records)
    input_unit, output_unit = measurement.input_unit, measurement.output_unit
    input_name, output_name = measurement.input_name, measurement.output_name
    resolution = _input_resolution(args)
    frequency_range = None
    if args.fmin is not None or args.fmax is not None:
        frequency_range = (args.fmin or 0.0, args.fmax or math.inf)
    try:
        result = identify_records(
            records, orders=None if args.orders is None else tuple(args.orders), delay=delay,
            max_order=args.max_order, criterion=args.criterion, stable=not args.no_stable, method=args.method,
            noise_model=args.noise_model, max_delay=args.max_delay, period=period, harmonics=harmonics,
            skip_periods=args.skip_periods, estimator=estimator, segment_s=args.segment,
            sample_rate=args.sample_rate, frequency_range=frequency_range, max_gap=args.max_gap,
            input_delay=args.input_delay, output_delay=args.output_delay, input_resolution=resolution,
            input_name=input_name, output_name=output_name)
    except IdentificationError as exc:
        raise CommandError(str(exc)) from exc
    fit, frf = result.fit, result.frf
    out_path = Path(args.out)
    plot_path = None if args.no_plot else Path(args.plot) if args.plot else out_path.with_name(out_path.stem + "_frf.png")
    csv_path = None if args.no_frf_csv else Path(args.frf_csv) if args.frf_csv else \
        out_path.with_name(out_path.stem + "_frf.csv")
    for p in (out_path, plot_path, csv_path):
        if p is not None and not p.parent.exists():
            raise CommandError(f"directory '{p.parent}' for '{p}' does not exist")
    infos = []
    for m, src in zip(measured, sources):
        info = {"file": str(src), **m.notes}
        if m.input_unit or m.output_unit:
            info["units"] = [m.input_unit, m.output_unit]
        infos.append(info)
    source_info = dict(infos[0]) if len(infos) == 1 else {"file": str(sources[0]), "records": infos}
    if resolution:
        source_info["input_resolution"] = resolution
    if args.input_delay or args.output_delay:
        source_info["delays_s"] = [args.input_delay, args.output_delay]
    source_info["excitation"] = result.excitation
    fit_extra = {"estimator": frf.method, "averages": None if frf.averages is None else float(frf.averages),
                 "resolution_hz": None if frf.resolution_hz is None else float(frf.resolution_hz),
                 "records": len(records), "warnings": list(result.warnings)}
    if result.scan is not None:
        fit_extra["order_scan"] = {"criterion": result.scan.criterion, "summary": result.scan.summary,
                                   "candidates": result.scan.table()}
    if result.validation:
        fit_extra["validation"] = [v.summary() for v in result.validation]
    if frf.coherence is not None:
        fit_extra["coherence_min"] = float(min(frf.coherence))
        fit_extra["coherence_median"] = float(sorted(frf.coherence)[frf.lines // 2])
    staged = []
    try:
        if plot_path is not None:
            from boom_slope.identification.plot import plot_frf_fit

            tmp_plot = staged_file(plot_path, ".png")
            staged.append((tmp_plot, plot_path))
            label = sources[0].parent.name + "/" + sources[0].name if sources[0].name == "bag" else sources[0].name
            more = f" and {len(sources) - 1} more" if len(sources) > 1 else ""
            plot_frf_fit(tmp_plot, frf, fit, input_unit=input_unit, output_unit=output_unit,
                         validation=result.validation,
                         title=f"FRF {output_name} / {input_name}: {label}{more}")
        if csv_path is not None:
            tmp_csv = staged_file(csv_path, ".csv")
            staged.append((tmp_csv, csv_path))
            write_frf_csv(tmp_csv, frf, fit, input_unit=input_unit, output_unit=output_unit,
                          excitation=result.excitation)
        write_model_file(out_path, fit, input_name="actuator_position", output_name="boom_roll",
                         input_unit=input_unit, output_unit=output_unit, source=source_info, preset=args.preset,
                         fit_extra=fit_extra)
        for tmp, final in staged:
            os.replace(tmp, final)
        staged = []
    finally:
        for tmp, _ in staged:
            tmp.unlink(missing_ok=True)
    for w in result.warnings:
        print(f"boom-slope identify: warning: {w}", file=sys.stderr)
    res = fit.resonance
    anti = fit.antiresonance
    if args.json:
        doc = {
            "parameters": {name: {"value": float(v), "std": float(sd)}
                           for name, v, sd in zip(fit.parameters, fit.values, fit.std)},
            "orders": list(fit.orders),
            "num": [float(v) for v in fit.num], "den": [float(v) for v in fit.den],
            "delay_s": fit.delay_s, "delay_std_s": fit.delay_std_s,
            "natural_frequency_hz": None if res is None else res.frequency_hz,
            "natural_frequency_std_hz": None if res is None else res.frequency_std_hz,
            "damping_ratio": None if res is None else res.damping_ratio,
            "damping_ratio_std": None if res is None else res.damping_std,
            "antiresonance_hz": None if anti is None else anti.frequency_hz,
            "antiresonance_std_hz": None if anti is None else anti.frequency_std_hz,
            "antiresonance_damping": None if anti is None else anti.damping_ratio,
            "antiresonance_damping_std": None if anti is None else anti.damping_std,
            "dc_gain": fit.dc_gain, "dc_gain_std": fit.dc_gain_sigma,
            "method": fit.method, "noise_model": fit.noise_model, "cost": fit.cost,
            "expected_cost": fit.expected_cost if math.isfinite(fit.expected_cost) else None,
            "cost_std": fit.cost_std, "covariance_scale": fit.covariance_scale, "lines": fit.lines,
            "frequency_range_hz": list(fit.frequency_range_hz), "estimator": frf.method, "records": len(records),
            "excitation": result.excitation, "model_file": str(out_path),
            "plot": None if plot_path is None else str(plot_path),
            "frf_csv": None if csv_path is None else str(csv_path),
            "order_scan": None if result.scan is None else result.scan.table(),
            "validation": [v.summary() for v in result.validation],
            "warnings": list(result.warnings),
        }
        print(json.dumps(doc, indent=2))
    else:
        print(f"{result.excitation}; fitted {fit.lines} lines, {fit.frequency_range_hz[0]:.4g}.."
              f"{fit.frequency_range_hz[1]:.4g} Hz ({fit.method}, {fit.noise_model} noise model), orders "
              f"{fit.orders[0]}, {fit.orders[1]}")
        for name, v, sd in zip(fit.parameters, fit.values, fit.std):
            print(f"  {name:4s} = {v: .6g} ± {sd:.2g}")
        if fit.delay_std_s is not None:
            print(f"  delay          {1000 * fit.delay_s:.4g} ± {1000 * fit.delay_std_s:.2g} ms")
        elif fit.delay_s:
            print(f"  delay          {1000 * fit.delay_s:.4g} ms (given)")
        if res is not None:
            print(f"  resonance      {res.frequency_hz:.5g} ± {res.frequency_std_hz:.2g} Hz, "
                  f"ζ = {res.damping_ratio:.4g} ± {res.damping_std:.2g}")
        if anti is not None:
            print(f"  anti-resonance {anti.frequency_hz:.5g} ± {anti.frequency_std_hz:.2g} Hz, "
                  f"ζ = {anti.damping_ratio:.4g} ± {anti.damping_std:.2g}")
        if fit.dc_gain is not None:
            print(f"  DC gain        {fit.dc_gain:.5g} ± {fit.dc_gain_sigma:.2g} {output_unit}/{input_unit}")
        std = f" ± {fit.cost_std:.2g}" if fit.cost_std is not None else ""
        expected = f"expected {fit.expected_cost:.5g}{std}" if math.isfinite(fit.expected_cost) else \
            "no expected value with so few periods"
        scaled = f"; σ widened ×{math.sqrt(fit.covariance_scale):.3g}" if fit.covariance_scale != 1.0 else ""
        print(f"  cost {fit.cost:.5g}, {expected}{scaled}")
        for v in result.validation:
            print(f"  validation {v.name}: fit {v.fit_percent:.1f} %, residual "
                  f"{'white' if v.white else 'not white'} (max |ρ| {max(abs(v.autocorrelation)):.3g}, "
                  f"bound {v.bound:.3g})")
        outs = [str(out_path)] + [str(p) for p in (plot_path, csv_path) if p is not None]
        print(f"wrote {', '.join(outs)}")
    return 0
