"""Benchmark of the in-process closed loop: simulated seconds per wall second with the nonlinear plant
at 100 Hz (goal: at least 1000x real time, one hour of field in 3.6 s), printed beside the rate of
scipy.signal.lfilter on the linearised loop measured in the same run, and what a step costs: the
plant's evaluations, the nodes' own cores (ultrasonic parsers, roll estimator, slope controller,
actuator driver) and the rest of the simulator. The nodes' cores alone set a ceiling on the loop's
speed however fast the simulator were: `realtime_factor_ceiling_with_free_simulator`.

    python bench/bench_sim.py [--duration 600] [--presets lab_cable,paper_pendulum]

Prints `name: value` lines."""
from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np

GOAL = 1000.0


def linearised_loop_rate(machine, n: int, h: float) -> float:
    """Samples per second of lfilter over the linearised closed loop (plant θ/u and θ/φ with the
    loop's slope controller as an integrator), two inputs (field slope, frame roll), n samples."""
    import control
    from scipy import signal

    from boom_slope.sim.compose import dc_gain, natural_frequency

    lin = machine.linear
    s = control.tf("s")
    k = 0.04 * natural_frequency(machine) / dc_gain(machine)
    C = -k / s
    L = lin.theta_u * C
    to_theta_from_slope = control.minreal(-L / (1 - L), verbose=False)
    to_theta_from_roll = control.minreal(lin.theta_phi / (1 - L), verbose=False)
    rng = np.random.default_rng(0)
    slope = np.cumsum(rng.standard_normal(n)) * 1e-4
    roll = rng.standard_normal(n) * 1e-2
    filters = []
    for sys_ in (to_theta_from_slope, to_theta_from_roll):
        d = control.sample_system(sys_, h, method="zoh")
        filters.append((np.asarray(d.num[0][0], float), np.asarray(d.den[0][0], float)))
    t0 = time.perf_counter()
    y = signal.lfilter(*filters[0], slope) + signal.lfilter(*filters[1], roll)
    wall = time.perf_counter() - t0
    assert np.all(np.isfinite(y))
    return n / wall


def evaluation_cost(machine) -> float:
    """Microseconds (process CPU time, best of 7) per evaluation of the plant's fast path along a
    moving trajectory: every call a new state and new inputs, as the integrator's stages are."""
    p = machine.plant
    hi = p.actuator_range[1]
    calls = []
    for k in range(5000):
        t = k * 0.0025
        calls.append(((p.rest_state[0] + 0.02 * math.sin(1.3 * t), 0.026 * math.cos(1.3 * t)),
                      (p.rest_u + 0.3 * (hi - p.rest_u) * math.sin(0.5 * t), 0.01, 0.1, 0.01 * math.sin(3.0 * t),
                       0.02, 0.1, 0.1, 0.2)))
    p.reset()
    evaluate = p.evaluate
    best = math.inf
    for _ in range(7):
        t0 = time.process_time()
        for state, inputs in calls:
            evaluate(state, inputs)
        best = min(best, time.process_time() - t0)
    return best / len(calls) * 1e6


# The cores the graph's nodes run, as the in-process loop calls them (ClosedLoop's attributes):
# the ultrasonic drivers' parsers, the roll estimator, the slope controller and the actuator driver.
NODE_CORES = {
    "range_drivers": ("receive",),
    "estimator": ("update", "estimate"),
    "controller": ("step", "preview"),
    "driver": ("command", "feedback", "step", "target_counts"),
}


def node_core_cost(scenario, machine, variant: str, repeats: int = 1) -> dict[str, float]:
    """Microseconds per plant step spent inside the nodes' cores (perf_counter inside timing
    wrappers, less the wrappers' own cost measured on a no-op), by node, the least of `repeats` runs.
    What the rest of the loop costs is the simulator's: plant, actuator, motor controller, sensors,
    scheduling. The no-op's cost includes a Python call, so the cores' own call overhead is counted
    as the rest's: the ceiling this gives is, if anything, too generous."""
    runs = [_node_core_cost(scenario, machine, variant) for _ in range(max(1, repeats))]
    return {node: min(run[node] for run in runs) for node in runs[0]}


def _node_core_cost(scenario, machine, variant: str) -> dict[str, float]:
    from boom_slope.sim import compose
    from boom_slope.tuning.controllers import run_variant

    clock = time.perf_counter_ns
    spent: dict[str, list[int]] = {}  # node -> [calls, ns]

    def timed(function, node):
        tally = spent.setdefault(node, [0, 0])

        def wrapper(*args):
            t0 = clock()
            out = function(*args)
            tally[1] += clock() - t0
            tally[0] += 1
            return out
        return wrapper

    class TimedLoop(compose.ClosedLoop):
        def run(self, *args):
            for node, methods in NODE_CORES.items():
                parts = getattr(self, node)
                for part in (parts.values() if isinstance(parts, dict) else (parts,)):
                    for name in methods:
                        if hasattr(part, name):
                            setattr(part, name, timed(getattr(part, name), node))
            return super().run(*args)

    original = compose.ClosedLoop
    compose.ClosedLoop = TimedLoop
    try:
        result = run_variant(scenario, machine, variant)
    finally:
        compose.ClosedLoop = original
    # the wrapper's own cost inside its timed interval, on a no-op with the same call shape
    noop = timed(lambda *a: None, "noop")
    for _ in range(200_000):
        noop(0.0, 0.0, 0.0)
    calls, ns = spent.pop("noop")
    overhead = ns / calls
    steps = result.integrator["steps"]
    return {node: max(0.0, (ns - calls * overhead) / steps * 1e-3) for node, (calls, ns) in spent.items()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--duration", type=float, default=600.0, help="simulated seconds of hill_drive")
    parser.add_argument("--presets", default="lab_cable,paper_pendulum,trapezium_example")
    parser.add_argument("--repeats", type=int, default=3, help="runs per preset; the fastest counts (a busy "
                        "machine only ever slows a run down)")
    parser.add_argument("--plot", help="draw the cost of a step per preset against the goal's budget (PNG)")
    args = parser.parse_args(argv)

    from boom_slope.params import ParameterError
    from boom_slope.sim.compose import load_machine, machine_from_plant
    from boom_slope.sim.plant import RotaryPendulum
    from boom_slope.sim.scenario import load_scenario
    from boom_slope.tuning.controllers import run_variant

    scenario = load_scenario("hill_drive").with_(duration=args.duration)
    h = scenario.timing.h
    n = round(args.duration / h)
    print(f"sim.scenario: hill_drive {args.duration:g} s at {1 / h:g} Hz ({n} plant steps)")
    # the machine is shared: wall-time factors suffer most from its load, CPU-time ones least
    print(f"sim.load_average_1min: {os.getloadavg()[0]:.2f} (cores: {os.cpu_count()})")
    print(f"sim.us_per_step_at_goal: {1e6 * h / GOAL:.1f}")
    best = 0.0
    costs = []  # (name, plant us/step, simulator's rest us/step, node cores us/step, CPU-time factor)
    for preset in args.presets.split(","):
        machine = load_machine(preset)
        variant = "controller"
        t0 = time.perf_counter()
        try:
            result = run_variant(scenario, machine, variant)
        except ParameterError as exc:  # no controller design for this machine: measure it passive
            print(f"sim.{preset}.note: {exc}")
            variant = "passive"
            t0 = time.perf_counter()
            result = run_variant(scenario, machine, variant)
        total = time.perf_counter() - t0
        for _ in range(args.repeats - 1):
            again = run_variant(scenario, machine, variant)
            assert np.array_equal(again.series["boom_roll"], result.series["boom_roll"])  # a seed's run
            result = min(result, again, key=lambda r: r.wall_time)
        print(f"sim.{preset}.variant: {variant}")
        print(f"sim.{preset}.parts: " + ", ".join(f"{k}={v}" for k, v in result.parts.items()))
        loop = result.realtime_factor
        best = max(best, loop)
        lfilter_rate = linearised_loop_rate(machine, n, h) * h  # simulated s per wall s
        steps = result.integrator["steps"]
        per_step = result.wall_time / steps * 1e6
        cost = evaluation_cost(machine)
        evals = result.integrator["evaluations_per_step"]
        print(f"sim.{preset}.realtime_factor: {loop:.0f}")
        print(f"sim.{preset}.realtime_factor_cpu_time: {result.cpu_realtime_factor:.0f}")
        print(f"sim.{preset}.realtime_factor_with_setup: {args.duration / total:.0f}")
        print(f"sim.{preset}.hour_of_field_s: {3600.0 / loop:.1f}")
        print(f"sim.{preset}.goal_ratio: {loop / GOAL:.3f}")
        print(f"sim.{preset}.lfilter_linearised_realtime_factor: {lfilter_rate:.0f}")
        print(f"sim.{preset}.nonlinear_over_lfilter: {loop / lfilter_rate:.5f}")
        print(f"sim.{preset}.us_per_step: {per_step:.1f}")
        print(f"sim.{preset}.plant_evaluation_us: {cost:.2f}")
        print(f"sim.{preset}.evaluations_per_step: {evals:.3f}")
        per_step_cpu = result.cpu_time / steps * 1e6
        print(f"sim.{preset}.us_per_step_cpu_time: {per_step_cpu:.1f}")
        print(f"sim.{preset}.plant_share_of_step: {min(1.0, evals * cost / per_step_cpu):.2f}")
        print(f"sim.{preset}.plant_us_per_step: {evals * cost:.1f}")
        print(f"sim.{preset}.rest_of_loop_us_per_step: {max(0.0, per_step_cpu - evals * cost):.1f}")
        print(f"sim.{preset}.rejected_steps: {result.integrator['rejected']}")
        # the floor under the loop: what the nodes' own cores cost, were the simulator free
        nodes = node_core_cost(scenario, machine, variant, args.repeats)
        node_us = sum(nodes.values())
        for node, us in nodes.items():
            print(f"sim.{preset}.node_core_us_per_step.{node}: {us:.2f}")
        print(f"sim.{preset}.node_cores_us_per_step: {node_us:.1f}")
        ceiling = 1e6 * h / node_us if node_us > 0 else math.inf
        print(f"sim.{preset}.realtime_factor_ceiling_with_free_simulator: {ceiling:.0f}")
        costs.append((preset, evals * cost, max(0.0, per_step_cpu - evals * cost - node_us), node_us,
                      result.cpu_realtime_factor))
        fixed = run_variant(scenario, machine, variant, error_control=False)
        drift = np.max(np.abs(fixed.series["boom_roll"] - result.series["boom_roll"]))
        print(f"sim.{preset}.realtime_factor_without_error_control: {fixed.realtime_factor:.0f}")
        print(f"sim.{preset}.max_roll_difference_without_error_control_rad: {drift:.2e}")
    # the loop itself, with a plant that costs next to nothing (the simulator's reference pendulum)
    pend = machine_from_plant(RotaryPendulum(mass=25.0, inertia=33.3, rod_length=0.5, joint_damping=5.0))
    result = min((run_variant(scenario, pend, "controller") for _ in range(args.repeats)), key=lambda r: r.wall_time)
    cost = evaluation_cost(pend)
    per_step_cpu = result.cpu_time / result.integrator["steps"] * 1e6
    print(f"sim.reference_pendulum.realtime_factor: {result.realtime_factor:.0f}")
    print(f"sim.reference_pendulum.realtime_factor_cpu_time: {result.cpu_realtime_factor:.0f}")
    print(f"sim.reference_pendulum.us_per_step: {result.wall_time / result.integrator['steps'] * 1e6:.1f}")
    print(f"sim.reference_pendulum.us_per_step_cpu_time: {per_step_cpu:.1f}")
    print(f"sim.reference_pendulum.plant_evaluation_us: {cost:.2f}")
    print("sim.reference_pendulum.parts: " + ", ".join(f"{k}={v}" for k, v in result.parts.items()))
    print(f"sim.best_preset_goal_ratio: {best / GOAL:.3f}")
    evals = result.integrator["evaluations_per_step"]
    nodes = sum(node_core_cost(scenario, pend, "controller", args.repeats).values())
    print(f"sim.reference_pendulum.node_cores_us_per_step: {nodes:.1f}")
    # no preset, so no controller design: the loop runs the stand-in integral controller
    costs.append(("reference pendulum\n(stand-in controller)", evals * cost,
                  max(0.0, per_step_cpu - evals * cost - nodes), nodes, result.cpu_realtime_factor))
    if args.plot:
        plot_costs(costs, 1e6 * h / GOAL, args.plot)
    return 0 if math.isfinite(best) else 1


def plot_costs(costs, budget: float, path: str) -> None:
    """Stacked bars, CPU microseconds per plant step: the plant's evaluations, the rest of the
    simulator, and the nodes' own cores, against the goal's budget."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.0, 2.0 + 0.7 * len(costs)), layout="constrained")
    names = [c[0] for c in costs][::-1]
    plant, rest, nodes = (np.array([c[i] for c in costs][::-1]) for i in (1, 2, 3))
    ax.barh(names, nodes, color="tab:red", label="the nodes' cores: ultrasonic parsers, roll estimator, "
            "slope controller, actuator driver")
    ax.barh(names, plant, left=nodes, color="tab:blue", label="plant: RK4's evaluations of the nonlinear model")
    ax.barh(names, rest, left=nodes + plant, color="tab:orange", label="rest of the simulator: actuator, "
            "motor controller, sensors, integrator, scheduling, recording")
    for y, (total, factor) in enumerate(zip(nodes + plant + rest, [c[4] for c in costs][::-1])):
        ax.text(total + 0.5, y, f"{factor:.0f}x real time", va="center")
    ax.axvline(budget, color="k", ls="--", lw=1.2)
    ax.text(budget, -0.75, f" goal 1000x: {budget:.0f} us a step", va="bottom", fontsize=8)
    ax.set_ylim(-0.8, len(costs) - 0.5)
    ax.set_xlabel("CPU time per 10 ms plant step [us]")
    ax.set_xlim(0, 1.3 * max(nodes + plant + rest))
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.25), fontsize=8, ncol=1)
    ax.set_title("In-process closed loop, hill_drive at 100 Hz: where a step's time goes")
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    sys.exit(main())
