"""Checks of a suspension model shared by the model tests: random states and inputs around its rest,
and its fast path (what the simulator integrates) against the generic mechanism it must equal."""
from __future__ import annotations

from boom_slope.models import Inputs, Suspension


def random_inputs(s: Suspension, rng) -> tuple[tuple[float, float], Inputs]:
    lo, hi = s.actuator_range
    u = float(rng.uniform(s.rest_u + 0.5 * (lo - s.rest_u), s.rest_u + 0.5 * (hi - s.rest_u)))
    state = (s.equilibrium(u, s.rest_theta) + float(rng.uniform(-0.05, 0.05)), float(rng.uniform(-0.2, 0.2)))
    inputs = Inputs(u, float(rng.uniform(-1, 1)) * 0.1 * (hi - lo), float(rng.uniform(-1, 1)) * (hi - lo),
                    float(rng.uniform(-0.05, 0.05)), float(rng.uniform(-0.2, 0.2)), float(rng.uniform(-1, 1)),
                    float(rng.uniform(-2, 2)), float(rng.uniform(-2, 2)))
    return state, inputs


def assert_fast_path_equals_mechanism(susp: Suspension, rng, samples: int) -> None:
    """θ'', the actuator's force and the energy of the fast path equal the generic mechanism's to 1e-9
    (relative) at `samples` random states and inputs."""
    for _ in range(samples):
        state, inputs = random_inputs(susp, rng)
        thdd, force = susp.evaluate(state, inputs)
        _, thdd_ref, force_ref = susp.reference.derivatives(0.0, state, inputs)
        assert abs(thdd - thdd_ref) <= 1e-9 * max(1.0, abs(thdd_ref))
        assert abs(force - force_ref) <= 1e-9 * max(1.0, abs(force_ref))
        e = susp.energy(state, inputs)
        e_ref = susp.reference.energy(state, inputs.u, inputs.u_dot, inputs.roll, inputs.roll_rate)
        assert abs(e - e_ref) <= 1e-9 * max(1.0, abs(e_ref))
