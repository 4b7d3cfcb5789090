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
* Watchdog (`watchdog`): when no valid command arrived for `command_timeout`, the driver either
  stops the motor ('stop', the default: the boom then rests on its passive suspension, which is
  what the machine does without the active system) or holds the measured position ('hold', motor
  energised); the next valid command resumes from the measured (or held) position.
* Start-up (`startup`): 'stop' (the default) sends no target before the first valid command, so
  the device stays in its "awaiting command" state and the motor is not energised by the driver
  alone; 'hold' holds the first measured position. Either way the driver never commands a
  position it has not measured from.
* The speed limit holds at the actuator: whenever the motor is not following (the device halts it:
  no power, a motor driver fault, ...; or the setpoint is further from the measured position than
  `tracking_window_time` x the speed limit), the setpoint restarts from the measured position, so
  it never runs ahead and the motor never catches up faster than commanded. A motor that keeps
  not following for `stall_timeout` while the device reports nothing is a stall: the motor is
  stopped and stays stopped until the driver is activated again (or `clear_stall`).

Calibration: two points (counts, position) of the scaled feedback, e.g. the potentiometer at the
two stroke ends; linear in between. Positions are rad (pulley angle, cable suspension) or m
(cylinder length), `position_unit`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from boom_slope.core.types import COMMAND_HOLD, COMMAND_POSITION
from boom_slope.drivers.jrk import (
    BITS_PER_BYTE,
    COUNTS_MAX,
    OPTIONS1_SERIAL_ENABLE_CRC,
    OPTIONS2_FEEDBACK_INVERT,
    SERIAL_TIMEOUT_UNIT,
    JrkError,
    Setting,
    Var,
    error_names,
    scale_feedback,
)
from boom_slope.drivers.jrk_host import JrkHost
from boom_slope.drivers.transport import LINK_PARAMS
from boom_slope.params import ParamSpec

MODE_POSITION = COMMAND_POSITION  # ActuatorCommand.MODE_POSITION
MODE_HOLD = COMMAND_HOLD  # ActuatorCommand.MODE_HOLD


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
    # On by default: with the Jrk's "Enable CRC" set it ignores a command whose CRC-7 is wrong, so a
    # flipped bit on the line can never become a wrong target (its answers carry no CRC: checked here).
    ParamSpec("crc", True, "append the CRC-7 byte to every command; must match the Jrk's 'Enable CRC' setting "
              "(on in the simulator and the emulator)"),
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
    ParamSpec("watchdog", "stop", "what the driver does when no valid command arrived for command_timeout: "
              "'stop' (Stop motor: the passive suspension carries the boom, the safe state) or 'hold' (hold "
              "the measured position, motor energised)", choices=("stop", "hold")),
    ParamSpec("startup", "stop", "before the first valid command: 'stop' (send no target, the motor stays "
              "off) or 'hold' (hold the first measured position, motor energised)", choices=("stop", "hold")),
    # A healthy Jrk position loop lags the ramp by well under 0.1 s (servo_model: tens of rad/s); 0.2 s
    # of the speed limit is far outside that and still small (0.05 rad at 0.25 rad/s).
    ParamSpec("tracking_window_time", 0.2, "the setpoint restarts from the measured position when it is "
              "further ahead than the speed limit times this (the motor is not following)", unit="s",
              minimum=0.01, maximum=10.0),
    ParamSpec("stall_timeout", 1.0, "not following for this long with no device error: a stall; the motor is "
              "stopped until the driver is activated again", unit="s", minimum=0.05, maximum=60.0),
    ParamSpec("bad_answers_fault", 3, "consecutive lost or refused answers that make an ERROR and stop the "
              "motor", minimum=1, maximum=100),
    # 0.3 s: an ERROR well within the 0.5 s the issue asks for, yet 7 cycles at 25 Hz and three
    # response timeouts (0.1 s) long, so one late answer on a loaded line is not a fault.
    ParamSpec("device_timeout", 0.3, "no good answer from the device for this long: ERROR and Stop motor",
              unit="s", minimum=0.02, maximum=10.0),
    ParamSpec("feedback_check_tolerance", 0, "how far the device's scaled feedback may be from the one its "
              "raw feedback and feedback min/max settings give (0: exact, as the Jrk computes it)",
              unit="counts", minimum=0, maximum=100),
    ParamSpec("require_serial_timeout", True, "refuse to drive the motor unless the device's own serial "
              "timeout (EEPROM, read back at connect) is on and at most serial_timeout_max, with its error "
              "enabled, so that a killed driver stops the motor; false: drive it anyway, with a loud "
              "warning (serial backend only: the simulator has no driver process of its own to lose)"),
    ParamSpec("serial_timeout_max", 0.5, "longest serial timeout the driver accepts in the device", unit="s",
              minimum=0.01, maximum=655.35),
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
    watchdog: str = "stop"  # "stop" | "hold"
    startup: str = "stop"  # "stop" | "hold"
    tracking_window_time: float = 0.2
    stall_timeout: float = 1.0

    def __post_init__(self):
        reason = check_limits(self)
        if reason:
            raise ValueError(reason)

    @classmethod
    def from_params(cls, values: dict[str, Any]) -> ActuatorConfig:
        return cls(
            # a parameter's lists, of any length: Calibration refuses one that is not two points
            calibration=Calibration(tuple(values["calibration_counts"]),
                                    tuple(float(p) for p in values["calibration_positions"])),  # type: ignore[arg-type]
            position_min=values["position_min"], position_max=values["position_max"],
            max_velocity=values["max_velocity"], command_timeout=values["command_timeout"],
            feedforward_horizon=values["feedforward_horizon"],
            velocity_filter_tau=values["velocity_filter_tau"],
            watchdog=values["watchdog"], startup=values["startup"],
            tracking_window_time=values["tracking_window_time"], stall_timeout=values["stall_timeout"],
        )


def check_limits(config: ActuatorConfig) -> str | None:
    for name in ("watchdog", "startup"):
        if getattr(config, name) not in ("stop", "hold"):
            return f"{name} must be 'stop' or 'hold', got {getattr(config, name)!r}"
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
    ramp_restarts: int = 0  # the setpoint restarted from the measured position (motor not following)
    stalls: int = 0


class ActuatorCore:
    """Setpoint generation, watchdog and state estimation, independent of the device protocol.

    `step(t)` gives the target position, or None when nothing may be sent: no measurement yet, or
    the motor is stopped (`stopped`, with `stop_reason`: 'startup', 'watchdog', 'stall', 'fault');
    `stop_requested` is set once on every change into the stopped state, for the driver to send
    Stop motor."""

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
        self.device_halted = False  # the device reports an error that stops the motor
        self.stopped = self.config.startup == "stop"
        self.stop_reason = "startup" if self.stopped else ""
        self.stop_requested = False
        self.not_following = False  # the last step restarted the ramp from the measured position
        self._cmd = (0.0, 0.0, 0.0)  # position, velocity, max_velocity
        self._cmd_t: float | None = None
        self._hold_at: float | None = None
        self._last_step: float | None = None
        self._lag_since: float | None = None  # start of the present spell of not following
        self._lag_from: float | None = None  # measured position at its start
        self._last_restart = -math.inf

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
        if self.stopped and self.stop_reason in ("startup", "watchdog", "fault"):
            self.stopped, self.stop_reason = False, ""  # a command resumes (a stall stays stopped)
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

    def stop(self, reason: str) -> None:
        """Stop the motor (Stop motor, not a held target): 'watchdog', 'stall', 'fault', ..."""
        if not self.stopped or self.stop_reason != reason:
            self.stop_requested = True
        self.stopped, self.stop_reason = True, reason
        self.mode = MODE_HOLD
        self._hold_at = None
        self.setpoint = None
        self._lag_since = self._lag_from = None

    def clear_stall(self) -> None:
        """An operator's (re-activation's) acknowledgement of a stall: the next command may move."""
        if self.stop_reason == "stall":
            self.stop_reason = "startup"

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
        self._lag_since = self._lag_from = None

    # -- output -----------------------------------------------------------------------------
    def step(self, t: float) -> float | None:
        """The target position for the device at `t`, or None when there is nothing safe to send."""
        cfg = self.config
        dt = 0.0 if self._last_step is None else max(0.0, t - self._last_step)
        self._last_step = t
        self.not_following = False
        if self.mode == MODE_POSITION and (self._cmd_t is None or t - self._cmd_t > cfg.command_timeout):
            self.holding_by_watchdog = True
            self.stats.watchdog_trips += 1
            if cfg.watchdog == "stop":
                self.stop("watchdog")
            else:
                self._enter_hold()
        if self.position is None or self.stopped:
            self.saturated_position = self.saturated_velocity = False
            return None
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
        speed = min(max_velocity, cfg.max_velocity)
        if self.setpoint is None:
            self.setpoint = self.position
        else:
            window = speed * cfg.tracking_window_time
            if self._lag_since is not None and (abs(self.position - self._lag_from) > 0.5 * window
                                                or t - self._last_restart > 2.0 * cfg.tracking_window_time):
                self._lag_since = self._lag_from = None  # it moved, or has followed since: no stall
            if self.device_halted or abs(self.setpoint - self.position) > window:
                self._not_following(t)  # the speed limit holds at the actuator, not at the setpoint
                if self.stopped:
                    return None
        limit = speed * dt
        move = clipped - self.setpoint
        self.saturated_velocity = abs(move) > limit
        self.setpoint += max(-limit, min(limit, move))
        self.setpoint = min(cfg.position_max, max(cfg.position_min, self.setpoint))
        return self.setpoint

    def _not_following(self, t: float) -> None:
        self.setpoint = self.position
        self.not_following = True
        self._last_restart = t
        self.stats.ramp_restarts += 1
        if self.device_halted:  # the device says why: not a stall
            self._lag_since = self._lag_from = None
            return
        if self._lag_since is None:
            self._lag_since, self._lag_from = t, self.position
        elif t - self._lag_since >= self.config.stall_timeout:
            self.stats.stalls += 1
            self.stop("stall")

    @property
    def command_age(self) -> float | None:
        return None if self._cmd_t is None or self._last_step is None else self._last_step - self._cmd_t


@dataclass
class PollStats:
    cycles: int = 0
    skipped: int = 0  # cycles with the previous reads still outstanding
    states: int = 0
    check_failures: int = 0  # answers that failed the driver's own checks (counted and dropped)
    faults: int = 0  # times bad answers or silence made an ERROR and stopped the motor
    stops_sent: int = 0


@dataclass(frozen=True)
class DeviceSettings:
    """What the driver reads back from the device's EEPROM when it connects."""

    crc: bool
    feedback_invert: bool
    feedback_error_minimum: int
    feedback_error_maximum: int
    feedback_minimum: int
    feedback_maximum: int
    serial_timeout: float  # s; 0: off
    serial_timeout_stops: bool  # its error is enabled: the device stops the motor on it

    # (offset, length) of the EEPROM reads that give these settings
    READS = ((Setting.OPTIONS_BYTE1, 2), (Setting.FEEDBACK_ERROR_MINIMUM, 8), (Setting.SERIAL_TIMEOUT, 8))

    @classmethod
    def from_blocks(cls, blocks: dict[int, bytes]) -> DeviceSettings:
        def u16(offset: int) -> int:
            for start, data in blocks.items():
                if start <= offset and offset + 2 <= start + len(data):
                    return data[offset - start] | data[offset - start + 1] << 8
            raise KeyError(offset)

        options = blocks[Setting.OPTIONS_BYTE1]
        return cls(
            crc=bool(options[0] >> OPTIONS1_SERIAL_ENABLE_CRC & 1),
            feedback_invert=bool(options[1] >> OPTIONS2_FEEDBACK_INVERT & 1),
            feedback_error_minimum=u16(Setting.FEEDBACK_ERROR_MINIMUM),
            feedback_error_maximum=u16(Setting.FEEDBACK_ERROR_MAXIMUM),
            feedback_minimum=u16(Setting.FEEDBACK_MINIMUM), feedback_maximum=u16(Setting.FEEDBACK_MAXIMUM),
            serial_timeout=u16(Setting.SERIAL_TIMEOUT) * SERIAL_TIMEOUT_UNIT,
            serial_timeout_stops=bool(u16(Setting.ERROR_ENABLE) >> JrkError.SERIAL_TIMEOUT & 1),
        )

    def implausible(self) -> str | None:
        """Why these cannot be a Jrk's settings (a misaligned or garbled answer), or None."""
        for name in ("feedback_error_minimum", "feedback_error_maximum", "feedback_minimum", "feedback_maximum"):
            if getattr(self, name) > COUNTS_MAX:
                return f"EEPROM {name} {getattr(self, name)} > {COUNTS_MAX}"
        return None

    def serial_timeout_problem(self, longest: float) -> str | None:
        """Why a killed driver would leave this device running, or None."""
        if self.serial_timeout <= 0.0:
            return ("the device's serial timeout is off (0): a killed driver would leave the motor running; "
                    "set it with Pololu's Jrk G2 Configuration Utility (Input tab, serial timeout)")
        if self.serial_timeout > longest + 1e-9:
            return (f"the device's serial timeout is {self.serial_timeout:.2f} s, longer than serial_timeout_max "
                    f"{longest:.2f} s")
        if not self.serial_timeout_stops:
            return "the device's serial timeout error is disabled (Errors tab): it would not stop the motor"
        return None


@dataclass
class DriverLimits:
    """The driver core's fault thresholds (node parameters of the same names)."""

    bad_answers_fault: int = 3
    device_timeout: float = 0.3
    feedback_check_tolerance: int = 0
    require_serial_timeout: bool = True
    serial_timeout_max: float = 0.5
    check_serial_timeout: bool = True  # False: the simulator's device, no driver process of its own to lose

    @classmethod
    def from_params(cls, values: dict[str, Any], check_serial_timeout: bool = True) -> DriverLimits:
        return cls(values["bad_answers_fault"], values["device_timeout"], values["feedback_check_tolerance"],
                   values["require_serial_timeout"], values["serial_timeout_max"], check_serial_timeout)


@dataclass
class ActuatorDriverCore:
    """ActuatorCore + a JrkHost: one cycle = set the target, read feedback and error flags.

    `start(t)` begins a session with a (re)connected device: Stop motor first, then the EEPROM
    settings are read back (feedback scaling for the answer checks, the serial timeout) before any
    target is sent. `cycle(t)` returns the bytes to send; `receive(data, t)` returns an
    ActuatorState for each feedback read that passed every check. `byte_time` (s per byte on the
    line; 0 in simulation) dates a sample: the device takes it when the read command has arrived.

    Every variables answer is checked: the echoed target must be the one sent, the scaled feedback
    must be what the raw feedback and the device's feedback min/max give, values must be possible.
    A failed check is counted and dropped (the host reads again once the line is quiet);
    `limits.bad_answers_fault` lost or refused answers in a row, or no good answer for
    `limits.device_timeout`, are a fault: Stop motor is sent and `fault` says why, until good
    answers come back."""

    config: ActuatorConfig = field(default_factory=ActuatorConfig)
    host: JrkHost = field(default_factory=JrkHost)
    byte_time: float = 0.0
    slow_every: int = 25  # cycles between reads of supply voltage, current and errors occurred
    limits: DriverLimits = field(default_factory=DriverLimits)
    core: ActuatorCore = field(init=False)
    stats: PollStats = field(default_factory=PollStats)
    error_flags_halting: int | None = None
    error_flags_occurred: int = 0  # accumulated since start
    vin_mv: int | None = None
    current_ma: int | None = None
    device_target: int | None = None
    last_state: ActuatorState | None = None
    settings: DeviceSettings | None = None
    refusal: str | None = None  # why the driver will not drive this device (its serial timeout)
    warning: str | None = None  # the same, when require_serial_timeout is off
    fault: str | None = None
    last_good: float | None = None  # time of the last answer that passed its checks
    answered: bool = False  # a checked answer since start(): the device is really there
    _blocks: dict = field(default_factory=dict, repr=False)
    _sent_target: int | None = field(default=None, repr=False)
    _last_target: int | None = field(default=None, repr=False)  # the target the last good answer echoed
    _batch: list = field(default_factory=list, repr=False)  # states waiting for their batch to complete
    _stop_pending: bool = field(default=True, repr=False)

    def __post_init__(self):
        self.core = ActuatorCore(self.config)

    def reconfigure(self, config: ActuatorConfig, limits: DriverLimits | None = None) -> None:
        self.config = config
        self.core.config = config
        if limits is not None:
            self.limits = limits
            if self.settings is not None:
                self._judge_settings()

    def start(self, t: float) -> None:
        """A (re)connected device: Stop motor first, then read its settings back."""
        self.host.reset()
        self.core.forget_measurement()
        if self.core.stop_reason != "stall":  # a stall stays until acknowledged
            self.core.stopped = self.config.startup == "stop"
            self.core.stop_reason = "startup" if self.core.stopped else ""
        self.core.stop_requested = False  # the session's own Stop motor covers it
        self._last_target = None
        self._batch = []
        self.error_flags_halting = None
        self.settings, self.refusal, self.warning, self._blocks = None, None, None, {}
        self._sent_target = None
        self._stop_pending = True
        self.last_good = t
        self.answered = False
        self.fault = None

    def cycle(self, t: float) -> bytes:
        self.host.expire(t)
        self.stats.cycles += 1
        out = bytearray()
        if self.last_good is None:
            self.last_good = t
        self._judge_line(t)
        if self._stop_pending or self.core.stop_requested:
            self._stop_pending = self.core.stop_requested = False
            self.stats.stops_sent += 1
            out += self.host.motor_off()
        if self.settings is None:  # nothing is driven before the device's settings are known
            if self.host.ready(t) and self.refusal is None:
                for offset, length in DeviceSettings.READS:
                    if len(self._blocks.get(offset, ())) < 2:
                        out += self.host.read_eeprom(offset, length, t + (len(out) + 3) * self.byte_time)
            return bytes(out)
        target = None if self.refusal or self.fault else self.core.step(t)
        if self.core.stop_requested:
            self.core.stop_requested = False
            self.stats.stops_sent += 1
            out += self.host.motor_off()
        if target is not None and not self.feedback_disconnected:
            counts = self.config.calibration.target(target)
            out += self.host.set_target(counts)
            self._sent_target = counts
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

    def _judge_line(self, t: float) -> None:
        """Bad answers in a row, or none for device_timeout: a fault, the motor stopped."""
        if self.fault is not None:
            return
        failures = self.host.stats.consecutive_failures
        if failures >= self.limits.bad_answers_fault:
            self._fault(f"{failures} lost or refused answers in a row"
                        + (f" (last refused: {self.host.stats.last_rejection})" if self.host.stats.last_rejection
                           else ""))
        elif self.last_good is not None and t - self.last_good > self.limits.device_timeout:
            self._fault(f"no good answer for {t - self.last_good:.2f} s > device_timeout "
                        f"{self.limits.device_timeout:.2f} s")

    def _fault(self, reason: str) -> None:
        self.fault = reason
        self.stats.faults += 1
        self._stop_pending = True
        self.core.forget_measurement()
        self.core.stop("fault")
        self.core.stop_requested = False  # covered by _stop_pending

    @property
    def feedback_disconnected(self) -> bool:
        flags = self.error_flags_halting or 0
        return bool(flags & (1 << JrkError.FEEDBACK_DISCONNECT))

    def check(self, values: dict[str, int]) -> str | None:
        """Why a variables answer cannot be what the device holds, or None."""
        expected = self._sent_target if self._sent_target is not None else self._last_target
        if "target" in values and expected is not None and values["target"] != expected:
            what = "sent" if self._sent_target is not None else "echoed before"
            return f"target echoed as {values['target']}, {what} {expected}"
        if "scaled_feedback" in values and "feedback" in values and self.settings is not None:
            s = self.settings
            expected = scale_feedback(values["feedback"], s.feedback_minimum, s.feedback_maximum, s.feedback_invert)
            if abs(values["scaled_feedback"] - expected) > self.limits.feedback_check_tolerance:
                return (f"scaled feedback {values['scaled_feedback']} disagrees with feedback {values['feedback']} "
                        f"(gives {expected})")
        return None

    def receive(self, data: bytes, t: float) -> list[ActuatorState]:
        """The states of every read batch (variables + error flags of one cycle) that arrived whole and
        passed its checks. A variables answer is held until the error flags read after it has been
        answered too: a lost or extra byte anywhere in the batch misaligns that answer, and drops
        the whole batch."""
        states: list[ActuatorState] = []
        unexpected = self.host.stats.unexpected_bytes
        for response in self.host.feed(data, t):
            values = response.values
            name = response.request.name
            if name == "eeprom":
                # Settings answers carry no check either: each block is read twice and must agree,
                # and the values must be possible, before anything is driven with them.
                reads = self._blocks.setdefault(response.request.offset, [])
                reads.append(values["raw"])
                if len(reads) == 2 and reads[0] != reads[1]:
                    self._blocks = {}
                    self._refuse(t, f"EEPROM settings at 0x{response.request.offset:02x} read twice, differently")
                    break
                self.host.accepted()
                if len(self._blocks) == len(DeviceSettings.READS) and all(len(r) == 2 for r in self._blocks.values()):
                    settings = DeviceSettings.from_blocks({k: r[0] for k, r in self._blocks.items()})
                    reason = settings.implausible()
                    if reason is not None:
                        self._blocks = {}
                        self._refuse(t, reason)
                        break
                    self.settings = settings
                    self._judge_settings()
                    self.last_good = t
                continue
            if "scaled_feedback" in values:
                reason = self.check(values)
                if reason is not None:
                    self._refuse(t, reason)
                    break  # what followed on the line is as doubtful
                self._batch = [(values, t if self.byte_time == 0.0 else response.request.sent_at)]
                continue
            if name == "errors_halting":
                self.error_flags_halting = values["error_flags_halting"]
                self.error_flags_occurred |= values["error_flags_halting"]
                self.core.device_halted = bool(self.error_flags_halting & ~(1 << JrkError.AWAITING_COMMAND))
                state = self._commit()
                if state is not None:
                    states.append(state)
            elif name == "errors_occurred":
                self.error_flags_occurred |= values["error_flags_occurred"]
            elif "vin_voltage" in values:
                self.vin_mv, self.current_ma = values["vin_voltage"], values["current"]
            self.host.accepted()
            self._good(t)
        if self.host.stats.unexpected_bytes != unexpected and states:
            # bytes nobody asked for came with this batch: it may have been shifted by them
            self._refuse(t, f"{self.host.stats.unexpected_bytes - unexpected} unexpected bytes with the answers")
            self.stats.states -= len(states)
            states = []
        if states:
            self.last_state = states[-1]
            for state in states:
                self.core.feedback(state.feedback_counts, state.stamp)
                state.position, state.velocity = self.core.position, self.core.velocity
        return states

    def _refuse(self, t: float, reason: str) -> None:
        self.stats.check_failures += 1
        self._batch = []
        self.host.reject(t, reason)

    def _good(self, t: float) -> None:
        if self.settings is not None:
            self.last_good = t
            self.answered = True
            if self.fault is not None and self.host.stats.consecutive_failures == 0:
                self.fault = None  # answers are good again; the motor stays stopped until a command

    def _commit(self) -> ActuatorState | None:
        """The held variables answer, now that its batch is complete."""
        if not self._batch:
            return None
        values, stamp = self._batch.pop()
        self._last_target = values["target"]
        self.device_target = values["target"]
        if self.settings is None or self.fault is not None or self.feedback_disconnected:
            return None  # with a feedback disconnect the counts mean nothing: publish nothing made-up
        self.stats.states += 1
        return ActuatorState(stamp, math.nan, math.nan, values["scaled_feedback"], self.device_target,
                             self.error_flags_halting or 0)

    def _judge_settings(self) -> None:
        if not self.limits.check_serial_timeout:
            self.refusal = self.warning = None
            return
        problem = self.settings.serial_timeout_problem(self.limits.serial_timeout_max)
        self.refusal = problem if self.limits.require_serial_timeout else None
        self.warning = problem if not self.limits.require_serial_timeout else None
        if self.refusal:
            self._stop_pending = True

    def stop_bytes(self, how: str) -> bytes:
        """What to send when the driver stops: 'motor_off', or 'hold' at the last measured position."""
        if how == "hold" and self.core.position is not None and self.refusal is None and self.fault is None:
            return self.host.set_target(self.config.calibration.target(self.core.position))
        return self.host.motor_off()

    def device_lost(self) -> None:
        self.host.reset()
        self.core.forget_measurement()
        self.error_flags_halting = None
        self.settings = None

    def errors(self) -> list[str]:
        return error_names(self.error_flags_halting or 0)


def byte_time(baudrate: int) -> float:
    """Seconds one byte takes on an 8N1 line."""
    return BITS_PER_BYTE / baudrate


def diagnose_device(driver: ActuatorDriverCore, line: tuple[int, str] | None, hint_no_answer: str,
                    ) -> tuple[int, str, dict[str, Any]]:
    """/diagnostics for the motor controller: level, message, values. `line` is the session's
    health ((ERROR, why) when the port is not connected); `hint_no_answer` what to check when the
    device never answered (it depends on the backend)."""
    from boom_slope.drivers.session import ERROR, OK, WARN

    stats = driver.host.stats
    settings = driver.settings
    values: dict[str, Any] = dict(
        stats.as_dict(), check_failures=driver.stats.check_failures, faults=driver.stats.faults,
        stops_sent=driver.stats.stops_sent, vin_mv=driver.vin_mv, current_ma=driver.current_ma,
        errors_halting=",".join(driver.errors()) or "none",
        errors_occurred=",".join(error_names(driver.error_flags_occurred)) or "none",
        serial_timeout="unknown" if settings is None else f"{settings.serial_timeout:.2f}")
    if line is not None:
        return line[0], line[1], values
    if not driver.answered and stats.timeouts + stats.rejected > 0:
        return ERROR, f"no valid answer to {stats.requests} reads: {hint_no_answer}", values
    if driver.fault is not None:
        return ERROR, f"motor stopped: {driver.fault}", values
    if driver.refusal is not None:
        return ERROR, f"refusing to drive the motor: {driver.refusal}", values
    if settings is None or driver.last_state is None:
        return WARN, "reading the device's settings" if settings is None else "waiting for the first feedback", values
    if driver.feedback_disconnected:
        return ERROR, "device reports feedback disconnect: position unknown, not published", values
    errors = [e for e in driver.errors() if e != "awaiting_command"]
    if errors:
        return ERROR, f"device stops the motor: {', '.join(errors)}", values
    if driver.core.stop_reason == "stall":
        return ERROR, "stall: the motor did not follow for stall_timeout; stopped until re-activated", values
    if driver.warning is not None:
        return WARN, f"driving without a safe serial timeout: {driver.warning}", values
    if stats.rejected or stats.timeouts:
        return WARN if stats.consecutive_failures else OK, (
            f"connected; {stats.timeouts} lost and {stats.rejected} refused answers so far"), values
    return OK, "connected", values


def diagnose_actuator(driver: ActuatorDriverCore, active: bool, unit: str) -> tuple[int, str, dict[str, Any]]:
    """/diagnostics for the command side: mode, setpoint, watchdog, stall."""
    from boom_slope.drivers.session import ERROR, OK, WARN

    core = driver.core
    values: dict[str, Any] = {
        "mode": "stopped" if core.stopped else "hold" if core.mode == MODE_HOLD else "position",
        "stop_reason": core.stop_reason or "none",
        "position": "unknown" if core.position is None else f"{core.position:.4f}",
        "velocity": f"{core.velocity:.4f}",
        "setpoint": "none" if core.setpoint is None else f"{core.setpoint:.4f}",
        "device_target_counts": driver.device_target,
        "commands_accepted": core.stats.accepted, "commands_rejected": core.stats.rejected,
        "last_rejection": core.stats.last_rejection or "none",
        "watchdog_trips": core.stats.watchdog_trips, "ramp_restarts": core.stats.ramp_restarts,
        "stalls": core.stats.stalls,
        "saturated_position": core.saturated_position, "saturated_velocity": core.saturated_velocity,
        "unit": unit,
    }
    if not active:
        return WARN, "inactive (lifecycle): holding, commands ignored", values
    if core.stop_reason == "stall":
        return ERROR, "stall: motor stopped until the driver is activated again", values
    if core.holding_by_watchdog:
        age = core.command_age or 0.0
        what = ("motor stopped" if core.stopped else
                f"holding at {'an unknown position' if core.setpoint is None else f'{core.setpoint:.4f}'}")
        return WARN, (f"watchdog: no valid command for {age:.2f} s > command_timeout "
                      f"{core.config.command_timeout:.2f} s: {what}"), values
    if core.position is None:
        return WARN, "no feedback yet: nothing commanded", values
    if core.stats.accepted == 0:
        if core.stopped:
            return OK, "no command yet: motor off (startup 'stop')", values
        at = "the present position" if core.setpoint is None else f"{core.setpoint:.4f}"
        return OK, f"no command yet: holding at {at}", values
    if core.stats.rejected and core.stats.last_rejection:
        return OK, f"{values['mode']}; last refused command: {core.stats.last_rejection}", values
    return OK, values["mode"], values
