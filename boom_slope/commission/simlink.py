"""The in-process simulator as the machine being commissioned: the same cores the graph runs
(ultrasonic drivers, roll estimator, actuator driver, the Jrk G2 device, the nonlinear plant), the
commissioning `Sequencer` in the slope controller's place (the controller OFF), on level, still
ground. What the nodes would publish (actuator/state, roll/estimate, the ranges) is kept and written
as a rosbag2 bag, the one identification reads.

`truth_machine` makes a machine whose suspension differs from its preset's (the resonance and its
damping scaled), so that commissioning has something to find that the preset does not already say.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np


def scaled_machine(preset: str | Path, resonance_scale: float = 1.0, damping_scale: float = 1.0,
                   iterations: int = 8):
    """The preset's machine with its boom's inertia and joint damping changed until its linear model's
    resonance is `resonance_scale` and its damping ratio `damping_scale` times the preset's (fixed-point
    iteration on the linearisation: ω² ~ 1/(I + m l²), ζ ~ c). Returns (machine, its resonance Hz,
    its damping ratio, the changed values)."""
    from boom_slope.config import preset_path
    from boom_slope.params import ParameterError
    from boom_slope.sim.compose import _preset_sections, load_machine

    if not (0.3 <= resonance_scale <= 3.0 and 0.2 <= damping_scale <= 5.0):
        raise ParameterError("truth", f"resonance x{resonance_scale} / damping x{damping_scale} outside "
                             "0.3..3 / 0.2..5")
    name, shared, _source = _preset_sections(preset)
    nominal = load_machine(preset)
    w0, z0 = float(nominal.linear.natural_frequency), float(nominal.linear.damping_ratio)
    section = dict(shared["machine"])
    key_damping = "joint_damping" if float(section.get("joint_damping", 0.0)) > 0 else "damper_coefficient"
    if float(section.get(key_damping, 0.0)) <= 0:
        raise ParameterError("truth", f"{name} has neither joint damping nor dampers to scale")
    inertia, damping = float(section["boom_inertia"]), float(section[key_damping])
    machine = nominal
    for _ in range(iterations):
        values = {**shared, "machine": {**section, "boom_inertia": inertia, key_damping: damping},
                  "name": f"{name}_truth", "source": str(preset_path(preset))}
        machine = load_machine(values)
        w, z = float(machine.linear.natural_frequency), float(machine.linear.damping_ratio)
        if abs(w / (w0 * resonance_scale) - 1) < 1e-4 and abs(z / (z0 * damping_scale) - 1) < 1e-4:
            break
        m = float(section["boom_mass"])
        arm2 = m * float(np.hypot(*section.get("boom_cg", [0.0, 0.0]))) ** 2  # the cg's own share
        inertia = max(0.05 * inertia, (inertia + arm2) * (w / (w0 * resonance_scale)) ** 2 - arm2)
        damping *= (z0 * damping_scale) / z
    changed = {"boom_inertia": inertia, key_damping: damping}
    return machine, float(machine.linear.natural_frequency) / (2 * math.pi), float(machine.linear.damping_ratio), \
        changed


truth_machine = scaled_machine  # a machine that differs from its preset, for commissioning to find


class _SequencerController:
    """The Sequencer as the in-process loop's controller part: its answers are the loop's command type
    (control.runtime.ActuatorCommand) already."""

    def __init__(self, sequencer):
        self.sequencer = sequencer
        self.name = "commissioning sequencer (slope controller OFF)"

    def step(self, t, estimate, actuator_position):
        return self.sequencer.step(t, estimate, actuator_position)


def commissioning_scenario(duration: float, seed: int = 6):
    """Level, still ground, ranges alone (the identification scenario's set-up), `duration` s."""
    from boom_slope.sim.scenario import scenario_from_mapping

    return scenario_from_mapping({"description": "commissioning: checks and excitation on level, still ground",
                                  "kind": "slant", "seed": seed, "duration": float(duration),
                                  "slant": {"slope": 0.0}, "imu": {"boom": False, "frame": False},
                                  "timing": {"record_rate": 50.0}}, "commissioning")


class SimulatorLink:
    """Runs a Sequencer on a simulated machine and keeps what the nodes publish."""

    kind = "in-process simulator"

    def __init__(self, machine, seed: int = 6):
        self.machine = machine
        self.seed = seed
        self.result: Any = None

    def run(self, sequencer, bag: Path | None = None):
        """Run the whole plan (the loop stops at the plan's duration; an abort only changes what the
        sequencer commands: back to rest, held), and write `bag` of it when given. Returns the
        ExcitationResult (series and `measured`)."""
        from boom_slope.sim import compose
        from boom_slope.sim.excitation import (
            ESTIMATE_FIELDS,
            ExcitationResult,
            RecordingDriver,
            RecordingEstimator,
        )
        from boom_slope.sim.imu import make_imus
        from boom_slope.sim.loop import ClosedLoop
        from boom_slope.sim.result import SimResult

        machine = self.machine
        scenario = commissioning_scenario(sequencer.duration(), self.seed)
        timing = compose.loop_timing(machine, scenario)
        machine.reset()
        sensors = compose.make_sensors(machine, scenario)
        streams = compose.streams_for(machine, scenario.seed)
        ol = compose.open_loop(scenario, machine, sensors, timing.h, streams)
        device = compose.make_device(machine)
        driver = RecordingDriver(compose.make_driver(machine), device)
        estimator = RecordingEstimator(compose.make_estimator(machine, sensors))
        controller = _SequencerController(sequencer)
        units = make_imus(compose.imu_spec(machine, scenario), ol.n_steps, timing.h, streams)
        loop = ClosedLoop(machine.plant, machine.actuator, machine.potentiometer, sensors, estimator, controller,
                          driver, device, timing, None, True, compose.make_range_drivers(machine, sensors), units)
        out = loop.run(ol, streams["potentiometer"], None)
        est = np.array(estimator.estimates, dtype=float).reshape(-1, len(ESTIMATE_FIELDS))
        state = np.array(driver.rows, dtype=float).reshape(-1, 3)
        measured = {"actuator_state": {"t": state[:, 0], "position": state[:, 1], "velocity": state[:, 2]},
                    "roll_estimate": {("t" if n == "stamp" else n): est[:, i] for i, n in enumerate(ESTIMATE_FIELDS)}}
        for side, rows in estimator.ranges.items():
            r = np.array(rows, dtype=float).reshape(-1, 2)
            measured[f"range_{side}"] = {"t": r[:, 0], "range": r[:, 1]}
        base = SimResult(
            scenario=scenario.name, variant="commissioning", preset=machine.name, seed=scenario.seed, h=timing.h,
            duration=ol.duration, series=out["series"], pings=out["pings"], integrator=out["integrator"],
            wall_time=out["wall_time"], cpu_time=out["cpu_time"],
            parts={"controller": controller.name, "plant": type(machine.plant.model).__name__},
            machine={"max_power": machine.actuator.max_power, "max_speed": machine.actuator.max_speed,
                     "stroke": list(machine.plant.actuator_range), "sensor_y": [float(y) for y in machine.plant.sensor_y],
                     "actuator_unit": machine.plant.actuator_unit, "sensor_rate": sensors["left"].rate,
                     "rest_tip_height": compose._rest_tip_height(machine)},
            notes={k: float(v) for k, v in (ol.notes | out["delays"]).items()})
        values = {name: getattr(base, name) for name in SimResult.__dataclass_fields__}
        self.result = ExcitationResult(**values, measured=measured)
        self.sensor = sensors["left"]
        if bag is not None:
            self.write_bag(bag)
        return self.result

    def write_bag(self, path: Path) -> Path:
        from boom_slope.sim.record import write_bag

        s = self.sensor
        return write_bag(self.result, path, sensor={"min_range": s.min_range, "max_range": s.max_range,
                                                    "field_of_view": s.field_of_view})

    def sensor_stamp_delay(self) -> float:
        """The sensor's ping -> stamp delay (its latency less the frame's transmission: the driver
        stamps the frame's first byte), what a user takes from the datasheet as identify's --output-delay."""
        return sensor_stamp_delay(self.machine, self.sensor)


def preset_sensor_stamp_delay(machine) -> float:
    """The ping -> stamp delay of the preset's sensor as the simulator models it."""
    from boom_slope.sim import compose

    sensors = compose.make_sensors(machine, commissioning_scenario(10.0))
    return sensor_stamp_delay(machine, sensors["left"])


def sensor_stamp_delay(machine, sensor) -> float:
    """A simulated sensor's ping -> stamp delay: its latency less the frame's transmission (the driver
    stamps the frame's first byte)."""
    from boom_slope.drivers.ultrasonic import UltrasonicConfig
    from boom_slope.sim import compose

    driver = UltrasonicConfig.from_params(compose.range_driver_values(machine, sensor, "left"))
    return sensor.latency - len(sensor.frame(1.0)) * driver.byte_time
