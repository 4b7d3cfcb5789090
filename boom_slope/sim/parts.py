"""The pluggable parts of the closed loop and the protocols they follow.

The in-process loop composes the same core objects the nodes use (DESIGN.md, "functional core"):

    estimator   update(side, range_m, stamp); estimate(t) -> .stamp, .valid, .roll_to_ground
                (boom_slope.estimation.RollEstimator)
    controller  step(t, estimate, actuator_position) -> command or (command, status); a command has
                .mode (0 position, 1 hold), .position, .velocity, .max_velocity
                (boom_slope.control SlopeController)
    driver      command(mode, position, velocity, max_velocity, t); feedback(counts, stamp);
                step(t) -> target position or None; .position   (boom_slope.drivers ActuatorCore)
    device      the motor controller: set_target(counts), set_feedback(counts), update(t) -> duty
                in -1..1                                      (boom_slope.drivers JrkDevice)

`boom_slope.sim.compose` builds them from the project's cores (the adapters below give them the
loop's protocol) and names them in every result (`parts`). `PassiveController` and `MotorOff` are
the suspension without its controller, as in the reference paper's comparisons; the
`IntegralSlopeController` is a simple stand-in for plants without a linear model to design for.
"""
from __future__ import annotations

import math

# the loop's command is the controller's own (one definition: boom_slope.core.types)
from boom_slope.core.types import COMMAND_HOLD, COMMAND_POSITION, ActuatorCommand


class PassiveController:
    """The suspension without its controller: the actuator is held where it is."""

    name = "passive"

    def step(self, t: float, estimate, actuator_position):
        position = actuator_position if actuator_position is not None else math.nan
        return ActuatorCommand(stamp=t, mode=COMMAND_HOLD, position=position, velocity=0.0, max_velocity=1.0)


class IntegralSlopeController:
    """Stand-in for boom_slope.control's SlopeController: the actuator's velocity is
    -gain · roll_to_ground / dc_gain (an integrator on the slope error), held on an invalid or stale
    estimate. `dc_gain` is θ/u of the plant at DC, so that the loop gain is `gain` [1/s]."""

    name = "stand-in integral controller"

    def __init__(self, gain: float, dc_gain: float, stroke: tuple[float, float], max_velocity: float,
                 rate: float = 50.0, timeout: float = 0.25):
        self.gain, self.dc_gain, self.stroke = gain, dc_gain, stroke
        self.max_velocity, self.period, self.timeout = max_velocity, 1.0 / rate, timeout
        self.target = None

    def step(self, t: float, estimate, actuator_position):
        if (estimate is None or not estimate.valid or t - estimate.stamp > self.timeout
                or actuator_position is None or not math.isfinite(actuator_position)):
            self.target = None
            return ActuatorCommand(stamp=t, mode=COMMAND_HOLD,
                                   position=actuator_position if actuator_position is not None else math.nan,
                                   velocity=0.0, max_velocity=self.max_velocity)
        if self.target is None:
            self.target = actuator_position
        velocity = -self.gain * estimate.roll_to_ground / self.dc_gain
        velocity = min(max(velocity, -self.max_velocity), self.max_velocity)
        self.target = min(max(self.target + velocity * self.period, self.stroke[0]), self.stroke[1])
        return ActuatorCommand(stamp=estimate.stamp, mode=COMMAND_POSITION, position=self.target,
                               velocity=velocity, max_velocity=self.max_velocity)


class DirectRanges:
    """Stand-in for the ultrasonic driver: the reported range as it is, stamped when it arrived."""

    name = "stand-in direct ranges"

    def receive(self, reported: float, frame: bytes, t: float) -> list[tuple[float, float]]:
        return [(reported, t)]


class UltrasonicDriverCore:
    """The ultrasonic driver's own core (boom_slope.drivers.ultrasonic.UltrasonicCore): the frame's
    bytes through its MaxSonar parser, REP 117 codes and speed-of-sound compensation."""

    name = "boom_slope.drivers UltrasonicCore"

    def __init__(self, core):
        self.core = core
        self.byte_time = core.config.byte_time
        self.min_range = core.config.min_range  # what the node puts in sensor_msgs/Range.min_range

    def receive(self, reported: float, frame: bytes, t: float) -> list[tuple[float, float]]:
        # `t` is when the frame has left the sensor: its first byte arrived a frame's time earlier
        return [(s.range, s.stamp) for s in self.core.feed(frame, t - len(frame) * self.byte_time)]


class ActuatorDriverCore:
    """The actuator driver's own core (boom_slope.drivers.actuator.ActuatorCore) behind the loop's
    driver protocol: its setpoint generation, limits, watchdog and calibration."""

    name = "boom_slope.drivers ActuatorCore"

    def __init__(self, core):
        self.core = core

    def command(self, mode: int, position: float, velocity: float, max_velocity: float, t: float):
        return self.core.command(mode, position, velocity, max_velocity, t)

    def feedback(self, counts: int, stamp: float) -> None:
        self.core.feedback(counts, stamp)

    def step(self, t: float):
        return self.core.step(t)

    @property
    def position(self):
        return self.core.position

    def target_counts(self, position: float) -> int:
        return self.core.config.calibration.target(position)


def jrk_coefficient(value: float) -> tuple[int, int]:
    """A Jrk PID coefficient as (multiplier 0..1023, exponent 0..18): value ≈ multiplier / 2**exponent."""
    if value <= 0.0:
        return (0, 0)
    exponent = min(18, max(0, math.floor(math.log2(1023.0 / value))))
    return (min(1023, round(value * 2 ** exponent)), exponent)


class JrkDeviceCore:
    """The Jrk G2 device core (boom_slope.drivers.jrk_device.JrkDevice): targets arrive as the host's bytes
    (JrkHost.set_target), its PID gives the duty cycle (-600..600 -> -1..1)."""

    name = "boom_slope.drivers JrkDevice"

    def __init__(self, device, host, duty_max: int):
        self.device, self.host, self.duty_max = device, host, float(duty_max)

    def set_target(self, counts: int) -> None:
        self.device.receive(self.host.set_target(counts), self.device.time)

    def set_feedback(self, counts: int) -> None:
        self.device.set_feedback(counts)

    @property
    def scaled_feedback(self) -> int:
        return self.device.scaled_feedback

    def update(self, t: float) -> float:
        return self.device.update(t) / self.duty_max


class MotorOff:
    """The passive machine: the motor controller reads its feedback but never drives the motor (the
    self-locking gear, or the cylinder's closed valves, hold the actuator where it is)."""

    def __init__(self, device):
        self.device = device
        self.name = f"{getattr(device, 'name', type(device).__name__)}, motor off"

    def set_target(self, counts: int) -> None:
        self.device.set_target(counts)

    def set_feedback(self, counts: int) -> None:
        self.device.set_feedback(counts)

    @property
    def scaled_feedback(self) -> int:
        return self.device.scaled_feedback

    def update(self, t: float) -> float:
        self.device.update(t)
        return 0.0


class RelativeController:
    """boom_slope.control's SlopeController works in the actuator's deviation from rest (its linear
    model is taken about u = 0); the loop's positions are absolute. This shifts both ways."""

    def __init__(self, controller, rest_u: float, name: str):
        self.controller = controller
        self.rest_u = rest_u
        self.name = name

    def step(self, t: float, estimate, actuator_position):
        position = None if actuator_position is None else actuator_position - self.rest_u
        out = self.controller.step(t, estimate, position)
        command = out[0] if isinstance(out, tuple) else out
        return ActuatorCommand(stamp=command.stamp, mode=command.mode,
                               position=command.position + self.rest_u, velocity=command.velocity,
                               max_velocity=command.max_velocity)
