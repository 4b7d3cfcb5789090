"""Tuning: controller designs from presets and simulations, above `boom_slope.control` (the design
methods and the runtime controller; it knows no simulator) and `boom_slope.sim` (the simulator; it
takes a controller and knows no design). This layer imports both; neither imports it.

Modules (import what you need; nothing heavy is imported here):

- `plant`:          a simulator machine as control's `Plant`: `control_plant` (a machine in a loop),
                    `design_plant` (the loop `boom-slope design` designs for), `plant_from_preset`,
                    `plant_from_model_file` (an identified model YAML completed by the preset it names)
- `controllers`:    `controller_from_values` / `controller_from_file` (the SlopeController the node runs
                    for a parameter set), `default_design` / `designed_controller` (a machine's default
                    design in a loop), `run_variant` / `simulate` (the simulator's runs with it)
- `simulated`:      `SimulatorEvaluator` (designs measured in boom_slope.sim), `design_machine` (the
                    default design of a preset: what `boom-slope design` writes and `boom-slope
                    simulate` runs), `scorecard` (a design and the passive machine on named scenarios)
- `default_design`: `default_design(preset, scenario)` / `default_design_values` (what `boom-slope sim`
                    writes and the slope_controller node's `design.from_preset` asks for)
"""
