"""Lockstep: the simulated graph's results do not depend on the machine's load. The same scenario
and seed run by `boom-slope sim` on this machine as it is and again with a CPU hog on every core
give the same metrics (within what the graph cannot order: see boom_slope.sim.lockstep), while the
same comparison without lockstep is what issue 17 measured drifting by seconds of settling time."""
from __future__ import annotations

import json
import math
import multiprocessing
import os

import pytest
from rosgraph_harness import BIN, run_group

from boom_slope.analysis.report import simulator_metrics

pytestmark = pytest.mark.slow  # whole graphs: deselected on CI's second Python

# s: the slanted step and its settling (the rate-damped design settles in about 14 s: `boom-slope
# simulate slanted_step --preset lab_cable --seed 7`; in 12 s it had not, and both runs gave None)
DURATION = 20.0
# What lockstep leaves to the scheduler: a command reaching the driver one tick (20 ms) early, an
# actuator state one plant step late. Measured with the IMUs, four runs before the rate damping: roll
# to ground RMS quiet vs hogged within 0.4 % (0.0590-0.0591 rad), actuator travel within 0.2 %,
# settling within 0.04 s, final roll to ground within 2.1e-4 rad; with it (CI, 12 s): RMS 0.040156
# vs 0.040141 rad, peak 0.083225 vs 0.083180 rad.
RELATIVE = {"roll_to_ground_rms": 0.02, "roll_to_ground_max": 0.02, "actuator_travel": 0.03}
ABSOLUTE = {"settling_time": 0.1, "final_roll_to_ground": math.radians(0.05)}


def _hog() -> None:
    import signal

    # forked from a process with rclpy's signal handlers, which would only flag a shutdown
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    while True:
        pass


def run_graph(tmp_path, name: str) -> dict:
    run = tmp_path / name
    run.mkdir()
    # slanted_step on lab_cable with the preset's frame and boom IMUs (100 Hz, best effort): lockstep
    # waits for the estimate of every IMU sample, then of every range frame, it sends
    out = run_group([str(BIN / "boom-slope"), "sim", "--scenario", "slanted_step", "--preset", "lab_cable",
                          "--duration", str(DURATION), "--seed", "7", "--rate-factor", "100",
                          "--record", str(run / "bag"), "--report", str(run / "report"), "--json"],
                         timeout=900, cwd=run)
    assert out.returncode == 0, out.stderr[-3000:]
    return simulator_metrics(json.loads(out.stdout))


def test_a_seed_gives_the_same_metrics_on_a_quiet_and_on_a_loaded_machine(tmp_path):
    quiet = run_graph(tmp_path, "quiet")
    hogs = [multiprocessing.Process(target=_hog, daemon=True) for _ in range(os.cpu_count() or 2)]
    for h in hogs:
        h.start()
    try:
        loaded = run_graph(tmp_path, "loaded")
    finally:
        for h in hogs:
            h.kill()
            h.join()
    for name in (*RELATIVE, *ABSOLUTE):
        print(f"{name}: quiet {quiet[name]!r}, loaded {loaded[name]!r}")  # shown with pytest -s
    for name, tol in RELATIVE.items():
        a, b = quiet[name], loaded[name]
        assert a is not None and b is not None, (name, a, b)
        assert abs(a - b) <= tol * abs(a), f"{name}: quiet {a:.6g}, loaded {b:.6g}"
    for name, tol in ABSOLUTE.items():
        a, b = quiet[name], loaded[name]
        assert a is not None and b is not None, (name, a, b)
        assert abs(a - b) <= tol, f"{name}: quiet {a:.6g}, loaded {b:.6g}"
