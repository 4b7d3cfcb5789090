"""Design a controller for a model as `boom-slope design MODEL` does, for scripts: a machine preset (its
plant in the simulator's loop, the designs measured in its simulator), an identified model file (its
`preset:` gives the actuator limits and the simulator), a reference plant (`reference:NAME`, measured
on the linear plant), or a `Plant`.
"""
from __future__ import annotations

from pathlib import Path

from boom_slope.control.design import DesignSet, design_all
from boom_slope.control.plant import ActuatorLimits, Plant, PlantError
from boom_slope.control.requirements import DesignOptions


def _model_file_preset(path: Path) -> str | None:
    """The `preset:` an identified model file names; None for a file that is not a model file."""
    import yaml

    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise PlantError(f"cannot read '{path}': {exc}") from exc
    if not (isinstance(data, dict) and "model" in data):
        raise LookupError(path)
    return str(data["preset"]) if data.get("preset") else None


def load_plant(model: str | Path | Plant, actuator: ActuatorLimits | None = None):
    """MODEL -> (Plant, the simulator's Machine to measure it in, or None): a Plant as it is; a
    reference plant (`reference:NAME`); an identified model file (with `actuator`'s limits, else its
    preset's); a preset (its plant in the loop the simulator runs it in, `design_plant`). Raises
    PlantError, or the ConfigError / ParameterError of a preset, naming what was wrong."""
    from boom_slope.control.reference import REFERENCE_PLANTS, reference_plant
    from boom_slope.sim.compose import load_machine
    from boom_slope.tuning.plant import design_plant, plant_from_model_file

    if isinstance(model, Plant):
        return model, None
    text = str(model)
    if text.startswith("reference:"):
        name = text.split(":", 1)[1]
        if name not in REFERENCE_PLANTS:
            raise PlantError(f"unknown reference plant '{name}'; known: {', '.join(REFERENCE_PLANTS)}")
        return reference_plant(name), None
    path = Path(text)
    if path.suffix in (".yaml", ".yml") and path.is_file():
        try:
            preset = _model_file_preset(path)
        except LookupError:
            pass  # a preset's parameter file
        else:
            plant = plant_from_model_file(path, actuator=actuator)
            return plant, (load_machine(preset) if preset else None)
    machine = load_machine(model)
    return design_plant(machine), machine  # the plant the simulator's controller variant designs for


def design(model: str | Path | Plant, options: DesignOptions | None = None, *, linear: bool = False,
           measure_passive: bool = True) -> DesignSet:
    """The paper-style lead and the LQG design for MODEL (see `load_plant`), analysed and measured on
    the design step: in the machine's simulator when there is one (`design_machine`; the passive
    machine beside them with `measure_passive`), else, or with `linear`, on the linear plant.
    `.design()` is the default (the better one, measured); `boom_slope.control.params
    .write_param_file(path, design_parameters(ds.design()))` writes what the node loads."""
    from boom_slope.tuning.simulated import design_machine

    plant, machine = load_plant(model)
    options = options or DesignOptions()
    if machine is not None and not linear:
        return design_machine(machine, plant, options, measure_passive=measure_passive)
    return design_all(plant, options)
