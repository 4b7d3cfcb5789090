"""The shared vocabulary: one definition of each value that crosses an area boundary.

Each type mirrors a boom_slope_msgs message (stamps in seconds, SI units, radians) and each constant
table mirrors that message's constants (msg_defs/msg/*.msg); the nodes convert between the two and
nothing else. The dataclasses are keyword-only: the fields' order is no part of the contract, and a
positional call (which once meant different fields in different areas) fails at once.

No imports from the rest of the package: this is the bottom of the layer order (test/test_layers.py).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

# BoomRoll.status: how the roll estimate stands
STATUS_OK = 0
STATUS_COASTING = 1
STATUS_STALE = 2
STATUS_NO_DATA = 3
STATUS_NAMES = {STATUS_OK: "ok", STATUS_COASTING: "coasting", STATUS_STALE: "stale", STATUS_NO_DATA: "no data"}

# ControllerStatus.mode (and the set_mode service's request): what the slope controller does
MODE_OFF = 0
MODE_AUTO = 1
MODE_MANUAL = 2
MODE_HOLD = 3
MODE_NAMES = {MODE_OFF: "OFF", MODE_AUTO: "AUTO", MODE_MANUAL: "MANUAL", MODE_HOLD: "HOLD"}
MODES_BY_NAME = {name: mode for mode, name in MODE_NAMES.items()}

# ActuatorCommand.mode
COMMAND_POSITION = 0  # boom_slope_msgs/ActuatorCommand.MODE_POSITION
COMMAND_HOLD = 1      # boom_slope_msgs/ActuatorCommand.MODE_HOLD

# ControllerStatus.tip_guard: the tip protection's action (boom_slope.control.tip_guard)
GUARD_NONE = 0        # boom_slope_msgs/ControllerStatus.TIP_GUARD_*
GUARD_LIFT_LEFT = 1
GUARD_LIFT_RIGHT = 2
GUARD_BOTH_LOW = 3
GUARD_NAMES = {GUARD_NONE: "none", GUARD_LIFT_LEFT: "lifting left tip", GUARD_LIFT_RIGHT: "lifting right tip",
               GUARD_BOTH_LOW: "both tips low"}


@dataclass(frozen=True, kw_only=True)
class RollEstimate:
    """Mirrors boom_slope_msgs/BoomRoll (stamp in seconds).

    The roll estimator fills every field; a consumer that has only some (the slope controller reading
    a BoomRoll, a design's simulation feeding a measured roll) gives those, and the rest say
    "unknown": NaN, 0 counts, no sources."""

    stamp: float                          # s: the newest sample the estimate is made of
    roll_to_ground: float                 # rad, boom roll relative to the ground line
    valid: bool = True
    status: int = STATUS_OK               # STATUS_*
    roll_to_ground_rate: float = math.nan  # rad/s
    height_left: float = math.nan         # m, at the sensors
    height_right: float = math.nan        # m
    height_difference: float = math.nan   # m, left - right
    height_mean: float = math.nan         # m
    height_rate: float = math.nan         # m/s, of the mean
    age_left: float = math.nan            # s, of the side's sample at `stamp`
    age_right: float = math.nan           # s
    rejected_left: int = 0                # samples refused by the side's outlier gate, so far
    rejected_right: int = 0
    imu_fused: bool = False               # a fresh boom IMU took part
    boom_roll: float = math.nan           # rad, absolute boom roll (boom IMU); NaN without one
    field_slope: float = math.nan         # rad, boom_roll - roll_to_ground
    # the sensing contract of BoomRoll's newer fields (NaN / empty where a source is absent)
    sources: int = 1                      # bit set of the sources used (boom_slope.estimation.imu)
    boom_roll_rate: float = math.nan      # rad/s, absolute boom roll rate (boom gyro)
    frame_roll: float = math.nan          # rad, absolute frame roll (frame IMU)
    frame_roll_rate: float = math.nan     # rad/s
    tip_height_left: float = math.nan     # m above the ground line
    tip_height_right: float = math.nan    # m
    sensor_ids: tuple[str, ...] = ()
    sensor_y: tuple[float, ...] = ()      # m, lateral position of each sensor
    sensor_heights: tuple[float, ...] = ()  # m
    sensor_used: tuple[bool, ...] = ()    # in the ground fit
    ground_fit_residual: float = 0.0      # m RMS


@dataclass(frozen=True, kw_only=True)
class ActuatorCommand:
    """Mirrors boom_slope_msgs/ActuatorCommand."""

    stamp: float            # stamp of the roll estimate answered (t when there is none)
    mode: int               # COMMAND_POSITION or COMMAND_HOLD
    position: float
    velocity: float
    max_velocity: float


@dataclass(frozen=True, kw_only=True)
class ControllerStatus:
    """Mirrors boom_slope_msgs/ControllerStatus."""

    stamp: float
    mode: int               # MODE_*
    requested_mode: int
    reason: str
    design: str
    setpoint: float
    roll_to_ground: float
    error: float
    command_position: float
    command_velocity: float
    actuator_position: float
    saturated_position: bool
    saturated_velocity: bool
    sensitivity: float
    loop_period: float
    estimate_age: float
    # tip protection (boom_slope.control.tip_guard): GUARD_* action, the heights it saw and predicted
    tip_guard: int = GUARD_NONE
    tip_guard_reason: str = ""
    min_tip_height: float = math.nan
    tip_height_left: float = math.nan
    tip_height_right: float = math.nan
    tip_predicted_left: float = math.nan
    tip_predicted_right: float = math.nan
