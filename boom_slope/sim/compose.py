"""Compose a simulation from a machine preset and a scenario: the plant (boom_slope.models), the
actuator physics and potentiometer, the two sensors, the estimator, the controller, the actuator
driver and the motor controller, and the open-loop signals; run it; return a `SimResult`.

The parts are the project's own cores, as the nodes run them: the ultrasonic driver's
`UltrasonicCore`, `boom_slope.estimation.RollEstimator`, `boom_slope.control`'s SlopeController with
its default design for the machine (or a `boom-slope design` file), the actuator driver's
`ActuatorCore` and the Jrk G2 `JrkDevice` (its PID tuned for the actuator), each configured from
the node's parameter defaults and the preset's section for that node. Each result names its parts.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from boom_slope.params import ParameterError
from boom_slope.sim import signals as sig
from boom_slope.sim.actuator import (
    DcMotorActuator,
    HydraulicCylinder,
    Potentiometer,
    actuator_from_preset,
    potentiometer_from_preset,
    servo_gains,
)
from boom_slope.sim.integrate import Tolerance
from boom_slope.sim.loop import ClosedLoop, LoopTiming
from boom_slope.sim.parts import (
    ActuatorDriverCore,
    IntegralSlopeController,
    JrkDeviceCore,
    MotorOff,
    PassiveController,
    UltrasonicDriverCore,
    jrk_coefficient,
)
from boom_slope.sim.physics import TIP_CONTACT, TipContact
from boom_slope.sim.plant import SimPlant
from boom_slope.sim.result import SimResult
from boom_slope.sim.scenario import Scenario, load_scenario
from boom_slope.sim.ultrasonic import UltrasonicSensor


@dataclass
class Machine:
    """A machine as the simulator needs it: plant, actuator, potentiometer, sensor settings."""

    name: str
    plant: SimPlant
    actuator: DcMotorActuator | HydraulicCylinder
    potentiometer: Potentiometer
    sensor: dict[str, Any]  # UltrasonicSensor values from the preset
    linear: Any = None  # boom_slope.models LinearModel, when the plant has one
    shared: dict | None = None
    source: Path | None = None  # the preset's parameter file (its node sections configure the cores)
    designs: dict = field(default_factory=dict, repr=False)  # controller designs made for it, by timing

    def reset(self) -> None:
        """Forget the plant's warm starts (the cable kernel's Newton): after a reset a seed reproduces
        a run bit for bit. `run_variant` resets the machine at the start of every run; a machine
        (its plant) serves one run at a time."""
        self.plant.reset()


def _preset_sections(preset: str | Path) -> tuple[str, dict, Path]:
    from boom_slope.config import ConfigError, load_param_file, preset_path

    path = preset_path(preset)
    shared = load_param_file(path).get("/**")
    if shared is None:
        raise ConfigError(f"parameter file '{path}' has no '/**: ros__parameters:' entry")
    return Path(path).stem, shared, Path(path)


# a preset's `sensors:` keys -> UltrasonicSensor's
SENSOR_KEYS = (("update_rate", "rate"), ("field_of_view", "field_of_view"), ("min_range", "min_range"),
               ("max_range", "max_range"))


def sensor_values(section: dict | None) -> dict[str, Any]:
    """UltrasonicSensor values from a preset's `sensors:` section (what it says of the device)."""
    section = dict(section or {})
    out = {}
    for key, name in SENSOR_KEYS:
        if key in section:
            out[name] = float(section[key])
    if "max_range" in out:
        out["max_range"] = min(out["max_range"], 9.999) - 0.001  # its next code means no echo
    return out


def load_machine(preset: str | Path | dict, dampers: float | None = None) -> Machine:
    """The machine of a preset name, a parameter file, or the shared sections as a dict; `dampers`
    [N s/m] replaces the preset's damper coefficient (0 removes them)."""
    try:
        from boom_slope.models import suspension_from_dict
    except ImportError as exc:  # pragma: no cover - the models are part of the package
        raise ImportError("boom_slope.models is needed to simulate a preset") from exc
    if isinstance(preset, dict):
        name, shared, source = str(preset.get("name", "machine")), preset, preset.get("source")
    else:
        name, shared, source = _preset_sections(preset)
    shared = {k: (dict(v) if isinstance(v, dict) else v) for k, v in shared.items()}
    if dampers is not None:
        shared.setdefault("machine", {})["damper_coefficient"] = float(dampers)
    suspension = suspension_from_dict(shared, name=name)
    plant = SimPlant(suspension, name)
    section = dict(shared.get("actuator") or {})
    actuator = actuator_from_preset(section, plant.actuator_range)
    pot = potentiometer_from_preset(section, plant.rest_u, plant.actuator_range)
    shared = {k: v for k, v in shared.items() if k not in ("name", "source")}
    sensor = sensor_values(shared.get("sensors"))
    _check_sensor(sensor, f"{source or name}: sensors")
    return Machine(name, plant, actuator, pot, sensor, suspension.linearize(), shared,
                   Path(source) if source else None)


def _check_sensor(values: dict[str, Any], path: str) -> None:
    """Refuse a preset's sensor values under the preset's own key names (`update_rate`, not the
    simulator's `rate`), so that the error points at the line to change."""
    try:
        UltrasonicSensor.from_mapping(values, "sensor")
    except ParameterError as exc:
        simulator_key = exc.name.rpartition(".")[2]
        preset_key = {name: key for key, name in SENSOR_KEYS}.get(simulator_key, simulator_key)
        raise ParameterError(f"{path}.{preset_key}", exc.reason) from None


def machine_from_plant(plant_model, actuator=None, potentiometer: Potentiometer | None = None,
                       sensor: dict | None = None, name: str | None = None) -> Machine:
    """A machine around any plant model (e.g. `boom_slope.sim.plant.RotaryPendulum`)."""
    plant = SimPlant(plant_model, name)
    lo, hi = plant.actuator_range
    actuator = actuator or DcMotorActuator(position_min=lo, position_max=hi)
    if potentiometer is None:
        span = 2.0 * max(abs(lo - plant.rest_u), abs(hi - plant.rest_u)) * 1.2
        potentiometer = Potentiometer(plant.rest_u - 0.5 * span, plant.rest_u + 0.5 * span)
    return Machine(plant.name, plant, actuator, potentiometer, dict(sensor or {}))


def damper_coefficient_for(machine: Machine, damping_ratio: float) -> float:
    """The coefficient of each damper of the preset's pair that gives the passive suspension the
    damping ratio `damping_ratio` (ζ is affine in the coefficient: the damping matrix is linear in
    it), from two linearisations."""
    shared = machine.shared | {"name": machine.name}
    z0 = load_machine(shared, dampers=0.0).linear.damping_ratio
    probe = 100.0
    z1 = load_machine(shared, dampers=probe).linear.damping_ratio
    if not z1 > z0:
        raise ParameterError("dampers_damping_ratio", f"the preset's dampers do not damp {machine.name}'s roll")
    if damping_ratio <= z0:
        raise ParameterError("dampers_damping_ratio", f"{damping_ratio!r} is not above the machine's own "
                             f"damping ratio {z0:.3f}")
    return probe * (damping_ratio - z0) / (z1 - z0)


def dc_gain(machine: Machine) -> float:
    """θ/u at DC: from the linear model, or a static finite difference of the plant."""
    if machine.linear is not None:
        return float(machine.linear.dc_gain)
    from boom_slope.sim.physics import equilibrium

    p = machine.plant
    d = 1e-4
    return (equilibrium(p, p.rest_u + d, 0.0, guess=p.rest_state[0]) -
            equilibrium(p, p.rest_u - d, 0.0, guess=p.rest_state[0])) / (2 * d)


def natural_frequency(machine: Machine) -> float:
    """The suspension's undamped resonance [rad/s] (linear model, or the plant's static stiffness)."""
    if machine.linear is not None:
        return float(machine.linear.natural_frequency)
    model = machine.plant.model
    coeffs = model.linear_coefficients()["den"]
    return math.sqrt(coeffs[2] / coeffs[0])


# -- the parts ---------------------------------------------------------------------------------------
# The project's cores, configured like their nodes: the node's parameter defaults, then the preset's
# section for that node; what only the machine knows (sensor positions, the potentiometer's
# calibration, the stroke) comes from the machine unless the preset's node section sets it.

def node_values(machine: Machine, node: str, specs) -> tuple[dict[str, Any], set[str]]:
    """The parameters node `/boom/<node>` gets: its specs' defaults, then the preset's file. Also
    returns the names the file set."""
    from boom_slope.params import defaults

    values = defaults(specs)
    given: set[str] = set()
    if machine.source is not None:
        from boom_slope.config import node_parameters

        names = {s.name for s in specs}
        for key, value in node_parameters(machine.source, f"/boom/{node}").items():
            if key in names:
                values[key] = value
                given.add(key)
    return values, given


def estimator_values(machine: Machine) -> dict[str, Any]:
    """The roll estimator's parameters, as its node gets them (defaults, then the preset's file),
    the sensor positions from the machine when no file gives them."""
    from boom_slope.estimation.roll import PARAMS

    y_left, y_right = machine.plant.sensor_y
    values, given = node_values(machine, "roll_estimator", PARAMS)
    if not {"sensors.left_y", "sensors.right_y"} & given:  # a machine given as a dict: no file
        values.update({"sensors.left_y": y_left, "sensors.right_y": y_right})
    # the tips and the sensors' mounting height of the machine's own geometry (tips at z = 0)
    if "machine.boom_half_width" not in given:
        values["machine.boom_half_width"] = 0.5 * (machine.plant.tip_y[0] - machine.plant.tip_y[1])
    if "sensors.mount_z" not in given:
        values["sensors.mount_z"] = 0.5 * sum(machine.plant.sensor_z)
    return values


def make_estimator(machine: Machine, sensors: dict[str, UltrasonicSensor] | None = None):
    from boom_slope.estimation.roll import RollEstimator, RollEstimatorConfig

    estimator = RollEstimator(RollEstimatorConfig.from_params(estimator_values(machine)))
    estimator.name = "boom_slope.estimation RollEstimator"
    return estimator


def range_driver_values(machine: Machine, sensor: UltrasonicSensor, side: str) -> dict[str, Any]:
    """An ultrasonic driver's parameters (defaults, the preset's file), the device's range codes
    from the simulated sensor when no file gives them."""
    from boom_slope.drivers.ultrasonic import PARAMS

    values, given = node_values(machine, f"ultrasonic_{side}", PARAMS)
    low, high = sensor.codes_mm
    if "min_code_mm" not in given:
        values["min_code_mm"] = low
    if "no_target_code_mm" not in given:
        values["no_target_code_mm"] = high
    return values


def make_range_drivers(machine: Machine, sensors: dict[str, UltrasonicSensor]) -> dict:
    from boom_slope.drivers.ultrasonic import UltrasonicConfig, UltrasonicCore

    return {side: UltrasonicDriverCore(UltrasonicCore(UltrasonicConfig.from_params(
        range_driver_values(machine, sensors[side], side)))) for side in sig.SIDES}


def driver_calibration(machine: Machine) -> dict[str, list]:
    """The actuator driver's calibration that matches the machine's potentiometer: two points at the
    ends of the stroke (scaled feedback = raw counts, the Jrk's default feedback scaling)."""
    pot = machine.potentiometer
    lo, hi = machine.plant.actuator_range
    return {"calibration_counts": [pot.counts(lo), pot.counts(hi)],
            "calibration_positions": [pot.position(pot.counts(lo)), pot.position(pot.counts(hi))]}


def actuator_driver_values(machine: Machine) -> dict[str, Any]:
    """The actuator driver's parameters (defaults, the preset's file), its calibration, stroke and
    speed from the machine when no file gives them."""
    from boom_slope.drivers.actuator import PARAMS

    lo, hi = machine.plant.actuator_range
    values, given = node_values(machine, "actuator_driver", PARAMS)
    if not {"calibration_counts", "calibration_positions"} & given:
        values.update(driver_calibration(machine))
    if "position_min" not in given:
        values["position_min"] = lo
    if "position_max" not in given:
        values["position_max"] = hi
    if "max_velocity" not in given:
        values["max_velocity"] = machine.actuator.max_speed
    if "position_unit" not in given:
        values["position_unit"] = machine.plant.actuator_unit
    return values


def make_driver(machine: Machine, initial_u: float | None = None):
    from boom_slope.drivers.actuator import ActuatorConfig, ActuatorCore

    return ActuatorDriverCore(ActuatorCore(ActuatorConfig.from_params(actuator_driver_values(machine))))


def make_jrk(machine: Machine, counts: int):
    """A Jrk G2 device core with its PID tuned for the machine's actuator and load
    (`actuator.servo_gains`; boom_slope.drivers.jrk), and its full-scale duty cycle."""
    from boom_slope.drivers.jrk import DUTY_MAX
    from boom_slope.drivers.jrk_device import JrkDevice, JrkSettings

    kp, kd = servo_gains(machine.actuator, machine.plant.load_inertia, machine.potentiometer.counts_per_unit)
    settings = JrkSettings(proportional=jrk_coefficient(kp * DUTY_MAX),
                           derivative=jrk_coefficient(kd * DUTY_MAX / JrkSettings.pid_period))
    crc = bool(actuator_driver_values(machine)["crc"])  # the simulated Jrk's "Enable CRC" matches the driver
    return JrkDevice(feedback=counts, settings=settings, crc=crc), DUTY_MAX


def make_device(machine: Machine, initial_u: float | None = None):
    u = machine.plant.rest_u if initial_u is None else initial_u
    counts = machine.potentiometer.counts(u)
    device, duty_max = make_jrk(machine, counts)
    from boom_slope.drivers.jrk_host import JrkHost

    return JrkDeviceCore(device, JrkHost(crc=device.crc), duty_max)


def imu_spec(machine: Machine, scenario: Scenario | None = None):
    """The IMUs of a run (boom_slope.sim.imu.ImuSpec): the preset's `imu:` section, then the
    scenario's `imu:` overrides (e.g. `imu: {boom: false}`). A preset without one fits none."""
    from boom_slope.sim.imu import ImuSpec

    values = dict((machine.shared or {}).get("imu") or {})
    path = f"{machine.source or machine.name}: imu"
    if scenario is not None and scenario.raw.get("imu"):
        values.update(scenario.raw["imu"])
        path = f"{scenario.name}: imu"
    return ImuSpec.from_mapping(values, path)


def loop_timing(machine: Machine, scenario: Scenario) -> LoopTiming:
    """The loop's rates from the nodes' parameters (the actuator driver's `rate`, the controller's
    `loop_rate`), overridden by what the scenario's `timing:` section says."""
    from boom_slope.drivers.actuator import PARAMS as DRIVER_PARAMS

    values: dict[str, Any] = {"driver_rate": float(node_values(machine, "actuator_driver", DRIVER_PARAMS)[0]["rate"])}
    values.update(scenario.raw.get("timing") or {})
    return LoopTiming.from_mapping(values, f"{scenario.name}: timing")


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
    from boom_slope.control.plant import plant_from_suspension

    sensor = sensors["left"]
    bandwidth, damping = servo_model(machine)
    # the lower sensor reaches its minimum range at this roll to ground (flat ground, boom at rest)
    clearance = machine.plant.sensor_rest_height - sensor.min_range
    roll_range = math.atan2(clearance, max(abs(y) for y in machine.plant.sensor_y)) if clearance > 0 else None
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
                                           damping=damping_from_values(values)), name)


def default_design(machine: Machine, sensors: dict[str, UltrasonicSensor], timing: LoopTiming, imus=None):
    """boom_slope.control's default design for this machine in this loop: `design_machine` (the
    paper-style lead and the stronger design, both measured in this simulator, the better one the
    default), designed once per machine and loop (its timing, sensors and the estimate it reads, fused
    or not: `control_plant`). `boom-slope design PRESET` makes the same."""
    plant = control_plant(machine, sensors, timing, imus)
    key = (timing.controller_rate, round(plant.delay, 9), round(plant.noise_std, 12), sensors["left"].rate,
           bool((imus if imus is not None else imu_spec(machine)).boom))
    cache = machine.designs
    if key not in cache:
        from boom_slope.control.design import DesignError
        from boom_slope.control.plant import PlantError
        from boom_slope.control.simulated import design_machine

        try:
            spec = imus if imus is not None else imu_spec(machine)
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
    if variant in ("passive", "dampers", "excitation"):  # excitation: the controller off, see sim.excitation
        return PassiveController()
    if controller_file is not None:
        return controller_from_file(controller_file, machine)[0]
    if machine.linear is not None:
        return designed_controller(machine, sensors, timing, imus)
    w_n = natural_frequency(machine)
    return IntegralSlopeController(gain=0.04 * w_n, dc_gain=dc_gain(machine), stroke=machine.plant.actuator_range,
                                   max_velocity=machine.actuator.max_speed, rate=timing.controller_rate)


def settled_actuator(plant, ol: sig.OpenLoop) -> float:
    """The actuator position whose equilibrium puts the boom parallel to the field under it at t = 0
    (bisection over the stroke; the nearer end stop when the stroke cannot reach it)."""
    from scipy.optimize import brentq

    from boom_slope.sim.physics import equilibrium

    roll, ay, az = (float(ol.half[k][0]) for k in ("frame_roll", "frame_acc_y", "frame_acc_z"))
    slope = float(ol.steps["field_slope"][0])
    # the search's answer must not depend on what the plant solved before (a controller designed in
    # the simulator between the run's reset and here): from the drawn warm start, every time
    plant.reset()
    guess = [plant.rest_state[0] + roll]

    def misalignment(u: float) -> float:
        guess[0] = equilibrium(plant, u, roll, ay, az, guess[0])
        return guess[0] - slope

    lo, hi = plant.actuator_range
    f_lo, f_hi = misalignment(lo), misalignment(hi)
    if f_lo * f_hi > 0:
        return lo if abs(f_lo) < abs(f_hi) else hi
    return float(brentq(misalignment, lo, hi, xtol=1e-12))


def make_sensors(machine: Machine, scenario: Scenario) -> dict[str, UltrasonicSensor]:
    values = dict(machine.sensor)
    values.update(scenario.sensor_overrides)
    sensor = UltrasonicSensor.from_mapping(values, f"{scenario.name}: sensor")
    return {"left": sensor, "right": sensor}


def geometry(machine: Machine) -> sig.Geometry:
    p = machine.plant
    return sig.Geometry(p.sensor_y, p.tip_y, p.frame_height, p.sensor_rest_height)


def open_loop(scenario: Scenario, machine: Machine, sensors: dict[str, UltrasonicSensor], h: float,
              streams: dict) -> sig.OpenLoop:
    g = geometry(machine)
    if scenario.kind == "field_drive":
        return sig.field_drive(scenario.setup, scenario.tractor, g, sensors, scenario.duration, h, streams)
    if scenario.kind == "shaker":
        return sig.shaker(scenario.setup, g, sensors, scenario.duration, h, streams)
    if scenario.kind == "plates":
        return sig.plates(scenario.setup, g, sensors, scenario.duration, h, streams)
    return sig.slant(scenario.setup, g, sensors, scenario.duration, h, streams)


def run_variant(scenario: Scenario, machine: Machine, variant: str = "controller", seed: int | None = None,
                controller_file: str | Path | None = None, timing: LoopTiming | None = None,
                tolerance: Tolerance | None = None, error_control: bool = True, controller=None,
                estimator=None, imus=None, contact: TipContact | None = TIP_CONTACT) -> SimResult:
    """One run. `controller` / `estimator` objects replace the composed ones (plug-in parts); `imus`
    (an ImuSpec, or a mapping of its fields) replaces the preset's and scenario's IMUs; `contact` a
    sim.physics.TipContact, or None for tips that pass through the soil (comparisons)."""
    seed = scenario.seed if seed is None else int(seed)
    timing = timing or loop_timing(machine, scenario)
    machine.reset()
    if variant == "dampers":
        if machine.shared is None:
            raise ParameterError("variant", "the 'dampers' variant needs a machine from a preset")
        coefficient = scenario.dampers or damper_coefficient_for(machine, scenario.dampers_damping_ratio)
        machine = load_machine(machine.shared | {"name": machine.name, "source": machine.source}, dampers=coefficient)
    sensors = make_sensors(machine, scenario)
    streams = sig.random_streams(seed)
    ol = open_loop(scenario, machine, sensors, timing.h, streams)
    estimator = estimator or make_estimator(machine, sensors)
    if controller_file is not None and variant == "controller" and controller is None:
        controller, rate = controller_from_file(controller_file, machine)
        timing = LoopTiming.from_mapping({**{f: getattr(timing, f) for f in LoopTiming.__dataclass_fields__},
                                          "controller_rate": rate}, "timing")
    from boom_slope.sim.imu import ImuSpec, make_imus

    spec = imus if isinstance(imus, ImuSpec) else (
        imu_spec(machine, scenario) if imus is None else ImuSpec.from_mapping(dict(imus), "imus"))
    controller = controller or make_controller(machine, variant, timing, controller_file, sensors, spec)
    initial_u = settled_actuator(machine.plant, ol) if scenario.start == "settled" else None
    driver, device = make_driver(machine, initial_u), make_device(machine, initial_u)
    if variant in ("passive", "dampers"):
        device = MotorOff(device)
    experiment = None
    if variant == "excitation":  # the motor controller's input plays the multisine; keep what the nodes publish
        from boom_slope.sim.excitation import ExcitationParts

        if scenario.excitation is None:
            raise ParameterError("variant", f"the 'excitation' variant needs a scenario with an 'excitation:' "
                                 f"section; {scenario.name} has none")
        experiment = ExcitationParts(scenario.excitation, machine, timing.h)
        device, driver, estimator = experiment.wrap(device, driver, estimator)
    range_drivers = make_range_drivers(machine, sensors)
    units = make_imus(spec, ol.n_steps, timing.h, streams)
    loop = ClosedLoop(machine.plant, machine.actuator, machine.potentiometer, sensors, estimator, controller,
                      driver, device, timing, tolerance, error_control, range_drivers, units, contact)
    out = loop.run(ol, streams["potentiometer"], initial_u)
    parts = {"ranges": _name(range_drivers["left"]), "estimator": _name(estimator),
             "controller": _name(controller), "driver": _name(driver), "device": _name(device),
             "plant": type(machine.plant.model).__name__,
             "imus": ", ".join(f"{name} IMU" for name in units) or "none"}
    result = SimResult(
        scenario=scenario.name, variant=variant, preset=machine.name, seed=seed, h=timing.h,
        duration=ol.duration, series=out["series"], pings=out["pings"], integrator=out["integrator"],
        wall_time=out["wall_time"], cpu_time=out["cpu_time"], parts=parts,
        machine={"max_power": machine.actuator.max_power, "max_speed": machine.actuator.max_speed,
                 "stroke": list(machine.plant.actuator_range), "sensor_y": [float(y) for y in machine.plant.sensor_y], "actuator_unit": machine.plant.actuator_unit,
                 "sensor_rate": sensors["left"].rate, "dropout_probability": sensors["left"].dropout_probability,
                 "false_echo_probability": sensors["left"].false_echo_probability,
                 "rest_tip_height": _rest_tip_height(machine)},
        notes={k: float(v) for k, v in (ol.notes | out["delays"]).items()},
        frequency=ol.steps.get("frequency"),
    )
    return result if experiment is None else experiment.result(result)


def _rest_tip_height(machine: Machine) -> float:
    p = machine.plant
    pose = p.boom_pose(p.rest_state[0], p.rest_u, 0.0, (0.0, p.frame_height))
    return 0.5 * (pose.tip_left[1] + pose.tip_right[1])


def _name(part) -> str:
    return getattr(part, "name", None) if isinstance(getattr(part, "name", None), str) else type(part).__name__


def simulate(scenario: str | Path | Scenario, preset: str | Path | dict, variants=None, seed: int | None = None,
             duration: float | None = None, controller_file=None, error_control: bool = True) -> list[SimResult]:
    """Every variant of a scenario on a machine (the scenario's own list unless `variants` is given)."""
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if duration is not None or seed is not None:
        sc = sc.with_(duration=duration, seed=seed)
    machine = load_machine(preset)
    chosen = tuple(variants) if variants else sc.variants
    return [run_variant(sc, machine, v, controller_file=controller_file, error_control=error_control) for v in chosen]


__all__ = ["Machine", "control_plant", "dc_gain", "load_machine", "loop_timing", "machine_from_plant",
           "make_sensors", "open_loop", "run_variant", "simulate"]
