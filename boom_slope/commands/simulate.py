"""Simulate a scenario in process: sensors -> roll estimator -> controller -> actuator -> plant, at
the nodes' rates, with transport delays, deterministic for a seed; no ROS graph, so an hour of field
runs in minutes or less.

SCENARIO is a scenario name (hill_drive, turn_on_slope, shaker_sweep, slanted_step,
two_plate_bench; the files are under config/scenarios/) or the path of your own scenario file.
Each of the scenario's variants runs (controller: the slope controller; passive: the actuator held;
dampers: held, with a pair of dampers) unless --variants says otherwise.

  boom-slope simulate slanted_step --preset lab_cable --plot fig11.png
  boom-slope simulate hill_drive --preset inuma_sprayer --duration 600 --json
  boom-slope simulate hill_drive --preset lab_cable --sensors 5     # 5 height sensors, not the preset's 2
  boom-slope simulate identification --preset lab_cable --record runs/ident/bag

--record writes each run as a rosbag2 bag with the graph's topics (boom_slope.sim.record): the ground
truth on sim/state and, for the identification scenario's excitation variant, actuator/state,
roll/estimate and the ranges as the nodes publish them, which `boom-slope identify` reads.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import shutil
from pathlib import Path

from boom_slope.commands import CommandError
from boom_slope.files import staged_dir, staged_file

NAME = "simulate"
HELP = "in-process closed loop on a scenario: metrics, JSON, plot"
ORDER = 30


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", metavar="SCENARIO", nargs="?", help="scenario name or scenario file (.yaml)")
    parser.add_argument("--list", action="store_true", help="list the scenarios with what they do, and stop")
    parser.add_argument("--preset", help="machine preset name or parameter file (.yaml)")
    parser.add_argument("--controller", metavar="FILE", type=Path,
                        help="controller parameter file written by `boom-slope design`")
    parser.add_argument("--variants", help="comma-separated variants to run (controller, passive, dampers)")
    parser.add_argument("--seed", type=int, help="seed of every random draw (default: the scenario's)")
    parser.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    parser.add_argument("--sensors", metavar="N|IDS",
                        help="height sensors instead of the preset's: a number 2 to 6 (evenly spaced between its "
                             "left and right one, ids inner1..) or a sensors.inner list 'id:y ...' of those between")
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument("--series", action="store_true", help="with --json: include the recorded series")
    parser.add_argument("--plot", metavar="FILE.png", type=Path, help="draw the variants' time histories")
    parser.add_argument("--record", metavar="DIR", type=Path,
                        help="write the run as a rosbag2 bag DIR (DIR/<variant> for several variants)")


def _fmt(value: float, unit: str, scale: float = 1.0, digits: int = 3) -> str:
    if not math.isfinite(value):
        return "never" if value > 0 else str(value)
    return f"{value * scale:.{digits}f} {unit}".strip()


def report(results) -> str:
    deg = 180.0 / math.pi
    first = results[0]
    unit = first.machine["actuator_unit"]
    lines = [f"scenario {first.scenario} on {first.preset}, seed {first.seed}, {first.duration:g} s simulated "
             f"at {1.0 / first.h:g} Hz"]
    rows = [
        ("tip strikes", lambda m: f"{m['tip_strikes']:.0f}"),
        ("tip in the ground for", lambda m: f"{m['tip_strike_time']:.1f} s ({m['tip_strike_share'] * 100:.1f} %)"),
        ("deepest tip strike", lambda m: _fmt(m["tip_strike_deepest"], "m")),
        ("cable slack", lambda m: "no cables" if not math.isfinite(m["cable_slack_time"]) else
         f"{m['cable_slack_events']:.0f}x, {m['cable_slack_time']:.2f} s (min {m['cable_tension_min']:.0f} N)"),
        ("roll to ground RMS", lambda m: _fmt(m["roll_to_ground_rms"], "°", deg)),
        ("roll to ground max", lambda m: _fmt(m["roll_to_ground_max"], "°", deg)),
        ("final roll to ground", lambda m: _fmt(m["final_roll_to_ground"], "°", deg)),
        ("settled within 0.5° after", lambda m: _fmt(m["settling_time"], "s", 1.0, 1)),
        ("tip height error RMS", lambda m: _fmt(m["tip_height_error_rms"], "m")),
        ("tips within 0.10 m", lambda m: _fmt(m["tip_within_0_10_m"], "%", 100.0, 1)),
        ("actuator travel", lambda m: _fmt(m["actuator_travel"], unit)),
        ("actuator speed max", lambda m: _fmt(m["actuator_speed_max"], f"{unit}/s")),
        ("time at max speed", lambda m: _fmt(m["time_at_max_speed"], "%", 100.0, 1)),
        ("motor power max", lambda m: _fmt(m["motor_power_max"], "W", 1.0, 1)),
        ("estimate valid", lambda m: _fmt(m["estimate_valid_share"], "%", 100.0, 1)),
        ("no-echo rate left/right", lambda m: f"{m['no_echo_rate_left'] * 100:.2f} / {m['no_echo_rate_right'] * 100:.2f} %"),
        ("real-time factor", lambda m: f"{m['realtime_factor']:.0f}x"),
    ]
    metrics = [r.metrics() for r in results]
    width = max(len(r.variant) for r in results) + 2
    lines.append(f"{'':28s}" + "".join(f"{r.variant:>{max(width, 16)}s}" for r in results))
    for label, fmt in rows:
        lines.append(f"{label:28s}" + "".join(f"{fmt(m):>{max(width, 16)}s}" for m in metrics))
    lines.append(f"motor's maximum power {first.machine['max_power']:.1f} W, speed {first.machine['max_speed']:.3g} "
                 f"{unit}/s; parts: " + ", ".join(f"{k} {v}" for k, v in first.parts.items()))
    notes = first.notes
    if "effective_command_delay" in notes:
        lines.append(f"transport delays as simulated at {1.0 / first.h:g} Hz: ping to estimator "
                     f"{notes['effective_range_delay_left'] * 1e3:.0f} ms, commands "
                     f"{notes['effective_command_delay'] * 1e3:.0f} ms, actuator states "
                     f"{notes['effective_state_delay'] * 1e3:.0f} ms")
    return "\n".join(lines)


def _check_writable(path: Path, option: str) -> None:
    """Refuse, before a run, an output whose nearest existing folder is not a writable folder."""
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise CommandError(f"{option} '{path}': '{folder}' is not a directory")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise CommandError(f"{option} '{path}': no permission to write in '{folder}'")


def _write_outputs(results, record: Path | None, plot_path: Path | None, sensor) -> None:
    """Write the bags and the plot all or nothing: each is staged beside its destination and the
    stages are moved into place only when every one of them was written."""
    from boom_slope.sim.record import write_bag
    from boom_slope.sim.result import plot

    staged: list[tuple[Path, Path]] = []  # (written, destination), in the order they go into place
    cleanup: list[Path] = []
    created: list[Path] = []  # folders made for the outputs, removed again if nothing lands
    writing: Path | None = None  # the output being written, for the error message
    stuck: list[Path] = []  # outputs in place that a failed rollback could not take back

    def make_parent(path: Path) -> None:
        missing = [p for p in (path.parent, *path.parent.parents) if not p.exists()]
        path.parent.mkdir(parents=True, exist_ok=True)
        created.extend(missing)

    try:
        if record is not None:
            destinations = {results[0].variant: record} if len(results) == 1 else {r.variant: record / r.variant
                                                                                     for r in results}
            for r in results:
                destination = writing = destinations[r.variant]
                make_parent(destination)
                stage = staged_dir(destination)
                cleanup.append(stage)
                write_bag(r, stage / destination.name, sensor=sensor)
                staged.append((stage / destination.name, destination))
        if plot_path is not None:
            writing = plot_path
            make_parent(plot_path)
            tmp = staged_file(plot_path, ".png")
            cleanup.append(tmp)
            plot(results, str(tmp))
            staged.append((tmp, plot_path))
        done: list[tuple[Path, Path]] = []
        try:
            for written, destination in staged:  # the plot last: the one that may replace a file
                writing = destination
                os.rename(written, destination)
                done.append((written, destination))
        except OSError:
            for written, destination in reversed(done):
                try:
                    os.rename(destination, written)
                except OSError:
                    stuck.append(destination)
            raise
    except OSError as exc:
        left = f"; could not take back {', '.join(map(str, stuck))}" if stuck else "; nothing was written"
        raise CommandError(f"could not write '{writing}': {exc.strerror or exc}{left}") from exc
    finally:
        for path in cleanup:
            if path.is_dir():
                shutil.rmtree(path, ignore_errors=True)
            elif path.exists():
                path.unlink()
        if not stuck and (not staged or not all(d.exists() for _, d in staged)):
            for folder in sorted(created, key=lambda f: len(f.parts), reverse=True):
                with contextlib.suppress(OSError):
                    folder.rmdir()  # only if empty


def run(args: argparse.Namespace) -> int:
    from boom_slope.params import ParameterError
    from boom_slope.sim.compose import load_machine
    from boom_slope.sim.scenario import VARIANTS, load_scenario
    from boom_slope.tuning.controllers import run_variant

    if args.list:
        from boom_slope.sim.scenario import list_scenarios

        for name in list_scenarios():
            sc = load_scenario(name)
            print(f"{name:18s} {sc.kind:12s} {sc.duration:7g} s  {sc.description}")
        return 0
    if args.scenario is None:
        raise CommandError("name a SCENARIO (boom-slope simulate --list shows them)")
    if args.preset is None:
        raise CommandError("--preset is needed: the machine to simulate (boom-slope info lists the presets)")
    scenario = load_scenario(args.scenario)
    if args.duration is not None or args.seed is not None:
        scenario = scenario.with_(duration=args.duration, seed=args.seed)
    variants = scenario.variants
    if args.variants:
        variants = tuple(v.strip() for v in args.variants.split(",") if v.strip())
        bad = [v for v in variants if v not in VARIANTS]
        if bad or not variants:
            raise CommandError(f"unknown variant {bad[0] if bad else args.variants!r}; known: {', '.join(VARIANTS)}")
    if args.controller is not None and not args.controller.is_file():
        raise CommandError(f"controller file '{args.controller}' does not exist")
    if args.plot is not None and args.plot.suffix.lower() != ".png":
        raise CommandError(f"--plot wants a .png file, got '{args.plot}'")
    bags = None
    if args.record is not None:
        bags = {v: args.record if len(variants) == 1 else args.record / v for v in variants}
        taken = [str(b) for b in bags.values() if b.exists()]
        if taken:
            raise CommandError(f"bag directory '{taken[0]}' exists already; choose a new --record")
        for bag in bags.values():
            _check_writable(bag, "--record")
    if args.plot is not None:
        if args.plot.is_dir():
            raise CommandError(f"--plot '{args.plot}' is a directory; name a .png file")
        _check_writable(args.plot, "--plot")
    machine = load_machine(args.preset)
    if args.sensors is not None:  # a parameter override of the preset's sensors.inner
        from boom_slope.sim.compose import with_inner_sensors

        text = args.sensors.strip()
        machine = with_inner_sensors(machine, int(text) if text.isdigit() else text)
    try:
        results = [run_variant(scenario, machine, v, controller_file=args.controller) for v in variants]
    except ValueError as exc:
        if isinstance(exc, ParameterError):
            raise
        raise CommandError(str(exc)) from exc
    _write_outputs(results, args.record, args.plot, machine.sensor)
    if args.json:
        print(json.dumps([r.to_dict(series=args.series) for r in results], indent=2))
    else:
        print(report(results))
        if args.plot is not None:
            print(f"plot: {args.plot}")
        for variant, bag in (bags or {}).items():
            print(f"bag ({variant}): {bag}")
    return 0
