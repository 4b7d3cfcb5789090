"""How long `boom-slope design PRESET` takes, robustness check included (issue 14 item 3: <= 30 s here).

Each preset's design runs as the user runs it, in its own process (`boom-slope design P -o FILE`, the
interpreter's start and imports included): its wall time and its CPU time (user + system, from the
child's rusage; on a machine shared with other work the wall time grows with the load, the CPU time
hardly). The baseline, measured in the same run, is one `Analyzer` construction for lab_cable (the
plant sampled, the design step simulated on the linear loop; sample_plant's cache cleared each time),
so `P.design_cpu_over_baseline` compares runs on machines of other speeds.

    python bench/bench_design_time.py [--presets lab_cable trailed_36m]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

GOAL_S = 30.0


def baseline_cpu(repeats: int = 5) -> float:
    """CPU seconds of one Analyzer construction for lab_cable (the least of `repeats`)."""
    from boom_slope.control import lti
    from boom_slope.control.analyzer import Analyzer
    from boom_slope.control.requirements import DesignOptions
    from boom_slope.sim.compose import load_machine
    from boom_slope.tuning.plant import design_plant

    plant = design_plant(load_machine("lab_cable"))
    best = float("inf")
    for _ in range(repeats):
        lti._SAMPLED.clear()
        c0 = time.process_time()
        Analyzer(plant, DesignOptions())
        best = min(best, time.process_time() - c0)
    return best


def design_time(preset: str, out: Path) -> tuple[float, float, int]:
    """(wall s, cpu s, exit status) of `boom-slope design preset -o out` in a child process."""
    cmd = [sys.executable, "-m", "boom_slope.cli", "design", preset, "-o", str(out)]
    with tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        code = os.waitstatus_to_exitcode(status)
        proc.returncode = code  # reaped by wait4
        if code != 0:
            err.seek(0)
            lines = err.read().decode(errors="replace").strip().splitlines()
            print(f"{preset}.design_error: {lines[-1] if lines else code}")
    return wall, usage.ru_utime + usage.ru_stime, code


def main(argv=None) -> int:
    from boom_slope.config import list_presets

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="*", default=None, help="default: every preset")
    args = parser.parse_args(argv)
    presets = args.presets or list_presets()
    base = baseline_cpu()
    print(f"baseline_analyzer_cpu_s: {base:.4f}")
    met_wall = met_cpu = 0
    with tempfile.TemporaryDirectory() as tmp:
        for preset in presets:
            wall, cpu, rc = design_time(preset, Path(tmp) / f"{preset}.yaml")
            print(f"{preset}.design_wall_s: {wall:.1f}")
            print(f"{preset}.design_cpu_s: {cpu:.1f}")
            print(f"{preset}.design_cpu_over_baseline: {cpu / base:.0f}")
            met_wall += rc == 0 and wall <= GOAL_S
            met_cpu += rc == 0 and cpu <= GOAL_S
            sys.stdout.flush()
    print(f"design_time_goal_{GOAL_S:g}s_wall_met: {met_wall}/{len(presets)}")
    print(f"design_time_goal_{GOAL_S:g}s_cpu_met: {met_cpu}/{len(presets)} (what an unloaded machine would take)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
