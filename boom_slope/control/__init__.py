"""Controller design (root locus, margins, discretisation) and the runtime filter. No simulator: designs
judged in boom_slope.sim (`SimulatorEvaluator`, `design_machine`) are `boom_slope.tuning`'s.

Modules (import what you need; nothing heavy is imported here):

- `plant`:     `Plant` (θ/u, θ/φ of the frame rolling about the ground, actuator-force models,
               `ActuatorLimits`, loop rate, delay, sensor noise and ping rate, rest position, sensor range);
               `Plant.from_coefficients`, `plant_from_suspension` (boom_slope.models); a preset's plant
               in the simulator's loop and an identified model file's are `boom_slope.tuning.plant`'s
- `reference`: plants of known structure: `paper_pendulum_plant()`, `lab_cable_plant()`,
               `EquivalentPendulum` (the Lagrangian model behind them)
- `design`:    `design_paper_lead`, `design_lqg`, `design_all` -> `DesignSet` (both designs, analysed,
               measured, and the default); `DesignOptions` (the requirements), `Analyzer`, `LoopAnalysis`,
               `bounds` (what bound a design), `transmissibility`
- `runtime`:   `SlopeController.step(t, RollEstimate, actuator_position) -> ActuatorCommand` (+ `.status`),
               `IncrementFilter` (second-order sections), `ControllerSettings`, mode constants
- `evaluate`:  `LinearPlantEvaluator.slanted_step(...)` (the runtime against the linear plant with stroke,
               speed and power limits: the fast check inside the design loop), `SlantedStep`,
               `StepMetrics`; the `Evaluator` protocol
- `params`:    the slope_controller node's `SPECS`, `validate_values` (refuses unstable changes),
               `design_parameters` / `write_param_file` (what `boom-slope design -o` writes)
- `lti`:       the sampled-loop toolkit (state space: poles, margins, lifted simulation, sections)
- `plots`, `report`: figures and the JSON/text report of `boom-slope design`
"""
