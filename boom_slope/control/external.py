"""The slope controller's relay of an outside run's commands in OFF (controller/external_command:
`boom-slope commission` driving the actuator open-loop through the one publisher on actuator/command).

At each tick the newest command whose stamp (the controller's clock) has come, while younger than
EXTERNAL_COMMAND_TIMEOUT, carried on along its velocity from its stamp to the tick, clipped to the
stroke and the speed limit; a run may send its plan up to EXTERNAL_COMMAND_HORIZON ahead. A run that
dies or falls silent leaves nothing to relay within EXTERNAL_COMMAND_TIMEOUT, and the controller holds.
Pure: time is an argument (boom_slope.nodes.slope_controller is its ROS adapter)."""
from __future__ import annotations

import math

from boom_slope.control.runtime import ControllerSettings
from boom_slope.core.types import COMMAND_HOLD, COMMAND_POSITION, ActuatorCommand

# s: an outside command older than this (its stamp, on the controller's clock) is not relayed (the
# controller holds instead). Half the actuator driver's default command_timeout (0.5 s), so the
# controller's HOLD comes before the driver's watchdog would stop the motor; 12 ticks of a 50 Hz loop.
EXTERNAL_COMMAND_TIMEOUT = 0.25
# s: how far ahead of the controller's clock an outside command may be stamped (a run that sends
# its plan ahead, so that its process lagging a moment behind a loaded machine's clock does not make
# the actuator's path jitter); one stamped further ahead is dropped.
EXTERNAL_COMMAND_HORIZON = 2.0


class ExternalCommands:
    """The outside run's commands by their stamps (the controller's clock): at each tick the newest
    whose stamp has come, carried on along its velocity from its stamp to the tick, clipped to the
    stroke and the speed limit; none when there is none yet or the newest due is older than
    EXTERNAL_COMMAND_TIMEOUT. A command replaces every one stamped at or after it (a new plan from
    that moment: an abort, say)."""

    def __init__(self):
        self.buffer: list[tuple[float, int, float, float, float]] = []  # (stamp, mode, position, velocity, max)

    def add(self, t: float, stamp: float, mode: int, position: float, velocity: float, max_velocity: float) -> bool:
        if not all(math.isfinite(x) for x in (stamp, position, velocity, max_velocity)) or \
                stamp > t + EXTERNAL_COMMAND_HORIZON or mode not in (COMMAND_HOLD, COMMAND_POSITION):
            return False
        while self.buffer and self.buffer[-1][0] >= stamp:
            self.buffer.pop()
        self.buffer.append((stamp, int(mode), position, velocity, max_velocity))
        return True

    def at(self, t: float, settings: ControllerSettings) -> ActuatorCommand | None:
        due = 0
        while due + 1 < len(self.buffer) and self.buffer[due + 1][0] <= t:
            due += 1
        del self.buffer[:due]  # the older ones are past
        if not self.buffer or self.buffer[0][0] > t or t - self.buffer[0][0] > EXTERNAL_COMMAND_TIMEOUT:
            return None
        stamp, mode, position, velocity, max_velocity = self.buffer[0]
        limit = float(settings.max_velocity)
        capped = min(max_velocity, limit) if max_velocity > 0 else limit
        lo, hi = settings.position_min, settings.position_max
        if mode == COMMAND_HOLD:
            return ActuatorCommand(stamp=t, mode=COMMAND_HOLD, position=min(max(position, lo), hi), velocity=0.0,
                                   max_velocity=capped)
        v = min(max(velocity, -capped), capped)
        position += v * (t - stamp)
        x = min(max(position, lo), hi)
        return ActuatorCommand(stamp=t, mode=COMMAND_POSITION, position=x, velocity=0.0 if x != position else v,
                               max_velocity=capped)
