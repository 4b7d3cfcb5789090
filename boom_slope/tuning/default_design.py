"""The controller design a run uses when none is given: boom_slope.control's default design for a
machine preset in the loop of a scenario (its rates, delay and sensors), as `boom-slope simulate`
uses it. One function for `boom-slope sim` (which writes it to the controller's parameter file) and
for the slope_controller node (`design.from_preset`, what the launch files ask for). No rclpy."""
from __future__ import annotations

from pathlib import Path
from typing import Any


class DefaultDesignError(ValueError):
    """No controller could be designed for this machine and loop; the message says why."""


def default_design(preset: str | Path, scenario: Any = None):
    """(design, machine) for `preset` (a name or parameter file) and `scenario` (a Scenario, a
    scenario name or file, or None or '': the loop as the preset and the nodes' defaults give it)."""
    from boom_slope.control.design import design_all
    from boom_slope.control.plant import PlantError
    from boom_slope.control.requirements import DesignError
    from boom_slope.sim import compose
    from boom_slope.sim.scenario import load_scenario
    from boom_slope.tuning.plant import design_plant

    machine = compose.load_machine(preset)
    if isinstance(scenario, (str, Path)):
        scenario = load_scenario(scenario) if str(scenario) else None
    try:
        from boom_slope.control.requirements import DesignOptions

        gyro = bool(compose.imu_spec(machine, scenario).boom)  # damp the resonance from the boom gyro
        design = design_all(design_plant(machine, scenario), DesignOptions(rate_damping=gyro)).design()
    except (DesignError, PlantError, ArithmeticError, ValueError) as exc:
        raise DefaultDesignError(f"no controller could be designed for {machine.name} ({exc})") from exc
    return design, machine


def default_design_values(preset: str | Path, scenario: Any = None) -> dict[str, Any]:
    """The slope_controller's parameter values of `default_design` (design, plant, limits)."""
    from boom_slope.control.params import design_parameters

    design, _ = default_design(preset, scenario)
    return design_parameters(design)
