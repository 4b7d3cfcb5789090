"""Record topics to a rosbag2 bag (MCAP by default, sqlite3 on request) that `ros2 bag play`,
Foxglove and PlotJuggler open. With no TOPICS, every topic is recorded; /parameter_events and
/diagnostics always are. The bag is flushed every --flush-period seconds, so a recorder that is
killed still leaves a bag that reads up to its last flush; `--recover BAG` then repairs it in place
(finishes the MCAP file, rebuilds metadata.yaml from the file, like `ros2 bag reindex`; `analyze`
reads an unrepaired one all the same). Stop it with Ctrl-C (or --duration)."""
from __future__ import annotations

import argparse
from pathlib import Path

from boom_slope.commands import CommandError

NAME = "record"
HELP = "record topics to a rosbag2 bag (MCAP or sqlite3)"
ORDER = 60


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("topics", nargs="*", metavar="TOPIC", help="topics to record (default: all)")
    parser.add_argument("-o", "--output", type=Path, help="bag directory to create")
    parser.add_argument("--recover", type=Path, metavar="BAG", default=None,
                        help="repair BAG left by a killed recorder (finish the MCAP file, rebuild metadata.yaml "
                             "from the storage file) and exit")
    parser.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap")
    parser.add_argument("--flush-period", type=float, default=0.5, metavar="S",
                        help="seconds between flushes to disk: at most this much is lost if killed (default 0.5)")
    parser.add_argument("--metadata-period", type=float, default=5.0, metavar="S",
                        help="seconds between rewrites of metadata.yaml while recording (default 5)")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="stop by itself after S seconds of wall time")
    parser.add_argument("--use-sim-time", action="store_true",
                        help="stamp messages with /clock time instead of wall time")


def _recover(bag: Path) -> int:
    from boom_slope.analysis.bag_recovery import recover_bag
    from boom_slope.msgdefs import typestore

    try:
        print(recover_bag(bag, typestore()))
    except (ValueError, OSError) as exc:
        raise CommandError(f"cannot recover '{bag}': {exc}") from exc
    return 0


def run(args: argparse.Namespace) -> int:
    if args.recover is not None:
        if args.output is not None or args.topics:
            raise CommandError("--recover BAG takes no -o/--output and no topics")
        return _recover(args.recover)
    if args.output is None:
        raise CommandError("-o/--output BAG is required (or --recover BAG)")
    if args.output.exists():
        raise CommandError(f"output '{args.output}' exists already; choose a new bag directory")
    if not args.flush_period > 0:
        raise CommandError(f"--flush-period must be > 0, got {args.flush_period}")
    if not args.metadata_period > 0:
        raise CommandError(f"--metadata-period must be > 0, got {args.metadata_period}")
    if args.output.parent and not args.output.parent.exists():
        raise CommandError(f"parent directory '{args.output.parent}' does not exist")
    topics = [t if t.startswith("/") else "/" + t for t in args.topics] or None

    from boom_slope.nodes.recorder import RecorderNode
    from boom_slope.nodes.runtime import run as run_node

    def make():
        node = RecorderNode(args.output, topics, args.storage, args.flush_period, args.use_sim_time,
                            args.metadata_period)
        if args.duration is not None:
            import os
            import signal

            from rclpy.clock import Clock, ClockType

            node.create_timer(args.duration, lambda: os.kill(os.getpid(), signal.SIGINT),
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        return node

    code = run_node(make, ["boom-slope-record"], exit_process=False)
    if code == 0:
        print(f"recorded to {args.output}")
    return code
