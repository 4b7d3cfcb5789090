"""Compose a simulation from a machine preset and a scenario: the plant (boom_slope.models), the
actuator physics and potentiometer, the two sensors, the estimator, the controller, the actuator
driver and the motor controller, and the open-loop signals; run it; return a `SimResult`.

The parts are the project's own cores, as the nodes run them: the ultrasonic driver's
`UltrasonicCore`, `boom_slope.estimation.RollEstimator`, the controller a run is given (the
simulator designs none: `boom_slope.tuning` composes boom_slope.control's SlopeController with the
default design for the machine, or a `boom-slope design` file, and runs it here), the actuator driver's
`ActuatorCore` and the Jrk G2 `JrkDevice` (its PID tuned for the actuator), each configured from
the node's parameter defaults and the preset's section for that node. Each result names its parts.
"""
from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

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
from boom_slope.sim.scenario import Scenario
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


def inner_sensors(machine: Machine) -> tuple[tuple[str, float], ...]:
    """The height sensors between the left and the right one, (id, y) left to right: the preset's
    `sensors.inner` (the estimator's parameter of the same name; empty: two sensors)."""
    from boom_slope.estimation.roll import parse_inner_sensors

    text = ((machine.shared or {}).get("sensors") or {}).get("inner", "")
    try:
        inner = parse_inner_sensors(str(text))
    except ValueError as exc:
        raise ParameterError("sensors.inner", str(exc).removeprefix("sensors.inner: ")) from None
    ys = [machine.plant.sensor_y[0], *(y for _, y in inner), machine.plant.sensor_y[1]]
    if any(not a > b for a, b in itertools.pairwise(ys)):
        raise ParameterError("sensors.inner", f"the height sensors must lie left to right between left_y and "
                             f"right_y (y decreasing), got y = {ys}")
    ids = ["left", "right", *(i for i, _ in inner)]
    if len(set(ids)) != len(ids) or len(ids) > 6:
        raise ParameterError("sensors.inner", f"2 to 6 height sensors with unique ids, got {ids}")
    return inner


def preset_inner_sensor_ids(preset: str | Path) -> list[str]:
    """The ids of a preset's height sensors between the left and the right one, left to right (each
    runs its own ultrasonic driver in the graph: boom_slope.graph)."""
    return [sensor_id for sensor_id, _ in inner_sensors(load_machine(preset))]


def measured_roll_range(sensor_y, rest_height: float, min_range: float, max_range: float) -> float | None:
    """The largest roll to ground (rad, either way) at which at least two of the height sensors at
    `sensor_y` still answer a range, on flat ground with the boom at rest: what the estimator's ground
    line needs (a too-close sensor is a bound on it: roll.RollEstimator). The boom rolls by r (REP 103,
    left up) about the point of its sensors' faces above y = 0, `rest_height` up; each beam points along
    the boom's -z, so the sensor at y reads (rest_height + y sin r) / cos r, in range within
    [min_range, max_range]. The line holds until the second-last sensor leaves: with two sensors the
    lower reaching its minimum range (or the higher its maximum). None when two sensors never leave
    (not limited); 0 when fewer than two answer at rest."""
    if not min_range <= rest_height <= max_range or len(sensor_y) < 2:
        return 0.0
    limit = math.inf
    for direction in (1.0, -1.0):
        exits = sorted(_beam_exit(direction * y, rest_height, min_range, max_range) for y in sensor_y)
        limit = min(limit, exits[-2])
    return None if math.isinf(limit) else limit


def _beam_exit(lever: float, height: float, min_range: float, max_range: float) -> float:
    """The smallest roll r in (0, pi/2) at which (height + lever sin r) / cos r leaves [min_range,
    max_range] (inf: never). It meets m where lever sin r - m cos r = -height, i.e.
    hypot(lever, m) sin(r - atan2(m, lever)) = -height."""
    first = math.inf
    for m in (min_range, max_range):
        radius = math.hypot(lever, m)
        if height > radius:
            continue
        phase, angle = math.atan2(m, lever), math.asin(-height / radius)
        for root in (phase + angle, phase + math.pi - angle):
            root = math.remainder(root, 2.0 * math.pi)
            if 0.0 < root < 0.5 * math.pi:
                first = min(first, root)
    return first


def sensors_roll_range(machine: Machine, sensor: UltrasonicSensor) -> float | None:
    """`measured_roll_range` of this machine's height sensors (the outer two and those between) with
    `sensor`'s ranges."""
    ys = [machine.plant.sensor_y[0], *(y for _, y in inner_sensors(machine)), machine.plant.sensor_y[1]]
    return measured_roll_range(ys, machine.plant.sensor_rest_height, sensor.min_range, sensor.max_range)


def evenly_spaced_inner(machine: Machine, count: int) -> str:
    """`sensors.inner` for `count` height sensors in all (2 to 6), evenly spaced between the left and
    the right one: ids `inner1`.. left to right ('' for two)."""
    if not 2 <= int(count) <= 6:
        raise ParameterError("sensors", f"2 to 6 height sensors, got {count!r}")
    y_left, y_right = machine.plant.sensor_y
    k = int(count) - 1
    return " ".join(f"inner{i}:{y_left + i * (y_right - y_left) / k:.6g}" for i in range(1, k))


def with_inner_sensors(machine: Machine, inner: str | int) -> Machine:
    """The machine with other height sensors between the left and the right one: `inner` a
    `sensors.inner` string ('id:y ...') or the number of sensors in all (evenly spaced). The preset's
    own file is untouched; the simulator, its range drivers and its estimator take the override."""
    text = evenly_spaced_inner(machine, inner) if isinstance(inner, int) else str(inner)
    shared = {k: (dict(v) if isinstance(v, dict) else v) for k, v in (machine.shared or {}).items()}
    shared.setdefault("sensors", {})["inner"] = text
    out = dataclasses.replace(machine, shared=shared, designs={})
    inner_sensors(out)  # refuse a bad one here, naming it
    return out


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
        from boom_slope.topics import absolute

        names = {s.name for s in specs}
        for key, value in node_parameters(machine.source, absolute(node)).items():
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
    # the frame IMU's mounting of the machine's own geometry (its lever arm about the frame's roll axis)
    if "machine.frame_height" not in given:
        values["machine.frame_height"] = float(machine.plant.frame_height)
    if "imu.frame_mount" not in given:
        values["imu.frame_mount"] = [float(v) for v in imu_spec(machine).frame_mount]
    # the machine's own height sensors (its preset's, or an override: with_inner_sensors)
    values["sensors.inner"] = " ".join(f"{i}:{y!r}" for i, y in inner_sensors(machine))
    return values


def make_estimator(machine: Machine, sensors: dict[str, UltrasonicSensor] | None = None):
    from boom_slope.estimation.roll import RollEstimator, RollEstimatorConfig

    estimator = RollEstimator(RollEstimatorConfig.from_params(estimator_values(machine)))
    estimator.name = "boom_slope.estimation RollEstimator"  # type: ignore[attr-defined]  # what `parts` reports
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
        range_driver_values(machine, sensors[side], side)))) for side in sensors}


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
    overrides = scenario.sensor_overrides
    values.update({k: v for k, v in overrides.items() if not isinstance(v, dict)})
    sensor = UltrasonicSensor.from_mapping(values, f"{scenario.name}: sensor")
    # every height sensor the same device (their errors are drawn per sensor: signals), but for a
    # sensor the scenario gives its own values (`sensor: {<id>: {...}}`)
    ids = geometry(machine).sensor_ids
    own = {k: v for k, v in overrides.items() if isinstance(v, dict)}
    unknown = sorted(set(own) - set(ids))
    if unknown:
        raise ParameterError(f"sensor.{unknown[0]}", f"{machine.name} has no height sensor {unknown[0]!r} "
                             f"(its sensors: {', '.join(ids)})")
    return {side: UltrasonicSensor.from_mapping(values | own[side], f"{scenario.name}: sensor.{side}")
            if side in own else sensor for side in ids}


def geometry(machine: Machine) -> sig.Geometry:
    p = machine.plant
    return sig.Geometry(p.sensor_y, p.tip_y, p.frame_height, p.sensor_rest_height, inner_sensors(machine))


def streams_for(machine: Machine, seed: int) -> dict:
    """The run's random streams (signals.random_streams), the machine's inner sensors' included."""
    return sig.random_streams(seed, tuple(i for i, _ in inner_sensors(machine)))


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


def stand_in_controller(machine: Machine, variant: str, timing: LoopTiming):
    """The controller the simulator composes by itself for a variant: none for the passive ones, the
    integral stand-in for a machine without a linear model; None where a run needs a designed one
    (the `controller` variant of a machine with a linear model: boom_slope.tuning designs it)."""
    if variant in ("passive", "dampers", "excitation"):  # excitation: the controller off, see sim.excitation
        return PassiveController()
    if machine.linear is not None:
        return None
    w_n = natural_frequency(machine)
    return IntegralSlopeController(gain=0.04 * w_n, dc_gain=dc_gain(machine), stroke=machine.plant.actuator_range,
                                   max_velocity=machine.actuator.max_speed, rate=timing.controller_rate)


def run_variant(scenario: Scenario, machine: Machine, variant: str = "controller", seed: int | None = None,
                timing: LoopTiming | None = None, tolerance: Tolerance | None = None, error_control: bool = True,
                controller=None, estimator=None, imus=None, contact: TipContact | None = TIP_CONTACT,
                controller_for=None) -> SimResult:
    """One run. `controller` / `estimator` objects replace the composed ones (plug-in parts); without a
    controller, `stand_in_controller`'s, or where the variant needs a designed one `controller_for(machine,
    sensors, timing)` (the simulator designs none: `boom_slope.tuning.run_variant` plugs its default
    design in here); `imus` (an ImuSpec, or a mapping of its fields) replaces the preset's and
    scenario's IMUs; `contact` a sim.physics.TipContact, or None for tips that pass through the soil
    (comparisons)."""
    seed = scenario.seed if seed is None else int(seed)
    timing = timing or loop_timing(machine, scenario)
    machine.reset()
    if variant == "dampers":
        if machine.shared is None:
            raise ParameterError("variant", "the 'dampers' variant needs a machine from a preset")
        coefficient = scenario.dampers or damper_coefficient_for(machine, scenario.dampers_damping_ratio)
        machine = load_machine(machine.shared | {"name": machine.name, "source": machine.source}, dampers=coefficient)
    sensors = make_sensors(machine, scenario)
    streams = streams_for(machine, seed)
    ol = open_loop(scenario, machine, sensors, timing.h, streams)
    estimator = estimator or make_estimator(machine, sensors)
    if controller is None:
        controller = stand_in_controller(machine, variant, timing)
    if controller is None:
        if controller_for is None:
            raise ParameterError("controller", f"the '{variant}' variant of {machine.name} needs a designed "
                                 "controller: give one (controller=...), or run boom_slope.tuning.run_variant")
        controller = controller_for(machine, sensors, timing)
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
    from boom_slope.sim.imu import ImuSpec, make_imus

    spec = imus if isinstance(imus, ImuSpec) else (
        imu_spec(machine, scenario) if imus is None else ImuSpec.from_mapping(dict(imus), "imus"))
    units = make_imus(spec, ol.n_steps, timing.h, streams)
    loop = ClosedLoop(machine.plant, machine.actuator, machine.potentiometer, sensors, estimator, controller,
                      driver, device, timing, tolerance, error_control, range_drivers, units, contact)
    out = loop.run(ol, streams["potentiometer"], initial_u)
    parts = {"ranges": _name(range_drivers["left"]), "estimator": _name(estimator),
             "controller": _name(controller), "driver": _name(driver), "device": _name(device),
             "plant": type(machine.plant.model).__name__,
             "imus": (", ".join(f"{name} IMU" for name in units) or "none")
             + (" (not delivered: the estimator takes no raw IMU samples, no update_inertial)"
                if units and not hasattr(estimator, "update_inertial") else "")}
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


__all__ = ["Machine", "dc_gain", "evenly_spaced_inner", "inner_sensors", "load_machine", "loop_timing",
           "machine_from_plant", "make_sensors", "open_loop", "run_variant", "stand_in_controller", "streams_for",
           "with_inner_sensors"]
