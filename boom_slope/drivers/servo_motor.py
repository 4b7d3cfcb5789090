"""A small geared DC motor with a potentiometer: the physics behind the Jrk emulator and the drivers'
tests (the simulator has its own 70 W motor model)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from boom_slope.drivers.jrk import COUNTS_MAX, DUTY_MAX


@dataclass
class ServoMotorModel:
    """A small geared DC motor with a potentiometer, for the emulators' and tests' own physics (the
    simulator has the real 70 W model): speed follows duty/600 * `max_speed` with time constant
    `time_constant`; the potentiometer reads `counts` (raw feedback, clipped at 0..4095)."""

    max_speed: float = 1500.0  # counts/s at full duty
    time_constant: float = 0.05  # s
    counts: float = 2048.0
    speed: float = 0.0
    history: list = field(default_factory=list, repr=False)

    def step(self, dt: float, duty_cycle: int) -> int:
        if dt > 0:
            wanted = self.max_speed * duty_cycle / DUTY_MAX
            self.speed += (wanted - self.speed) * (1.0 - math.exp(-dt / self.time_constant))
            self.counts = min(float(COUNTS_MAX), max(0.0, self.counts + self.speed * dt))
        return round(self.counts)
