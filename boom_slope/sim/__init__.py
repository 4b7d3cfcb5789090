"""The simulator: field, tractor, sensor and actuator models; the suspension plant; the in-process
closed loop; the machine the `suspension_sim` node runs. Pure and seeded: no rclpy, no clock reads.

Public API
----------
Run a scenario with a controller of one's own (the simulator takes a controller and designs none:
`boom_slope.tuning.controllers.simulate` / `run_variant` run it with the machine's default design,
what `boom-slope simulate` does)::

    from boom_slope.sim import load_scenario, load_machine, run_variant
    r = run_variant(load_scenario("hill_drive").with_(duration=600), load_machine("inuma_sprayer"),
                    "controller", seed=3, controller=my_controller)  # plug in any controller object
    r.metrics(); r.series["roll_to_ground"]; r.pings["left"]; r.to_dict(); plot([r], "out.png")

Models, each a frozen dataclass with `SPECS` (ParamSpec: unit, range) and `from_mapping`:

- `field`: `SlopeProfile`, `Route` (speed 5-30 km/h, turns), `Roughness` (ISO 8608 classes, lateral
  coherence), `Canopy`, `Field` (together);
- `tractor.Tractor`: frame roll and heave from the two rear wheel tracks, the suspension's pivot motion;
- `rigs`: `Shaker` (the paper's Fig. 10), `PlateSegments` (two-plate bench), `Slant` (Fig. 11);
- `ultrasonic.UltrasonicSensor`: first echo within the beam cone, noise, dropouts, false echoes,
  rate, latency, speed of sound;
- `actuator`: `DcMotorActuator` (12 V, 70 W motor on the pulley), `HydraulicCylinder`,
  `Potentiometer`, from a preset with `actuator_from_preset`;
- `plant`: `SimPlant` (a `boom_slope.models` Suspension, or `RotaryPendulum`, the simulator's own
  closed-form reference) and `integrate`: RK4 with an embedded third-order error estimate (FSAL),
  step rejection and halving (`Tolerance`, `StepStats`, `integrate_inputs`).

Composition: `signals` (open-loop signals, precomputed and vectorised: the frame's motion, the ground
under every sensor and tip, the pings' error draws), `physics.Physics` (plant + actuator + sensors,
stepped), `loop.ClosedLoop` (with `LoopTiming`: rates and transport delays), `parts` (the protocols
of estimator, controller, driver and motor controller, and stand-ins), `compose` (presets and
scenarios to runs), `machine.MachineSimulator` (byte-level devices for the node), `scenario`
(`config/scenarios/*.yaml` by name).

Identification experiments: `excitation` (a scenario's `excitation:` section; the variant
`excitation` drives the motor controller's input along a multisine with the controller off, in the
in-process loop and in `MachineSimulator` alike, and keeps what the nodes would publish) and
`record.write_bag` (a run as a rosbag2 bag with the graph's topics, `boom-slope simulate --record`),
which `boom-slope identify` reads::

    r = run_variant(load_scenario("identification"), load_machine("lab_cable"), "excitation")
    r.measured["roll_estimate"]; r.multisine; write_bag(r, "runs/ident/bag")
"""
from boom_slope.sim.compose import Machine, load_machine, machine_from_plant, run_variant
from boom_slope.sim.result import SimResult, plot
from boom_slope.sim.scenario import Scenario, list_scenarios, load_scenario

__all__ = ["Machine", "Scenario", "SimResult", "list_scenarios", "load_machine", "load_scenario",
           "machine_from_plant", "plot", "run_variant"]
