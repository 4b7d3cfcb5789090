"""Design the slope controller for a machine: the paper's root-locus lead design and an LQG design
beside it, both under the actuator's stroke, speed and power limits, the sensor noise and the loop's
delays; the better one, measured on a slanted step in the machine's in-process simulator (the same
cores the node graph runs), goes into a ROS parameter file for the slope_controller node. It is the
design `boom-slope simulate` runs for the preset's controller variant.

MODEL is a machine preset (`lab_cable`, or a parameter file), an identified model file (the YAML
`boom-slope identify` writes; its `preset:` gives the actuator limits and the simulator it is measured
in, or give the limits here), or one of the reference plants of known structure
(`reference:paper_pendulum`, `reference:lab_cable`; measured on the linear plant).

    boom-slope design lab_cable -o config/lab_cable_controller.yaml --plots runs/design
    ros2 run boom_slope slope_controller --ros-args --params-file config/lab_cable_controller.yaml
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

from boom_slope.commands import CommandError

NAME = "design"
HELP = "controller design: model -> slope_controller parameter file, margins, plots"
ORDER = 30


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("model", metavar="MODEL", help="preset, identified model file, or reference:NAME")
    parser.add_argument("-o", "--output", type=Path, help="write the slope_controller parameter file here")
    parser.add_argument("--design", choices=("best", "paper_lead", "lqg"), default="best",
                        help="which design goes into the file (default: the better one, measured)")
    parser.add_argument("--json", action="store_true", help="print the full design report as JSON")
    parser.add_argument("--plots", type=Path, metavar="DIR", help="write root locus, Bode, step and "
                        "transmissibility figures (PNG) here")
    parser.add_argument("--loop-rate", type=float, help="controller rate, Hz (default: the preset's loop, 50)")
    parser.add_argument("--delay", type=float, help="measurement + compute + transport delay, s (default: the "
                        "preset's sensors and loop)")
    parser.add_argument("--noise-std", type=float, help="roll measurement noise, rad (default: the preset's "
                        "sensors)")
    parser.add_argument("--linear", action="store_true", help="measure the designs on the linear plant with "
                        "the actuator's limits instead of the simulator (faster, less faithful)")
    parser.add_argument("--damped-redesign", action="store_true", help="design the slope loop again on the "
                        "plant with the boom gyro's rate damping closed inside, the feedback-only loop kept as its "
                        "fallback for a lost gyro (off by default: with a frame IMU it measured no better, and it "
                        "doubles the design time)")
    parser.add_argument("--step-deg", type=float, default=5.0, help="slanted design step, degrees (default 5)")
    parser.add_argument("--noise-bandwidth-hz", type=float, help="low-pass / dominant-pole bound, Hz "
                        "(default: 4x the resonance)")
    limits = parser.add_argument_group("actuator limits for an identified model without a preset")
    limits.add_argument("--stroke", type=float, nargs=2, metavar=("MIN", "MAX"), help="actuator stroke (rad or m)")
    limits.add_argument("--max-velocity", type=float, help="actuator speed limit (rad/s or m/s)")
    limits.add_argument("--max-power", type=float, help="actuator mechanical power, W")


def load_plant(model: str, args: argparse.Namespace | None = None):
    """MODEL -> (Plant, the simulator's Machine to measure it in or None): `boom_slope.tuning.design
    .load_plant`, with --stroke/--max-velocity/--max-power as an identified model's actuator limits."""
    from boom_slope.control.plant import ActuatorLimits, PlantError
    from boom_slope.params import ParameterError
    from boom_slope.tuning.design import load_plant as tuning_load_plant

    actuator = None
    if args is not None and (args.stroke or args.max_velocity):
        if not (args.stroke and args.max_velocity):
            raise CommandError("give both --stroke MIN MAX and --max-velocity (and --max-power)")
        actuator = ActuatorLimits(position_min=args.stroke[0], position_max=args.stroke[1],
                                  max_velocity=args.max_velocity, max_power=args.max_power)
    try:
        return tuning_load_plant(model, actuator)
    except PlantError as exc:
        raise CommandError(str(exc)) from exc
    except (ParameterError, ValueError) as exc:  # a ConfigError too
        raise CommandError(f"{model}: {exc}") from exc


def identified_delay(model: str) -> float:
    """model.delay_s of an identified model file (boom_slope.identification.modelfile: the model's
    pure delay); 0 for a preset, a reference or a model without one."""
    import math
    from pathlib import Path

    import yaml

    if model.startswith("reference:") or not Path(model).is_file():
        return 0.0
    try:
        doc = yaml.safe_load(Path(model).read_text())
    except (OSError, yaml.YAMLError):
        return 0.0  # load_plant says what is wrong with it
    entry = doc.get("model") if isinstance(doc, dict) else None
    if not isinstance(entry, dict) or entry.get("kind") != "transfer_function":
        return 0.0  # a preset file: no model in it
    delay = entry.get("delay_s", 0.0)
    delay = 0.0 if delay is None else delay
    if isinstance(delay, bool) or not isinstance(delay, (int, float)) or not math.isfinite(delay) or delay < 0:
        raise CommandError(f"model file '{model}': 'model.delay_s' must be a finite number >= 0 (s), got {delay!r}")
    return float(delay)


def _boom_gyro(machine) -> bool:
    """The preset fits a boom IMU whose gyro the estimator fuses: the design damps the resonance from it."""
    from boom_slope.sim.compose import estimator_values, imu_spec

    return bool(imu_spec(machine).boom) and bool(estimator_values(machine)["fuse_gyro"])


def run(args: argparse.Namespace) -> int:
    import json

    from boom_slope.control.design import design_all
    from boom_slope.control.evaluate import SlantedStep
    from boom_slope.control.params import (
        complete_values,
        design_parameters,
        validate_values,
        write_param_file,
    )
    from boom_slope.control.plant import PlantError
    from boom_slope.control.report import report, summary
    from boom_slope.control.requirements import DesignError, DesignOptions
    from boom_slope.tuning.simulated import design_machine

    if args.output is None and not args.json and args.plots is None:
        raise CommandError("nothing to do: give -o FILE.yaml, --json or --plots DIR")
    plant, machine = load_plant(args.model, args)
    # an identified model's own pure delay (model.delay_s: what identify found beyond the sensors'
    # known latency) is in the loop too: added to the preset's loop delay unless --delay says all
    model_delay = identified_delay(args.model)
    delay = args.delay if args.delay is not None else (plant.delay + model_delay if model_delay > 0 else None)
    try:
        plant = plant.with_loop(args.loop_rate, delay, args.noise_std)
    except PlantError as exc:
        raise CommandError(str(exc)) from exc
    if not 0.1 <= args.step_deg <= 30.0:
        raise CommandError(f"--step-deg {args.step_deg} outside [0.1, 30] degrees")
    options = DesignOptions(
        scenario=SlantedStep(amplitude=math.radians(args.step_deg)),
        noise_bandwidth=2 * math.pi * args.noise_bandwidth_hz if args.noise_bandwidth_hz else None,
        rate_damping=machine is not None and _boom_gyro(machine), damped_redesign=args.damped_redesign)
    try:
        if machine is not None and not args.linear:
            ds = design_machine(machine, plant, options, measure_passive=True)
        else:
            ds = design_all(plant, options)
        chosen = ds.design(None if args.design == "best" else args.design)
    except DesignError as exc:
        raise CommandError(str(exc)) from exc
    except (ArithmeticError, ValueError) as exc:  # the simulator could not run the machine
        raise CommandError(f"{args.model}: measuring the designs in the simulator failed ({type(exc).__name__}: "
                           f"{exc}); --linear measures them on the linear plant") from exc
    values = complete_values(design_parameters(chosen))
    reason = validate_values(values)
    if reason is not None:  # the node would refuse it: say so now rather than at start-up
        raise CommandError(f"the node would refuse this design: {reason}")
    rep = report(ds)
    plots = []
    if args.plots is not None:
        from boom_slope.control.plots import all_plots

        plots = [str(p) for p in all_plots(ds, args.plots)]
    if args.output is not None:
        a = ds.results[chosen.kind].analysis
        m = a.margins
        header = "\n".join([
            f"slope_controller parameters: {chosen.name} ({chosen.kind}) for {plant.name}",
            f"written by `boom-slope design {args.model}`; load with --ros-args --params-file {args.output.name}",
            f"dominant closed-loop damping {a.dominant_damping:.3f}; gain margin {m.gain_margin_db:.1f} dB, "
            f"phase margin {m.phase_margin_deg:.1f} deg, delay margin {m.delay_margin * 1e3:.0f} ms, "
            f"sensitivity peak {m.sensitivity_peak_db:.1f} dB",
            f"slanted {math.degrees(abs(ds.step.amplitude)):.2f} deg step in the {ds.evaluator}: settles in "
            f"{ds.measured[chosen.kind].metrics.settling_time:.2f} s" + (f" ({ds.step_bound})" if ds.step_bound else ""),
            f"chosen: {ds.choice}",
            f"loop delay {plant.delay * 1e3:.1f} ms" + (f" (the model's identified {model_delay * 1e3:.1f} ms included)"
                                                     if model_delay > 0 and args.delay is None else ""),
            *_robustness_header(rep, chosen.kind),
        ])
        args.output.parent.mkdir(parents=True, exist_ok=True)
        write_param_file(args.output, values, header=header)
    if args.json:
        rep["chosen"] = chosen.kind
        rep["output"] = str(args.output) if args.output else None
        rep["plots"] = plots
        rep["loop_delay_s"] = float(plant.delay)
        rep["model_delay_s"] = model_delay
        print(json.dumps(rep, indent=2))
    else:
        print(summary(ds, rep))
        print(f"  chosen: {chosen.kind}" + (f" -> {args.output}" if args.output else ""))
        for p in plots:
            print(f"  figure: {p}")
    return 0


def _robustness_header(rep: dict, kind: str) -> list[str]:
    from boom_slope.control.report import robustness_lines

    entry = rep["designs"].get(kind, {})
    lines = robustness_lines(entry, ascii=True, refused=True)
    ff = entry.get("feedforward")
    if ff:
        lines.append(f"frame-roll feedforward {ff['bandwidth_hz']:.2f} Hz (design.feedforward_sos; parameter "
                     "feedforward: false switches it off; without a frame IMU the controller runs feedback-only)")
    return lines
