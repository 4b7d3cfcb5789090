"""A designed slope controller: the increment filter K(z) and what the runtime runs of it.

Structure (every design). The loop must have zero steady-state slope error, so it needs an
integrator. The paper's velocity-commanded DC motor had one of its own; our actuator driver takes
position targets (a Jrk-style position servo), so the integrator is in the controller, at the very
end: the controller computes a position increment per period and accumulates it into the target.
That is the same loop the paper had, and it makes anti-windup exact (clip the increment to the
speed, the target to the stroke; see boom_slope.control.runtime). D(z) = K(z) / (1 - z^-1).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from boom_slope.control.lti import (
    DiscreteSS,
    sos_from_ss,
    with_accumulator,
)
from boom_slope.control.plant import Plant, Rational
from boom_slope.control.runtime import IncrementFilter, sections_from_rows


@dataclass(frozen=True)
class ControllerDesign:
    """A designed controller: the increment filter K(z) (error in rad -> target increment per period)
    as state space (for analysis) and as second-order sections (what the runtime runs)."""

    name: str
    kind: str                                  # "paper_lead" or "lqg"
    plant: Plant
    increment: DiscreteSS = field(compare=False)
    sos: np.ndarray | None = field(default=None, compare=False)   # None: from `increment` when first needed
    continuous: Rational | None = None         # C(s), the integrator included (paper_lead)
    prewarp: float | None = None
    parameters: dict[str, Any] = field(default_factory=dict, compare=False)
    feedforward: Any = field(default=None, compare=False)  # FeedforwardDesign (frame roll), None: feedback only
    damping: Any = field(default=None, compare=False)      # control.damping.DampingDesign (boom gyro), None: none
    # the feedback-only design the runtime switches to when the boom rate is lost (this one designed on
    # the plant with `damping` closed inside: plant.damping_loop); None: this one runs there too
    fallback: Any = field(default=None, compare=False)

    @property
    def loop_rate(self) -> float:
        return self.plant.loop_rate

    def controller(self, gain: float = 1.0) -> DiscreteSS:
        """D(z) = gain K(z) / (1 - z^-1): error -> actuator target."""
        d = with_accumulator(self.increment)
        return DiscreteSS(d.A, d.B, gain * d.C, gain * d.D, d.period)

    def sections(self) -> np.ndarray:
        if self.sos is None:
            object.__setattr__(self, "sos", sos_from_ss(self.increment))
        return self.sos

    def increment_filter(self) -> IncrementFilter:
        return IncrementFilter(self.name, self.loop_rate, sections_from_rows(self.sections()))

    def scaled(self, gain: float, name: str | None = None) -> ControllerDesign:
        inc = self.increment
        cont = None
        if self.continuous is not None:
            cont = Rational(tuple(gain * np.asarray(self.continuous.num)), self.continuous.den)
        sos = np.array(self.sections(), float)
        sos[0, :3] *= gain
        return replace(self, name=name or self.name, continuous=cont, sos=sos,
                       increment=DiscreteSS(inc.A, inc.B, gain * inc.C, gain * inc.D, inc.period))


def design_from_increment(name: str, kind: str, plant: Plant, increment: DiscreteSS, **kwargs) -> ControllerDesign:
    return ControllerDesign(name=name, kind=kind, plant=plant, increment=increment, **kwargs)


def integral_gain(design: ControllerDesign) -> float:
    """K(1)/T: the integral gain (actuator units per second per rad of error)."""
    return float(np.real(design.increment.freqresp(np.array([0.0]))[0])) / design.plant.period
