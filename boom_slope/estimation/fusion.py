"""Roll to ground from the boom gyro and the ranges: a two-state Kalman filter, pure.

Why a Kalman filter and not a fixed complementary filter: the ranges arrive irregularly (two free-
running sensors, dropouts, rejected outliers), late (the sensor's latency and the pair's age) and
with a noise that changes with the ground and the crop; the gyro has a bias that must be learnt from
the ranges. A KF weights each range by the time since the last one and by its noise, estimates the
bias as a state, and says its own variance. Its steady state is a complementary filter (fast part
from the gyro, slow part from the ranges) with the crossover set by the ratio of the two noises.

    roll_to_ground = boom_roll - ground_slope         (the slope of the ground line under the boom)
    state x = [r, b]: r roll to ground, b the boom gyro's bias
    predict (each gyro sample g over dt):  r += (g - b) dt;  b random walk
        process noise: the gyro's white noise, the ground slope's own change (`slope_rate_noise`:
        the ground under a moving boom changes slope, which the gyro cannot see), the bias' walk
    update (each range pair z = atan2(h_l - h_r, y_l - y_r), measured at t_z < now):
        the innovation is taken against the filter's own estimate at t_z (kept in a short history),
        so the ranges' delay does not delay the estimate: their information corrects the present.

Faults, detected against the ranges: a bias estimate beyond `bias_limit` (a biased gyro, or one
stuck at a non-zero value: the ranges say the boom is not turning), `stuck_count` identical samples
in a row (stuck at any value, zero included), or a drift: over `drift_window` the gyro's own
integrated roll parts from the ranges' roll by more than `bias_limit` over that time and a change of
the ground's slope under the boom of `drift_limit` together explain. The ranges' roll is the boom's
roll less the ground line's slope, so that difference is exactly the gyro's bias times the window
plus how much the ground's slope changed, and no field changes it by as much as `drift_limit`. It
catches a bias beyond the limit that the filter is slow to learn (tuned to trust the ranges), and
it does not depend on the filter's tuning. A check on the innovations alone (one-sided innovations,
used before) also fired when a filter tuned for smooth ground (a small `slope_rate_noise`) lagged
a real slope change: over a few seconds a biased gyro and a changing slope look the same. A
faulted gyro is no longer fused (latched, counted) and the estimate falls back to the ranges
without a jump (`RollFusion.handover`).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass


class RollFusion:
    """The filter. `predict(gyro, stamp)` per boom gyro sample, `update(z, t_z, sigma)` per range
    pair, `roll`/`rate`/`bias` the present estimate."""

    def __init__(self, slope_rate_noise: float = 0.05, gyro_noise: float = 1e-3, bias_walk: float = 1e-4,
                 initial_bias_sigma: float = 0.01, bias_limit: float = 0.05, stuck_count: int = 25,
                 history: float = 1.0, drift_window: float = 20.0, drift_limit: float = 0.5):
        self.q_r = slope_rate_noise ** 2
        self.q_g = gyro_noise ** 2
        self.q_b = bias_walk ** 2
        self.initial_bias_sigma = initial_bias_sigma
        self.bias_limit = bias_limit
        self.stuck_count = stuck_count
        self.history_span = history
        self.drift_window = drift_window
        self.drift_limit = drift_limit
        self.reset()
        self.faults = 0
        self.fault: str | None = None

    def reset(self) -> None:
        self.roll: float | None = None  # None: not started
        self.bias = 0.0
        self.rate = 0.0
        self.stamp: float | None = None
        self.p = [[0.0, 0.0], [0.0, 0.0]]
        # (stamp, roll, the raw gyro's integrated angle): the filter's past, for late measurements
        self.history: deque[tuple[float, float, float]] = deque()
        self.gyro_angle = 0.0
        self._last_gyro: float | None = None
        self._same = 0
        # (t_z, the ranges' roll, the gyro's angle at t_z) over the drift window
        self._drift: deque[tuple[float, float, float]] = deque()

    @property
    def started(self) -> bool:
        return self.roll is not None

    def start(self, roll: float, stamp: float, sigma: float) -> None:
        self.roll, self.stamp = float(roll), float(stamp)
        self.p = [[sigma * sigma, 0.0], [0.0, self.initial_bias_sigma ** 2]]
        self.history = deque([(self.stamp, self.roll, self.gyro_angle)])

    def _set_fault(self, reason: str) -> None:
        if self.fault is None:
            self.fault = reason
            self.faults += 1

    def check_stuck(self, gyro: float) -> None:
        if gyro == self._last_gyro:
            self._same += 1
            if self._same + 1 >= self.stuck_count:
                self._set_fault(f"gyro stuck at {gyro:+.5f} rad/s ({self._same + 1} identical samples)")
        else:
            self._same = 0
        self._last_gyro = gyro

    def predict(self, gyro: float, stamp: float) -> None:
        if self.roll is None or stamp <= self.stamp:
            return
        dt = min(stamp - self.stamp, 0.2)  # a gap: do not integrate across it blindly
        rate = gyro - self.bias
        self.roll += rate * dt
        self.gyro_angle += gyro * dt
        self.rate = rate
        (p00, p01), (p10, p11) = self.p
        # F = [[1, -dt], [0, 1]]
        p00 = p00 - dt * (p10 + p01) + dt * dt * p11 + (self.q_r + self.q_g) * dt
        p01 = p01 - dt * p11
        p11 = p11 + self.q_b * dt
        self.p = [[p00, p01], [p01, p11]]
        self.stamp = stamp
        self.history.append((stamp, self.roll, self.gyro_angle))
        horizon = stamp - self.history_span
        while len(self.history) > 2 and self.history[0][0] < horizon:
            self.history.popleft()

    def roll_at(self, t: float) -> float:
        """The filter's own estimate at a past time t (linear between its samples)."""
        return self._at(t, 1)

    def _at(self, t: float, column: int) -> float:
        h = self.history
        if t >= h[-1][0]:
            return h[-1][column]
        if t <= h[0][0]:
            return h[0][column]
        hi = len(h) - 1
        while hi > 0 and h[hi - 1][0] > t:
            hi -= 1
        t0, v0, t1, v1 = h[hi - 1][0], h[hi - 1][column], h[hi][0], h[hi][column]
        return v0 + (v1 - v0) * (t - t0) / (t1 - t0) if t1 > t0 else v1

    def update(self, z: float, t_z: float, sigma: float) -> float:
        """A range pair's roll z measured at t_z with noise sigma; returns the innovation."""
        innovation = z - self.roll_at(t_z)
        (p00, p01), (_, p11) = self.p
        s = p00 + sigma * sigma
        k0, k1 = p00 / s, p01 / s
        self.roll += k0 * innovation
        self.bias += k1 * innovation
        # shift the kept history with the correction, so a later, older measurement sees it
        self.history = deque((t, r + k0 * innovation, a) for t, r, a in self.history)
        self.p = [[(1 - k0) * p00, (1 - k0) * p01], [(1 - k0) * p01, p11 - k1 * p01]]
        if abs(self.bias) > self.bias_limit:
            self._set_fault(f"gyro bias {self.bias:+.4f} rad/s beyond {self.bias_limit:g} rad/s against the ranges")
        self._check_drift(z, t_z)
        return innovation

    def _check_drift(self, z: float, t_z: float) -> None:
        """The gyro's integrated roll against the ranges' over the last drift_window (module docstring)."""
        window = self._drift
        window.append((t_z, z, self._at(t_z, 2)))
        while len(window) > 2 and window[1][0] <= t_z - self.drift_window:
            window.popleft()
        t0, z0, a0 = window[0]
        if t_z - t0 <= 0.0:
            return
        drift = (window[-1][2] - a0) - (z - z0)
        span = t_z - t0
        if abs(drift) > self.drift_limit + self.bias_limit * span:
            least = (abs(drift) - self.drift_limit) / span
            self._set_fault(f"gyro drift against the ranges: its roll moved {drift:+.3f} rad more than theirs in "
                            f"{span:.1f} s, a bias of at least {math.copysign(least, drift):+.4f} rad/s (limit "
                            f"{self.bias_limit:g}) whatever the ground's slope did under the boom (up to "
                            f"{self.drift_limit:g} rad)")

    @property
    def sigma(self) -> float:
        return math.sqrt(max(self.p[0][0], 0.0))


class Handover:
    """A step-free change of source: the new source's value plus an offset that starts at the jump and
    decays with time constant `tau`."""

    def __init__(self, tau: float):
        self.tau = tau
        self.offset = 0.0
        self.t0: float | None = None

    def begin(self, jump: float, t: float) -> None:
        self.offset, self.t0 = jump, t

    def value(self, t: float) -> float:
        if self.t0 is None:
            return 0.0
        return self.offset * math.exp(-max(0.0, t - self.t0) / self.tau)


@dataclass(frozen=True)
class FusionModel:
    """What the controller design needs to know of the fused roll to ground (`fusion_model`)."""

    crossover: float     # rad/s: below it the ranges lead, above it the gyro
    loop_delay: float    # s: delay of the boom's own motion in the estimate (the gyro's path)
    ground_delay: float  # s: low-frequency delay of a change of the ground's slope (the ranges' path)
    noise_std: float     # rad: standard deviation of the estimate on a still boom over still ground


def fusion_model(slope_rate_noise: float, gyro_noise: float, range_sigma: float, range_rate: float,
                 range_delay: float, imu_rate: float, imu_latency: float) -> FusionModel:
    """The fused estimate's steady state, in closed form (the scalar discrete Riccati equation of
    `RollFusion` with its bias known): roll to ground is a random walk of density
    q = slope_rate_noise^2 + gyro_noise^2, corrected by range pairs of variance range_sigma^2 every
    T = 1 / range_rate. P- = (Q + sqrt(Q^2 + 4 Q sigma^2)) / 2 with Q = q T, gain K = P- / (P- + sigma^2).

    * the boom's own motion (what the actuator moves, what the loop closes on) reaches the estimate
      through the gyro: delayed by the IMU's latency and half its sample period (`loop_delay`);
    * a change of the ground's slope, which the gyro does not see, through the ranges' discrete
      first-order low-pass (pole 1 - K): range_delay + T / 2 + (1 - K) T / K at low frequency
      (`ground_delay`); `crossover` = -ln(1 - K) / T;
    * noise on a still boom over still ground, just after a range pair: the error recursion
      e+ = (1 - K)(e+ + gyro noise over T) + K v, V+ = ((1 - K)^2 gyro_noise^2 T + K^2 sigma^2) / (1 - (1 - K)^2).
    """
    period = 1.0 / range_rate
    big_q = (slope_rate_noise ** 2 + gyro_noise ** 2) * period
    r = range_sigma ** 2
    p_prior = 0.5 * (big_q + math.sqrt(big_q * big_q + 4.0 * big_q * r))
    k = p_prior / (p_prior + r)
    a = 1.0 - k
    variance = (a * a * gyro_noise ** 2 * period + k * k * r) / (1.0 - a * a)
    crossover = -math.log(a) / period if a > 0.0 else math.inf
    return FusionModel(crossover, imu_latency + 0.5 / imu_rate, range_delay + 0.5 * period + a * period / k,
                       math.sqrt(variance))


__all__ = ["FusionModel", "Handover", "RollFusion", "fusion_model"]
