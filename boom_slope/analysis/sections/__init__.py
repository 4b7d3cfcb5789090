"""The sections of a run's metrics, one concept a module; each `section(ctx, out)` reads the run
through its `RunContext`, writes its part of the metrics into `out`, says in `ctx.skip` what it could
not compute and why, and leaves in `ctx` what the figures and later sections need.

`SECTIONS` is the order `evaluate` runs them in (a later one reads an earlier one's results:
`segments` the roll, tip and actuator series and the parameter changes)."""
from __future__ import annotations

from boom_slope.analysis.sections import (
    actuator,
    diagnostics,
    heights,
    latency,
    loop,
    record,
    roll,
    sensors,
    slopes,
    transmissibility,
)

SECTIONS = (heights.tip_strikes, roll.roll, roll.estimator, heights.tip_height, slopes.slope_changes,
            actuator.actuator, loop.modes, sensors.sensors, latency.latency, loop.controller,
            transmissibility.transmissibility, record.parameters, record.segments, diagnostics.diagnostics)
