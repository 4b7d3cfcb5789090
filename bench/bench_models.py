"""Cost of one evaluation of the suspension model (θ'' and the actuator's force), fast path against
the generic mechanism measured in the same run, and what it means for the simulator's goal: one
hour of field at 100 Hz with RK4 (4 evaluations a step) in 3.6 s, the whole loop.

The fast path is timed along a moving trajectory (a new state and new inputs every call, as the
integrator's stages are), so that its memos and the cable's warm start are no better than in a
simulation; also the cable closure's Newton steps per solve on that trajectory. Times are the
best of several repetitions of the process's CPU time (a busy machine disturbs wall time most).

    python bench/bench_models.py
"""
from __future__ import annotations

import math
import time

from boom_slope.models import Inputs, load_suspension
from boom_slope.models.kernels import CableKernel

PRESETS = ("paper_pendulum", "lab_cable", "inuma_sprayer", "trapezium_example", "curved_profile_example")
EVALS_PER_HOUR = 4 * 100 * 3600


def trajectory(susp, n: int, dt: float = 0.0025):
    """n (state, inputs) along a slow swing with the actuator moving: successive calls differ as an
    RK4 integrator's stages at 100 Hz do (a quarter step apart)."""
    hi = susp.actuator_range[1]
    out = []
    for k in range(n):
        t = k * dt
        u = susp.rest_u + 0.4 * (hi - susp.rest_u) * math.sin(0.5 * t)
        out.append(((susp.rest_theta + 0.02 * math.sin(1.3 * t), 0.026 * math.cos(1.3 * t)),
                    (u, 0.02 * math.cos(0.5 * t), 0.02, 0.01 * math.sin(3.0 * t), 0.03 * math.cos(3.0 * t), 0.1,
                     0.5, -0.4)))
    return out


def per_call(fn, calls, repeats: int = 7) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.process_time()
        for state, inputs in calls:
            fn(state, inputs)
        best = min(best, (time.process_time() - t0) / len(calls))
    return best


def main() -> None:
    for name in PRESETS:
        susp = load_suspension(name)
        calls = trajectory(susp, 8000)
        susp.reset()
        fast = per_call(susp.evaluate, calls)
        hi = susp.actuator_range[1]
        u = susp.rest_u + 0.3 * (hi - susp.rest_u)
        state = (susp.equilibrium(u, susp.rest_theta) + 0.02, 0.05)
        inputs = tuple(Inputs(u, 0.01, 0.02, 0.03, 0.02, 0.1, 0.5, -0.4))
        ref = per_call(lambda s, i, m=susp: m.reference.derivatives(0.0, s, i), [(state, inputs)] * 30, 3)
        print(f"models.{name}.fast_eval_us: {fast * 1e6:.2f}")
        print(f"models.{name}.reference_eval_us: {ref * 1e6:.1f}")
        print(f"models.{name}.speedup_vs_reference: {ref / fast:.0f}")
        if isinstance(susp.kernel, CableKernel):
            k = susp.kernel
            susp.reset()
            k.solves = k.iterations = 0
            for s, i in calls:
                susp.evaluate(s, i)
            print(f"models.{name}.newton_steps_per_closure: {k.iterations / k.solves:.3f}")
        # the model alone, one hour at 100 Hz with RK4: seconds, and the share of the 3.6 s budget
        hour = fast * EVALS_PER_HOUR
        print(f"models.{name}.model_seconds_per_field_hour_rk4_100hz: {hour:.2f}")
        print(f"models.{name}.share_of_1000x_budget: {hour / 3.6:.2f}")


if __name__ == "__main__":
    main()
