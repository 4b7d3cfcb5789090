"""Slope changes: what the controller does where it matters (issue 14 item 6).

Every preset on hill_drive and turn_on_slope (the scenarios' own seeds), in the in-process simulator:
- `passive`: the suspension alone;
- `feedback`: the feedback-only design as it was before the fused estimate: designed for the ranges'
  delay and noise (the loop without a boom IMU), no feedforward, no rate damping;
- `new_no_ff`: `boom-slope design PRESET` as it is now (designed for the fused estimate's delay and
  noise, the resonance damped from the boom gyro), without its feedforward (no frame IMU);
- `new`: the same with its frame-roll feedforward: what runs with both IMUs.
Figures: the peak and RMS roll to ground over the run (after the warm-up), as ratios to the passive
boom's in the same run. Goals: peak <= 0.5x passive, RMS <= 0.35x passive.

The clean ramp: the slanted step (frame and field together) of 8 degrees in 3 s, RMS roll to ground
over 20 s, against the bound a quadratic program over the linearised plant gives with the loop's delay
and the actuator's speed (boom_slope.control.bound, computed in this run). Goal: within 10x of it.

The peak goal's own limit: for each slope change, from the boom settled before it, the least peak
roll to ground any actuator path gives that cannot see the change coming (held for the loop's delay;
within the actuator's speed and stroke; boom_slope.control.bound.peak_bound, a linear program; the
slope alone, no roughness, no tip contact), over the simulated passive boom's peak in the run (the
goal's yardstick, which a tip striking the soil holds down): `peak_bound_without_preview_over_passive`
(the worst change); on the clean ramp, over the linear passive boom's, `ramp_8deg_3s.peak_bound_over_passive`.
Where it exceeds the goal, no causal controller with this actuator meets it, to first order
(`peak_goal_out_of_reach_without_preview`).

Tip strikes: beside the controller's (count, time, deepest), whether the actuator could have kept
both tips off the soil at all (boom_slope.control.bound.tip_bound: a linear program over the same
linearised plant, knowing the run in advance, on the passive boom's tip heights); goal
`strikes_where_preventable: 0`, and the runs no actuator path can save are named.

Then each preset's robustness table (the chosen design's worst gain margin, phase margin and damping
over the plant set: resonance +-15 % and +-30 %, damping x0.5 and x2, delay +50 %), its supported
sensitivity range, and how long the design took (goal <= 30 s; the machine's load disturbs this).

The frame roll comes from the simulated frame IMU the preset fits (its `imu:` section: noise, bias,
latency, through the roll estimator), as the node graph would have it. `--frame-imu ideal` gives the
controller the simulated frame's true roll instead, `--imu-delay` late, no noise (what a perfect
frame IMU would give; also the default for a preset without one), said in the output
(`frame_roll_source`).

    python bench/bench_slope_changes.py [--presets lab_cable inuma_sprayer] [--scenarios hill_drive]
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import replace

import numpy as np

SCENARIOS = ("hill_drive", "turn_on_slope")
PEAK_GOAL = 0.5
RMS_GOAL = 0.35
QP_GOAL = 10.0
RAMP = (math.radians(8.0), 3.0)
RAMP_WINDOW = 20.0


class TrueFrameRoll:
    """A roll estimator whose estimates also carry the simulated frame's true roll, `delay` late (an
    ideal frame IMU): the frame's motion is open-loop, so it is read from the run's own signals."""

    def __init__(self, inner, ol, delay: float):
        self.inner = inner
        self.name = f"{getattr(inner, 'name', type(inner).__name__)} + true frame roll"
        self._t = np.arange(len(ol.half["frame_roll"])) * (0.5 * ol.h)
        self._roll = np.asarray(ol.half["frame_roll"], float)
        self._rate = np.asarray(ol.half["frame_roll_rate"], float)
        self.delay = delay
        self.update = inner.update
        # the IMUs' raw samples too: without them the boom gyro is never fused and the loop runs its
        # fallback (the simulator hands IMU samples only to an estimator that has `update_inertial`)
        if hasattr(inner, "update_inertial"):
            self.update_inertial = inner.update_inertial

    def estimate(self, t: float):
        e = self.inner.estimate(t)
        if e is None:
            return None
        tt = max(t - self.delay, 0.0)
        return replace(e, frame_roll=float(np.interp(tt, self._t, self._roll)),
                       frame_roll_rate=float(np.interp(tt, self._t, self._rate)))


def estimator_for(evaluator, scenario, design, seed, mode: str, delay: float):
    """(estimator or None, frame_roll_source) for a run of `scenario`."""
    from boom_slope.sim.compose import make_estimator, make_sensors, open_loop, streams_for

    machine = evaluator.machine
    sensors = make_sensors(machine, scenario)
    estimator = make_estimator(machine, sensors)
    timing = evaluator.timing(scenario, design.loop_rate)
    seed = scenario.seed if seed is None else seed
    ol = open_loop(scenario, machine, sensors, timing.h, streams_for(machine, seed))
    if mode == "none":
        return None, "none"
    if mode == "ideal":
        machine.reset()
        return TrueFrameRoll(estimator, ol, delay), f"ideal frame IMU ({delay * 1e3:.0f} ms late, no noise)"
    return None, "the roll estimator's"


def estimate_has_frame_roll(evaluator, scenario) -> bool:
    """Does this run's loop carry a simulated frame IMU (the preset's `imu: frame`, the scenario's
    overrides), whose roll the estimator hands the controller?"""
    from boom_slope.sim.compose import imu_spec

    return bool(imu_spec(evaluator.machine, scenario).frame)


def ramp_rms(result, window: float) -> float:
    s = result.series
    keep = s["t"] <= window
    return float(np.sqrt(np.mean(np.square(s["roll_to_ground"][keep]))))


def rest_tip_heights(machine) -> tuple[float, float]:
    """The tips' heights (m) over level ground with the machine at rest, from its geometry (a run's
    median would count the passive boom's lasting tilt on a hillside as its rest)."""
    p = machine.plant
    pose = p.boom_pose(p.rest_state[0], p.rest_u, 0.0, (0.0, p.frame_height))
    return float(pose.tip_left[1]), float(pose.tip_right[1])


def strike_entries(series) -> list[float]:
    """Times (s) a tip enters the soil (its true height comes to 0 or below), either tip, as
    analysis.metrics.tip_strikes counts them."""
    t = np.asarray(series["t"], float)
    out = []
    for key in ("tip_height_left", "tip_height_right"):
        down = np.nan_to_num(np.asarray(series[key], float), nan=np.inf) <= 0.0
        starts = np.flatnonzero(down & ~np.concatenate([[False], down[:-1]]))
        out.extend(float(t[k]) for k in starts)
    return sorted(out)


def plot_runs(path: str, preset: str, scenario: str, runs: dict, metrics: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    s = runs["passive"].series
    a1.plot(s["t"], np.degrees(s["field_slope"]), "k", lw=1, label="field slope")
    a1.plot(s["t"], np.degrees(s["frame_roll"]), color="0.6", lw=0.6, label="frame roll")
    a1.set_ylabel("°")
    a1.legend(loc="upper right", fontsize=8)
    labels = {"passive": "passive", "feedback": "feedback only, designed for the ranges (before)",
              "new_no_ff": "fused-estimate design + rate damping", "new": "+ frame-roll feedforward (now)"}
    for variant, r in runs.items():
        m = metrics[variant]
        a2.plot(r.series["t"], np.degrees(r.series["roll_to_ground"]), lw=0.8,
                label=f"{labels[variant]}: peak {math.degrees(m['roll_to_ground_max']):.1f}°, "
                      f"RMS {math.degrees(m['roll_to_ground_rms']):.2f}°")
        if variant != "passive":
            a3.plot(r.series["t"], r.series["actuator_position"], lw=0.8, label=labels[variant])
    a2.set_ylabel("roll to ground, °")
    a2.legend(loc="upper right", fontsize=8)
    a3.set_ylabel("actuator")
    a3.set_xlabel("t, s")
    a3.legend(loc="upper right", fontsize=8)
    a1.set_title(f"{preset}, {scenario}")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    print(f"figure: {path}")


def main(argv=None) -> int:
    from boom_slope.config import list_presets
    from boom_slope.control.bound import (
        passive_disturbance,
        peak_bound,
        qp_bound,
        slope_change_bounds,
        tip_bound,
    )
    from boom_slope.control.evaluate import SlantedStep
    from boom_slope.control.report import supported_range
    from boom_slope.control.requirements import DesignError, DesignOptions
    from boom_slope.sim.compose import imu_spec, load_machine
    from boom_slope.sim.imu import ImuSpec
    from boom_slope.sim.scenario import load_scenario
    from boom_slope.tuning.plant import design_plant
    from boom_slope.tuning.simulated import SimulatorEvaluator, design_machine

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="*", default=None, help="default: every preset")
    parser.add_argument("--scenarios", nargs="*", default=list(SCENARIOS))
    parser.add_argument("--frame-imu", choices=("auto", "ideal", "estimator"), default="auto",
                        help="where the frame roll comes from (auto: the estimator's when it has one, else ideal)")
    parser.add_argument("--imu-delay", type=float, default=0.01, help="ideal frame IMU's delay, s")
    parser.add_argument("--damped-redesign", action="store_true",
                        help="design the slope loop again on the rate-damped plant (DesignOptions.damped_redesign)")
    parser.add_argument("--plot", help="a preset's first scenario as a figure (PNG): slope, roll to "
                        "ground of each variant, actuator")
    parser.add_argument("--plot-preset", help="the preset of the figure (default: the first)")
    args = parser.parse_args(argv)
    plotted = False
    presets = args.presets or list_presets()
    goals = {"peak": [], "rms": [], "qp": []}
    peak_out_of_reach: list[str] = []  # runs whose peak goal no causal controller can meet (peak_bound)
    strikes_where_preventable: list[str] = []
    unpreventable: list[str] = []
    strikes_causal: list[str] = []
    unpreventable_causal: list[str] = []
    table = []  # (preset, scenario, ratios "feedback / new_no_ff / new" of peak and RMS, tip strikes)
    for preset in presets:
        machine = load_machine(preset)
        plant = design_plant(machine)
        old_plant = design_plant(machine, imus=ImuSpec())  # the ranges alone: the design before the fused estimate
        try:
            old = design_machine(machine, old_plant, DesignOptions()).design().increment_filter()
        except (DesignError, ArithmeticError, ValueError) as exc:
            print(f"{preset}.design_ranges_only: refused: {exc}")
            continue
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            ds = design_machine(machine, plant, replace(DesignOptions(), rate_damping=bool(imu_spec(machine).boom),
                                                         damped_redesign=args.damped_redesign))
        except (DesignError, ArithmeticError, ValueError) as exc:
            print(f"{preset}.design: refused: {exc}")
            continue
        design_time = time.perf_counter() - t0
        design_cpu = time.process_time() - c0
        chosen = ds.design()
        fb = chosen.increment_filter()
        ff = chosen.feedforward.increment_filter(chosen.name) if chosen.feedforward is not None else None
        damping = chosen.damping
        print(f"{preset}.design_delay_ms: {plant.delay * 1e3:.1f} (ranges alone {old_plant.delay * 1e3:.1f})")
        print(f"{preset}.design_noise_mrad: {plant.noise_std * 1e3:.3f} (ranges alone {old_plant.noise_std * 1e3:.3f})")
        print(f"{preset}.rate_damping: {ds.damping_note or 'none asked'}")
        print(f"{preset}.feedforward_choice: {ds.feedforward_note or 'kept as designed'}")
        print(f"{preset}.fallback_without_boom_rate: "
              f"{ds.design().fallback.name if ds.design().fallback is not None else 'none (the design itself)'}")
        print(f"{preset}.design_time_s: {design_time:.1f}")
        print(f"{preset}.design_cpu_s: {design_cpu:.1f}")
        print(f"{preset}.design_time_goal_30s: {'met' if design_time <= 30.0 else 'missed'} (wall; the cpu time "
              "is what a quiet machine would take)")
        print(f"{preset}.design: {chosen.kind} '{chosen.name}'" + (f", feedforward {chosen.feedforward.bandwidth / (2 * math.pi):.3f} Hz"
                                                                   if ff is not None else ", no feedforward"))
        rob = ds.results[chosen.kind].robustness
        if rob is not None:
            for key, value in rob.worst.items():
                print(f"{preset}.robust_worst_{key}: {value:.3f} ({rob.worst_of[key]})")
        sens = supported_range(chosen)
        print(f"{preset}.supported_sensitivity: {sens['min']:g}..{sens['max']:g}")
        evaluator = SimulatorEvaluator(machine)
        for name in args.scenarios:
            sc = load_scenario(name)
            mode = args.frame_imu
            if mode == "auto":
                mode = "estimator" if estimate_has_frame_roll(evaluator, sc) else "ideal"
            estimator, source = estimator_for(evaluator, sc, fb, None, mode, args.imu_delay)
            runs = {
                "passive": evaluator.run(sc, plant, None, variant="passive"),
                "feedback": evaluator.run(sc, old_plant, old),
                "new_no_ff": evaluator.run(sc, plant, fb, damping=damping),
                "new": evaluator.run(sc, plant, fb, feedforward=ff, estimator=estimator, damping=damping),
            }
            m = {k: r.metrics() for k, r in runs.items()}
            if args.plot and not plotted and preset == (args.plot_preset or presets[0]):
                plot_runs(args.plot, preset, name, runs, m)
                plotted = True
            p_peak, p_rms = m["passive"]["roll_to_ground_max"], m["passive"]["roll_to_ground_rms"]
            print(f"{preset}.{name}.frame_roll_source: {source}")
            for variant in runs:
                print(f"{preset}.{name}.{variant}_peak_deg: {math.degrees(m[variant]['roll_to_ground_max']):.3f}")
                print(f"{preset}.{name}.{variant}_rms_deg: {math.degrees(m[variant]['roll_to_ground_rms']):.3f}")
            for variant in ("feedback", "new_no_ff", "new"):
                print(f"{preset}.{name}.{variant}_tip_strikes: {m[variant]['tip_strikes']:.0f}")
                peak = m[variant]["roll_to_ground_max"] / p_peak
                rms = m[variant]["roll_to_ground_rms"] / p_rms
                print(f"{preset}.{name}.{variant}_peak_over_passive: {peak:.3f}")
                print(f"{preset}.{name}.{variant}_rms_over_passive: {rms:.3f}")
            # could the actuator keep both tips off the soil here at all (knowing the run in advance)?
            tips = tip_bound(plant, runs["passive"].series["t"], runs["passive"].series["tip_height_left"],
                             runs["passive"].series["tip_height_right"], tuple(machine.plant.tip_y))
            new_m = m["new"]
            print(f"{preset}.{name}.passive_lowest_tip_m: {tips.passive_lowest:.3f}")
            print(f"{preset}.{name}.tip_bound_best_lowest_tip_m: {tips.best_lowest:.3f}")
            print(f"{preset}.{name}.tip_strikes_preventable: {'yes' if tips.preventable else 'no'}")
            print(f"{preset}.{name}.new_tip_strike_time_s: {new_m['tip_strike_time']:.2f}")
            print(f"{preset}.{name}.new_tip_strike_deepest_m: {new_m['tip_strike_deepest']:.3f}")
            if not tips.preventable:
                unpreventable.append(f"{preset}.{name}")
            elif new_m["tip_strikes"] > 0:
                strikes_where_preventable.append(f"{preset}.{name} ({new_m['tip_strikes']:.0f})")
            # the same question without preview: per slope change, from the boom settled before it, the
            # actuator held for the loop's delay after it starts (no controller sees a change coming)
            ps = runs["passive"].series
            changes = slope_change_bounds(plant, ps["t"], ps["field_slope"], rest_tip_heights(machine),
                                          tuple(machine.plant.tip_y))
            lost = [c for c in changes if not c.preventable]
            print(f"{preset}.{name}.slope_changes: {len(changes)}, unpreventable without preview {len(lost)}"
                  + "".join(f"; {c.start:.1f}-{c.end:.1f} s ({math.degrees(c.change):+.1f} deg): best lowest tip "
                            f"{c.best_lowest:.3f} m, clear from {c.clear_from:.1f} s" for c in lost))
            entries = strike_entries(runs["new"].series)
            excused = [te for te in entries if any(c.start <= te < c.clear_from for c in lost)]
            print(f"{preset}.{name}.new_tip_strikes_unpreventable_without_preview: {len(excused)}"
                  + (f" (at {', '.join(f'{te:.1f}' for te in excused)} s)" if excused else ""))
            left_over = len(entries) - len(excused)
            print(f"{preset}.{name}.new_tip_strikes_preventable_without_preview: {left_over}"
                  + (f" (at {', '.join(f'{te:.1f}' for te in entries if te not in excused)} s)" if left_over else ""))
            if left_over:
                strikes_causal.append(f"{preset}.{name} ({left_over})")
            if excused:
                unpreventable_causal.append(f"{preset}.{name} ({len(excused)})")
            # the least peak any causal path leaves on each change (the slope alone, the contact-free
            # linear plant), against the goal's own yardstick: the simulated passive boom's peak over the run
            # (which a tip striking the soil can hold down)
            worst = max((c for c in changes if math.isfinite(c.best_peak)), key=lambda c: c.best_peak, default=None)
            reach = math.nan
            if worst is not None:
                reach = worst.best_peak / p_peak
                print(f"{preset}.{name}.peak_bound_without_preview_over_passive: {reach:.3f} (the change at "
                      f"{worst.start:.1f}-{worst.end:.1f} s, {math.degrees(worst.change):+.1f} deg: at best "
                      f"{math.degrees(worst.best_peak):.2f} deg, the actuator held "
                      f"{math.degrees(worst.passive_peak):.2f} deg; the simulated passive boom's peak "
                      f"{math.degrees(p_peak):.2f} deg)")
                if reach > PEAK_GOAL:
                    peak_out_of_reach.append(f"{preset}.{name} ({reach:.2f}x)")
            variants = ("feedback", "new_no_ff", "new")
            table.append((preset, name,
                          " / ".join(f"{m[v]['roll_to_ground_max'] / p_peak:.2f}" for v in variants),
                          " / ".join(f"{m[v]['roll_to_ground_rms'] / p_rms:.2f}" for v in variants),
                          " / ".join(f"{m[v]['tip_strikes']:.0f}" for v in variants)))
            peak = m["new"]["roll_to_ground_max"] / p_peak
            rms = m["new"]["roll_to_ground_rms"] / p_rms
            goals["peak"].append(peak <= PEAK_GOAL)
            goals["rms"].append(rms <= RMS_GOAL)
            out_of_reach = peak > PEAK_GOAL and reach > PEAK_GOAL
            why = f" (out of reach without preview: {reach:.2f}x at best)" if out_of_reach else ""
            print(f"{preset}.{name}.peak_goal_{PEAK_GOAL:g}x: {'met' if peak <= PEAK_GOAL else 'missed'}{why}")
            print(f"{preset}.{name}.rms_goal_{RMS_GOAL:g}x: {'met' if rms <= RMS_GOAL else 'missed'}")
        # the clean ramp against the QP bound
        step = SlantedStep(amplitude=RAMP[0], ramp_time=RAMP[1])
        sc = evaluator.scenario(step, RAMP_WINDOW + 5.0)
        mode = args.frame_imu
        if mode == "auto":
            mode = "estimator" if estimate_has_frame_roll(evaluator, sc) else "ideal"
        estimator, source = estimator_for(evaluator, sc, fb, None, mode, args.imu_delay)
        ramp = {"passive": evaluator.run(sc, plant, None, variant="passive"),
                "feedback": evaluator.run(sc, old_plant, old),
                "new_no_ff": evaluator.run(sc, plant, fb, damping=damping),
                "new": evaluator.run(sc, plant, fb, feedforward=ff, estimator=estimator, damping=damping)}
        t = np.arange(0.0, RAMP_WINDOW, plant.period)
        ramp_held = passive_disturbance(plant, t, step.angle(t))  # the ramp's roll to ground, actuator held
        bound = qp_bound(plant, t, ramp_held)
        print(f"{preset}.ramp_8deg_3s.frame_roll_source: {source}")
        print(f"{preset}.ramp_8deg_3s.qp_bound_rms_deg: {math.degrees(bound.rms):.4f}")
        print(f"{preset}.ramp_8deg_3s.qp_bound_stroke_ratio: {bound.stroke_ratio:.2f}")
        # the least peak without preview (the delay, the speed, the stroke): the peak goal's own limit
        least = peak_bound(plant, t, ramp_held)
        passive_peak = float(np.max(np.abs(ramp_held)))
        print(f"{preset}.ramp_8deg_3s.peak_bound_over_passive: {least.peak / passive_peak:.3f} "
              f"({math.degrees(least.peak):.2f} of {math.degrees(passive_peak):.2f} deg; actuator at most "
              f"{plant.actuator.max_velocity:g}/s)")
        for variant, r in ramp.items():
            print(f"{preset}.ramp_8deg_3s.{variant}_rms_deg: {math.degrees(ramp_rms(r, RAMP_WINDOW)):.4f}")
        if chosen.feedforward is not None:
            # what the band-limited feedforward alone gives on the linear plant (no feedback, no noise):
            # how much of the gap to the bound is the feedforward's own low-pass and inverse
            from boom_slope.control.feedforward_design import slope_response

            alone, _ = slope_response(plant, chosen.feedforward, t, step.angle(t))
            print(f"{preset}.ramp_8deg_3s.feedforward_alone_linear_rms_deg: "
                  f"{math.degrees(float(np.sqrt(np.mean(alone ** 2)))):.4f}")
        for variant in ("feedback", "new_no_ff", "new"):
            ratio = ramp_rms(ramp[variant], RAMP_WINDOW) / bound.rms if bound.rms > 0 else math.inf
            print(f"{preset}.ramp_8deg_3s.{variant}_over_qp: {ratio:.1f}")
        ratio = ramp_rms(ramp["new"], RAMP_WINDOW) / bound.rms if bound.rms > 0 else math.inf
        goals["qp"].append(ratio <= QP_GOAL)
        print(f"{preset}.ramp_8deg_3s.qp_goal_{QP_GOAL:g}x: {'met' if ratio <= QP_GOAL else 'missed'}")
        sys.stdout.flush()
    print("table: ratio to passive, feedback (ranges) / new without feedforward / new | peak | RMS | tip strikes")
    for preset, name, peak, rms, strikes in table:
        print(f"table: {preset} {name} | {peak} | {rms} | {strikes}")
    for key, results in goals.items():
        print(f"goals_{key}_met: {sum(results)}/{len(results)}")
    # the goal: no strike where the actuator could have prevented it (boom_slope.control.bound.tip_bound)
    print(f"strikes_where_preventable: {len(strikes_where_preventable)}"
          + (f" ({', '.join(strikes_where_preventable)})" if strikes_where_preventable else ""))
    print(f"strikes_unpreventable_by_the_actuator: {', '.join(unpreventable) or 'none'}")
    # and without preview (boom_slope.control.bound.slope_change_bounds): the strikes no causal controller avoids
    print(f"strikes_where_preventable_without_preview: {len(strikes_causal)}"
          + (f" ({', '.join(strikes_causal)})" if strikes_causal else ""))
    print(f"strikes_unpreventable_without_preview: {', '.join(unpreventable_causal) or 'none'}")
    # the runs whose peak goal is beyond every causal controller with this actuator (peak_bound)
    print(f"peak_goal_out_of_reach_without_preview: {len(peak_out_of_reach)}"
          + (f" ({', '.join(peak_out_of_reach)})" if peak_out_of_reach else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
