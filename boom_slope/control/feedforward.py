"""Frame-roll feedforward in the runtime: pure Python, no scipy, time-free (one call a loop period).

The designed feedforward F(z) maps the frame's absolute roll (rad, the frame IMU) to an actuator
target (see boom_slope.control.feedforward_design). Like the feedback it runs in incremental form:
K_ff(z) = (1 - z^-1) F(z) as second-order sections gives a target increment per period, which the
controller adds to the feedback's increment before its speed, stroke and lead limits (so the
anti-windup covers both: nothing is accumulated that the actuator did not get; what a clip drops,
the feedback's integrator makes up from the roll error it leaves).

Without a frame roll (NaN: no frame IMU, or it dropped out) or switched off, the increment is 0 and
the filter stops; when the frame roll comes back the filter starts in the steady state of that roll,
whose increment is 0 (K_ff has its zero at z = 1): no bump either way, and the target keeps what the
feedforward had put in it (the feedback's integrator takes it over from there).
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from boom_slope.control.runtime import IncrementFilter


class FrameRollFeedforward:
    """The feedforward's state in the controller: `increment(frame_roll, enabled)` once a period."""

    def __init__(self, design: IncrementFilter | None):
        from boom_slope.control.runtime import SosState  # runtime imports this module

        self.design = design
        self._state = SosState(design) if design is not None else None
        self.live = False  # the filter is running on a frame roll

    def increment(self, frame_roll: float, enabled: bool = True) -> float:
        """The target increment of this period for this frame roll (rad); 0 when there is none."""
        if self._state is None or not enabled or not math.isfinite(frame_roll):
            self.live = False
            return 0.0
        if not self.live:
            self._state.settle(frame_roll)  # bumpless start: the steady state of this roll
            self.live = True
            return 0.0
        return self._state.step(frame_roll)

    def stop(self) -> None:
        """Forget the running state (the controller left AUTO/MANUAL)."""
        self.live = False

    def snapshot(self):
        return self.live, ([list(s) for s in self._state.state] if self._state is not None else None)

    def restore(self, snap) -> None:
        self.live, state = snap
        if self._state is not None:
            self._state.state = state
