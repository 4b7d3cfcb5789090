"""The frame IMU's lever arm (`frame_imu_lever_arm`): what taking it out of the accelerometer does to the
control, over several seeds, on the presets whose design runs the frame-roll feedforward.

For each preset the shipped design (`boom-slope design`'s, made once), then for each scenario and seed
in the in-process simulator: the passive boom, and the design with the estimator's frame roll taken
with and without the lever arm (a copy of the preset's parameter file with only
`/**/roll_estimator: frame_imu_lever_arm` set, so the estimator reads it as its node would). Printed:
RMS and peak roll to ground over the passive boom's in the same run, per seed and their mean, tip
strikes summed, and the lever's mean over the plain accelerometer's (`*_on_over_off`, below 1: the
lever helps). The frame roll's own error is `python bench/study_estimation.py --only lever`.

    python bench/bench_frame_lever.py [--presets lab_cable] [--seeds 1 2 3 4] [--scenarios hill_drive]
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

FEEDFORWARD_PRESETS = ("lab_cable", "inuma_sprayer", "paper_pendulum")
SCENARIOS = ("hill_drive", "turn_on_slope")


def lever_machine(preset: str, directory: Path, lever: bool):
    """The preset's machine, its roll estimator's `frame_imu_lever_arm` set to `lever` in a copy of its file."""
    import yaml

    from boom_slope.config import preset_path
    from boom_slope.sim.compose import load_machine

    doc = yaml.safe_load(preset_path(preset).read_text())
    section = doc.setdefault("/**/roll_estimator", {}).setdefault("ros__parameters", {})
    section["frame_imu_lever_arm"] = lever
    path = directory / f"{preset}_lever_{'on' if lever else 'off'}.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return load_machine(path)


def report(preset: str, tmp: Path, args) -> None:
    from boom_slope.sim.compose import load_machine, make_estimator
    from boom_slope.sim.scenario import load_scenario
    from boom_slope.tuning.plant import design_plant
    from boom_slope.tuning.simulated import SimulatorEvaluator, design_machine

    shipped = load_machine(preset)
    plant = design_plant(shipped)
    chosen = design_machine(shipped, plant).design()  # rate damping where the preset fits a boom IMU
    if chosen.feedforward is None:
        print(f"{preset}: the design runs no frame-roll feedforward (nothing to compare)")
        return
    feedback = chosen.increment_filter()
    feedforward = chosen.feedforward.increment_filter(chosen.name)
    machines = {lever: lever_machine(preset, tmp, lever) for lever in (False, True)}
    print(f"{preset}.frame_imu_lever_m: {list(make_estimator(machines[True]).config.frame_imu_lever)}")
    for name in args.scenarios:
        scenario = load_scenario(name)
        means = {}
        for lever, machine in machines.items():
            assert make_estimator(machine).config.frame_imu_lever_arm is lever  # the file's value reached it
            evaluator = SimulatorEvaluator(machine)
            rows = []
            for seed in args.seeds:
                passive = evaluator.run(scenario, plant, None, variant="passive", seed=seed).metrics()
                run = evaluator.run(scenario, plant, feedback, feedforward=feedforward, damping=chosen.damping,
                                    seed=seed).metrics()
                rows.append((run["roll_to_ground_rms"] / passive["roll_to_ground_rms"],
                             run["roll_to_ground_max"] / passive["roll_to_ground_max"], int(run["tip_strikes"])))
            rms, peak, strikes = (np.array(col, float) for col in zip(*rows))
            key = f"{preset}.{name}.lever_{'on' if lever else 'off'}"
            print(f"{key}.rms_over_passive: {rms.mean():.3f} (seeds {' '.join(f'{v:.3f}' for v in rms)})")
            print(f"{key}.peak_over_passive: {peak.mean():.3f} (seeds {' '.join(f'{v:.3f}' for v in peak)})")
            print(f"{key}.tip_strikes: {int(strikes.sum())} (seeds {' '.join(str(int(v)) for v in strikes)})")
            means[lever] = (rms.mean(), peak.mean())
        print(f"{preset}.{name}.rms_on_over_off: {means[True][0] / means[False][0]:.3f}")
        print(f"{preset}.{name}.peak_on_over_off: {means[True][1] / means[False][1]:.3f}", flush=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="*", default=list(FEEDFORWARD_PRESETS))
    parser.add_argument("--seeds", nargs="*", type=int, default=[1, 2, 3, 4])
    parser.add_argument("--scenarios", nargs="*", default=list(SCENARIOS))
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        for preset in args.presets:
            report(preset, Path(tmp), args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
