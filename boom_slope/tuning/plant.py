"""A machine of the simulator as boom_slope.control's `Plant`: the loop the simulator composes for a
preset (the controller's rate, the sensors' noise and ping rate, the transport delays, the motor
controller's servo) around the suspension's linearisation, so that `boom-slope design PRESET`
designs for what `boom-slope simulate` runs; and an identified model file completed by the preset it
names. Above control and sim: it imports both.
"""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

from boom_slope.control.plant import ActuatorLimits, Plant, PlantError, Rational, plant_from_suspension
from boom_slope.sim.actuator import HydraulicCylinder, servo_gains
from boom_slope.sim.compose import (
    Machine,
    estimator_values,
    imu_spec,
    load_machine,
    loop_timing,
    make_sensors,
    node_values,
    sensors_roll_range,
)
from boom_slope.sim.loop import LoopTiming
from boom_slope.sim.scenario import Scenario
from boom_slope.sim.ultrasonic import UltrasonicSensor


def loop_delay(machine: Machine, sensors: dict[str, UltrasonicSensor], timing: LoopTiming) -> float:
    """The loop's delay from the ground to the actuator as the controller design sees it: the sensor's
    latency, the range's transport, half a ping period (a sampled measurement's mean age) and the
    command's transport."""
    sensor = sensors["left"]
    return sensor.latency + timing.range_delay + 0.5 * sensor.period + timing.command_delay


def servo_model(machine: Machine) -> tuple[float, float]:
    """(natural frequency rad/s, damping ratio) of the motor controller's position loop for small
    errors, as `make_jrk` tunes it: a DC motor's PID with its back-EMF damping, or a cylinder's
    proportional loop through its valve's lag (u'' τ + u' = v_max kp c e)."""
    act = machine.actuator
    pot = machine.potentiometer
    kp, kd = servo_gains(act, machine.plant.load_inertia, pot.counts_per_unit)
    c = pot.counts_per_unit
    if isinstance(act, HydraulicCylinder):
        gain = act.max_speed * kp * c
        w = math.sqrt(gain / act.time_constant)
        return w, 1.0 / (2.0 * act.time_constant * w)
    inertia = act.rotor_inertia + machine.plant.load_inertia
    w = math.sqrt(act.stall_torque * kp * c / inertia)
    return w, act.stall_torque * (1.0 / act.no_load_speed + kd * c) / (2.0 * w * inertia)


def roll_noise(machine: Machine, sensor: UltrasonicSensor) -> float:
    """Standard deviation of one roll-to-ground estimate from the two sensors' range noise
    (independent, σ each): √2 σ over their baseline."""
    y_left, y_right = machine.plant.sensor_y
    return math.sqrt(2.0) * max(sensor.noise_std, 1e-4) / abs(y_left - y_right)


def fused_estimate(machine: Machine, sensors: dict[str, UltrasonicSensor], timing: LoopTiming,
                   imus=None):
    """The fused roll to ground's model (`boom_slope.estimation.fusion.fusion_model`) when the loop fuses a
    boom gyro (`imus`, an ImuSpec, else the preset's `imu:` section, fits a boom IMU and the estimator's
    `fuse_gyro` is on), else None: the ranges alone. The filter's own settings (its slope_rate_noise,
    gyro_noise and range_noise, as the estimator node gets them) set its gain; the ranges' arrival
    delay is the sensor's latency and the range's transport (fusion_model adds the half ping period)."""
    from boom_slope.estimation.fusion import fusion_model

    spec = imus if imus is not None else imu_spec(machine)
    values = estimator_values(machine)
    if not (spec.boom and bool(values["fuse_gyro"])):
        return None
    sensor = sensors["left"]
    baseline = abs(float(values["sensors.left_y"]) - float(values["sensors.right_y"]))
    # the filter's gain comes from what it assumes (its range_noise, gyro_noise)...
    assumed = fusion_model(float(values["slope_rate_noise"]), float(values["gyro_noise"]),
                           math.sqrt(2.0) * float(values["range_noise"]) / baseline, sensor.rate,
                           sensor.latency + timing.range_delay, spec.rate, spec.latency)
    # ...its scatter from what the parts really do: fusion_model's error recursion with that gain, the
    # sensors' pair noise and the IMU's gyro noise (density x sqrt(rate) a sample, over the ping period)
    period = 1.0 / sensor.rate
    a = math.exp(-assumed.crossover * period)
    k = 1.0 - a
    gyro_density = spec.gyro_noise_density
    variance = (a * a * gyro_density ** 2 * period + k * k * roll_noise(machine, sensor) ** 2) / (1.0 - a * a)
    return replace(assumed, noise_std=math.sqrt(variance))


def control_plant(machine: Machine, sensors: dict[str, UltrasonicSensor], timing: LoopTiming, imus=None,
                  **kwargs):
    """boom_slope.control's Plant of this machine (`plant_from_suspension`, in the actuator's deviation
    from rest, the frame rolling about the ground) in this loop: the controller's rate, the loop's
    delay and the estimate's noise, the motor controller's servo. Plant fields as keywords override.

    The delay and noise are those of the estimate the controller reads: with a fused boom gyro
    (`fused_estimate`; `imus` an ImuSpec, else the preset's) the gyro's path (the IMU's latency and half
    its sample period) plus the command's transport, and the fused estimate's noise; with the ranges
    alone the ranges' (`loop_delay`, `roll_noise`). Either way held over a ping period (the fused
    estimate's error is reset by each range pair)."""
    sensor = sensors["left"]
    bandwidth, damping = servo_model(machine)
    # beyond this roll to ground fewer than two sensors answer a range (flat ground, boom at rest)
    # (None when not limited, as when no sensor answers at rest: then nothing is known to limit it)
    roll_range = sensors_roll_range(machine, sensor) or None
    fused = fused_estimate(machine, sensors, timing, imus)
    if fused is None:
        delay, noise, estimate = loop_delay(machine, sensors, timing), roll_noise(machine, sensor), "the ranges alone"
    else:
        delay, noise = fused.loop_delay + timing.command_delay, fused.noise_std
        estimate = (f"the fused boom gyro and ranges (delay {fused.loop_delay * 1e3:.1f} ms + command "
                    f"{timing.command_delay * 1e3:.1f} ms, noise {math.degrees(noise):.4f}°; a slope change "
                    f"reaches it {fused.ground_delay * 1e3:.0f} ms late through the ranges)")
    values = {"name": machine.name, "source": f"boom_slope.sim machine {machine.name}, estimate from {estimate}",
              "loop_rate": timing.controller_rate, "delay": delay,
              "noise_std": noise, "measurement_rate": min(sensor.rate, timing.controller_rate),
              "servo_bandwidth": bandwidth, "servo_damping": min(damping, 4.9), "roll_range": roll_range}
    values.update(kwargs)
    return plant_from_suspension(machine.plant.model, roll_axis_depth=machine.plant.frame_height, **values)


def design_plant(machine: Machine, scenario: Scenario | None = None, **kwargs):
    """The Plant `boom-slope design` designs for: this machine in the loop of `scenario` (its sensor
    and timing overrides), or of none (the sensors and the loop as the preset and the nodes' defaults
    give them): what `designed_controller` designs for in a run without overrides."""
    if scenario is None:
        sensor = UltrasonicSensor.from_mapping(dict(machine.sensor), "sensor")
        sensors = {"left": sensor, "right": sensor}
        from boom_slope.drivers.actuator import PARAMS as DRIVER_PARAMS

        rate = float(node_values(machine, "actuator_driver", DRIVER_PARAMS)[0]["rate"])
        timing = LoopTiming.from_mapping({"driver_rate": rate}, "timing")
    else:
        sensors, timing = make_sensors(machine, scenario), loop_timing(machine, scenario)
        kwargs.setdefault("imus", imu_spec(machine, scenario))
    return control_plant(machine, sensors, timing, **kwargs)


def plant_from_preset(preset: str | Path, **kwargs) -> Plant:
    """A machine preset (`lab_cable`, `paper_pendulum`, or a parameter file's path) in the loop the
    simulator composes for it (`design_plant`: the controller's rate, the
    sensors' noise and rate, the transport delays, the motor controller's servo), so that `boom-slope
    design PRESET` designs for what `boom-slope simulate` runs. Plant fields as keywords override."""
    from boom_slope.config import ConfigError
    from boom_slope.params import ParameterError

    try:
        machine = load_machine(preset)
        kwargs.setdefault("name", Path(str(preset)).stem)
        kwargs.setdefault("source", f"preset {preset}")
        return design_plant(machine, **kwargs)
    except (ConfigError, ParameterError) as exc:
        raise PlantError(f"preset {str(preset)!r}: {exc}") from exc


# ---------------------------------------------------------------------------------------------
# From an identified model file (issue 5)

def plant_from_model_file(path: str | Path, actuator: ActuatorLimits | None = None, **kwargs) -> Plant:
    """An identified model YAML (`model: {kind: transfer_function, num, den, input_unit, ...}`).

    The actuator limits come from `actuator` if given, else from the file's `preset:` (its shared
    `actuator:` section; with the suspension models installed, the preset's force model too)."""
    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise PlantError(f"cannot read model file '{path}': {exc}") from exc
    if not isinstance(data, dict) or not isinstance(data.get("model"), dict):
        raise PlantError(f"model file '{path}': expected a 'model:' mapping at the top")
    model = data["model"]
    if model.get("kind") != "transfer_function":
        raise PlantError(f"model file '{path}': model.kind must be 'transfer_function', got {model.get('kind')!r}")
    for key in ("num", "den"):
        if key not in model:
            raise PlantError(f"model file '{path}': model.{key} is missing")
    if model.get("input", "actuator_position") != "actuator_position" or \
            model.get("output", "boom_roll") != "boom_roll":
        raise PlantError(f"model file '{path}': expected input actuator_position and output boom_roll, got "
                         f"{model.get('input')!r} -> {model.get('output')!r}")
    unit = str(model.get("input_unit", "rad"))
    preset = data.get("preset")
    force_u = force_phi = theta_phi = None
    notes = [f"identified model {path.name}"]
    if actuator is None and not preset:
        raise PlantError(f"model file '{path}' names no preset: give the actuator limits "
                         "(stroke, max velocity, max power) explicitly")
    loop: dict[str, Any] = {}
    if preset:
        # The preset's machine gives the actuator's limits (about its rest, like the identified
        # deviations), the frame-roll path and the force model that identification does not measure,
        # and the loop it runs in (rate, delays, sensor noise, servo) as the simulator composes it.
        from boom_slope.config import ConfigError
        from boom_slope.params import ParameterError

        try:
            machine = plant_from_preset(preset)
        except (ConfigError, ParameterError, PlantError) as exc:
            raise PlantError(f"model file '{path}': preset {preset!r}: {exc}") from exc
        if machine.actuator.unit != unit:
            raise PlantError(f"model file '{path}': its input is in {unit} but preset {preset!r}'s actuator "
                             f"moves in {machine.actuator.unit}")
        actuator = actuator or machine.actuator
        theta_phi, force_u, force_phi = machine.theta_phi, machine.force_u, machine.force_phi
        loop = {"loop_rate": machine.loop_rate, "delay": machine.delay, "noise_std": machine.noise_std,
                "measurement_rate": machine.measurement_rate, "rest_position": machine.rest_position,
                "roll_range": machine.roll_range}
        notes.append(f"actuator limits, θ/φ, force model and loop from preset {preset!r}")
    loop.update(kwargs)
    kwargs = loop
    name = str(kwargs.pop("name", None) or preset or path.stem)
    return Plant(name=name, theta_u=Rational(tuple(model["num"]), tuple(model["den"])), actuator=actuator,
                 theta_phi=theta_phi, force_u=force_u, force_phi=force_phi, source=str(path),
                 notes=tuple(notes), **kwargs)
