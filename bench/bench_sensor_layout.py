"""Where the height sensors sit: each preset as shipped against the same machine with a roll-sensing pair
on the centre section (what trapezium_example, curved_profile_example and the trailed presets had
before they fitted a sensor near each tip and one at the centre), over several seeds.

For each layout, scenario and seed, in the in-process simulator: the layout's own design
(`boom-slope design`'s, made for that machine: the wider lever gives a less noisy estimate), the
controller's RMS roll to ground over the passive boom's in the same run, its tip strikes, and the
estimate's error (RMS of estimate - truth after the first 5 s). With three sensors the truth is the
line through the soil under all three, so the passive figure changes with the layout too. Printed per
seed and as the mean over the seeds, and the shipped layout's mean over the pair's (`*_over_pair`,
below 1: the shipped layout does better). One seed's verdict says little: the seeds of one layout
spread by up to 1.5x here.

    python bench/bench_sensor_layout.py [--presets trailed_36m] [--seeds 1 2 3 4] [--scenarios hill_drive]
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

LAYOUT_PRESETS = ("trapezium_example", "curved_profile_example", "trailed_24m", "trailed_36m")
# the centre-section pair each had (m, +-y): the others' default
PAIR = {"curved_profile_example": 1.2}
PAIR_DEFAULT = 0.9
SCENARIOS = ("hill_drive", "turn_on_slope")


def pair_machine(preset: str, directory: Path):
    """The preset's machine with two height sensors on the centre section instead of its own: a copy
    of its parameter file in `directory` with only the `sensors:` positions changed, so that every
    node section (the estimator's, the drivers') reads the same sensors as the simulator."""
    import yaml

    from boom_slope.config import preset_path
    from boom_slope.sim.compose import load_machine

    doc = yaml.safe_load(preset_path(preset).read_text())
    sensors = doc["/**"]["ros__parameters"]["sensors"]
    sensors.pop("inner", None)
    y = PAIR.get(preset, PAIR_DEFAULT)
    sensors.update(left_y=y, right_y=-y)
    path = directory / f"{preset}.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return load_machine(path)


def runs(machine, scenarios, seeds) -> dict:
    """{scenario: [(rms over passive, strikes, estimate error deg) per seed]} of the machine's design."""
    from boom_slope.control.requirements import DesignOptions
    from boom_slope.sim.compose import imu_spec
    from boom_slope.sim.scenario import load_scenario
    from boom_slope.tuning.plant import design_plant
    from boom_slope.tuning.simulated import SimulatorEvaluator, design_machine

    plant = design_plant(machine)
    chosen = design_machine(machine, plant, replace(DesignOptions(), rate_damping=bool(imu_spec(machine).boom))).design()
    feedback = chosen.increment_filter()
    feedforward = chosen.feedforward.increment_filter(chosen.name) if chosen.feedforward is not None else None
    evaluator = SimulatorEvaluator(machine)
    out = {}
    for name in scenarios:
        scenario = load_scenario(name)
        rows = []
        for seed in seeds:
            passive = evaluator.run(scenario, plant, None, variant="passive", seed=seed).metrics()
            run = evaluator.run(scenario, plant, feedback, feedforward=feedforward, damping=chosen.damping, seed=seed)
            m, s = run.metrics(), run.series
            error = s["estimate_roll"] - s["roll_to_ground"]
            keep = np.isfinite(error) & (s["t"] > 5.0)
            rows.append((m["roll_to_ground_rms"] / passive["roll_to_ground_rms"], int(m["tip_strikes"]),
                         math.degrees(float(np.sqrt(np.mean(error[keep] ** 2))))))
        out[name] = rows
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="*", default=list(LAYOUT_PRESETS))
    parser.add_argument("--seeds", nargs="*", type=int, default=[1, 2, 3, 4])
    parser.add_argument("--scenarios", nargs="*", default=list(SCENARIOS))
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        for preset in args.presets:
            report(preset, Path(tmp), args)
    return 0


def report(preset: str, tmp: Path, args) -> None:
    """The preset's figures, shipped against the pair, printed."""
    from boom_slope.sim.compose import inner_sensors, load_machine

    shipped = load_machine(preset)
    ys = [shipped.plant.sensor_y[0], *(y for _, y in inner_sensors(shipped)), shipped.plant.sensor_y[1]]
    print(f"{preset}.shipped_sensor_y: {' '.join(f'{y:g}' for y in ys)}")
    pair = pair_machine(preset, tmp)
    print(f"{preset}.pair_sensor_y: {' '.join(f'{y:g}' for y in pair.plant.sensor_y)}")
    figures = {"shipped": runs(shipped, args.scenarios, args.seeds), "pair": runs(pair, args.scenarios, args.seeds)}
    for scenario in args.scenarios:
        means = {}
        for layout, by_scenario in figures.items():
            rows = by_scenario[scenario]
            rms, strikes, error = (np.array(col, float) for col in zip(*rows))
            key = f"{preset}.{scenario}.{layout}"
            print(f"{key}.rms_over_passive: {rms.mean():.3f} (seeds {' '.join(f'{v:.3f}' for v in rms)})")
            print(f"{key}.tip_strikes: {int(strikes.sum())} (seeds {' '.join(str(int(v)) for v in strikes)})")
            print(f"{key}.estimate_error_deg: {error.mean():.2f}")
            means[layout] = (rms.mean(), error.mean())
        print(f"{preset}.{scenario}.rms_over_pair: {means['shipped'][0] / means['pair'][0]:.3f}")
        print(f"{preset}.{scenario}.estimate_error_over_pair: {means['shipped'][1] / means['pair'][1]:.3f}",
              flush=True)


if __name__ == "__main__":
    sys.exit(main())
