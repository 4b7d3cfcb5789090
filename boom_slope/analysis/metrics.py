"""Performance metrics of a run, from time series (numpy arrays, time in seconds). Pure functions:
the bag reader extracts the series, these compute the figures a boom-control user judges by.

- Roll to ground: RMS and maximum of the boom's roll relative to the ground (rad).
- Boom-tip height error against the target height: RMSD, the share of time within 10 cm and within
  25 cm of target (f10, f25, the figures of Burgers, Gaard & Hyronimus's comparison of commercial
  boom-height systems) and a Hockley-style time-in-band score (Griffith, Strelioff & Schnaider,
  ASABE 2012: the more time near target, the higher; here 100 × Σ w_k f_k over bands of the error
  relative to the target height of 0–10 %, 10–20 %, 20–30 %, 30–40 % and beyond, weighted 1, 0.75,
  0.5, 0.25 and 0; the original paper's band weights are not reproduced here, so compare this score
  between boom_slope runs, not with published values).
- Settling after slope changes: time from the end of each slope change until the roll to the field
  stays within a band (0.5° by default).
- Actuator: travel, power (mean and peak of |P|), share of time saturated.
- Time per controller mode, sensor dropout rate, end-to-end latency percentiles.
Time-weighted shares use the sample intervals, so irregular sampling is counted honestly.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

HOCKLEY_BANDS = (0.10, 0.20, 0.30, 0.40)  # |error| / target height, upper band edges
HOCKLEY_WEIGHTS = (1.0, 0.75, 0.5, 0.25, 0.0)


def _as_series(t, *ys) -> tuple[np.ndarray, ...]:
    t = np.asarray(t, dtype=float)
    out = [t]
    for y in ys:
        y = np.asarray(y, dtype=float)
        if y.shape[0] != t.shape[0]:
            raise ValueError(f"series of length {y.shape[0]} does not match {t.shape[0]} time stamps")
        out.append(y)
    if t.size and np.any(np.diff(t) < 0):
        raise ValueError("time stamps must be non-decreasing")
    return tuple(out)


def sample_weights(t: np.ndarray) -> np.ndarray:
    """Duration each sample stands for (zero-order hold forward; the last one gets the median step)."""
    t = np.asarray(t, dtype=float)
    if t.size < 2:
        return np.ones_like(t)
    dt = np.diff(t)
    return np.append(dt, np.median(dt))


def weighted_share(t: np.ndarray, mask: np.ndarray) -> float:
    w = sample_weights(t)
    total = float(np.sum(w))
    return float(np.sum(w[mask])) / total if total > 0 else float("nan")


def rms(t, y) -> float:
    t, y = _as_series(t, y)
    w = sample_weights(t)
    return math.sqrt(float(np.sum(w * y * y) / np.sum(w))) if y.size else float("nan")


@dataclass(frozen=True)
class HeightMetrics:
    rmsd: float  # m
    f10: float  # share of time within 0.10 m of target
    f25: float  # share of time within 0.25 m of target
    hockley: float  # 0..100, see module docstring
    mean_error: float  # m, + above target

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def height_metrics(t, heights, target: float) -> HeightMetrics:
    """Metrics of one or more height series (columns of `heights`) against a target height (m)."""
    if not target > 0:
        raise ValueError(f"target height must be > 0 m, got {target}")
    t = np.asarray(t, dtype=float)
    h = np.asarray(heights, dtype=float)
    if h.ndim == 1:
        h = h[:, None]
    _as_series(t, h[:, 0])
    err = h - target
    w = np.repeat(sample_weights(t)[:, None], h.shape[1], axis=1)
    ok = np.isfinite(err)
    w, err = w[ok], err[ok]
    total = float(np.sum(w))
    share = lambda m: float(np.sum(w[m]) / total)  # noqa: E731
    rel = np.abs(err) / target
    edges = (0.0, *HOCKLEY_BANDS, math.inf)
    score = sum(wk * share((rel >= lo) & (rel < hi))
                for wk, lo, hi in zip(HOCKLEY_WEIGHTS, edges[:-1], edges[1:]))
    return HeightMetrics(
        rmsd=math.sqrt(float(np.sum(w * err * err) / total)),
        f10=share(np.abs(err) <= 0.10),
        f25=share(np.abs(err) <= 0.25),
        hockley=100.0 * score,
        mean_error=float(np.sum(w * err) / total),
    )


def slope_changes(t, slope, min_step: float = math.radians(1.0), quiet: float = 2.0,
                  min_rate: float = 0.0) -> list[tuple[float, float]]:
    """(start, end) times of the slope changes in a field-slope series: spans where the slope moves,
    separated by at least `quiet` seconds of constant slope, whose total change exceeds `min_step`.
    A measured (noisy) slope moves only where it changes faster than `min_rate` (rad/s); the
    simulator's exact slope moves wherever it changes at all (the default, 0)."""
    t, slope = _as_series(t, slope)
    if t.size < 3:
        return []
    step = np.diff(slope)
    moving = np.abs(step) > 1e-9
    if min_rate > 0:
        moving &= np.abs(step) > min_rate * np.diff(t)
    events: list[list[float]] = []
    for i in np.flatnonzero(moving):
        t0, t1 = t[i], t[i + 1]
        if events and t0 - events[-1][1] < quiet:
            events[-1][1] = t1
        else:
            events.append([t0, t1])
    out = []
    for t0, t1 in events:
        s0 = np.interp(t0, t, slope)
        s1 = np.interp(t1, t, slope)
        if abs(s1 - s0) >= min_step:
            out.append((float(t0), float(t1)))
    return out


def settling_time(t, error, start: float, band: float, hold: float = 0.0) -> float:
    """Seconds after `start` until |error| enters `band` and stays there to the end of the series
    (or for `hold` s when given); NaN when it never settles."""
    t, error = _as_series(t, error)
    after = t >= start
    ts, es = t[after], np.abs(error[after])
    if ts.size == 0:
        return float("nan")
    outside = np.flatnonzero(es > band)
    if outside.size == 0:
        return 0.0
    last_out = outside[-1]
    if last_out == ts.size - 1:
        return float("nan")
    settled_at = ts[last_out + 1]
    if hold and ts[-1] - settled_at < hold:
        return float("nan")
    return float(settled_at - start)


def overshoot(t, error, start: float, step: float) -> float:
    """Largest excursion past zero after `start`, relative to the size of the step (0 = none)."""
    t, error = _as_series(t, error)
    e = error[t >= start]
    if e.size == 0 or step == 0:
        return float("nan")
    # error starts with the sign of the step's effect; overshoot is the opposite sign's extreme
    sign = math.copysign(1.0, e[0]) if e[0] != 0 else math.copysign(1.0, step)
    past = -sign * e
    return float(max(0.0, np.max(past)) / abs(step))


def actuator_metrics(t, position, power=None, saturated=None) -> dict:
    t, position = _as_series(t, position)
    out = {"travel": float(np.sum(np.abs(np.diff(position)))) if position.size > 1 else 0.0,
           "range": float(np.ptp(position)) if position.size else float("nan")}
    if power is not None:
        _, power = _as_series(t, power)
        out["power_mean"] = float(np.sum(sample_weights(t) * np.abs(power)) / np.sum(sample_weights(t)))
        out["power_peak"] = float(np.max(np.abs(power))) if power.size else float("nan")
    if saturated is not None:
        _, sat = _as_series(t, saturated)
        out["time_saturated"] = weighted_share(t, sat.astype(bool))
    return out


def mode_times(t, modes, names: dict[int, str]) -> dict[str, float]:
    """Seconds spent in each mode (mode codes -> names)."""
    t, modes = _as_series(t, modes)
    w = sample_weights(t)
    return {name: float(np.sum(w[modes == code])) for code, name in names.items()}


def dropout_rate(ranges) -> float:
    """Share of range samples that carry no distance (REP 117: ±Inf or NaN)."""
    r = np.asarray(ranges, dtype=float)
    return float(np.mean(~np.isfinite(r))) if r.size else float("nan")


def percentiles(values, qs=(50, 99)) -> dict[str, float]:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return {f"p{q}": (float(np.percentile(v, q)) if v.size else float("nan")) for q in qs}


@dataclass(frozen=True)
class TipStrikes:
    """Boom tips at or below the ground: strikes (a tip entering the ground; left and right counted
    apart), the time with a tip in the ground, and the deepest a tip went (m below; 0 when none)."""

    count: int
    count_left: int
    count_right: int
    time: float      # s with either tip at or below the ground
    share: float     # of the time
    deepest: float   # m below the ground, >= 0

    def to_dict(self) -> dict:
        return {"count": self.count, "count_left": self.count_left, "count_right": self.count_right,
                "time": self.time, "share": self.share, "deepest": self.deepest}


def tip_strikes(t, tip_left, tip_right) -> TipStrikes:
    """TipStrikes from true tip heights above the ground under them (m; NaN samples count as clear)."""
    t, left, right = _as_series(t, tip_left, tip_right)
    if t.size == 0:
        return TipStrikes(0, 0, 0, 0.0, math.nan, 0.0)
    down_l = np.nan_to_num(left, nan=np.inf) <= 0.0
    down_r = np.nan_to_num(right, nan=np.inf) <= 0.0

    def entries(down: np.ndarray) -> int:
        return int(down[0]) + int(np.sum(down[1:] & ~down[:-1]))

    either = down_l | down_r
    w = sample_weights(t)
    depth = -np.concatenate([left[down_l], right[down_r]])
    n_l, n_r = entries(down_l), entries(down_r)
    return TipStrikes(n_l + n_r, n_l, n_r, float(np.sum(w[either])), weighted_share(t, either),
                      float(np.max(depth)) if depth.size else 0.0)
