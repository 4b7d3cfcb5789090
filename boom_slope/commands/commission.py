"""Commission a machine in one run: checks at rest (the sensors alive and where the preset's geometry
puts them; the actuator moving both ways, as far and as fast as asked, the boom's roll following with
the model's sign), an excitation designed for the machine played with the slope controller OFF while
the run watches the roll to ground and the tips (beyond the limits: back to rest, held, nothing
loaded), the bag, identification with uncertainty, a robust design (the identified delay added to
the loop's), the new design against the current one on the preset's scenarios, and on confirmation
(--yes) the new design written as the slope_controller's parameter file. An HTML report of every
step: DIR/index.html.

The machine is a running graph (the default: `boom-slope sim` on a level, still scenario with the
controller OFF, or the real machine's nodes, on this ROS_DOMAIN_ID): the run asks the slope_controller
to OFF, drives the actuator through the controller's relay (controller/external_command), records
the bag with `boom-slope record`, asks the controller back to its mode at the end (done, aborted,
Ctrl-C, error), and on confirmation loads the design live through the controller's parameters
(one atomic change, validated by the node, read back). Or the in-process simulator (`--sim`: the
graph's own cores, the controller's place taken by the run), optionally with a suspension that
differs from the preset (`--truth-resonance 0.8 --truth-damping 1.2`: what commissioning should find).

    boom-slope sim --scenario commissioning --preset lab_cable --mode off --duration 900 &
    boom-slope commission --preset lab_cable -o runs/commission_graph --yes
    boom-slope commission --preset lab_cable --sim --truth-resonance 0.8 --truth-damping 1.2 -o runs/commission --yes
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from boom_slope.commands import CommandError

NAME = "commission"
HELP = "commission a machine: checks, excitation, identification, robust design, switch-over, report"
ORDER = 45


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--preset", required=True, help="machine preset or parameter file")
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="DIR",
                        help="new directory for the bag, the model, the designs and the report")
    parser.add_argument("--sim", action="store_true",
                        help="commission the in-process simulator of the preset (default: the running graph)")
    parser.add_argument("--namespace", default=None, help="the running graph's namespace (default /boom)")
    parser.add_argument("--connect-timeout", type=float, default=30.0, metavar="S",
                        help="wall seconds to wait for the running graph (default 30)")
    parser.add_argument("--truth-resonance", type=float, default=1.0, metavar="X",
                        help="--sim: the simulated suspension's resonance, times the preset's (default 1)")
    parser.add_argument("--truth-damping", type=float, default=1.0, metavar="X",
                        help="--sim: its damping ratio, times the preset's (default 1)")
    parser.add_argument("--yes", action="store_true", help="switch over to the new design without asking (on a "
                        "terminal the run asks; otherwise, without --yes, nothing changes)")
    parser.add_argument("--max-roll-deg", type=float, default=6.0,
                        help="abort beyond this roll to ground from rest, degrees (default 6)")
    parser.add_argument("--min-tip-height", type=float, default=0.15, help="abort below this tip height, m "
                        "(default 0.15)")
    parser.add_argument("--period", type=float, default=100.0, help="the excitation's period, s (default 100)")
    parser.add_argument("--periods", type=int, default=4, help="averaged periods after one settling period "
                        "(default 4)")
    parser.add_argument("--scenarios", nargs="+", default=["hill_drive", "turn_on_slope"],
                        help="scenarios the designs are compared on (default hill_drive turn_on_slope)")
    parser.add_argument("--scenario-duration", type=float, default=60.0, metavar="S",
                        help="simulated seconds of each comparison (default 60)")
    parser.add_argument("--current", type=Path, help="the design running today (default: the preset's)")
    parser.add_argument("--seed", type=int, default=6)
    parser.add_argument("--json", action="store_true", help="print the outcome as JSON")


def run(args: argparse.Namespace) -> int:
    import json
    import sys

    from boom_slope.commission.core import Limits
    from boom_slope.commission.run import CommissionError, commission
    from boom_slope.commission.simlink import SimulatorLink, truth_machine
    from boom_slope.config import preset_path
    from boom_slope.nodes.commission_link import GraphLinkError

    if not args.sim and (args.truth_resonance != 1.0 or args.truth_damping != 1.0):
        raise CommandError("--truth-resonance and --truth-damping are for --sim (the in-process simulator); "
                           "a running graph's suspension is its own (suspension_sim's preset)")
    if not 1.0 <= args.connect_timeout <= 600.0:
        raise CommandError(f"--connect-timeout must be within 1..600 s, got {args.connect_timeout}")
    if args.output.exists() and any(args.output.iterdir()):
        raise CommandError(f"output directory '{args.output}' is not empty: commission into a new one")
    if not (0.5 <= args.max_roll_deg <= 20):
        raise CommandError(f"--max-roll-deg must be within 0.5..20, got {args.max_roll_deg}")
    if not (0.0 <= args.min_tip_height <= 2.0):
        raise CommandError(f"--min-tip-height must be within 0..2 m, got {args.min_tip_height}")
    if not (10.0 <= args.period <= 1000.0) or not (1 <= args.periods <= 20):
        raise CommandError("--period must be within 10..1000 s and --periods within 1..20")
    if args.current is not None and not args.current.is_file():
        raise CommandError(f"--current '{args.current}' does not exist")
    preset = preset_path(args.preset)
    say = (lambda *a: None) if args.json else (lambda text: print(text, flush=True))
    if args.sim:
        machine, fn, zeta, _ = truth_machine(preset, args.truth_resonance, args.truth_damping)
        say(f"[commission] the simulated machine: resonance {fn:.4g} Hz, damping ratio {zeta:.3g}")
        link: Any = SimulatorLink(machine, args.seed)
        load = None
    else:
        from boom_slope.nodes.commission_link import GraphLink
        from boom_slope.sim.compose import load_machine

        fn = zeta = None
        graph = GraphLink(load_machine(preset), namespace=args.namespace, connect_timeout=args.connect_timeout,
                          say=say)
        try:
            graph.driver_limits()  # the graph is there (before anything is written)
        except GraphLinkError as exc:
            graph.close()
            raise CommandError(str(exc)) from exc
        link, load = graph, graph.load
    limits = Limits(max_roll=math.radians(args.max_roll_deg), min_tip_height=args.min_tip_height)
    def confirm(question: str) -> bool:
        if args.json or not sys.stdin.isatty():
            return False
        return input(f"[commission] {question} [y/N] ").strip().lower() in ("y", "yes")

    try:
        outcome = commission(str(preset), link, args.output, yes=args.yes,
                             limits=limits, period=args.period, periods=args.periods,
                             scenarios=tuple(args.scenarios), scenario_duration=args.scenario_duration,
                             current=args.current, load=load, confirm=confirm, say=say)
    except (CommissionError, GraphLinkError) as exc:
        raise CommandError(str(exc)) from exc
    except KeyboardInterrupt:
        raise CommandError("interrupted (Ctrl-C): the actuator was left held and the controller asked back "
                           f"to its mode ({getattr(link, 'restored', None) or 'nothing to restore'}); nothing loaded") from None
    finally:
        if hasattr(link, "close"):
            link.close()
    if args.json:
        summary = outcome.as_dict()
        summary["comparison"] = [{k: v for k, v in r.items() if not k.endswith("_series")}
                                 for r in outcome.comparison]
        if args.sim:
            summary["truth"] = {"resonance_hz": fn, "damping_ratio": zeta}
        print(json.dumps(summary, indent=2, default=str))
    else:
        say(f"[commission] report: {args.output / 'index.html'}")
    if not outcome.ok:
        print(f"boom-slope commission: stopped: {outcome.stopped}", file=sys.stderr)
        return 1
    return 0
