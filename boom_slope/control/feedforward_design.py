"""Frame-roll feedforward design: the actuator motion that cancels the frame roll's transmission.

The boom's roll is θ = θ/φ(s) φ + θ/u(s) u (u the actuator's position) and on a planar slope the frame
stands on the slope, φ ≈ β, so the roll to ground is r = θ - β ≈ (θ/φ - 1) φ + θ/u u. The motion
u = F φ with F = (1 - θ/φ) / (θ/u) makes r = 0 whatever the frame does. It is band-limited by a
Butterworth low-pass L(s) of unit DC gain (the passive suspension must go on filtering the tractor's
fast roll, 1-3 Hz), and the servo (target -> position) is inverted inside the band, so the target is

    u_target = F(s) L(s) / servo(s) · φ,

and in the model the roll to ground on a planar slope becomes (θ/φ - 1)(1 - L) φ, the flat-field
transmissibility θ/φ + (1 - θ/φ) L. The cut-off is the highest for which the frame roll from
`tractor_roll_frequency` up leaks through the feedforward at most `tractor_roll_leak` times
(|L| <= leak there); the order is two more than F/servo's improperness (so that L rolls off at
least as 40 dB/decade beyond it). Discretised by the bilinear transform as poles and zeros (the
slow poles of a slow suspension sampled fast would lose their roots in polynomial coefficients),
and run in incremental form K_ff(z) = (1 - z^-1) F(z) L(z) / servo(z) (boom_slope.control.feedforward).

Right-half-plane zeros of θ/u cannot be inverted: they are reflected into the left half-plane
(the magnitude is cancelled, the phase not) and the design says so.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from boom_slope.control.plant import Plant, Rational
from boom_slope.control.runtime import IncrementFilter, sections_from_rows

TRACTOR_ROLL_FREQUENCY = 2 * math.pi * 1.0  # rad/s: a tractor's roll on its tyres is 1-3 Hz
ZERO_DAMPING = 0.7                            # θ/u zeros damped less than this are inverted damped this
TRACTOR_ROLL_LEAK = 0.05                     # at most this share of that roll goes through the feedforward
SLOPE_CHANGE = (math.radians(8.0), 3.0)      # the slope change the feedforward is sized for (issue 14)
PEAK_GAIN = 3.0                              # |F L / servo| at most this x its static gain at any frequency
CUTOFF_GRID = 7                              # cut-offs tried between a quarter of the leak's and it


class FeedforwardError(ValueError):
    """No feedforward for this plant; the message says why."""


@dataclass(frozen=True)
class FeedforwardDesign:
    zeros: np.ndarray          # of F L / servo (continuous, rad/s)
    poles: np.ndarray
    gain: float
    lowpass: Rational          # L(s)
    bandwidth: float           # rad/s: L's cut-off
    order: int                 # L's order
    sos: np.ndarray            # K_ff(z) = (1 - z^-1) F(z) L(z) / servo(z) as second-order sections
    loop_rate: float
    notes: tuple[str, ...] = ()

    def increment_filter(self, name: str) -> IncrementFilter:
        return IncrementFilter(f"{name} feedforward", self.loop_rate,
                               sections_from_rows(self.sos))

    def dc_gain(self) -> float:
        """Actuator target per rad of frame roll at standstill."""
        return float(np.real(self.gain * np.prod(-self.zeros) / np.prod(-self.poles)))

    def target_response(self, omega: np.ndarray) -> np.ndarray:
        """F L / servo (s = jω), continuous."""
        s = 1j * np.asarray(omega, float)
        out = np.full(s.shape, self.gain, dtype=complex)
        for z in self.zeros:
            out *= s - z
        for p in self.poles:
            out /= s - p
        return out

    def as_dict(self) -> dict:
        return {"bandwidth_hz": self.bandwidth / (2 * math.pi), "lowpass_order": self.order,
                "dc_gain": self.dc_gain(), "sections": len(self.sos), "notes": list(self.notes)}


def _roots(coeffs) -> np.ndarray:
    return np.roots(coeffs) if len(coeffs) > 1 else np.array([], dtype=complex)


def _lowpass(order: int, cutoff: float, ramp_matched: bool) -> Rational:
    """Butterworth low-pass of unit DC gain; `ramp_matched`: its numerator takes the denominator's
    first-order term too, L = (d1 s + d0) / D(s), so that 1 - L has a double zero at s = 0 and a
    ramp goes through without a lag (one order less roll-off)."""
    _b, a = signal.butter(order, cutoff, analog=True)
    a = np.asarray(a, float)
    num = (a[-2], a[-1]) if ramp_matched else (a[-1],)
    return Rational(num, tuple(a))


def lowpass_cutoff(order: int, frequency: float = TRACTOR_ROLL_FREQUENCY, leak: float = TRACTOR_ROLL_LEAK,
                   ramp_matched: bool = True) -> float:
    """The cut-off (rad/s) whose |L| is `leak` at `frequency` (|L| falls with the cut-off there)."""
    lo, hi = 1e-4 * frequency, frequency
    for _ in range(80):
        mid = math.sqrt(lo * hi)
        if abs(_lowpass(order, mid, ramp_matched)(1j * frequency)) > leak:
            hi = mid
        else:
            lo = mid
    return lo


def design_feedforward(plant: Plant, frequency: float = TRACTOR_ROLL_FREQUENCY, leak: float = TRACTOR_ROLL_LEAK,
                       bandwidth: float | None = None, ramp_matched: bool = True,
                       slope_change: tuple[float, float] | None = SLOPE_CHANGE,
                       peak_gain: float | None = PEAK_GAIN) -> FeedforwardDesign:
    """The frame-roll feedforward for a plant (see the module docstring); `bandwidth` (rad/s) fixes the
    cut-off instead of `frequency` and `leak`. With `slope_change` (amplitude rad, ramp time s) the
    cut-off is lowered where the actuator's limits make a slower feedforward better on that ramp; with
    `peak_gain` it is lowered until the feedforward amplifies the frame's roll at most that much over
    its static gain at any frequency."""
    if plant.theta_phi is None:
        raise FeedforwardError(f"plant '{plant.name}' has no frame-roll model (theta_phi): no feedforward")
    if not 0.0 < leak < 1.0:
        raise FeedforwardError(f"tractor_roll_leak must be in (0, 1), got {leak}")
    gp, gu = plant.theta_phi, plant.theta_u
    notes = []
    # F = (1 - N_phi/D_phi) / (N_u/D_u) = (D_phi - N_phi) D_u / (D_phi N_u); D_u and D_phi are usually one
    dp = np.asarray(gp.den, float)
    du = np.asarray(gu.den, float)
    numer_phi = np.polysub(dp, np.asarray(gp.num, float))
    if len(dp) == len(du) and np.allclose(dp / dp[0], du / du[0], rtol=1e-9, atol=1e-12):
        zeros = list(_roots(numer_phi))
        poles = list(_roots(gu.num))
        gain = numer_phi[np.flatnonzero(numer_phi)[0]] * du[0] / (dp[0] * gu.num[0])
    else:
        zeros = list(_roots(numer_phi)) + list(_roots(du))
        poles = list(_roots(dp)) + list(_roots(gu.num))
        gain = numer_phi[np.flatnonzero(numer_phi)[0]] * du[0] / (dp[0] * gu.num[0])
    # zeros of θ/u at or near the imaginary axis (the actuator's anti-resonance: its reaction on the
    # frame cancels its pull on the boom) or beyond it cannot be inverted: each becomes a pole of the
    # same natural frequency damped ZERO_DAMPING (exact at DC, approximate near it, cut off by L above)
    weak = [p for p in poles if abs(p) > 0 and -p.real / abs(p) < ZERO_DAMPING - 1e-12]
    if weak:
        poles = [p for p in poles if not (abs(p) > 0 and -p.real / abs(p) < ZERO_DAMPING - 1e-12)]
        for p in weak:
            w = abs(p)
            poles.append(complex(-ZERO_DAMPING * w, math.copysign(w * math.sqrt(1 - ZERO_DAMPING ** 2), p.imag))
                         if abs(p.imag) > 1e-12 else complex(-w, 0.0))
        notes.append(f"theta_u has {len(weak)} zero(s) damped below {ZERO_DAMPING} (at "
                     + ", ".join(f"{abs(p) / (2 * math.pi):.2f} Hz" for p in weak if p.imag >= 0)
                     + f"): inverted as damped {ZERO_DAMPING} (exact at standstill, not at that frequency)")
    servo = plant.actuator.servo()
    if len(servo.den) > 1:  # invert the servo inside the band
        zeros += list(_roots(servo.den))
        gain *= servo.den[0] / servo.num[0]
    improper = len(zeros) - len(poles)
    order = max(improper, 0) + (3 if ramp_matched else 2)
    if bandwidth is not None:
        wc = float(bandwidth)
    else:
        wc = lowpass_cutoff(order, frequency, leak, ramp_matched)
    if not (math.isfinite(wc) and wc > 0):
        raise FeedforwardError(f"feedforward bandwidth must be > 0 rad/s, got {wc}")
    nyquist = math.pi * plant.loop_rate
    if wc > 0.5 * nyquist:
        raise FeedforwardError(f"feedforward bandwidth {wc / (2 * math.pi):.2f} Hz is above a quarter of the loop "
                               f"rate {plant.loop_rate} Hz")
    if bandwidth is None and slope_change is not None:
        # the actuator's speed and stroke clip what it asks: a lower cut-off asks less but lags more,
        # so the cut-off (at most the leak's) is the one with the smallest peak roll to ground on the
        # slope change, the target clipped as the runtime clips it (feedforward alone)
        def peak(cutoff: float) -> float:
            trial = _assemble(plant, zeros, poles, gain, _lowpass(order, cutoff, ramp_matched), cutoff, order, ())
            _, r, _ = ramp_response(plant, trial, *slope_change, duration=slope_change[1] + 8.0 / plant.resonance()[0])
            return float(np.max(np.abs(r)))

        grid = wc * np.geomspace(0.25, 1.0, CUTOFF_GRID)
        peaks = [peak(c) for c in grid]
        best = float(grid[int(np.argmin(peaks))])
        if best < wc:
            notes.append(f"cut-off lowered from {wc / (2 * math.pi):.3f} Hz to {best / (2 * math.pi):.3f} Hz: the "
                         f"actuator's speed clips the feedforward on a {math.degrees(slope_change[0]):.0f}° slope "
                         f"change in {slope_change[1]:g} s less there (peak roll to ground {math.degrees(min(peaks)):.2f}° "
                         f"against {math.degrees(peaks[-1]):.2f}°)")
            wc = best
    # a rough field rolls the frame near the resonance too, where 1/θ/u is large: the feedforward may
    # amplify the frame's roll into the actuator by at most `peak_gain` x what it asks at standstill
    def peak_ratio(cutoff: float) -> float:
        trial = _assemble(plant, zeros, poles, gain, _lowpass(order, cutoff, ramp_matched), cutoff, order, ())
        w = np.geomspace(1e-3 * plant.resonance()[0], math.pi * plant.loop_rate, 800)
        return float(np.max(np.abs(trial.target_response(w)))) / abs(trial.dc_gain())

    if peak_gain is not None and peak_ratio(wc) > peak_gain:
        before = peak_ratio(wc)
        lo, hi = 1e-3 * wc, wc
        for _ in range(40):
            mid = math.sqrt(lo * hi)
            lo, hi = (mid, hi) if peak_ratio(mid) <= peak_gain else (lo, mid)
        notes.append(f"cut-off lowered from {wc / (2 * math.pi):.3f} Hz to {lo / (2 * math.pi):.3f} Hz: above it the "
                     f"feedforward would amplify the frame's roll more than {peak_gain:g}x its static gain "
                     f"(the inverted resonance: {before:.1f}x)")
        wc = lo
    return _assemble(plant, zeros, poles, gain, _lowpass(order, wc, ramp_matched), wc, order, tuple(notes))


def _assemble(plant: Plant, zeros: list, poles: list, gain: float, lowpass: Rational, wc: float, order: int,
              notes: tuple[str, ...]) -> FeedforwardDesign:
    zeros = zeros + list(lowpass.zeros())
    poles = poles + list(lowpass.poles())
    gain = gain * lowpass.num[0] / lowpass.den[0]
    zeros_a, poles_a = np.asarray(zeros, complex), np.asarray(poles, complex)
    zd, pd, kd = signal.bilinear_zpk(zeros_a, poles_a, float(np.real(gain)), plant.loop_rate)
    # (1 - z^-1): a zero at z = 1 and a pole at z = 0
    zd = np.append(zd, 1.0)
    pd = np.append(pd, 0.0)
    sos = signal.zpk2sos(zd, pd, kd)
    return FeedforwardDesign(zeros_a, poles_a, float(np.real(gain)), lowpass, wc, order,
                             np.asarray(sos, float), float(plant.loop_rate), notes)


def _actuated(plant: Plant, omega: np.ndarray) -> np.ndarray:
    s = 1j * np.asarray(omega, float)
    return plant.theta_u(s) * plant.actuator.servo()(s)


def residual_response(plant: Plant, ff: FeedforwardDesign | None, omega: np.ndarray) -> np.ndarray:
    """|roll to ground / frame roll| on a planar slope the frame stands on (the model, the feedback
    holding the actuator): |θ/φ - 1| without the feedforward, |θ/φ - 1 + θ/u servo F_ff| with it."""
    g = plant.theta_phi(1j * np.asarray(omega, float)) - 1.0
    if ff is not None:
        g = g + _actuated(plant, omega) * ff.target_response(omega)
    return np.abs(g)


def flat_field_transmissibility(plant: Plant, ff: FeedforwardDesign | None, omega: np.ndarray) -> np.ndarray:
    """|boom roll / frame roll| on flat ground (the tractor's own roll, the feedback holding the
    actuator): |θ/φ| without the feedforward, |θ/φ + θ/u servo F_ff| with it."""
    g = plant.theta_phi(1j * np.asarray(omega, float))
    if ff is not None:
        g = g + _actuated(plant, omega) * ff.target_response(omega)
    return np.abs(g)


def ramp_response(plant: Plant, ff: FeedforwardDesign | None, amplitude: float, ramp_time: float,
                  duration: float, clip: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, roll to ground, target) at the loop rate for a linear slope ramp the frame stands on, the
    feedforward alone (`slope_response`)."""
    T = 1.0 / plant.loop_rate
    t = np.arange(round(duration / T) + 1) * T
    phi = amplitude * np.clip(t / ramp_time, 0.0, 1.0)
    r, target = slope_response(plant, ff, t, phi, clip)
    return t, r, target


def slope_response(plant: Plant, ff: FeedforwardDesign | None, t: np.ndarray, phi: np.ndarray,
                   clip: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(roll to ground, target) for a slope φ(t) (sampled at the loop rate) the frame stands on, the
    feedforward alone (the model's actuated path θ/u servo; no feedback): how much of the passive
    boom's swing the feedforward takes away, and the target it needs; `clip`: each increment clipped
    to the actuator's speed and the target to its stroke, as the runtime does."""
    from boom_slope.control.evaluate import _lsim

    T = 1.0 / plant.loop_rate
    r = _lsim(plant.theta_phi, t, phi) - phi
    target = np.zeros_like(t)
    if ff is not None:
        increments = signal.sosfilt(ff.sos, phi - phi[0])
        if clip:
            act = plant.actuator
            step = act.max_velocity * T
            u = 0.0
            for k, du in enumerate(np.clip(increments, -step, step)):
                u = min(max(u + du, act.position_min), act.position_max)
                target[k] = u
        else:
            target = np.cumsum(increments)
        r = r + _lsim(plant.actuated(), t, target)
    return r, target
