"""Sensor noise against bandwidth, explicitly (issue 14 item 2): the chosen design's loop gain scaled
over the operator's range and beyond (x0.5 .. x2.37, the sensitivity 1..10), and for each gain
- the crossover frequency and the gain and phase margins (sampled loop with its delay),
- the RMS roll to ground on a rough field (hill_drive's first `--duration` s in the simulator: ISO
  class D undulations, the 8° slope change, the sensors' noise and dropouts),
- the RMS roll to ground on the clean 8°-in-3 s ramp (linear model, 20 s),
- the actuator travel a minute the measurement noise alone causes (linear model).
Faster loops follow the ramp better and pass more of the sensors' noise and the field's roughness
into the actuator; the figure shows where the design sits. The design is `boom-slope design PRESET`'s:
for the fused estimate's delay and noise where the preset fits a boom IMU, with its rate damping (the
linear figures on the plant with the damping closed, `control.damping_design.damped_plant`; the gain
scaled is the slope loop's, the damping's stays). `--ranges-only` makes the figure for the design of
a loop without the boom IMU (the ranges' delay and noise, no damping), as before.

    python bench/bench_crossover_trade.py [--preset lab_cable] [--plot docs/crossover_trade.png]
"""
from __future__ import annotations

import argparse
import math
import sys

import numpy as np

GAINS = (0.5, 0.71, 1.0, 1.41, 2.0, 2.37)


def main(argv=None) -> int:
    from dataclasses import replace

    from boom_slope.control.analyzer import Analyzer
    from boom_slope.control.damping_design import damped_plant
    from boom_slope.control.evaluate import SlantedStep
    from boom_slope.control.lti import LOOP_ROLL, closed_loop, margins
    from boom_slope.control.requirements import DesignOptions
    from boom_slope.sim.compose import imu_spec, load_machine
    from boom_slope.sim.imu import ImuSpec
    from boom_slope.sim.scenario import load_scenario
    from boom_slope.tuning.plant import design_plant
    from boom_slope.tuning.simulated import SimulatorEvaluator, design_machine

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="lab_cable")
    parser.add_argument("--duration", type=float, default=60.0, help="hill_drive seconds (default 60)")
    parser.add_argument("--noise-std", type=float, help="roll noise for the linear figures, rad (default: the plant's)")
    parser.add_argument("--plot", help="write the figure here (PNG)")
    parser.add_argument("--ranges-only", action="store_true", help="the design for the ranges alone (no boom IMU)")
    args = parser.parse_args(argv)
    machine = load_machine(args.preset)
    gyro = bool(imu_spec(machine).boom) and not args.ranges_only
    plant = design_plant(machine) if gyro else design_plant(machine, imus=ImuSpec())
    ds = design_machine(machine, plant, replace(DesignOptions(), rate_damping=gyro))
    chosen = ds.design()
    run_plant = plant
    print(f"{args.preset}.design_delay_ms: {plant.delay * 1e3:.1f}")
    print(f"{args.preset}.design_noise_mrad: {plant.noise_std * 1e3:.3f}")
    print(f"{args.preset}.rate_damping: {ds.damping_note or 'none'}")
    if chosen.damping is not None:
        plant = damped_plant(plant, chosen.damping)
    if args.noise_std is not None:
        plant = plant.with_loop(None, None, args.noise_std)
    ramp = SlantedStep(math.radians(8.0), ramp_time=3.0)
    analyzer = Analyzer(plant, DesignOptions(scenario=ramp, horizon=20.0))
    evaluator = SimulatorEvaluator(machine)
    field = load_scenario("hill_drive").with_(duration=args.duration)
    rows = []
    for g in GAINS:
        d = chosen.scaled(g)
        c = d.controller()
        m = margins(c, analyzer.sampled)
        stable = bool(np.all(np.abs(closed_loop(c, analyzer.sampled).poles()) < 1.0))
        ramp_rms = math.inf
        noise_travel = math.inf
        field_rms = math.inf
        if stable:
            r = closed_loop(c, analyzer.sampled).simulate(analyzer.scenario.disturbance)[:, LOOP_ROLL]
            ramp_rms = float(np.sqrt(np.mean(r ** 2)))
            noise_travel = analyzer.noise_rms(c) * math.sqrt(2 / math.pi) * 60.0
            try:
                run = evaluator.run(field, run_plant, d.increment_filter(), damping=chosen.damping)
                field_rms = run.metrics()["roll_to_ground_rms"]
            except (ArithmeticError, ValueError):
                field_rms = math.nan
        hz = m.crossover / (2 * math.pi)
        rows.append((g, hz, m.gain_margin_db, m.phase_margin_deg, field_rms, ramp_rms, noise_travel))
        tag = f"{args.preset}.gain_x{g:g}"
        print(f"{tag}.crossover_hz: {hz:.4f}")
        print(f"{tag}.gain_margin_db: {m.gain_margin_db:.2f}")
        print(f"{tag}.phase_margin_deg: {m.phase_margin_deg:.1f}")
        print(f"{tag}.rough_field_rms_deg: {math.degrees(field_rms):.3f}")
        print(f"{tag}.clean_ramp_rms_deg: {math.degrees(ramp_rms):.3f}")
        print(f"{tag}.noise_travel_per_minute: {noise_travel:.4f}")
        sys.stdout.flush()
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        arr = np.array(rows, float)
        fig, ax = plt.subplots(figsize=(7, 4))
        ax.plot(arr[:, 1], np.degrees(arr[:, 4]), "o-", label="rough field (hill_drive, simulator)")
        ax.plot(arr[:, 1], np.degrees(arr[:, 5]), "s-", label="clean 8° ramp in 3 s (linear)")
        for g, hz, *_ in rows:
            ax.annotate(f"x{g:g}", (hz, 0), textcoords="offset points", xytext=(0, 4), fontsize=7)
        ax.set_xscale("log")
        ax.set_xlabel("crossover, Hz (the design's gain x0.5 .. x2.37)")
        ax.set_ylabel("RMS roll to ground, °")
        ax2 = ax.twinx()
        ax2.plot(arr[:, 1], arr[:, 6], "^:", color="grey", label="noise travel a minute")
        ax2.set_ylabel("actuator travel a minute from sensor noise")
        ax.axvline(run_plant.resonance()[0] / (2 * math.pi), color="k", lw=0.5, ls="--")
        damped = " + rate damping" if chosen.damping is not None else ""
        ax.set_title(f"{args.preset}: {chosen.kind} design{damped}, delay {run_plant.delay * 1e3:.0f} ms, "
                     f"noise {plant.noise_std * 1e3:.2f} mrad")
        ax.legend(loc="upper right", fontsize=8)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=110)
        print(f"figure: {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
