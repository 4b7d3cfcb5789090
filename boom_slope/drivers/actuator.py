"""The actuator driver's core: ActuatorCommand semantics, calibration, limits, the watchdog and the
poll cycle of a Jrk G2-style motor controller. Pure: the node gives it commands, received bytes
and times, and sends the bytes it returns over whichever transport it has.

Semantics (msg_defs/msg/ActuatorCommand.msg):

* MODE_POSITION: move to `position`, never faster than `max_velocity`. The driver runs a
  setpoint that approaches the (velocity-extrapolated) command at no more than
  min(command max_velocity, the driver's own max_velocity), clipped to the stroke
  [position_min, position_max], and sends it to the device as a 12-bit target every cycle.
* MODE_HOLD: stop where you are: the target becomes the measured position at the moment of the
  change, and stays there.
* Watchdog: when no valid command arrived for `command_timeout`, the driver holds (as MODE_HOLD)
  and says so; the next valid command resumes from the held position.
* Before the first feedback the driver sends no target at all (the device stays stopped, in its
  "awaiting command" state): it never commands a position it has not measured from.

Calibration: two points (counts, position) of the scaled feedback, e.g. the potentiometer at the
two stroke ends; linear in between. Positions are rad (pulley angle, cable suspension) or m
(cylinder length), `position_unit`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from boom_slope.drivers.jrk import (
    BITS_PER_BYTE,
    COUNTS_MAX,
    JrkError,
    JrkHost,
    Var,
    error_names,
)
from boom_slope.drivers.transport import LINK_PARAMS
from boom_slope.params import ParamSpec

MODE_POSITION = 0  # ActuatorCommand.MODE_POSITION
MODE_HOLD = 1  # ActuatorCommand.MODE_HOLD


def _two_ints(value) -> str | None:
    if len(value) != 2 or not all(isinstance(v, int) and 0 <= v <= COUNTS_MAX for v in value):
        return f"needs two integer counts 0..{COUNTS_MAX}, got {value!r}"
    if value[0] == value[1]:
        return f"the two calibration counts must differ, got {value!r}"
    return None


def _two_floats(value) -> str | None:
    if len(value) != 2 or not all(isinstance(v, float) and math.isfinite(v) for v in value):
        return f"needs two finite positions, got {value!r}"
    if value[0] == value[1]:
        return f"the two calibration positions must differ, got {value!r}"
    return None


# Lab set-up values (Deprez et al. 2003: cable suspension, 12 V 70 W DC motor turning the pulley)
# are assumed until the machine presets set them: +-0.30 rad of pulley travel, 0.25 rad/s.
PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("backend", "serial", "where the motor controller is: a serial port or the simulator's "
              "ByteFrame topics", choices=("serial", "sim")),
    ParamSpec("device", "", "serial device path of the motor controller; empty: none configured"),
    ParamSpec("baudrate", 9600, "serial baud rate set in the Jrk (factory default 9600)", unit="baud",
              minimum=1200, maximum=1_500_000),
    ParamSpec("device_number", -1, "Pololu-protocol device number 0..127; -1: compact protocol",
              minimum=-1, maximum=127),
    ParamSpec("crc", False, "append the CRC-7 byte to every command (the Jrk's 'Enable CRC' setting)"),
    ParamSpec("rate", 25.0, "control and state rate (one target and one feedback read per cycle)",
              unit="Hz", minimum=1.0, maximum=200.0),
    ParamSpec("joint_name", "boom_tilt_actuator", "joint name in actuator/state"),
    ParamSpec("position_unit", "rad", "unit of the actuator coordinate", choices=("rad", "m")),
    ParamSpec("calibration_counts", [410, 3685], "scaled-feedback counts of the two calibration points",
              unit="counts", constraint=_two_ints),
    ParamSpec("calibration_positions", [-0.30, 0.30], "actuator positions at the two calibration points",
              unit="rad or m", constraint=_two_floats),
    ParamSpec("position_min", -0.30, "stroke limit, low end", unit="rad or m"),
    ParamSpec("position_max", 0.30, "stroke limit, high end", unit="rad or m"),
    ParamSpec("max_velocity", 0.25, "the driver's own speed limit", unit="rad/s or m/s", minimum=1e-6),
    ParamSpec("command_timeout", 0.5, "hold position when no valid command arrived for this long",
              unit="s", minimum=0.01, maximum=60.0),
    ParamSpec("feedforward_horizon", 0.1, "extrapolate a command with its velocity for at most this "
              "long (0: off)", unit="s", minimum=0.0, maximum=1.0),
    ParamSpec("velocity_filter_tau", 0.05, "time constant of the velocity estimate's low-pass filter",
              unit="s", minimum=0.0, maximum=5.0),
    ParamSpec("response_timeout", 0.1, "a read the device has not answered within this is lost",
              unit="s", minimum=0.005, maximum=5.0),
    ParamSpec("lost_after_timeouts", 5, "consecutive lost reads after which the device counts as gone "
              "(the port is reopened)", minimum=1, maximum=1000),
    ParamSpec("on_exit", "motor_off", "what the device is told when the driver stops: 'motor_off' (the "
              "Jrk decelerates and brakes) or 'hold' (target = present position)",
              choices=("motor_off", "hold")),
    ParamSpec("poll_rate", 200.0, "how often the serial port is read", unit="Hz", minimum=1.0,
              maximum=2000.0),
    *LINK_PARAMS,
)


@dataclass(frozen=True)
class Calibration:
    """Linear map between scaled-feedback counts and the actuator coordinate, through two points."""

    counts: tuple[int, int] = (410, 3685)
    positions: tuple[float, float] = (-0.30, 0.30)

    def __post_init__(self):
        reason = _two_ints(list(self.counts)) or _two_floats([float(p) for p in self.positions])
        if reason:
            raise ValueError(f"calibration {reason}")

    @property
    def per_count(self) -> float:
        return (self.positions[1] - self.positions[0]) / (self.counts[1] - self.counts[0])

    def position(self, counts: float) -> float:
        return self.positions[0] + (counts - self.counts[0]) * self.per_count

    def counts_for(self, position: float) -> float:
        return self.counts[0] + (position - self.positions[0]) / self.per_count

    def target(self, position: float) -> int:
        """The device target for `position`, rounded to whole counts and kept inside 0..4095."""
        return max(0, min(COUNTS_MAX, round(self.counts_for(position))))


@dataclass(frozen=True)
class ActuatorConfig:
    calibration: Calibration = Calibration()
    position_min: float = -0.30
    position_max: float = 0.30
    max_velocity: float = 0.25
    command_timeout: float = 0.5
    feedforward_horizon: float = 0.1
    velocity_filter_tau: float = 0.05

    def __post_init__(self):
        reason = check_limits(self)
        if reason:
            raise ValueError(reason)

    @classmethod
    def from_params(cls, values: dict[str, Any]) -> ActuatorConfig:
        return cls(
            calibration=Calibration(tuple(values["calibration_counts"]),
                                    tuple(float(p) for p in values["calibration_positions"])),
            position_min=values["position_min"], position_max=values["position_max"],
            max_velocity=values["max_velocity"], command_timeout=values["command_timeout"],
            feedforward_horizon=values["feedforward_horizon"],
            velocity_filter_tau=values["velocity_filter_tau"],
        )


def check_limits(config: ActuatorConfig) -> str | None:
    if not config.position_min < config.position_max:
        return f"position_min ({config.position_min}) must be below position_max ({config.position_max})"
    cal = config.calibration
    for name in ("position_min", "position_max"):
        counts = cal.counts_for(getattr(config, name))
        if not -0.5 <= counts <= COUNTS_MAX + 0.5:
            return (f"{name} {getattr(config, name)} maps to {counts:.0f} counts, outside the device's "
                    f"0..{COUNTS_MAX} (check the calibration)")
    return None


def validate(values: dict[str, Any]) -> str | None:
    """Cross-parameter checks of the node's parameters (the reason to refuse, or None)."""
    try:
        ActuatorConfig.from_params(values)
    except ValueError as exc:
        return str(exc)
    if values["reconnect_min_delay"] > values["reconnect_max_delay"]:
        return "reconnect_min_delay must not exceed reconnect_max_delay"
    return None


def check_command(mode: int, position: float, velocity: float, max_velocity: float) -> str | None:
    """Why an ActuatorCommand is refused, or None."""
    if mode == MODE_HOLD:
        return None
    if mode != MODE_POSITION:
        return f"unknown mode {mode} (MODE_POSITION=0, MODE_HOLD=1)"
    if not math.isfinite(position):
        return f"position is {position!r}"
    if not math.isfinite(velocity):
        return f"velocity is {velocity!r}"
    if not (math.isfinite(max_velocity) and max_velocity > 0):
        return f"max_velocity must be > 0, got {max_velocity!r}"
    return None


@dataclass
class ActuatorState:
    stamp: float  # s, when the device sampled the feedback
    position: float
    velocity: float
    feedback_counts: int
    target_counts: int | None  # the target the device reported holding
    error_flags: int  # error flags halting, as last read


@dataclass
class CommandStats:
    accepted: int = 0
    rejected: int = 0
    last_rejection: str = ""
    watchdog_trips: int = 0


class ActuatorCore:
    """Setpoint generation, watchdog and state estimation, independent of the device protocol."""

    def __init__(self, config: ActuatorConfig | None = None):
        self.config = config or ActuatorConfig()
        self.stats = CommandStats()
        self.mode = MODE_HOLD
        self.holding_by_watchdog = False
        self.position: float | None = None  # last measured
        self.velocity = 0.0
        self.position_stamp: float | None = None
        self.setpoint: float | None = None  # last target position sent
        self.saturated_position = False
        self.saturated_velocity = False
        self._cmd = (0.0, 0.0, 0.0)  # position, velocity, max_velocity
        self._cmd_t: float | None = None
        self._hold_at: float | None = None
        self._last_step: float | None = None

    # -- inputs -----------------------------------------------------------------------------
    def command(self, mode: int, position: float, velocity: float, max_velocity: float,
                t: float) -> str | None:
        """Take an ActuatorCommand received at `t`; returns the reason when it is refused."""
        reason = check_command(mode, position, velocity, max_velocity)
        if reason is not None:
            self.stats.rejected += 1
            self.stats.last_rejection = reason
            return reason
        self.stats.accepted += 1
        self._cmd_t = t
        self.holding_by_watchdog = False
        if mode == MODE_HOLD:
            self._enter_hold()
        else:
            if self.mode != MODE_POSITION:
                # Start from where the device is being held (no jump), else from where it is, and
                # count the speed limit from now, not from the last cycle.
                self.setpoint = self._hold_at if self._hold_at is not None else self.position
                if self._last_step is not None:
                    self._last_step = max(self._last_step, t)
            self.mode = MODE_POSITION
            self._cmd = (position, velocity, max_velocity)
        return None

    def hold(self) -> None:
        """Stop where you are (deactivation, device errors, an operator's stop)."""
        self._enter_hold()

    def _enter_hold(self) -> None:
        if self.mode != MODE_HOLD or self._hold_at is None:
            self._hold_at = self.position
        self.mode = MODE_HOLD

    def feedback(self, counts: int, stamp: float) -> None:
        """A scaled-feedback sample taken at `stamp`."""
        position = self.config.calibration.position(counts)
        if self.position is not None and self.position_stamp is not None and stamp > self.position_stamp:
            dt = stamp - self.position_stamp
            raw = (position - self.position) / dt
            tau = self.config.velocity_filter_tau
            self.velocity += (raw - self.velocity) * (dt / (tau + dt))
        elif self.position is None:
            self.velocity = 0.0
        self.position, self.position_stamp = position, stamp
        if self.mode == MODE_HOLD and self._hold_at is None:
            self._hold_at = position

    def forget_measurement(self) -> None:
        """The device was lost: what we measured is no longer true; hold once it is back."""
        self.position = self.position_stamp = None
        self.velocity = 0.0
        self.setpoint = None
        self._hold_at = None
        self.mode = MODE_HOLD
        self._last_step = None

    # -- output -----------------------------------------------------------------------------
    def step(self, t: float) -> float | None:
        """The target position for the device at `t`, or None when there is nothing safe to send."""
        cfg = self.config
        dt = 0.0 if self._last_step is None else max(0.0, t - self._last_step)
        self._last_step = t
        if self.position is None:
            return None
        if self.mode == MODE_POSITION and (self._cmd_t is None or t - self._cmd_t > cfg.command_timeout):
            self._enter_hold()
            self.holding_by_watchdog = True
            self.stats.watchdog_trips += 1
        if self.mode == MODE_HOLD:
            if self._hold_at is None:
                self._hold_at = self.position
            self.setpoint = min(cfg.position_max, max(cfg.position_min, self._hold_at))
            self.saturated_position = self.saturated_velocity = False
            return self.setpoint
        position, velocity, max_velocity = self._cmd
        ahead = min(max(t - self._cmd_t, 0.0), cfg.feedforward_horizon)
        reference = position + velocity * ahead
        clipped = min(cfg.position_max, max(cfg.position_min, reference))
        self.saturated_position = clipped != reference
        if self.setpoint is None:
            self.setpoint = self.position
        limit = min(max_velocity, cfg.max_velocity) * dt
        move = clipped - self.setpoint
        self.saturated_velocity = abs(move) > limit
        self.setpoint += max(-limit, min(limit, move))
        self.setpoint = min(cfg.position_max, max(cfg.position_min, self.setpoint))
        return self.setpoint

    @property
    def command_age(self) -> float | None:
        return None if self._cmd_t is None or self._last_step is None else self._last_step - self._cmd_t


@dataclass
class PollStats:
    cycles: int = 0
    skipped: int = 0  # cycles with the previous reads still outstanding
    states: int = 0


@dataclass
class ActuatorDriverCore:
    """ActuatorCore + a JrkHost: one cycle = set the target, read feedback and error flags.

    `cycle(t)` returns the bytes to send; `receive(data, t)` returns an ActuatorState for each
    feedback read answered. `byte_time` (s per byte on the line; 0 in simulation) dates a sample:
    the device takes it when the read command has arrived."""

    config: ActuatorConfig = field(default_factory=ActuatorConfig)
    host: JrkHost = field(default_factory=JrkHost)
    byte_time: float = 0.0
    slow_every: int = 25  # cycles between reads of supply voltage, current and errors occurred
    core: ActuatorCore = field(init=False)
    stats: PollStats = field(default_factory=PollStats)
    error_flags_halting: int | None = None
    error_flags_occurred: int = 0  # accumulated since start
    vin_mv: int | None = None
    current_ma: int | None = None
    device_target: int | None = None
    last_state: ActuatorState | None = None

    def __post_init__(self):
        self.core = ActuatorCore(self.config)

    def reconfigure(self, config: ActuatorConfig) -> None:
        self.config = config
        self.core.config = config

    def cycle(self, t: float) -> bytes:
        self.host.expire(t)
        self.stats.cycles += 1
        out = bytearray()
        target = self.core.step(t)
        if target is not None and not self.feedback_disconnected:
            out += self.host.set_target(self.config.calibration.target(target))
        if not self.host.ready(t):
            self.stats.skipped += 1
            return bytes(out)
        framing = self.host.framing

        def arrival(data_bytes: int) -> float:  # when the device has the whole read command
            return t + (len(out) + framing.packet_length(data_bytes)) * self.byte_time

        out += self.host.read_variables(Var.TARGET, 12, arrival(2))  # target .. duty cycle
        out += self.host.read_errors_halting(arrival(0))
        if self.stats.cycles % self.slow_every == 1:
            out += self.host.read_variables(Var.VIN_VOLTAGE, 4, arrival(2))
            out += self.host.read_errors_occurred(arrival(0))
        return bytes(out)

    @property
    def feedback_disconnected(self) -> bool:
        flags = self.error_flags_halting or 0
        return bool(flags & (1 << JrkError.FEEDBACK_DISCONNECT))

    def receive(self, data: bytes, t: float) -> list[ActuatorState]:
        states = []
        for response in self.host.feed(data, t):
            values = response.values
            if response.request.name == "errors_halting":
                self.error_flags_halting = values["error_flags_halting"]
                self.error_flags_occurred |= values["error_flags_halting"]
            elif response.request.name == "errors_occurred":
                self.error_flags_occurred |= values["error_flags_occurred"]
            elif "vin_voltage" in values:
                self.vin_mv, self.current_ma = values["vin_voltage"], values["current"]
            if "scaled_feedback" in values:
                self.device_target = values.get("target")
                # On a serial line the device sampled when the read arrived; in simulation the
                # answer's own stamp is the device's time.
                stamp = t if self.byte_time == 0.0 else response.request.sent_at
                if self.feedback_disconnected:
                    continue  # the counts mean nothing: publish nothing made-up
                self.core.feedback(values["scaled_feedback"], stamp)
                state = ActuatorState(stamp, self.core.position, self.core.velocity,
                                      values["scaled_feedback"], self.device_target,
                                      self.error_flags_halting or 0)
                self.last_state = state
                self.stats.states += 1
                states.append(state)
        return states

    def stop_bytes(self, how: str) -> bytes:
        """What to send when the driver stops: 'motor_off', or 'hold' at the last measured position."""
        if how == "hold" and self.core.position is not None:
            return self.host.set_target(self.config.calibration.target(self.core.position))
        return self.host.motor_off()

    def device_lost(self) -> None:
        self.host.reset()
        self.core.forget_measurement()
        self.error_flags_halting = None

    def errors(self) -> list[str]:
        return error_names(self.error_flags_halting or 0)


def byte_time(baudrate: int) -> float:
    """Seconds one byte takes on an 8N1 line."""
    return BITS_PER_BYTE / baudrate
