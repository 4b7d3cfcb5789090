"""What `boom-slope analyze` is asked: the options of an analysis, checked, and the error it raises
for bad options or a run that cannot be analysed at all."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

DEG = 180.0 / math.pi  # degrees per radian: what the messages to people are in
SETTLE_BAND = math.radians(0.5)  # "parallel to the field", as boom-slope simulate judges it


class AnalysisError(ValueError):
    """Bad options or a run that cannot be analysed at all; the message says what and why."""


@dataclass(frozen=True)
class Options:
    preset: str | Path | None = None
    target_height: float | None = None
    warmup: float = 2.0
    start: float | None = None
    end: float | None = None
    settle_band: float = SETTLE_BAND
    segment: float | None = None  # s, Welch segment for the transmissibility (default: from the record)
    namespace: str = "/boom"

    def check(self) -> None:
        def finite(name, value, low=None, strict=False):
            if value is None:
                return
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise AnalysisError(f"{name} must be a finite number, got {value!r}")
            if low is not None and (value <= low if strict else value < low):
                raise AnalysisError(f"{name} must be {'>' if strict else '≥'} {low:g}, got {value!r}")

        finite("target height", self.target_height, 0.0, strict=True)
        finite("warmup", self.warmup, 0.0)
        finite("start", self.start)
        finite("end", self.end)
        finite("settle band", self.settle_band, 0.0, strict=True)
        finite("segment", self.segment, 0.0, strict=True)
        if self.start is not None and self.end is not None and not self.start < self.end:
            raise AnalysisError(f"start ({self.start:g} s) must come before end ({self.end:g} s)")


