"""Slope following: where the actuator must stand to rest the boom parallel to a cross-slope, and
how steep a slope a machine can follow inside its stroke. Nonlinear model only (no linearisation).

On a cross-slope β the tractor's frame rolls with the ground (φ = β) and a boom parallel to the field
rests at θ = β. The actuator position u_β that does it makes θ = β a static equilibrium of the frame
rolled by β: θ''(θ = β, θ' = 0; u_β, φ = β) = 0, one equation in u. Linearly
u_β - u_rest ≈ β (1 - G_φ) / G with G = θ/u and G_φ = θ/φ at DC; over a large stroke the chain is
not linear, so it is solved on the nonlinear model.

The static map of a slope, u -> θ_eq(u, φ = β) over the whole stroke, says whether the actuator is
usable there: it must be monotonic (every u one stable rest angle, the same sense of action as at
rest) and its local gain ∂θ_eq/∂u near the rest gain (a controller tuned on the linear model stays
tuned). A slope counts as followable when, besides, u_β leaves `roll_margin` of boom roll to the
end stops each way (so the controller can still move the boom both ways there, to damp the
resonance or to take the next change of slope) and the actuator's static load at u_β is at most
`load_limit` of its stall force (a DC motor's speed falls linearly with its load: at half the
stall torque it still runs at half its no-load speed).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

from .kernels import Inputs
from .mechanism import ClosureError
from .suspension import rest_newton

DEFAULT_ROLL_MARGIN = math.radians(2.0)  # boom roll left to each end stop on the steepest slope
DEFAULT_LOAD_LIMIT = 0.5                 # static load at most half the actuator's stall force
MAP_POINTS = 61                          # samples of the static map over the stroke
SEARCH_LIMIT = math.radians(45.0)        # steepest slope looked at


def _at_rest(susp, theta: float, u: float, roll: float) -> tuple[float, float]:
    """(θ'', F) with the boom at rest at θ, the actuator at u, the frame still and rolled by `roll`.

    Works around the fast cable kernel's Newton (`kernels.CableKernel.closure`): its step tolerance
    (1e-15 of the chain's size) is below the residual's rounding at some configurations, where it
    cycles between two neighbouring floats and reports that the chain does not close. There the
    mean of two points 1e-12 rad either side is used (exact to 1e-24 rad²); a chain that really
    does not close fails there too. Remove when the kernel's tolerance is fixed."""
    inputs = Inputs(u, roll=roll)
    try:
        return susp.evaluate((theta, 0.0), inputs)
    except ClosureError:
        error = None
        for eps in (1e-12, 1e-11, 1e-10):
            try:
                a = susp.evaluate((theta + eps, 0.0), inputs)
                b = susp.evaluate((theta - eps, 0.0), inputs)
            except ClosureError as exc:
                error = exc
                continue
            return 0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])
        raise error from None


def _rest_acceleration(susp, theta: float, u: float, roll: float) -> float:
    return _at_rest(susp, theta, u, roll)[0]


def _rest_angle(susp, u: float, guess: float, roll: float) -> float | None:
    """The boom's rest angle near `guess` (Newton on θ'' = 0, as `Suspension.equilibrium`, through
    `_at_rest`); None when Newton wanders off by more than a radian or does not converge."""
    return rest_newton(lambda theta: _rest_acceleration(susp, theta, u, roll), guess)


def _stiffness(susp, theta: float, u: float, roll: float) -> float:
    """-∂θ''/∂θ at rest: positive for a stable equilibrium."""
    h = 1e-6
    return -(_rest_acceleration(susp, theta + h, u, roll) - _rest_acceleration(susp, theta - h, u, roll)) / (2 * h)


def _local_gain(susp, theta: float, u: float, roll: float) -> float:
    """∂θ_eq/∂u at an equilibrium, by the implicit function theorem on θ''(θ, u) = 0."""
    lo, hi = susp.actuator_range
    h = 1e-6 * max(1.0, abs(u))
    a, b = max(lo, u - h), min(hi, u + h)
    d_u = (_rest_acceleration(susp, theta, b, roll) - _rest_acceleration(susp, theta, a, roll)) / (b - a)
    return d_u / _stiffness(susp, theta, u, roll)


@dataclass(frozen=True)
class StaticMap:
    """θ_eq(u) over the stroke on a frame rolled by `slope` (rad), by continuation from u_rest."""
    slope: float
    u: tuple[float, ...]
    theta: tuple[float | None, ...]  # None where no stable rest angle was found
    failure: str | None              # why the map is not usable over the whole stroke, else None
    sense: float                     # +1 or -1: the sign of the rest DC gain θ/u

    @property
    def complete(self) -> bool:
        return self.failure is None

    @property
    def monotonic(self) -> bool:
        """Strictly monotonic over the whole stroke in the sense the actuator has at rest."""
        if not self.complete:
            return False
        return all(self.sense * (b - a) > 0.0 for a, b in zip(self.theta, self.theta[1:]))

    def gains(self) -> list[float]:
        """Secant gains ∂θ_eq/∂u between neighbouring samples."""
        return [(t1 - t0) / (u1 - u0) for u0, u1, t0, t1 in zip(self.u, self.u[1:], self.theta, self.theta[1:])
                if t0 is not None and t1 is not None]

    @property
    def theta_at_min(self) -> float | None:
        return self.theta[0]

    @property
    def theta_at_max(self) -> float | None:
        return self.theta[-1]


def static_map(susp, slope: float, points: int = MAP_POINTS) -> StaticMap:
    """The static map u -> θ_eq on a frame rolled by `slope`: each rest angle from Newton started at
    the previous one, outwards from the rest position, every one checked stable."""
    lo, hi = susp.actuator_range
    u0 = susp.rest_u
    sense = 1.0 if susp.linearize().dc_gain >= 0.0 else -1.0
    us = [lo + (hi - lo) * i / (points - 1) for i in range(points)]
    start = min(range(points), key=lambda i: abs(us[i] - u0))
    thetas: list[float | None] = [None] * points
    failure = None
    # the rest angle nearest u_rest: from the level frame's rest angle turned by the slope's share
    seed = susp.rest_theta + susp.linearize().dc_gain_phi * slope
    for indices in (range(start, points), range(start - 1, -1, -1)):
        theta = seed if indices.start == start else thetas[start]
        if theta is None:  # the first sweep failed at its very start
            break
        for i in indices:
            try:
                found = _rest_angle(susp, us[i], theta, slope)
                stable = found is not None and _stiffness(susp, found, us[i], slope) > 0.0
            except ClosureError as exc:
                failure = failure or f"the chain cannot close at u = {us[i]:.6g} {susp.actuator_unit}: {exc}"
                break
            if not stable:
                failure = failure or f"no stable rest angle at u = {us[i]:.6g} {susp.actuator_unit}"
                break
            thetas[i] = theta = found
    return StaticMap(slope, tuple(us), tuple(thetas), failure, sense)


@dataclass(frozen=True)
class SlopePoint:
    """What following one cross-slope takes. Angles in rad, u in the actuator's unit (rad or m),
    load in its force unit (N·m or N). Fields after `u` are None when no u in the stroke rests the
    boom parallel to the slope."""
    slope: float
    u: float | None            # actuator position resting the boom at θ = β on the frame rolled by β
    to_min: float | None       # u - u_min: stroke left towards the lower end stop
    to_max: float | None       # u_max - u
    roll_to_min: float | None  # θ_eq(u_min) - β: boom roll the actuator can still add towards u_min
    roll_to_max: float | None  # θ_eq(u_max) - β
    gain: float | None         # local static gain ∂θ_eq/∂u at u (rad per actuator unit)
    load: float | None         # the actuator's static load at u
    monotonic: bool            # the static map on this slope is monotonic over the stroke
    failure: str | None        # why the static map is not usable over the whole stroke

    @property
    def roll_authority(self) -> float | None:
        """The smaller of the boom roll the actuator can still add each way [rad]."""
        if self.roll_to_min is None or self.roll_to_max is None:
            return None
        return min(abs(self.roll_to_min), abs(self.roll_to_max))

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["roll_authority"] = self.roll_authority
        return out


def slope_point(susp, slope: float, points: int = MAP_POINTS) -> SlopePoint:
    """The actuator position for a cross-slope `slope` [rad] and the margins it leaves."""
    smap = static_map(susp, slope, points)
    none = SlopePoint(slope, None, None, None, None, None, None, None, smap.monotonic, smap.failure)
    bracket = None
    for i in range(len(smap.u) - 1):
        a, b = smap.theta[i], smap.theta[i + 1]
        if a is not None and b is not None and (a - slope) * (b - slope) <= 0.0:
            bracket = i
            break
    if bracket is None:
        return none
    from scipy.optimize import brentq  # here: the nodes import boom_slope.models, and need no scipy

    # θ = β is a rest angle where θ''(β; u) = 0; near a stable equilibrium θ'' has the sign of θ_eq - β
    u_a, u_b = smap.u[bracket], smap.u[bracket + 1]
    try:
        u = brentq(lambda x: _rest_acceleration(susp, slope, x, slope), u_a, u_b, xtol=1e-14)
    except ValueError:  # θ'' does not change sign over the bracket: solve θ_eq(u) = β instead
        theta_a = smap.theta[bracket]

        def offset(x: float) -> float:
            theta = _rest_angle(susp, x, theta_a, slope)
            return math.nan if theta is None else theta - slope

        u = brentq(offset, u_a, u_b, xtol=1e-14)
    lo, hi = susp.actuator_range
    t_min, t_max = smap.theta_at_min, smap.theta_at_max
    return SlopePoint(
        slope, u, u - lo, hi - u,
        None if t_min is None else t_min - slope, None if t_max is None else t_max - slope,
        _local_gain(susp, slope, u, slope), _at_rest(susp, slope, u, slope)[1],
        smap.monotonic, smap.failure)


@dataclass(frozen=True)
class SlopeCapability:
    """The steepest cross-slopes a machine follows inside its stroke, each way [rad], and why it
    stops there."""
    slope_min: float          # most negative followable slope (≤ 0)
    slope_max: float          # most positive followable slope (≥ 0)
    limit_min: str            # what stops it beyond slope_min
    limit_max: str
    roll_margin: float        # rad of boom roll the end stops must leave each way
    load_limit: float         # fraction of the stall force the static load may take
    stall_force: float
    rest_gain: float          # DC gain θ/u at rest (level frame)
    unit: str
    force_unit: str
    points: tuple[SlopePoint, ...] = field(default=())

    @property
    def followable(self) -> float:
        """The steepest slope followed both ways [rad]."""
        return min(-self.slope_min, self.slope_max)

    def to_dict(self) -> dict[str, Any]:
        out = {k: v for k, v in asdict(self).items() if k != "points"}
        out["followable"] = self.followable
        out["points"] = [p.to_dict() for p in self.points]
        return out


def why_not_followable(point: SlopePoint, roll_margin: float, load_limit: float,
                       stall_force: float) -> tuple[str, str] | None:
    """None when the slope is followable, else (tag, reason): tag one of 'static map', 'stroke',
    'end stop', 'load'."""
    if not point.monotonic:
        return "static map", point.failure or "the static map is not monotonic over the stroke"
    if point.u is None:
        return "stroke", "no actuator position in the stroke rests the boom parallel to it"
    if point.roll_authority < roll_margin:
        return "end stop", (f"an end stop leaves less than {math.degrees(roll_margin):.3g} deg of boom roll "
                            f"({math.degrees(point.roll_authority):.2f} deg)")
    if abs(point.load) > load_limit * stall_force:
        return "load", (f"the static load {abs(point.load):.4g} is more than {load_limit:.0%} of the stall "
                        f"force {stall_force:.4g}")
    return None


def slope_capability(susp, roll_margin: float = DEFAULT_ROLL_MARGIN, load_limit: float = DEFAULT_LOAD_LIMIT,
                     table_step: float = math.radians(2.5), points: int = MAP_POINTS,
                     resolution: float = math.radians(0.05)) -> SlopeCapability:
    """The steepest slopes each way such that every slope from 0 to there is followable (steps of
    0.5°, then bisection to `resolution`), and a table at multiples of `table_step` out to one step
    beyond the followable range (at least ±15°)."""
    if not roll_margin >= 0.0:
        raise ValueError(f"roll_margin must be >= 0 rad, got {roll_margin!r}")
    if not 0.0 < load_limit:
        raise ValueError(f"load_limit must be > 0, got {load_limit!r}")
    if not table_step > 0.0:
        raise ValueError(f"table_step must be > 0 rad, got {table_step!r}")
    stall = susp.actuator_capability.stall_force
    cache: dict[float, SlopePoint] = {}

    def point(beta: float) -> SlopePoint:
        if beta not in cache:
            cache[beta] = slope_point(susp, beta, points)
        return cache[beta]

    def reason(beta: float) -> str | None:
        why = why_not_followable(point(beta), roll_margin, load_limit, stall)
        return None if why is None else why[1]

    limits = {}
    for sign in (1.0, -1.0):
        coarse = math.radians(0.5)
        good, bad, why = 0.0, None, None
        if reason(0.0) is not None:
            limits[sign] = (0.0, reason(0.0))
            continue
        beta = coarse
        while beta <= SEARCH_LIMIT + 1e-12:
            why = reason(sign * beta)
            if why is not None:
                bad = beta
                break
            good, beta = beta, beta + coarse
        if bad is None:
            limits[sign] = (good, f"not looked at: slopes steeper than {math.degrees(SEARCH_LIMIT):.0f} deg")
            continue
        while bad - good > resolution:
            mid = 0.5 * (good + bad)
            why_mid = reason(sign * mid)
            if why_mid is None:
                good = mid
            else:
                bad, why = mid, why_mid
        limits[sign] = (good, why)
    reach = max(math.radians(15.0), max(limits[1.0][0], limits[-1.0][0]) + table_step)
    n = math.floor(reach / table_step + 1e-9)
    table = tuple(point(k * table_step) for k in range(-n, n + 1))
    return SlopeCapability(-limits[-1.0][0], limits[1.0][0], limits[-1.0][1], limits[1.0][1], roll_margin,
                           load_limit, stall, susp.linearize().dc_gain, susp.actuator_unit, susp.force_unit, table)


__all__ = ["DEFAULT_LOAD_LIMIT", "DEFAULT_ROLL_MARGIN", "SlopeCapability", "SlopePoint", "StaticMap",
           "slope_capability", "slope_point", "static_map", "why_not_followable"]
