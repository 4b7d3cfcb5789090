"""Controller benchmark in the in-process simulator: the paper's pendulum and the lab cable set-up with
the 70 W actuator.

For the passive suspension, the passive suspension with dampers, the paper-style design and the best
design (the default `boom-slope design PRESET` picks, measured in the simulator): the damping ratio of
the dominant closed-loop poles, the settling time of the slanted step (frame and field roll together
over 1 s) to within 0.5° of the slope, the overshoot and the peak motor power, all measured in the
simulator (nonlinear suspension, the actuator behind its motor controller, ultrasonic sensors, the
roll estimator). Goals, against the paper-style design measured in the same run: dominant damping >=
0.4, settling time at most half of the paper-style design's (printed as a ratio). Then both designs
and the passive machine on every named scenario (the comparison issue 6 asks for).

The paper's pendulum preset moves a hydraulic cylinder (1 kW); here it gets the paper's 70 W: a
cylinder whose force at full speed is 70 W / 0.05 m/s (`--pendulum-power`).

    python bench/bench_control.py [--plants paper_pendulum lab_cable inuma_sprayer] [--no-scenarios]
"""
from __future__ import annotations

import argparse
import math
import sys
import time

from boom_slope.control.design import DAMPING_GOAL
from boom_slope.sim.compose import damper_coefficient_for, load_machine
from boom_slope.tuning.plant import design_plant
from boom_slope.tuning.simulated import SCENARIOS, design_machine, scorecard


def machine_named(name: str, pendulum_power: float):
    machine = load_machine(name)
    if name == "paper_pendulum" and pendulum_power > 0:
        shared = {k: (dict(v) if isinstance(v, dict) else v) for k, v in machine.shared.items()}
        speed = float(shared["actuator"]["max_speed"])
        shared["actuator"]["max_force"] = pendulum_power / speed
        machine = load_machine(shared | {"name": f"{name}_{pendulum_power:g}w", "source": machine.source})
    return machine


def fmt(x: float, digits: int = 3) -> str:
    return f"{x:.{digits}f}" if math.isfinite(x) else "inf"


def dampers_damping(machine, ratio: float = 0.5) -> float:
    coefficient = damper_coefficient_for(machine, ratio)
    with_dampers = load_machine(machine.shared | {"name": machine.name, "source": machine.source}, dampers=coefficient)
    return float(with_dampers.linear.damping_ratio)


SCENARIO_FIGURES = {
    "slanted_step": ("settling_time", "final_roll_to_ground", "actuator_travel", "motor_power_max"),
    "hill_drive": ("roll_to_ground_rms", "tip_rmsd", "tip_f10", "actuator_travel", "estimate_valid_share"),
    "turn_on_slope": ("roll_to_ground_rms", "roll_to_ground_max", "tip_f10", "estimate_valid_share"),
    "two_plate_bench": ("plates0_in_phase_0.1hz_boom_roll_rms", "plates2_anti_phase_0.5hz_time_at_end_stops",
                        "plates2_anti_phase_0.5hz_travel", "plates2_anti_phase_0.5hz_boom_roll_rms"),
    "shaker_sweep": ("transmissibility_below", "transmissibility_resonance", "transmissibility_above",
                     "actuator_travel"),
}


def bench(name: str, pendulum_power: float, scenarios: bool) -> None:
    t0 = time.monotonic()
    machine = machine_named(name, pendulum_power)
    plant = design_plant(machine)
    ds = design_machine(machine, plant, measure_passive=True)
    wall = time.monotonic() - t0
    wn, zeta = plant.resonance()
    act = plant.actuator
    power = act.max_power if act.max_power is not None else act.max_force * act.max_velocity
    print(f"{name}.machine: {machine.name}")
    print(f"{name}.resonance_hz: {wn / (2 * math.pi):.4f}")
    print(f"{name}.actuator: {act.max_velocity:g} {act.unit}/s, {power:g} W, stroke "
          f"[{act.position_min:g}, {act.position_max:g}] about {plant.rest_position:g}")
    print(f"{name}.evaluator: {ds.evaluator}")
    print(f"{name}.design_step_deg: {math.degrees(abs(ds.step.amplitude)):.2f}" +
          (f" ({ds.step_bound})" if ds.step_bound else ""))
    rows = {}
    if "passive" in ds.measured:
        rows["passive"] = (zeta, ds.measured["passive"])
    if "passive_with_dampers" in ds.measured:
        rows["passive_with_dampers"] = (dampers_damping(machine), ds.measured["passive_with_dampers"])
    if "paper_lead" in ds.results:
        rows["paper_style"] = (ds.results["paper_lead"].analysis.dominant_damping, ds.measured["paper_lead"])
    rows["best"] = (ds.results[ds.default].analysis.dominant_damping, ds.measured[ds.default])
    for row, (zeta_dom, response) in rows.items():
        m = response.metrics
        print(f"{name}.{row}.dominant_damping: {zeta_dom:.3f}")
        print(f"{name}.{row}.settling_time_s: {fmt(m.settling_time, 2)}")
        print(f"{name}.{row}.overshoot_pct: {100 * m.overshoot:.1f}")
        print(f"{name}.{row}.peak_power_w: {fmt(m.peak_power, 1)}")
        extra = getattr(response, "extra", {}) or {}
        if extra.get("travel_needed") and "actuator_travel" in extra:
            print(f"{name}.{row}.commanded_travel_over_needed: {extra['travel'] / extra['travel_needed']:.2f}")
            print(f"{name}.{row}.actuator_travel_over_needed: {extra['actuator_travel'] / extra['travel_needed']:.2f}")
    print(f"{name}.best.design: {ds.default}")
    print(f"{name}.choice: {ds.choice}")
    best_damping, best = rows["best"][0], rows["best"][1].metrics
    print(f"{name}.goal.best_dominant_damping_at_least_{DAMPING_GOAL}: "
          f"{'met' if best_damping >= DAMPING_GOAL else 'NOT met'} ({best_damping:.3f})")
    if "paper_style" in rows:
        paper = rows["paper_style"][1].metrics
        ratio = best.settling_time / paper.settling_time if math.isfinite(paper.settling_time) else \
            (0.0 if math.isfinite(best.settling_time) else math.nan)
        print(f"{name}.goal.settling_ratio_best_over_paper_style: {fmt(ratio)} "
              f"({'met' if ratio <= 0.5 else 'NOT met'}, goal <= 0.5)")
    for kind, why in ds.failures.items():
        print(f"{name}.{kind}.failed: {why}")
    print(f"{name}.design_wall_time_s: {wall:.1f}")
    if not scenarios:
        return
    t0 = time.monotonic()
    designs = {"paper_style": ds.results["paper_lead"].design if "paper_lead" in ds.results else None,
               "best": ds.design()}
    cards = {row: scorecard(machine, plant, d.increment_filter()) for row, d in designs.items() if d is not None}
    for i, scenario in enumerate(SCENARIOS):
        for row, card in cards.items():
            for variant, figures in (("passive", card[i].passive), (row, card[i].controller)):
                if "failed" in figures:
                    print(f"{name}.{scenario}.{variant}.failed: {figures['failed']}")
        for key in SCENARIO_FIGURES[scenario]:
            values = {"passive": next(iter(cards.values()))[i].passive.get(key, math.nan)}
            values.update({row: card[i].controller.get(key, math.nan) for row, card in cards.items()})
            print(f"{name}.{scenario}.{key}: " + "  ".join(f"{row} {fmt(v, 4)}" for row, v in values.items()))
    print(f"{name}.scenarios_wall_time_s: {time.monotonic() - t0:.1f}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plants", nargs="+", default=["paper_pendulum", "lab_cable", "inuma_sprayer"])
    parser.add_argument("--pendulum-power", type=float, default=70.0,
                        help="W at full speed for the paper pendulum's cylinder (0: the preset's own)")
    parser.add_argument("--no-scenarios", action="store_true", help="only the slanted step")
    args = parser.parse_args(argv)
    for name in args.plants:
        bench(name, args.pendulum_power, not args.no_scenarios)
    return 0


if __name__ == "__main__":
    sys.exit(main())
