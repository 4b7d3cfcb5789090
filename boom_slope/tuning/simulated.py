"""Controller designs judged in the in-process simulator (`boom_slope.sim`): the nonlinear suspension,
the DC motor's torque-speed line (or the cylinder's flow limit) behind the Jrk-style motor controller,
the ultrasonic sensors with their noise, dropouts and false echoes, the roll estimator, the actuator
driver, transport delays: the same cores the node graph runs.

- `SimulatorEvaluator(machine)` stands in for `evaluate.LinearPlantEvaluator` wherever an `Evaluator`
  is taken: its `slanted_step` runs the `slanted_step` scenario (frame and field roll together) with
  the given step, so `design_all` measures its candidates where they will run.
- `design_machine(machine)`: `design_all` for the machine's plant (`tuning.plant.control_plant`),
  measured in the simulator: the default design of `boom-slope design PRESET` and of the simulator's
  controller variant.
- `scorecard(machine, design)`: the design and the passive machine on the named scenarios, with the
  figures a boom-control user judges by (`Score`); the benchmark and the tests use it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from boom_slope.control.evaluate import SlantedStep, StepResponse, step_metrics
from boom_slope.control.runtime import ControllerSettings, IncrementFilter

SCENARIOS = ("slanted_step", "hill_drive", "turn_on_slope", "two_plate_bench", "shaker_sweep")


def controller_values(plant, design: IncrementFilter, settings: ControllerSettings | None = None,
                      feedforward: IncrementFilter | None = None, damping=None,
                      fallback: IncrementFilter | None = None) -> dict[str, Any]:
    """The slope_controller parameters for an increment filter (and a frame-roll feedforward) on a
    plant (what `boom-slope design` writes for it), with `settings` (in the actuator's own coordinate)
    replacing the defaults."""
    from boom_slope.control.params import NO_DESIGN, plant_values

    values = plant_values(plant)
    values.update({"loop_rate": float(design.loop_rate), "design.name": design.name,
                   "design.increment_sos": design.flat(),
                   "design.feedforward_sos": feedforward.flat() if feedforward is not None else list(NO_DESIGN)})
    if damping is not None:  # a boom_slope.control.damping.DampingDesign
        values.update({"design.damping_gain": float(damping.gain), "design.damping_washout": float(damping.washout),
                       "design.damping_lowpass": float(damping.lowpass)})
    if fallback is not None:  # the feedback-only loop run without a boom rate
        values["design.fallback_sos"] = fallback.flat()
    if settings is not None:
        values.update({"limits.position_min": settings.position_min, "limits.position_max": settings.position_max,
                       "limits.max_velocity": settings.max_velocity, "sensitivity": settings.sensitivity,
                       "deadband": settings.deadband, "manual_tilt": settings.manual_tilt,
                       "setpoint_rate": settings.setpoint_rate, "estimate_timeout": settings.estimate_timeout,
                       "max_lead_time": settings.max_lead_time})
    return values


class SimulatorEvaluator:
    """The `Evaluator` protocol on the in-process simulator of one machine (`boom_slope.sim.Machine`)."""

    name = "in-process simulator (boom_slope.sim)"

    def __init__(self, machine, seed: int | None = None, base_scenario: str = "slanted_step",
                 dampers_damping_ratio: float | None = None):
        from boom_slope.sim.scenario import load_scenario

        self.machine = machine
        self.seed = seed
        self.base = load_scenario(base_scenario)
        self.dampers_damping_ratio = dampers_damping_ratio
        self.last_result: Any = None  # the SimResult of the last run (boom_slope.sim.result)

    def scenario(self, step: SlantedStep, horizon: float):
        from boom_slope.sim.scenario import scenario_from_mapping

        raw = dict(self.base.raw)
        raw.update(kind="slant", duration=float(horizon), slant={"slope": float(step.amplitude),
                                                                "ramp_time": float(step.ramp_time)})
        if self.dampers_damping_ratio is not None:
            raw.pop("dampers", None)
            raw["dampers_damping_ratio"] = float(self.dampers_damping_ratio)
        return scenario_from_mapping(raw, self.base.name, self.base.source)

    def timing(self, scenario, loop_rate: float):
        from boom_slope.sim.compose import loop_timing
        from boom_slope.sim.loop import LoopTiming

        timing = loop_timing(self.machine, scenario)
        fields = {f: getattr(timing, f) for f in LoopTiming.__dataclass_fields__}
        return LoopTiming.from_mapping({**fields, "controller_rate": float(loop_rate)}, "timing")

    def run(self, scenario, plant, design: IncrementFilter | None, settings: ControllerSettings | None = None,
            variant: str | None = None, seed: int | None = None, feedforward: IncrementFilter | None = None,
            estimator=None, damping=None, fallback: IncrementFilter | None = None):
        """One run of a scenario: the design (and its feedforward) as the node would run it (None:
        passive, or `variant`); `estimator` replaces the composed one."""
        from boom_slope.sim.compose import run_variant
        from boom_slope.tuning.controllers import controller_from_values

        seed = self.seed if seed is None else seed
        if design is None:
            return run_variant(scenario, self.machine, variant or "passive", seed=seed)
        if abs(design.loop_rate - plant.loop_rate) > 1e-9:
            raise ValueError(f"design runs at {design.loop_rate} Hz, the plant's loop at {plant.loop_rate} Hz")
        controller = controller_from_values(controller_values(plant, design, settings, feedforward, damping, fallback),
                                            f"boom_slope.control '{design.name}'")
        return run_variant(scenario, self.machine, "controller", seed=seed,
                           timing=self.timing(scenario, design.loop_rate), controller=controller,
                           estimator=estimator)

    def slanted_step(self, plant, design: IncrementFilter | None, settings: ControllerSettings | None,
                     scenario: SlantedStep, horizon: float, *, dampers: bool = False, damping=None) -> StepResponse:
        sc = self.scenario(scenario, horizon)
        if design is None:
            # the passive machine: the motor is off and nothing reads the estimate, so the IMUs are not
            # simulated (the boom's motion is the same to the bit; a third of the run's time saved)
            from boom_slope.sim.compose import run_variant
            from boom_slope.sim.imu import ImuSpec

            result = run_variant(sc, self.machine, "dampers" if dampers else "passive", seed=self.seed,
                                 imus=ImuSpec())
        else:
            result = self.run(sc, plant, design, settings, damping=damping)
        self.last_result = result
        return step_response(result, scenario, plant.rest_position,
                             label=design.name if design is not None else result.variant)


def step_response(result, scenario: SlantedStep, rest: float = 0.0, label: str = "") -> StepResponse:
    """A simulated slanted step as the evaluators' StepResponse (actuator in its deviation from rest)."""
    s = result.series
    t = s["t"]
    u = s["actuator_position"] - rest
    power = s["motor_power"]
    metrics = step_metrics(t, s["boom_roll"], s["field_slope"], scenario, scenario.amplitude, u,
                           s["actuator_velocity"], power)
    travel = float(np.sum(np.abs(np.diff(u))))
    need = abs(float(u[-1] - u[0]))
    # what the controller asked for (held commands count as no motion); the actuator's own travel adds
    # the motor controller's hunting about its target within the feedback's resolution
    command = s["command_position"]
    asked = np.where(s["command_hold"] > 0.5, np.nan, command)
    commanded = float(np.nansum(np.abs(np.diff(asked)))) if np.any(np.isfinite(asked)) else 0.0
    return StepResponse(t, s["boom_roll"], s["field_slope"], s["roll_to_ground"], u, s["actuator_velocity"], power,
                        metrics, label=label, extra={"travel": commanded, "actuator_travel": travel,
                                                     "travel_needed": need, "result": result})


_DESIGNS: dict = {}  # design_machine's answers in this process: a design is deterministic
ROUGH_FIELD = "hill_drive"  # the rough field the feedforward's band is chosen on (its own seed)


def rough_field(machine, plant, scenario: str = ROUGH_FIELD):
    """The machine's frame roll and the ground under its boom (the line between its sensors) on a rough
    field, open loop in its simulator, at the plant's loop rate (boom_slope.control.design.RoughField)."""
    from boom_slope.control.design import RoughField
    from boom_slope.sim.compose import make_sensors, open_loop, streams_for
    from boom_slope.sim.scenario import load_scenario

    sc = load_scenario(scenario)
    h = 0.002
    ol = open_loop(sc, machine, make_sensors(machine, sc), h, streams_for(machine, sc.seed))
    t_half = np.arange(len(ol.half["frame_roll"])) * (0.5 * ol.h)
    left, right = np.asarray(ol.steps["sensor_left_z"], float), np.asarray(ol.steps["sensor_right_z"], float)
    t_steps = np.arange(len(left)) * ol.h
    ground = np.arctan2(left - right, ol.line_y["sensor_left"] - ol.line_y["sensor_right"])
    t = np.arange(0.0, min(t_half[-1], t_steps[-1]), plant.period)
    return RoughField(scenario, t, np.interp(t, t_half, np.asarray(ol.half["frame_roll"], float)),
                      np.interp(t, t_steps, ground))


def design_machine(machine, plant=None, options=None, seed: int | None = None, measure_passive: bool = False,
                   boom_gyro: bool | None = None):
    """`design_all` for a simulator machine (its plant from `tuning.plant.design_plant` unless given),
    every measurement in the simulator (the passive machine too with `measure_passive`). The answer
    is kept for the process: the same plant, options and machine give the same design. With a boom
    gyro (`boom_gyro`; None: the preset's `imu:` fits one) the design damps the resonance from its
    rate (`DesignOptions.rate_damping`) unless `options` are given."""
    import json
    from dataclasses import replace

    from boom_slope.control.design import design_all
    from boom_slope.control.requirements import DesignOptions
    from boom_slope.sim.compose import imu_spec
    from boom_slope.tuning.plant import design_plant

    plant = plant if plant is not None else design_plant(machine)
    if options is None:
        if boom_gyro is None:
            boom_gyro = bool(imu_spec(machine).boom)
        options = replace(DesignOptions(), rate_damping=bool(boom_gyro))
    key = (json.dumps(plant.to_dict(), sort_keys=True, default=str), repr(options), machine.name,
           json.dumps(machine.shared, sort_keys=True, default=str), seed)
    evaluator = SimulatorEvaluator(machine, seed=seed)
    if key not in _DESIGNS:
        field = rough_field(machine, plant) if options.feedforward and plant.theta_phi is not None else None
        _DESIGNS[key] = design_all(plant, options, evaluator=evaluator, measure_passive=measure_passive,
                                   rough_field=field)
    ds = _DESIGNS[key]
    if measure_passive and "passive" not in ds.measured and "simulator" in ds.evaluator:
        ds.measured["passive"] = evaluator.slanted_step(plant, None, None, ds.step, ds.horizon)
        ds.measured["passive_with_dampers"] = evaluator.slanted_step(plant, None, None, ds.step, ds.horizon,
                                                                     dampers=True)
    return _DESIGNS[key]


# ---------------------------------------------------------------------------------------------
# Scenario scorecard

@dataclass
class Score:
    """One scenario, the design (`controller`) beside the passive machine (`passive`), as metrics."""

    scenario: str
    controller: dict[str, float]
    passive: dict[str, float]
    results: dict[str, Any] = field(default_factory=dict, repr=False)

    def as_dict(self) -> dict[str, Any]:
        return {"scenario": self.scenario, "controller": self.controller, "passive": self.passive}


def _segment(t: np.ndarray, start: float, end: float) -> np.ndarray:
    return (t >= start) & (t < end)


def scenario_metrics(result, rest: float = 0.0, resonance_hz: float | None = None) -> dict[str, float]:
    """The figures of one run: roll to ground, tip height (boom_slope.analysis.metrics), actuator
    travel and end-stop time, and per scenario kind what that scenario is for."""
    from boom_slope.analysis.metrics import height_metrics
    from boom_slope.sim.result import WARMUP

    s = result.series
    t = s["t"]
    out = dict(result.metrics())
    keep = t >= min(WARMUP, 0.5 * t[-1])
    tips = np.column_stack([s["tip_height_left"][keep], s["tip_height_right"][keep]])
    h = height_metrics(t[keep], tips, result.machine["rest_tip_height"])
    out.update(tip_rmsd=h.rmsd, tip_f10=h.f10)
    lo, hi = result.machine["stroke"]
    u = s["actuator_position"]
    margin = 1e-3 * (hi - lo)
    at_stop = (u <= lo + margin) | (u >= hi - margin)
    out["time_at_end_stops"] = float(np.mean(at_stop))
    if result.scenario == "two_plate_bench" or "plates" in result.scenario:
        out.update(_plates_metrics(result, at_stop))
    if result.frequency is not None and resonance_hz is not None:
        out.update(_sweep_metrics(result, resonance_hz))
    return out


def _plates_metrics(result, at_stop: np.ndarray) -> dict[str, float]:
    """Per plate segment: end-stop time, actuator travel and boom roll amplitude."""
    from boom_slope.sim.scenario import load_scenario

    try:
        rig = load_scenario(result.scenario).setup
    except Exception:  # a plates scenario of one's own without a file: nothing per segment
        return {}
    s = result.series
    t = s["t"]
    out = {}
    start = 0.0
    for i, (mode, freq, dur) in enumerate(zip(rig.mode, rig.frequency, rig.duration)):
        inside = _segment(t, start + rig.ramp_time, start + dur - rig.ramp_time)
        tag = f"plates{i}_{mode}_{freq:g}hz"
        if np.any(inside):
            out[f"{tag}_time_at_end_stops"] = float(np.mean(at_stop[inside]))
            out[f"{tag}_travel"] = float(np.sum(np.abs(np.diff(s["actuator_position"][inside]))))
            out[f"{tag}_boom_roll_rms"] = float(np.sqrt(np.mean(np.square(s["boom_roll"][inside]
                                                                           - np.mean(s["boom_roll"][inside])))))
        start += dur
    return out


def _sweep_metrics(result, resonance_hz: float) -> dict[str, float]:
    """Transmissibility of the swept frame roll to the boom's roll: RMS of the boom's roll over the
    frame's in frequency bands (below, at and above the resonance)."""
    s = result.series
    t = s["t"]
    f = np.interp(t, np.arange(len(result.frequency)) * result.h, result.frequency)
    out = {}
    bands = {"below": (0.0, 0.5 * resonance_hz), "resonance": (0.8 * resonance_hz, 1.25 * resonance_hz),
             "above": (2.0 * resonance_hz, math.inf)}
    for name, (a, b) in bands.items():
        inside = (f >= a) & (f < b)
        if np.sum(inside) > 10:
            frame = float(np.sqrt(np.mean(np.square(s["frame_roll"][inside]))))
            boom = float(np.sqrt(np.mean(np.square(s["boom_roll"][inside]))))
            out[f"transmissibility_{name}"] = boom / frame if frame > 0 else math.nan
    return out


def scorecard(machine, plant, design: IncrementFilter, scenarios=SCENARIOS, durations: dict | None = None,
              seed: int | None = None) -> list[Score]:
    """The design and the passive machine on each scenario (its own duration unless `durations`
    says), measured by `scenario_metrics`."""
    from boom_slope.sim.scenario import load_scenario

    evaluator = SimulatorEvaluator(machine, seed=seed)
    wp, _ = plant.resonance()
    out = []
    for name in scenarios:
        sc = load_scenario(name)
        if durations and name in durations:
            sc = sc.with_(duration=durations[name])
        hz = wp / (2 * math.pi)
        runs: dict[str, Any] = {}
        figures: dict[str, dict[str, Any]] = {}
        for variant, d in (("controller", design), ("passive", None)):
            try:
                runs[variant] = evaluator.run(sc, plant, d, seed=seed)
                figures[variant] = scenario_metrics(runs[variant], plant.rest_position, hz)
            except (ArithmeticError, ValueError) as exc:  # the simulator could not run it: say so
                figures[variant] = {"failed": f"{type(exc).__name__}: {exc}"}
        out.append(Score(name, figures["controller"], figures["passive"], runs))
    return out
