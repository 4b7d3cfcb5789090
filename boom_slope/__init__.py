"""boom_slope: slow-active slope following for crop-sprayer booms, and the toolchain that tunes it.

Pure cores (models, identification, control, estimation, drivers, sim, tuning, analysis) never
import rclpy and take time as an argument; `boom_slope.nodes` holds the thin rclpy adapters.

The scripting API: the functions the `boom-slope` commands run, each imported on first use (so that
`import boom_slope` stays cheap)::

    import boom_slope as bs
    designs = bs.design("lab_cable")                                  # DesignSet: .design(), .choice
    runs = bs.simulate("hill_drive", "lab_cable", duration=60.0)      # [SimResult]: .metrics(), .series
    bag = bs.write_bag(runs[0], "runs/hill")                          # a rosbag2 bag of the graph's topics
    bs.analyze(bag).metrics["roll_to_ground"]["rms"]                  # Analysis
    bs.identify(bag_of_an_excitation, period=100.0, preset="lab_cable").fit.resonance   # Identification

- `load_machine(preset)`, `load_scenario(name)`: `boom_slope.sim`'s Machine and Scenario;
- `simulate(scenario, preset, variants=None, seed=None, duration=None, controller_file=None)` and
  `run_variant(scenario, machine, variant, ...)`: runs with the machine's default design
  (`boom_slope.tuning.controllers`);
- `design(model, options=None, linear=False)`: `boom-slope design` (`boom_slope.tuning.design`);
- `identify(sources, excitation=None, period=None, preset=None, **options)`: `boom-slope identify`
  without its files (`boom_slope.identification.measurement.identify_files`);
- `analyze(bag, preset=None, ...)`: `boom-slope analyze` (`boom_slope.analysis.report.analyze`);
- `write_bag(result, path)`: a SimResult as a bag (`boom_slope.sim.record.write_bag`).
"""

__version__ = "0.1.0"

_API = {  # name -> (module, attribute), imported on first use
    "analyze": ("boom_slope.analysis.report", "analyze"),
    "design": ("boom_slope.tuning.design", "design"),
    "identify": ("boom_slope.identification.measurement", "identify_files"),
    "load_machine": ("boom_slope.sim.compose", "load_machine"),
    "load_scenario": ("boom_slope.sim.scenario", "load_scenario"),
    "run_variant": ("boom_slope.tuning.controllers", "run_variant"),
    "simulate": ("boom_slope.tuning.controllers", "simulate"),
    "write_bag": ("boom_slope.sim.record", "write_bag"),
}

__all__ = ["__version__", *_API]


def __getattr__(name: str):
    if name not in _API:
        raise AttributeError(f"module 'boom_slope' has no attribute {name!r}")
    import importlib

    module, attribute = _API[name]
    value = getattr(importlib.import_module(module), attribute)
    globals()[name] = value  # later look-ups skip this hook
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_API))
