"""The controller a simulated run uses: boom_slope.control's SlopeController as the slope_controller node
runs it, from a `boom-slope design` parameter file or the machine's default design (designed in the
simulator, once per machine and loop timing); and `run_variant` / `simulate`, the simulator's runs
with that controller plugged in (`boom_slope.sim.compose.run_variant` designs none).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from boom_slope.control.plant import PlantError
from boom_slope.params import ParameterError
from boom_slope.sim import compose
from boom_slope.sim.compose import Machine, loop_timing
from boom_slope.sim.integrate import Tolerance
from boom_slope.sim.loop import LoopTiming
from boom_slope.sim.physics import TIP_CONTACT, TipContact
from boom_slope.sim.result import SimResult
from boom_slope.sim.scenario import Scenario, load_scenario
from boom_slope.sim.ultrasonic import UltrasonicSensor
from boom_slope.tuning.plant import control_plant


class NamedController:
    """A SlopeController under the name the run's `parts` reports."""

    def __init__(self, controller, name: str):
        self.controller = controller
        self.name = name
        self.step = controller.step
        self.preview = controller.preview  # the node's command_on_estimate (its default)


def controller_from_values(values: dict[str, Any], name: str) -> NamedController:
    """The SlopeController the slope_controller node runs for these parameter values (its filter, its
    settings and limits, in AUTO): one reading of a design, for the node, a file and the simulator."""
    from boom_slope.control.params import (
        complete_values,
        damping_from_values,
        fallback_from_values,
        feedforward_from_values,
        filter_from_values,
        settings_from_values,
    )
    from boom_slope.control.runtime import MODE_AUTO, SlopeController

    values = complete_values(values)
    design = filter_from_values(values)
    if design is None:
        raise ParameterError("controller", f"{name} holds no controller design (design.increment_sos)")
    return NamedController(SlopeController(design, settings_from_values(values), mode=MODE_AUTO,
                                           feedforward=feedforward_from_values(values),
                                           damping=damping_from_values(values),
                                           fallback=fallback_from_values(values)), name)


def default_design(machine: Machine, sensors: dict[str, UltrasonicSensor], timing: LoopTiming, imus=None):
    """boom_slope.control's default design for this machine in this loop: `design_machine` (the
    paper-style lead and the stronger design, both measured in this simulator, the better one the
    default), designed once per machine and loop (its timing, sensors and the estimate it reads, fused
    or not: `control_plant`; `imus` an ImuSpec, else the preset's). `boom-slope design PRESET` makes the same."""
    spec = imus if imus is not None else compose.imu_spec(machine)
    plant = control_plant(machine, sensors, timing, spec)
    key = (timing.controller_rate, round(plant.delay, 9), round(plant.noise_std, 12), sensors["left"].rate,
           bool(spec.boom))
    cache = machine.designs
    if key not in cache:
        from boom_slope.control.requirements import DesignError
        from boom_slope.tuning.simulated import design_machine

        try:
            cache[key] = design_machine(machine, plant, boom_gyro=bool(spec.boom)).design()
        except (DesignError, PlantError, ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
            raise ParameterError("controller", f"boom_slope.control could not design a controller for "
                                 f"{machine.name} ({type(exc).__name__}: {exc}); give one with --controller, "
                                 "or run the passive variant") from exc
    return cache[key]


def designed_controller(machine: Machine, sensors: dict[str, UltrasonicSensor], timing: LoopTiming, imus=None):
    """The default design (`default_design`) as the slope_controller node would run it from the file
    `boom-slope design` writes (`controller_from_values` of its parameters)."""
    from boom_slope.control.params import design_parameters

    design = default_design(machine, sensors, timing, imus)
    return controller_from_values(design_parameters(design),
                                  f"boom_slope.control {design.kind} design '{design.name}'")


def controller_from_file(path: str | Path, machine: Machine) -> tuple[Any, float]:
    """The SlopeController a `boom-slope design` parameter file describes, and its loop rate."""
    from boom_slope.control.params import read_param_file

    values = read_param_file(path)
    controller = controller_from_values(values, f"'{path}'")
    controller.name = f"boom_slope.control '{controller.controller.design.name}' from {path}"
    return controller, float(controller.controller.design.loop_rate)


def make_controller(machine: Machine, variant: str, timing: LoopTiming, controller_file: str | Path | None = None,
                    sensors: dict[str, UltrasonicSensor] | None = None, imus=None):
    """The controller of a variant: the simulator's stand-in (none, or the integral one), else the
    file's, else the machine's default design (`designed_controller`)."""
    stand_in = compose.stand_in_controller(machine, variant, timing)
    if stand_in is not None:
        return stand_in
    if controller_file is not None:
        return controller_from_file(controller_file, machine)[0]
    return designed_controller(machine, sensors, timing, imus)


def run_variant(scenario: Scenario, machine: Machine, variant: str = "controller", seed: int | None = None,
                controller_file: str | Path | None = None, timing: LoopTiming | None = None,
                tolerance: Tolerance | None = None, error_control: bool = True, controller=None,
                estimator=None, imus=None, contact: TipContact | None = TIP_CONTACT) -> SimResult:
    """`boom_slope.sim.compose.run_variant` with the controller this layer composes: `controller_file`'s
    (at its loop rate) or the machine's default design (`designed_controller`), unless `controller`
    is given or the variant needs none."""
    if controller_file is not None and variant == "controller" and controller is None:
        timing = timing or loop_timing(machine, scenario)
        controller, rate = controller_from_file(controller_file, machine)
        timing = LoopTiming.from_mapping({**{f: getattr(timing, f) for f in LoopTiming.__dataclass_fields__},
                                          "controller_rate": rate}, "timing")
    from boom_slope.sim.imu import ImuSpec

    # the default design is made for the estimate this run's IMUs give (fused with a boom gyro, or not)
    spec = imus if isinstance(imus, ImuSpec) else (
        compose.imu_spec(machine, scenario) if imus is None else ImuSpec.from_mapping(dict(imus), "imus"))

    def controller_for(m, sensors, t):
        return designed_controller(m, sensors, t, spec)

    return compose.run_variant(scenario, machine, variant, seed=seed, timing=timing, tolerance=tolerance,
                               error_control=error_control, controller=controller, estimator=estimator,
                               imus=imus, contact=contact, controller_for=controller_for)


def simulate(scenario: str | Path | Scenario, preset: str | Path | dict, variants=None, seed: int | None = None,
             duration: float | None = None, controller_file=None, error_control: bool = True) -> list[SimResult]:
    """Every variant of a scenario on a machine (the scenario's own list unless `variants` is given)."""
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if duration is not None or seed is not None:
        sc = sc.with_(duration=duration, seed=seed)
    machine = compose.load_machine(preset)
    chosen = tuple(variants) if variants else sc.variants
    return [run_variant(sc, machine, v, controller_file=controller_file, error_control=error_control) for v in chosen]
