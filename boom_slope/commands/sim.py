"""Run the whole node graph against the simulator: every node as its own process (the executables
`ros2 run` starts, each with the preset's parameter file through --ros-args --params-file), the
graph checked connected, the scenario run on simulated time, every topic recorded to a rosbag2
bag, every process stopped cleanly, and the bag analysed into a report.

A node that dies is reported with the end of its log, and the others are stopped safely (the
controller first, so the actuator driver's watchdog holds the actuator)."""
from __future__ import annotations

import argparse
import os
import sys
import time
from datetime import datetime
from pathlib import Path

from boom_slope import topics as t
from boom_slope.commands import CommandError

NAME = "sim"
HELP = "run the whole node graph against the simulator, record a bag, analyse it"
ORDER = 50

# Topic edges that must be matched (publisher and subscriber both present) before the run starts.
EDGES = (
    *(t.sim_ultrasonic_raw_topic(side) for side in t.SIDES), *(t.range_topic(side) for side in t.SIDES),
    t.ROLL_ESTIMATE, t.ACTUATOR_COMMAND, t.ACTUATOR_STATE, t.SIM_ACTUATOR_RAW_IN, t.SIM_ACTUATOR_RAW_OUT,
)
# Read by the recorder alone, and what the run is judged on: recorded from the scenario's start.
RECORDED_ONLY = (t.SIM_STATE, t.CONTROLLER_STATUS)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", required=True, help="scenario name (see boom-slope simulate --list) or file")
    parser.add_argument("--preset", default="lab_cable", help="machine preset or parameter file (default lab_cable)")
    parser.add_argument("--controller", type=Path, action="append", default=[], metavar="FILE",
                        help="extra parameter file for the nodes, e.g. from `boom-slope design -o FILE`")
    parser.add_argument("--duration", type=float, default=None, metavar="S", help="simulated seconds")
    parser.add_argument("--seed", type=int, default=None)
    parser.add_argument("--rate-factor", type=float, default=1.0, metavar="F",
                        help="simulated seconds per wall second (default 1: real time)")
    parser.add_argument("--record", type=Path, default=None, metavar="DIR",
                        help="bag directory to create (default runs/<time>/bag)")
    parser.add_argument("--report", type=Path, default=None, metavar="DIR",
                        help="report directory (default beside the bag)")
    parser.add_argument("--mode", choices=["auto", "off"], default="auto",
                        help="controller mode asked for once the graph is up: auto (slope following, "
                        "default) or off (the passive suspension alone)")
    parser.add_argument("--domain-id", type=int, default=None, metavar="N",
                        help="ROS_DOMAIN_ID of the simulated graph (default: the environment's, else 0)")
    parser.add_argument("--network", action="store_true",
                        help="let the simulated graph be discovered from other hosts (default: this host only, "
                        "so a simulation never talks to a real machine's nodes on the network)")
    parser.add_argument("--no-lockstep", dest="lockstep", action="store_false",
                        help="pace the simulator on the wall clock alone (default: lockstep, the simulator "
                        "steps only when the loop's messages for the last step have arrived, so that the results "
                        "do not depend on the machine's load)")
    parser.add_argument("--no-analyze", action="store_true", help="record only")
    parser.add_argument("--grace", type=float, default=2.0, metavar="S",
                        help="when a node dies, seconds of simulated time (at most 20x as many of wall time) to keep "
                        "recording the others before stopping them")
    parser.add_argument("--json", action="store_true", help="print the run's metrics as JSON")
    parser.add_argument("--connect-timeout", type=float, default=60.0, metavar="S",
                        help="wall seconds to wait for the graph to connect (default 60)")


def run(args: argparse.Namespace) -> int:
    from boom_slope.config import preset_path
    from boom_slope.sim.scenario import load_scenario

    preset = preset_path(args.preset)
    scenario = load_scenario(args.scenario)
    for extra in args.controller:
        if not extra.is_file():
            raise CommandError(f"parameter file '{extra}' does not exist")
    if args.duration is not None and not args.duration > 0:
        raise CommandError(f"--duration must be > 0 s, got {args.duration}")
    if not 0.01 <= args.rate_factor <= 100:
        raise CommandError(f"--rate-factor must be within 0.01 .. 100, got {args.rate_factor}")
    duration = float(args.duration if args.duration is not None else scenario.duration)
    run_dir = Path("runs") / datetime.now().strftime("%Y%m%d-%H%M%S")
    bag = args.record or run_dir / "bag"
    report = args.report or bag.parent / "report"
    if bag.exists():
        raise CommandError(f"bag directory '{bag}' exists already; choose a new one with --record")
    bag.parent.mkdir(parents=True, exist_ok=True)

    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise CommandError(f"--domain-id must be within 0 .. 232, got {args.domain_id}")
    # The simulated graph publishes actuator commands: keep it on this host unless asked, so that it
    # can never drive a real machine's actuator driver on the same network. The launcher's own probe
    # (rclpy in this process) must see the same graph: set it here, before rclpy starts.
    if args.domain_id is not None:
        os.environ["ROS_DOMAIN_ID"] = str(args.domain_id)
    if not args.network:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        os.environ.pop("ROS_LOCALHOST_ONLY", None)

    from boom_slope.graph import GraphProcesses, NodeLaunch, executable_path, sim_graph
    from boom_slope.nodes.graph_probe import GraphProbe

    say = (lambda *a: None) if args.json else (lambda text: print(f"[sim] {text}", flush=True))
    controller_files = list(args.controller)
    if not controller_files:
        # The design the in-process simulator uses for this machine and loop, as the node's file.
        controller_files = [default_controller_file(preset, scenario, bag.parent / "controller.yaml")]
        say(f"controller: {controller_files[0]}")
    from boom_slope.sim.compose import preset_inner_sensor_ids

    nodes = sim_graph(preset, scenario.name if not Path(args.scenario).exists() else args.scenario,
                      duration=duration, seed=args.seed, rate_factor=args.rate_factor,
                      extra_params_files=controller_files, lockstep=args.lockstep,
                      inner_sensors=preset_inner_sensor_ids(preset))
    logs = bag.parent / "logs"
    procs = GraphProcesses(logs)
    probe = GraphProbe()
    failure = None
    try:
        recorder = NodeLaunch("boom-slope", "boom_slope_recorder")
        procs.start(recorder, [executable_path("boom-slope"), "record", "-o", str(bag), "--use-sim-time"])
        for node in nodes:
            procs.start(node)
        say(f"started {len(nodes)} nodes and the recorder on ROS_DOMAIN_ID {os.environ.get('ROS_DOMAIN_ID', '0')}"
            f"{'' if args.network else ' (this host only)'}; logs in {logs}")
        failure = probe.wait_connected([n.fqn for n in nodes], [t.absolute(e) for e in EDGES],
                                       procs, timeout=args.connect_timeout,
                                       recorded=tuple(t.absolute(e) for e in RECORDED_ONLY))
        if failure is None and args.mode == "auto":
            say("graph connected; controller to AUTO")
            failure = probe.set_mode(t.absolute(t.SET_MODE_SERVICE), "AUTO", procs)
        if failure is None:
            say("starting the scenario")
            failure = probe.start_simulation(t.absolute(t.NODE_SUSPENSION_SIM), procs)
        if failure is None:
            t0 = time.monotonic()
            # in lockstep the pace is the loop's, however slow the machine: the run is bounded by
            # the probe's check that simulated time keeps advancing, the total only loosely
            budget = duration * 30 + 60 if args.lockstep else duration / args.rate_factor * 3 + 30
            failure = probe.wait_sim_time(t.absolute(t.SIM_STATE), duration, procs, timeout=budget)
            if failure is None:
                say(f"scenario done: {duration:g} s simulated in {time.monotonic() - t0:.1f} s")
        if failure and procs.dead():
            # Keep the others running and recorded a moment, so the bag shows how the graph reacted
            # (a dead controller: the actuator driver's watchdog holds the actuator). In lockstep the
            # simulator would wait for the dead node: release it to the wall clock first.
            print(f"[sim] {failure.splitlines()[0]}; recording {args.grace:g} s more, then stopping the others",
                  file=sys.stderr, flush=True)
            if all(p.launch.name != "suspension_sim" for p in procs.dead()):
                if args.lockstep:
                    probe.set_bool_parameter(t.absolute(t.NODE_SUSPENSION_SIM), "lockstep", False, timeout=5.0)
                # simulated seconds, so that a loaded machine records as much of the reaction
                probe.spin_sim_for(t.absolute(t.SIM_STATE), args.grace, wall_timeout=20 * args.grace + 10, end=duration)
            else:
                probe.spin_for(args.grace)
    except KeyboardInterrupt:
        failure = "interrupted (Ctrl-C): the graph was stopped and the bag kept"
    finally:
        codes = procs.stop()
        rec = [p for p in procs.running if p.launch.name == "boom_slope_recorder"]
        probe.close()
    bad = {name: code for name, code in codes.items() if code != 0}
    if failure:
        stopped = ", ".join(f"{name} {code}" for name, code in codes.items())
        raise CommandError(f"{failure}\nexit codes: {stopped}; bag (up to here): {bag}; logs: {logs}")
    if bad:
        details = "; ".join(f"{name} exited {code}" for name, code in bad.items())
        raise CommandError(f"not every process stopped cleanly: {details} (logs in {logs})")
    say(f"bag: {bag}")
    if rec and not bag.exists():
        raise CommandError(f"the recorder wrote no bag (log: {rec[0].log})")
    if args.no_analyze:
        return 0
    from boom_slope.analysis.report import analyze_bag

    result = analyze_bag(bag, report_dir=report, preset=str(preset))
    if args.json:
        import json

        print(json.dumps(result, indent=2, default=str))
    else:
        say(f"report: {report / 'index.html'}")
    return 0


def default_controller_file(preset: Path, scenario, path: Path) -> Path:
    """Write the controller design the in-process simulator uses for this machine and this loop
    (boom_slope.control's default, for the loop's rate and delay) as the slope_controller's file."""
    from boom_slope.control.params import design_parameters, write_param_file
    from boom_slope.tuning.default_design import DefaultDesignError, default_design

    try:
        design, machine = default_design(preset, scenario)
    except DefaultDesignError as exc:
        raise CommandError(f"{exc}; give one with --controller FILE (boom-slope design), or run --mode off") from exc
    write_param_file(path, design_parameters(design), header=(
        f"boom-slope sim: the default design for {machine.name} ({design.kind} '{design.name}'),\n"
        f"for a {design.loop_rate:g} Hz loop, as boom-slope simulate uses it"))
    return path
