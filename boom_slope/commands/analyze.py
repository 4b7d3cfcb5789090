"""Analyse a run from its rosbag2 bag (MCAP or sqlite3; from `boom-slope record`, `boom-slope sim` or
`ros2 bag record`): roll to ground, boom-tip height error (RMSD, time within 10 and 25 cm, Hockley
index), settling after slope changes, actuator travel, power and saturation, time per controller
mode, sensor dropouts, latency range sample -> estimate -> command (from the messages' own stamps
and ages, never the recorder's receive times; the recorder's lag apart), loop timing,
transmissibility, parameter changes and diagnostics. Prints a summary (or JSON), and with --report
writes an HTML report with figures.

A bag from the simulator is judged on its ground truth (sim/state); a bag from the machine on what
it measured; a bag of ranges only (with --preset) on the two sensors' distances paired as the
estimator pairs them. A bag whose recorder was killed is read up to its last flush. Bags on
another namespace: --namespace.

examples:
  boom-slope analyze runs/demo/bag
  boom-slope analyze runs/demo/bag --preset lab_cable --report runs/demo/report
  boom-slope analyze runs/new/bag --compare runs/old/bag --report runs/compare
  boom-slope analyze field.mcap --target-height 0.5 --json > field.json
"""
from __future__ import annotations

import argparse
import json
import math
import sys

from boom_slope.commands import CommandError

NAME = "analyze"
HELP = "bag -> metrics and an HTML report with figures (one run, or two compared)"
ORDER = 70


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", metavar="BAG", help="rosbag2 directory, or its .mcap/.db3 file")
    parser.add_argument("--compare", metavar="BAG2", help="a second run to put beside the first (B/A ratios)")
    parser.add_argument("--json", action="store_true", help="print the metrics as JSON (SI units, radians)")
    parser.add_argument("--report", metavar="DIR", help="write index.html, metrics.json and the figures to DIR")
    parser.add_argument("--preset", help="machine preset (or parameter file): geometry, target height, the passive "
                                         "suspension's model (default: the one the simulator names in the bag)")
    parser.add_argument("--target-height", type=float, metavar="M",
                        help="boom-tip target height (default: the preset's rest height, else the median height)")
    parser.add_argument("--warmup", type=float, default=2.0, metavar="S",
                        help="seconds left out at the start of the metrics window (default: %(default)s)")
    parser.add_argument("--start", type=float, metavar="S", help="metrics window start, on the report's time axis")
    parser.add_argument("--end", type=float, metavar="S", help="metrics window end")
    parser.add_argument("--settle-band", type=float, default=0.5, metavar="DEG",
                        help="|roll| within this many degrees counts as parallel (default: %(default)s)")
    parser.add_argument("--segment", type=float, metavar="S", help="Welch segment for the transmissibility")
    parser.add_argument("--namespace", default="/boom", help="namespace of the graph's topics (default: %(default)s)")
    parser.add_argument("--label", help="name of the run in the report (default: the bag's name)")
    parser.add_argument("--compare-label", metavar="LABEL", help="name of the --compare run")
    parser.add_argument("--strict", action="store_true",
                        help="fail when a topic of the graph is missing from the bag")


def run(args: argparse.Namespace) -> int:
    from boom_slope.analysis.bagio import BagError
    from boom_slope.analysis.evaluate import AnalysisError
    from boom_slope.analysis.report import ReportError, analyze, render_text, to_json, write_report

    if not (math.isfinite(args.settle_band) and args.settle_band > 0):
        raise CommandError(f"--settle-band must be a positive number of degrees, got {args.settle_band!r}")
    options = dict(preset=args.preset, target_height=args.target_height, warmup=args.warmup, start=args.start,
                   end=args.end, settle_band=math.radians(args.settle_band), segment=args.segment,
                   namespace=args.namespace)
    try:
        analyses = [analyze(args.bag, label=args.label, **options)]
        if args.compare:
            analyses.append(analyze(args.compare, label=args.compare_label, **options))
    except (BagError, AnalysisError) as exc:
        raise CommandError(str(exc)) from exc
    if args.strict:
        missing = [f"{a.label}: {', '.join(a.metrics['bag']['missing_topics'])}" for a in analyses
                   if a.metrics["bag"]["missing_topics"]]
        if missing:
            raise CommandError("topics missing (--strict): " + "; ".join(missing))
    index = None
    if args.report:
        try:
            index = write_report(args.report, analyses)
        except (ReportError, OSError) as exc:
            raise CommandError(f"cannot write the report: {exc}") from exc
    try:
        if args.json:
            print(json.dumps(to_json(analyses), indent=2, allow_nan=False))
        else:
            print(render_text(analyses))
        if index is not None:
            print(f"report: {index}", file=sys.stderr if args.json else sys.stdout)
        sys.stdout.flush()
    except BrokenPipeError:  # `| head`: the reader has what it wanted
        sys.stdout = None
    return 0
