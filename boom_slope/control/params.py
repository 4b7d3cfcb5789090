"""The slope controller's parameters: specs (shared by the node and `boom-slope design`), what they
mean to the runtime, and the loop check that refuses a change which would make the loop unstable.

The parameter file `boom-slope design` writes holds the design (its increment filter as second-order
sections) and the plant it was designed for, so that the running node can check every later change
(sensitivity, a new filter) against that plant: a change whose loop is unstable, or whose gain or
phase margin falls below the configured floor, is refused with the reason and changes nothing.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from boom_slope.control.runtime import (
    MODES_BY_NAME,
    ControllerSettings,
    IncrementFilter,
    sensitivity_gain,
)
from boom_slope.params import ParamSpec

NO_DESIGN = [0.0]   # ROS cannot declare an empty double array: [0.0] stands for "none"
NODE_PATTERN = "/**/slope_controller"

SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("loop_rate", 50.0, "controller rate; the design's sampling rate", "Hz", 1.0, 1000.0,
              read_only=True),
    ParamSpec("mode_on_start", "OFF", "mode requested at start-up", choices=tuple(MODES_BY_NAME),
              aliases=tuple((number, name) for name, number in MODES_BY_NAME.items())),
    ParamSpec("command_on_estimate", True, "also publish the next period's command as soon as a roll "
              "estimate arrives (the same command the tick sends; a measurement does not wait for the tick)"),
    ParamSpec("sensitivity", 5.0, "operator sensitivity: 1 gentle .. 10 sharp, 5 = as designed "
              "(1.5 dB of loop gain a step)", "", 1.0, 10.0),
    ParamSpec("deadband", 0.0, "roll-to-ground errors smaller than this are not corrected", "rad", 0.0, 0.0873),
    ParamSpec("manual_tilt", 0.0, "roll to ground held in MANUAL (positive: left tip up)", "rad", -0.35, 0.35),
    ParamSpec("setpoint_rate", 0.1, "how fast the setpoint moves to a new goal (mode change, new tilt)",
              "rad/s", 0.001, 1.0),
    ParamSpec("estimate_timeout", 0.25, "an older roll estimate puts the controller in HOLD", "s", 0.01, 5.0),
    ParamSpec("max_lead_time", 0.5, "the target never leads the actuator by more than max_velocity x this",
              "s", 0.05, 10.0),
    ParamSpec("min_tip_height", 0.2, "while a boom tip's height above the ground, predicted tip_horizon ahead "
              "from its falling rate, is below this, the slope loop never lowers that tip (priority over "
              "following the slope)", "m", 0.0, 3.0),
    ParamSpec("tip_horizon", 0.5, "how far ahead a falling tip's height is predicted for min_tip_height "
              "(the boom's response to the actuator: the design file sets a sixth of the roll resonance's "
              "period, 0.5..5 s)", "s", 0.0, 5.0),
    ParamSpec("limits.position_min", -1.0, "actuator stroke, lower end, in the position the actuator driver "
              "reports (the design file sets it from the machine's end stops)", "rad or m", -10.0, 10.0),
    ParamSpec("limits.position_max", 1.0, "actuator stroke, upper end (the design file sets it from the "
              "machine's end stops)", "rad or m", -10.0, 10.0),
    ParamSpec("limits.max_velocity", 0.5, "actuator speed limit (the design file sets it: the actuator's "
              "no-load speed)", "rad/s or m/s", 1e-4, 10.0),
    ParamSpec("design.name", "", "name of the controller design ('' none)"),
    ParamSpec("design.kind", "", "paper_lead or lqg"),
    ParamSpec("design.increment_sos", NO_DESIGN,
              "increment filter K(z) = (1 - z^-1) D(z): error (rad) -> target increment per period, as "
              "second-order sections b0 b1 b2 a0 a1 a2 ...; [0.0] = none"),
    ParamSpec("design.from_preset", False, "with no design given (design.increment_sos [0.0]), design at "
              "start-up the default for `preset` in the loop of design.scenario, as `boom-slope sim` does "
              "(what the launch files ask for)", read_only=True),
    ParamSpec("design.scenario", "", "scenario whose loop (rates, sensors) design.from_preset designs for "
              "('' the preset's own loop)", read_only=True),
    ParamSpec("design.feedforward_sos", NO_DESIGN,
              "frame-roll feedforward K_ff(z) = (1 - z^-1) F(z): frame roll (rad, frame IMU) -> target increment "
              "per period, as second-order sections b0 b1 b2 a0 a1 a2 ...; [0.0] = none (feedback only)"),
    ParamSpec("design.damping_gain", 0.0, "rate damping of the roll resonance (boom_slope.control.damping): "
              "actuator target per rad/s of the boom's washed-out absolute roll rate (boom gyro); 0 = none", "rad or m per rad/s",
              -100.0, 100.0),
    ParamSpec("design.damping_washout", 0.1, "corner of the rate damping's high-pass (takes out the gyro's "
              "bias)", "rad/s", 1e-3, 100.0),
    ParamSpec("design.damping_lowpass", 10.0, "corner of the rate damping's low-pass (keeps the gyro's noise "
              "out of the actuator)", "rad/s", 1e-3, 1000.0),
    ParamSpec("design.fallback_sos", NO_DESIGN,
              "the feedback-only increment filter (as design.increment_sos) run while the boom's roll rate is "
              "lost (BoomRoll.sources without SOURCE_BOOM_IMU, or the rate NaN) when design.increment_sos was "
              "designed with the rate damping closed inside; the switch either way is bumpless; [0.0] = none "
              "(design.increment_sos runs there too)"),
    ParamSpec("feedforward", True, "add the design's frame-roll feedforward when the roll estimate carries a "
              "frame roll (false: feedback only)"),
    ParamSpec("plant.name", "", "the plant the design is for"),
    ParamSpec("plant.theta_u_num", NO_DESIGN, "boom roll / actuator position, numerator (descending powers of s)"),
    ParamSpec("plant.theta_u_den", [1.0], "boom roll / actuator position, denominator"),
    ParamSpec("plant.servo_bandwidth", 2 * math.pi * 2.0, "actuator position servo natural frequency",
              "rad/s", 0.1, 1000.0),
    ParamSpec("plant.servo_damping", 0.8, "actuator position servo damping ratio", "", 0.05, 5.0),
    ParamSpec("plant.delay", 0.05, "measurement + compute + transport delay of the loop", "s", 0.0, 2.0),
    ParamSpec("plant.rest_position", 0.0, "actuator position the plant's linear model is taken about (the "
              "machine at rest); the stroke limits must contain it", "rad or m", -10.0, 10.0),
    ParamSpec("min_gain_margin_db", 3.0, "refuse a change that leaves less gain margin than this", "dB", 0.0, 20.0),
    ParamSpec("min_phase_margin_deg", 20.0, "refuse a change that leaves less phase margin than this",
              "deg", 0.0, 89.0),
)
SPEC_NAMES = frozenset(s.name for s in SPECS)


def settings_from_values(values: Mapping[str, Any]) -> ControllerSettings:
    return ControllerSettings(
        position_min=float(values["limits.position_min"]), position_max=float(values["limits.position_max"]),
        max_velocity=float(values["limits.max_velocity"]), sensitivity=float(values["sensitivity"]),
        deadband=float(values["deadband"]), manual_tilt=float(values["manual_tilt"]),
        setpoint_rate=float(values["setpoint_rate"]), estimate_timeout=float(values["estimate_timeout"]),
        max_lead_time=float(values["max_lead_time"]),
        min_tip_height=float(values["min_tip_height"]), tip_horizon=float(values["tip_horizon"]),
        feedforward=bool(values["feedforward"]),
    )


def _is_none(coeffs) -> bool:
    return len(coeffs) == 0 or all(float(c) == 0.0 for c in coeffs)


def filter_from_values(values: Mapping[str, Any]) -> IncrementFilter | None:
    sos = list(values["design.increment_sos"])
    if _is_none(sos) and len(sos) <= 1:
        return None
    name = str(values["design.name"]) or "unnamed design"
    return IncrementFilter.from_flat(name, float(values["loop_rate"]), sos)


def feedforward_from_values(values: Mapping[str, Any]) -> IncrementFilter | None:
    """The design's frame-roll feedforward (None: the file has none)."""
    sos = list(values["design.feedforward_sos"])
    if _is_none(sos) and len(sos) <= 1:
        return None
    name = (str(values["design.name"]) or "unnamed design") + " feedforward"
    return IncrementFilter.from_flat(name, float(values["loop_rate"]), sos)


def fallback_from_values(values: Mapping[str, Any]) -> IncrementFilter | None:
    """The feedback-only filter run without a boom rate (None: the file has none)."""
    sos = list(values["design.fallback_sos"])
    if _is_none(sos) and len(sos) <= 1:
        return None
    name = (str(values["design.name"]) or "unnamed design") + " fallback (no boom rate)"
    return IncrementFilter.from_flat(name, float(values["loop_rate"]), sos)


def damping_from_values(values: Mapping[str, Any]):
    """The design's rate damping (a boom_slope.control.damping.DampingDesign; None: the file has none)."""
    from boom_slope.control.damping import DampingDesign

    gain = float(values["design.damping_gain"])
    if gain == 0.0:
        return None
    return DampingDesign(gain, float(values["design.damping_washout"]), float(values["loop_rate"]),
                         float(values["design.damping_lowpass"]))


def plant_from_values(values: Mapping[str, Any]):
    """The plant the node checks changes against (None when the file has none)."""
    from boom_slope.control.plant import ActuatorLimits, Plant, Rational

    num = list(values["plant.theta_u_num"])
    if _is_none(num):
        return None
    rest = float(values["plant.rest_position"])
    act = ActuatorLimits(position_min=float(values["limits.position_min"]) - rest,
                         position_max=float(values["limits.position_max"]) - rest,
                         max_velocity=float(values["limits.max_velocity"]),
                         servo_bandwidth=float(values["plant.servo_bandwidth"]),
                         servo_damping=float(values["plant.servo_damping"]))
    theta_u = Rational(tuple(num), tuple(values["plant.theta_u_den"]))
    return Plant(name=str(values["plant.name"]) or "plant", theta_u=theta_u, actuator=act,
                 loop_rate=float(values["loop_rate"]), delay=float(values["plant.delay"]), rest_position=rest)


def loop_check(filt: IncrementFilter, plant, gain: float, min_gain_margin_db: float,
               min_phase_margin_deg: float) -> str | None:
    """Why the loop of this filter, scaled by `gain`, on this plant is refused (None: accepted)."""
    from boom_slope.control.lti import (
        DiscreteSS,
        closed_loop,
        margins,
        sample_plant,
        ss_from_sos,
        with_accumulator,
    )

    sampled = sample_plant(plant)
    d = with_accumulator(ss_from_sos(np.asarray(filt.sos, float), plant.period))
    controller = DiscreteSS(d.A, d.B, gain * d.C, gain * d.D, d.period)
    poles = closed_loop(controller, sampled).poles()
    radius = float(np.max(np.abs(poles))) if poles.size else 0.0
    if radius >= 1.0 - 1e-12:
        return f"the loop would be unstable (closed-loop pole at |z| = {radius:.6f} >= 1)"
    m = margins(controller, sampled)
    if m.gain_margin_db < min_gain_margin_db:
        return f"the loop would have {m.gain_margin_db:.1f} dB of gain margin, below the {min_gain_margin_db} dB floor"
    if m.gain_margin_low_db > -min_gain_margin_db:
        return (f"the loop would go unstable {-m.gain_margin_low_db:.1f} dB below this gain, inside the "
                f"{min_gain_margin_db} dB floor")
    if m.phase_margin_deg < min_phase_margin_deg:
        return (f"the loop would have {m.phase_margin_deg:.1f}° of phase margin, below the "
                f"{min_phase_margin_deg}° floor")
    return None


def validate_values(values: Mapping[str, Any]) -> str | None:
    """Cross-parameter check of a complete set of values (each already passed its own spec)."""
    try:
        settings = settings_from_values(values)
    except ValueError as exc:
        return str(exc)
    try:
        filt = filter_from_values(values)
    except ValueError as exc:
        return f"parameter 'design.increment_sos': {exc}"
    try:
        ff = feedforward_from_values(values)
    except ValueError as exc:
        return f"parameter 'design.feedforward_sos': {exc}"
    if ff is not None and filt is None:
        return "parameter 'design.feedforward_sos' is set without a feedback design (design.increment_sos)"
    try:
        fallback = fallback_from_values(values)
    except ValueError as exc:
        return f"parameter 'design.fallback_sos': {exc}"
    try:
        damping = damping_from_values(values)
    except ValueError as exc:
        return f"parameters 'design.damping_*': {exc}"
    if fallback is not None and (filt is None or damping is None):
        return ("parameter 'design.fallback_sos' is set without a design that needs it (design.increment_sos "
                "with a rate damping, design.damping_gain != 0)")
    if filt is None:
        return None
    try:
        plant = plant_from_values(values)
    except ValueError as exc:
        return f"parameters 'plant.*': {exc}"
    if plant is None:
        return ("parameter 'design.increment_sos' is set but 'plant.theta_u_num' is not: without the plant "
                "the design was made for, no change could be checked")
    floors = (float(values["min_gain_margin_db"]), float(values["min_phase_margin_deg"]))
    # every loop that can run is checked on the plant it runs on: the design with the rate damping closed
    # inside when there is one; without a boom rate the fallback (or, without one, the design itself) on
    # the plant alone
    checks = []
    if damping is not None:
        from boom_slope.control.damping_design import damped_plant

        checks.append((filt, damped_plant(plant, damping), " with the rate damping"))
    checks.append((fallback or filt, plant, " without a boom rate" if damping is not None else ""))
    for f, p, where in checks:
        reason = loop_check(f, p, sensitivity_gain(settings.sensitivity), *floors)
        if reason is not None:
            return (f"with sensitivity {settings.sensitivity:g}, design '{f.name}' on plant '{plant.name}'{where}: "
                    f"{reason}; {supported_sensitivity_text(f, p, *floors)}")
    return None


SENSITIVITY_SPEC = next(s for s in SPECS if s.name == "sensitivity")


def supported_sensitivities(filt: IncrementFilter, plant, min_gain_margin_db: float,
                            min_phase_margin_deg: float, resolution: float = 0.1) -> tuple[float, float] | None:
    """The sensitivities around the designed 5 for which this design on this plant passes the loop
    check (with the margin floors): (lo, hi) within the parameter's 1..10 to `resolution`, or None
    when even 5 fails. Bisection on each side of 5, assuming the accepted set is one interval there
    (margins fall monotonically as the gain moves away from the design's)."""
    lo_bound, hi_bound = float(SENSITIVITY_SPEC.minimum), float(SENSITIVITY_SPEC.maximum)

    def ok(s: float) -> bool:
        return loop_check(filt, plant, sensitivity_gain(s), min_gain_margin_db, min_phase_margin_deg) is None

    nominal = 5.0
    if not ok(nominal):
        return None

    def edge(good: float, bound: float) -> float:
        if ok(bound):
            return bound
        bad = bound
        while abs(bad - good) > resolution:
            mid = 0.5 * (good + bad)
            good, bad = (mid, bad) if ok(mid) else (good, mid)
        return good

    return edge(nominal, lo_bound), edge(nominal, hi_bound)


def supported_sensitivity_text(filt: IncrementFilter, plant, min_gain_margin_db: float,
                               min_phase_margin_deg: float) -> str:
    span = supported_sensitivities(filt, plant, min_gain_margin_db, min_phase_margin_deg)
    floors = f"{min_gain_margin_db:g} dB / {min_phase_margin_deg:g}° margin floors"
    if span is None:
        return f"this design on this plant holds no sensitivity at all (not even the designed 5) with the {floors}"
    lo, hi = span
    # Rounded inwards to 0.1: every value of the stated range is accepted.
    return (f"this design on this plant holds sensitivity {math.ceil(lo * 10 - 1e-9) / 10:g}.."
            f"{math.floor(hi * 10 + 1e-9) / 10:g} of the 1..10 range with the {floors}")


# ---------------------------------------------------------------------------------------------
# The parameter file `boom-slope design` writes

def plant_values(plant) -> dict[str, Any]:
    """The parameters that describe the plant a design is for and the actuator's limits (in the
    position the actuator driver reports: the plant's deviations plus its rest position), and the
    tip guard's horizon for its resonance."""
    from boom_slope.control.tip_guard import horizon_for

    act = plant.actuator
    return {
        "loop_rate": float(plant.loop_rate),
        "plant.name": plant.name,
        "plant.theta_u_num": [float(c) for c in plant.theta_u.num],
        "plant.theta_u_den": [float(c) for c in plant.theta_u.den],
        "plant.servo_bandwidth": float(act.servo_bandwidth),
        "plant.servo_damping": float(act.servo_damping),
        "plant.delay": float(plant.delay),
        "plant.rest_position": float(plant.rest_position),
        "limits.position_min": float(plant.rest_position + act.position_min),
        "limits.position_max": float(plant.rest_position + act.position_max),
        "limits.max_velocity": float(act.max_velocity),
        # the tip guard looks ahead a sixth of the roll resonance's period (control.tip_guard.horizon_for)
        "tip_horizon": horizon_for(plant),
    }


def design_parameters(design, settings_overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Flat parameter values for a ControllerDesign (boom_slope.control.controller_design)."""
    values = plant_values(design.plant.physical)  # the rate damping, when closed inside, is its own parameters
    values.update({
        "loop_rate": float(design.loop_rate),
        "design.name": design.name,
        "design.kind": design.kind,
        "design.increment_sos": [float(c) for c in design.increment_filter().flat()],
    })
    ff = getattr(design, "feedforward", None)
    values["design.feedforward_sos"] = [float(c) for c in ff.increment_filter(design.name).flat()] \
        if ff is not None else list(NO_DESIGN)
    damping = getattr(design, "damping", None)
    if damping is not None:
        values["design.damping_gain"] = float(damping.gain)
        values["design.damping_washout"] = float(damping.washout)
        values["design.damping_lowpass"] = float(damping.lowpass)
    fallback = getattr(design, "fallback", None)
    values["design.fallback_sos"] = [float(c) for c in fallback.increment_filter().flat()] \
        if fallback is not None else list(NO_DESIGN)
    values.update(settings_overrides or {})
    return values


def settings_for(plant, **overrides) -> ControllerSettings:
    """The node's settings for a plant: its defaults, the plant's limits, then `overrides`."""
    values = complete_values(plant_values(plant))
    values.update(overrides)
    return settings_from_values(values)


def complete_values(values: Mapping[str, Any]) -> dict[str, Any]:
    """Defaults for every spec, overridden by `values` (unknown names refused)."""
    from boom_slope.params import check_values, defaults

    out = defaults(SPECS)
    out.update(check_values(SPECS, values))
    return out


def write_param_file(path: str | Path, values: Mapping[str, Any], header: str = "") -> None:
    """A ROS parameter file for /**/slope_controller (nested as rcl reads it)."""
    import yaml

    from boom_slope.config import unflatten

    body = {NODE_PATTERN: {"ros__parameters": unflatten(dict(values))}}
    text = yaml.safe_dump(body, sort_keys=False, default_flow_style=None, width=100)
    comment = "".join(f"# {line}\n" if line else "#\n" for line in header.splitlines())
    Path(path).write_text(comment + text)


def read_param_file(path: str | Path) -> dict[str, Any]:
    """The slope controller's flat parameter values in a parameter file (for the tools and tests)."""
    from boom_slope.config import node_parameters
    from boom_slope.topics import NODE_SLOPE_CONTROLLER, absolute

    flat = node_parameters(path, absolute(NODE_SLOPE_CONTROLLER))
    return {k: v for k, v in flat.items() if k in SPEC_NAMES}
