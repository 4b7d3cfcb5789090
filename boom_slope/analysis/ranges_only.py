"""A bag of ranges only (no estimate, no simulator truth): the two sensors' distances paired as the
roll estimator pairs them, and the heights the estimator would take from them (range + the preset's
mounting offset). What roll to ground and tip heights such a bag can give come from these."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from boom_slope.estimation.roll import RollEstimatorConfig


@dataclass(frozen=True)
class PairedHeights:
    """Both sensors' heights on the union of their sample times, NaN-free only where `paired`."""

    time: np.ndarray            # s
    height_left: np.ndarray     # m: the left range + the estimator's offset
    height_right: np.ndarray    # m
    paired: np.ndarray          # bool: both sides have a distance, at most max_pair_age apart
    config: RollEstimatorConfig  # the preset's roll estimator (sensor positions, tips, offsets)
    source: str                 # what the heights are, for the metrics' "source"

    def roll_to_ground(self) -> np.ndarray:
        """The ground line's roll through the two heights, on the full time axis (NaN where unpaired)."""
        roll = np.arctan2(self.height_left - self.height_right, self.config.y_left - self.config.y_right)
        return np.where(self.paired, roll, math.nan)


def pair_ranges(left: tuple[np.ndarray, np.ndarray], right: tuple[np.ndarray, np.ndarray], max_pair_age: float):
    """Both sides' distances at every sample of either, as the estimator pairs them: each side's latest
    distance (+Inf, no echo, and NaN are none; a −Inf, too close, is only a bound, left out too: there is
    no outlier gate here to catch a bound far from the ground). `left`, `right`: (time, range) arrays.
    Returns (t, range_left, range_right, paired): paired where both sides have a distance and the two
    are no more than `max_pair_age` apart (else a gap)."""
    t = np.union1d(left[0], right[0])
    out = []
    for ts, r in (left, right):
        ok = np.isfinite(r)
        ts, r = ts[ok], r[ok]
        i = np.searchsorted(ts, t, side="right") - 1
        have = i >= 0
        k = np.clip(i, 0, None)
        out.append((np.where(have, r[k] if r.size else math.nan, math.nan),
                    np.where(have, ts[k] if ts.size else math.nan, math.nan)))
    (rl, tl), (rr, tr) = out
    with np.errstate(invalid="ignore"):
        paired = np.isfinite(rl) & np.isfinite(rr) & (np.abs(tl - tr) <= max_pair_age)
    return t, rl, rr, paired
