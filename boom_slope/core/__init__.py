"""The lowest layer: the value types and constants every other area shares.

`types`: the roll estimate (BoomRoll), the actuator command (ActuatorCommand) and the controller's
status (ControllerStatus) as plain frozen dataclasses, and the message constants they carry
(estimate status, controller mode, command mode, tip-guard action). Estimation, control, sim,
analysis, identification, drivers and the nodes' message conversions all use these one definitions.
"""
from boom_slope.core.types import (
    COMMAND_HOLD,
    COMMAND_POSITION,
    GUARD_BOTH_LOW,
    GUARD_LIFT_LEFT,
    GUARD_LIFT_RIGHT,
    GUARD_NAMES,
    GUARD_NONE,
    MODE_AUTO,
    MODE_HOLD,
    MODE_MANUAL,
    MODE_NAMES,
    MODE_OFF,
    MODES_BY_NAME,
    STATUS_COASTING,
    STATUS_NAMES,
    STATUS_NO_DATA,
    STATUS_OK,
    STATUS_STALE,
    ActuatorCommand,
    ControllerStatus,
    RollEstimate,
)

__all__ = [
    "COMMAND_HOLD",
    "COMMAND_POSITION",
    "GUARD_BOTH_LOW",
    "GUARD_LIFT_LEFT",
    "GUARD_LIFT_RIGHT",
    "GUARD_NAMES",
    "GUARD_NONE",
    "MODES_BY_NAME",
    "MODE_AUTO",
    "MODE_HOLD",
    "MODE_MANUAL",
    "MODE_NAMES",
    "MODE_OFF",
    "STATUS_COASTING",
    "STATUS_NAMES",
    "STATUS_NO_DATA",
    "STATUS_OK",
    "STATUS_STALE",
    "ActuatorCommand",
    "ControllerStatus",
    "RollEstimate",
]
