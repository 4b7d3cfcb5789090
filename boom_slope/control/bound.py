"""What the actuator could do at best: a quadratic program over the linearised plant.

Given the roll to ground the passive boom would have, d(t) (the actuator held), the best any
controller could do with this actuator is the target u(t) that minimises Σ r_k², r = d + G u, where G
is the actuated path θ/u · servo sampled with a zero-order hold, subject to
- the actuator's speed: |u_k - u_(k-1)| <= max_velocity · T,
- the loop's delay: u stays at rest until `delay` after the disturbance starts (no controller
  can answer a slope change it has not measured yet),
- the stroke is checked afterwards (`stroke_ratio`; not a constraint: the slopes asked are inside it).
With the increments w as the variables, u = cumsum(w) and G u = S w with S the Toeplitz matrix of the
sampled step response, a bounded least-squares problem (scipy.optimize.lsq_linear). The force-speed
line is not modelled, so this is a bound: no controller on this linear plant does better.
`peak_bound` minimises the peak instead (a linear program); `tip_bound` maximises the lowest tip;
`slope_change_bounds` asks both of each slope change without preview.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import linalg, optimize, signal

from boom_slope.control.plant import Plant


@dataclass(frozen=True)
class Bound:
    t: np.ndarray
    roll_to_ground: np.ndarray   # rad, the optimum
    target: np.ndarray           # actuator target (deviation from rest)
    rms: float                   # rad over the window
    peak: float                  # rad
    stroke_ratio: float          # peak |target| / the stroke's end on that side
    converged: bool


def _first_moving(d: np.ndarray) -> int:
    """The disturbance's start: the first sample it leaves its first value by 1e-6 of its peak (0 if never)."""
    moving = np.flatnonzero(np.abs(d - d[0]) > 1e-6 * max(np.max(np.abs(d - d[0])), 1e-12))
    return int(moving[0]) if moving.size else 0


def _stroke_ratio(act, u: np.ndarray) -> float:
    """Peak |target| over the stroke's end on its side (1: the whole stroke used)."""
    return max(float(np.max(u)) / act.position_max if act.position_max > 0 else 0.0,
               float(np.min(u)) / act.position_min if act.position_min < 0 else 0.0)


def step_response(plant: Plant, period: float, n: int) -> np.ndarray:
    """The ZOH-sampled unit step response of θ/u · servo, n samples (s_0 = D)."""
    tf = plant.actuated()
    a, b, c, d = signal.tf2ss(np.asarray(tf.num, float), np.asarray(tf.den, float))
    ad, bd, cd, dd, _ = signal.cont2discrete((a, b, c, d), period, method="zoh")
    x = np.zeros((ad.shape[0], 1))
    out = np.empty(n)
    for k in range(n):
        out[k] = float((cd @ x + dd)[0, 0])
        x = ad @ x + bd
    return out


def qp_bound(plant: Plant, t: np.ndarray, disturbance: np.ndarray, delay: float | None = None,
             period: float = 0.1) -> Bound:
    """The bound for a disturbance d(t) (roll to ground with the actuator held, rad, starting at rest
    at t[0]), resampled at `period`; `delay` (s) default: the plant's loop delay."""
    delay = plant.delay if delay is None else float(delay)
    grid = np.arange(t[0], t[-1] + 0.5 * period, period)
    d = np.interp(grid, t, disturbance)
    n = len(grid)
    s = step_response(plant, period, n)
    S = linalg.toeplitz(s, np.zeros(n))
    limit = plant.actuator.max_velocity * period
    free = np.arange(n) >= _first_moving(d) + math.ceil(delay / period - 1e-9)
    lo = np.where(free, -limit, -1e-15)
    hi = np.where(free, limit, 1e-15)
    res = optimize.lsq_linear(S, -d, bounds=(lo, hi), method="trf", lsmr_tol="auto", max_iter=500)
    w = res.x
    u = np.cumsum(w)
    r = d + S @ w
    return Bound(grid, r, u, float(np.sqrt(np.mean(r ** 2))), float(np.max(np.abs(r))),
                 _stroke_ratio(plant.actuator, u), bool(res.success))


def peak_bound(plant: Plant, t: np.ndarray, disturbance: np.ndarray, delay: float | None = None,
               period: float = 0.1) -> Bound:
    """The least peak roll to ground any actuator path gives for the disturbance d(t) (rad, the roll
    to ground with the actuator held, from rest at t[0]), resampled at `period`: a linear program,
    minimise z subject to |d + S w| <= z at every sample, |w_k| <= max_velocity · T, the actuator
    at rest until `delay` (default: the plant's loop delay) after d starts moving, and the stroke on
    u = cumsum(w). Knowing d in advance once it has started, it bounds every causal controller's
    peak on a slope change it did not see coming (qp_bound minimises the RMS instead)."""
    delay = plant.delay if delay is None else float(delay)
    grid = np.arange(t[0], t[-1] + 0.5 * period, period)
    d = np.interp(grid, t, disturbance)
    n = len(grid)
    S = linalg.toeplitz(step_response(plant, period, n), np.zeros(n))
    act = plant.actuator
    limit = act.max_velocity * period
    held = min(n, _first_moving(d) + math.ceil(delay / period - 1e-9))
    bounds = [(0.0, 0.0)] * held + [(-limit, limit)] * (n - held) + [(None, None)]
    ones = np.ones((n, 1))
    cumsum = np.tril(np.ones((n, n)))
    none = np.zeros((n, 1))
    A_ub = np.vstack([np.hstack([S, -ones]),       # d + S w <= z
                      np.hstack([-S, -ones]),      # -(d + S w) <= z
                      np.hstack([cumsum, none]),   # u <= position_max
                      np.hstack([-cumsum, none])])  # -u <= -position_min
    b_ub = np.concatenate([-d, d, np.full(n, act.position_max), np.full(n, -act.position_min)])
    c = np.zeros(n + 1)
    c[-1] = 1.0
    res = optimize.linprog(c, A_ub=A_ub, b_ub=b_ub, bounds=bounds, method="highs")
    if not res.success:
        return Bound(grid, d, np.zeros(n), float(np.sqrt(np.mean(d ** 2))), float(np.max(np.abs(d))), 0.0, False)
    w = res.x[:n]
    u = np.cumsum(w)
    r = d + S @ w
    return Bound(grid, r, u, float(np.sqrt(np.mean(r ** 2))), float(np.max(np.abs(r))), _stroke_ratio(act, u), True)


def passive_disturbance(plant: Plant, t: np.ndarray, slope: np.ndarray) -> np.ndarray:
    """(θ/φ - 1) φ: the passive boom's roll to ground when the frame stands on the slope φ(t)."""
    from boom_slope.control.evaluate import _lsim

    return _lsim(plant.theta_phi, t, slope) - slope


@dataclass(frozen=True)
class TipBound:
    """Could the actuator keep both tips off the soil through a run? The best lowest tip height any
    target path within the actuator's speed and stroke gives (a linear program over the same
    linearised plant, knowing the whole run in advance), against the passive boom's."""

    t: np.ndarray
    target: np.ndarray           # the path that lifts the lowest tip the most
    passive_lowest: float        # m, the passive boom's lowest tip height over the run
    best_lowest: float           # m, the highest lowest tip height the actuator can give
    converged: bool

    @property
    def preventable(self) -> bool:
        """Every strike of the passive boom can be prevented (the best lowest tip is above the soil)."""
        return self.converged and self.best_lowest > 0.0


def tip_bound(plant: Plant, t: np.ndarray, tip_left: np.ndarray, tip_right: np.ndarray,
              tip_y: tuple[float, float], delay: float | None = None, period: float = 0.2,
              judged_from: float | None = None) -> TipBound:
    """TipBound for the passive boom's tip heights (m above the soil under them, the actuator held at
    rest) over t: the actuator's path u changes the roll by G u (θ/u · servo, sampled), and a tip at
    lateral position y (m, left positive) by y · G u, to first order. Maximise z subject to
    h_i + y_i (S w) >= z for both tips at every sample, |w_k| <= max_velocity · T (at rest for the
    loop's `delay` from the start), the stroke on cumsum(w); with `judged_from` (s) the tips count
    only from that time on (what a path can still save after a strike it could not). The passive heights come from a run
    with tip contact, which holds a striking tip up: a strike it calls preventable is so in the
    linear model only; one it calls unpreventable is unpreventable (the contact only helps the passive boom)."""
    delay = plant.delay if delay is None else float(delay)
    grid = np.arange(t[0], t[-1] + 0.5 * period, period)
    left = np.interp(grid, t, np.asarray(tip_left, float))
    right = np.interp(grid, t, np.asarray(tip_right, float))
    n = len(grid)
    S = linalg.toeplitz(step_response(plant, period, n), np.zeros(n))
    act = plant.actuator
    limit = act.max_velocity * period
    held = min(n, math.ceil(delay / period - 1e-9))
    lo = np.full(n, -limit)
    hi = np.full(n, limit)
    lo[:held] = hi[:held] = 0.0
    # variables x = [w (n), z]; minimise -z
    y_left, y_right = float(tip_y[0]), float(tip_y[1])
    ones = np.ones((n, 1))
    cumsum = np.tril(np.ones((n, n)))
    judged = grid >= judged_from - 1e-9 if judged_from is not None else np.ones(n, bool)
    if not judged.any():
        judged[-1] = True
    A_ub = np.vstack([
        np.hstack([-y_left * S, ones])[judged],     # z - y_l S w <= h_l
        np.hstack([-y_right * S, ones])[judged],    # z - y_r S w <= h_r
        np.hstack([cumsum, np.zeros((n, 1))]),      # u <= position_max
        np.hstack([-cumsum, np.zeros((n, 1))]),     # -u <= -position_min
    ])
    b_ub = np.concatenate([left[judged], right[judged], np.full(n, act.position_max), np.full(n, -act.position_min)])
    c = np.zeros(n + 1)
    c[-1] = -1.0
    bounds = [(float(a), float(b)) for a, b in zip(lo, hi)] + [(None, None)]
    res = optimize.linprog(c, A_ub=A_ub, b_ub=b_ub, bounds=bounds, method="highs")
    passive = float(min(np.min(left[judged]), np.min(right[judged])))
    if not res.success:
        return TipBound(grid, np.zeros(n), passive, passive, False)
    return TipBound(grid, np.cumsum(res.x[:n]), passive, float(res.x[-1]), True)


@dataclass(frozen=True)
class SlopeChange:
    """A stretch of the run over which the field's cross-slope moves (a hillside's slope change, a
    turn onto the opposite slope), and what the best actuator path that cannot see it coming does."""

    start: float                 # s, the slope starts moving
    end: float                   # s, it has stopped
    change: float                # rad, slope at `end` minus slope at `start`
    window_end: float            # s, end of the stretch judged (the boom's settling after `end`)
    best_lowest: float           # m, the highest lowest tip any such path gives over [start, window_end]
    converged: bool
    clear_from: float            # s, from here on some such path keeps both tips off the soil (start when preventable)
    passive_peak: float = math.nan  # rad, the peak roll to ground over the stretch, the actuator held (slope alone)
    best_peak: float = math.nan     # rad, the least peak any such path gives (peak_bound)

    @property
    def peak_ratio(self) -> float:
        """best_peak / passive_peak: the share of the held actuator's peak no causal controller can
        take off this change (the actuator's speed and stroke, the loop's delay)."""
        return self.best_peak / self.passive_peak if self.passive_peak > 0 else math.nan

    @property
    def preventable(self) -> bool:
        return self.converged and self.best_lowest > 0.0


def slope_changes(t: np.ndarray, slope: np.ndarray, min_rate: float = 1e-3,
                  merge: float = 1.0) -> list[tuple[float, float]]:
    """(start, end) of each stretch where the slope moves faster than `min_rate` (rad/s), stretches
    less than `merge` s apart joined (a ramp's numerical corners are not two changes)."""
    t = np.asarray(t, float)
    slope = np.asarray(slope, float)
    if t.size < 2:
        return []
    rate = np.abs(np.diff(slope) / np.diff(t))
    moving = rate > min_rate
    out: list[list[float]] = []
    for k in np.flatnonzero(moving):
        a, b = float(t[k]), float(t[k + 1])
        if out and a - out[-1][1] <= merge:
            out[-1][1] = b
        else:
            out.append([a, b])
    return [(a, b) for a, b in out]


def slope_change_bounds(plant: Plant, t: np.ndarray, slope: np.ndarray, tip_rest: tuple[float, float],
                        tip_y: tuple[float, float], settle: float | None = None, min_rate: float = 1e-3,
                        period: float = 0.2) -> list[SlopeChange]:
    """Without preview: for each slope change of the field's cross-slope `slope(t)` (rad), the boom
    settled on the slope before it (tips `tip_rest` m above the soil, left and right; no roughness),
    `tip_bound` over the change and the boom's settling after it (`settle` s, default three periods
    of the plant's resonance), the actuator held at rest until the loop's delay after the change
    starts: no controller can answer a slope change before it has measured it. A change it calls
    unpreventable strikes a tip under every causal controller (to first order, on this linear plant;
    later changes inside the window are foreseen, which only helps). The field's roughness comes on
    top; the verdict is the slope's alone. For an unpreventable change, `clear_from` is the earliest
    time (to a grid step) from which some such path keeps both tips up to the window's end: a strike
    before it is the change's, one after it the controller's. Each change also gets the least peak
    roll to ground such a path gives (`best_peak`, by `peak_bound`) beside the one with the actuator
    held (`passive_peak`): a peak no causal controller can bring lower."""
    t = np.asarray(t, float)
    slope = np.asarray(slope, float)
    if settle is None:
        wn, _ = plant.resonance()
        settle = 3.0 * 2.0 * math.pi / wn if wn > 0 else 30.0
    out = []
    for start, end in slope_changes(t, slope, min_rate):
        keep = (t >= start) & (t <= min(end + settle, t[-1]))
        tt = t[keep]
        if tt.size < 2:
            continue
        d = passive_disturbance(plant, tt - tt[0], slope[keep] - slope[keep][0])
        left = tip_rest[0] + tip_y[0] * d
        right = tip_rest[1] + tip_y[1] * d
        b = tip_bound(plant, tt, left, right, tip_y, period=period)
        clear = float(tt[0])
        if b.converged and b.best_lowest <= 0.0:
            # bisect on the grid for the first time from which the tips can be kept up
            lo, hi = 0, int(np.rint((tt[-1] - tt[0]) / period))
            while hi - lo > 1:
                mid = (lo + hi) // 2
                m = tip_bound(plant, tt, left, right, tip_y, period=period, judged_from=tt[0] + mid * period)
                if m.converged and m.best_lowest > 0.0:
                    hi = mid
                else:
                    lo = mid
            clear = float(tt[0] + hi * period)
        peak = peak_bound(plant, tt, d, period=period)
        out.append(SlopeChange(float(start), float(end), float(np.interp(end, t, slope) - np.interp(start, t, slope)),
                               float(tt[-1]), b.best_lowest, b.converged, clear, float(np.max(np.abs(d))),
                               peak.peak if peak.converged else math.nan))
    return out
