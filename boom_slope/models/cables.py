"""Cables cannot push: the tension in each half of a cable suspension's cable at rest.

At a static equilibrium (boom, frame and actuator still, θ'' = 0) the multipliers of the generic
mechanism's cable constraints (`mechanism.Cable`: length(q) - L = 0) are the halves' tensions: the
constraint force on the boom is -λ ∂length/∂q, a pull towards the pulley for λ > 0. A half whose
tension would be negative would have to push: a real cable goes slack there and the one-degree-of-
freedom model (both halves taut) no longer describes the machine. `Suspension` refuses such a
geometry (`slack_reason`), at rest, over the actuator's stroke and with the frame rolled by
±`CHECK_SLOPE`, and the simulator reports a half going slack in motion (`tensions_in_motion`).
"""
from __future__ import annotations

import math

import numpy as np

from .jet import Jet

CHECK_SLOPE = math.radians(10.0)   # frame roll the cables are checked at: every preset follows ±10°
MIN_TENSION_SHARE = 0.0            # a tension at or below this share of the boom's weight is slack


def static_tensions(susp, theta: float, u: float, roll: float = 0.0) -> tuple[float, float]:
    """(left, right) tension (N) in the cable halves with the boom still at θ, the actuator at u and the
    frame still and rolled by `roll`; meaningful at a rest angle θ (θ'' = 0), where it is statics."""
    mech = susp.mechanism
    q = mech.solve_positions(theta, u, roll)
    frame = (Jet(0.0), Jet(0.0), Jet(roll))
    _, lam, _ = mech.accelerations(q, np.zeros_like(q), u, 0.0, 0.0, frame)
    return float(lam[0]), float(lam[1])


def slack_half(tensions: tuple[float, float], weight: float) -> int | None:
    """0 (left) or 1 (right) for the half with the lower tension when it is slack, else None."""
    i = 0 if tensions[0] <= tensions[1] else 1
    return i if tensions[i] <= MIN_TENSION_SHARE * weight else None


def tensions_in_motion(susp, state, inputs, external: complex = 0j, external_moment: float = 0.0
                       ) -> tuple[float, float]:
    """(left, right) tension (N) in motion: the force the cables apply to the boom (Newton for the
    centre of gravity, `FastModel.link_force`: m (a - g) less the dampers' and the `external` force,
    frame coordinates) split along the two free cables. Leaves the cable kernel's warm start as it was,
    so a simulation that looks at its tensions computes the same bits as one that does not."""
    kernel = susp.kernel
    saved = kernel.warm_start()
    try:
        force, th_r, c = susp.fast.link_force(state, inputs, external, external_moment)
        d1, d2 = kernel.free_cables(th_r, inputs[0], c)
    finally:
        kernel.set_warm_start(saved)
    det = d1.real * d2.imag - d1.imag * d2.real
    t1 = (force.real * d2.imag - force.imag * d2.real) / det
    t2 = (d1.real * force.imag - d1.imag * force.real) / det
    return t1, t2
