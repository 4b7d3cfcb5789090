"""Excitation design: a random-phase multisine on a (quasi-)logarithmic grid of harmonics of one
period, with a low crest factor, scaled to the actuator's stroke, speed and acceleration.

    x(t) = offset + Σ_k A_k cos(2π k t / T + φ_k)

Every line is a whole harmonic k of the period T, so an experiment of whole periods has no leakage
(`frf.periodic_frf`). A logarithmic grid puts as many lines per octave near the 0.3 Hz resonance as
at 3 Hz, where a linear grid would spend most lines above the band of interest; at the low end the
grid becomes linear where harmonics run out. `odd_only` keeps the excited lines odd so that even
nonlinear distortion falls on lines that are not excited and shows.

Crest factor: random phases give about 3–4 (max |x| / rms). The iterative clipping of Van der
Ouderaa, Schoukens & Renneboog (1988) (clip the time signal, keep only the phases of its excited
lines, repeat) brings it to about 2, and an L_p-norm descent on the phases with p rising towards
the peak norm (Guillaume, Schoukens, Pintelon & Kollár, 1991) to about 1.7 for a flat spectrum;
the best of a few seeded random starts is kept. It works on every signal that is limited at once
(position against the stroke, velocity against the speed, the boom's roll through a prior model
against a safe swing): the amplitude scale is set by the tightest, and lowering the largest of the
peak-to-limit ratios buys amplitude, i.e. signal-to-noise, on every line. (Lowering only the
signal that binds at random phases would let another one bind instead.)

The boom's roll. At the resonance a lightly damped boom answers the actuator many times over its
DC gain: a quarter of the lab actuator's stroke swings the 4 m beam by ±10°, a 24 m boom's tips
by metres. With a prior model (the preset's linearised suspension, before anything is measured),
`peak_output` caps the boom's predicted peak roll and `shape='prior'` lowers the lines where the
prior amplifies (within ±15 % of its resonance, which an analytic model may miss by that much)
and keeps the rest at full amplitude: the boom stays in its small-signal range, where the
linear model to be identified holds, and the lines the output hardly sees keep their
signal-to-noise.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from boom_slope.identification.errors import IdentificationError


@dataclass(frozen=True)
class Multisine:
    """A periodic excitation: lines at `harmonics / period_s` Hz with cosine amplitudes and phases.
    Pure function of time: `position(t)`, `velocity(t)`, `acceleration(t)` for a scalar or an array."""

    period_s: float
    harmonics: np.ndarray
    amplitudes: np.ndarray
    phases: np.ndarray
    offset: float = 0.0

    def __post_init__(self):
        for name in ("harmonics", "amplitudes", "phases"):
            object.__setattr__(self, name, np.asarray(getattr(self, name),
                                                      dtype=int if name == "harmonics" else float))
        if not (self.harmonics.shape == self.amplitudes.shape == self.phases.shape):
            raise IdentificationError("multisine: harmonics, amplitudes and phases must have one length")
        if not (math.isfinite(self.period_s) and self.period_s > 0):
            raise IdentificationError(f"multisine: period must be positive, got {self.period_s!r}")
        if self.harmonics.size == 0 or (self.harmonics < 1).any() or len(set(self.harmonics)) != self.harmonics.size:
            raise IdentificationError("multisine: harmonics must be distinct integers ≥ 1")
        if not (np.all(np.isfinite(self.amplitudes)) and np.all(np.isfinite(self.phases))):
            raise IdentificationError("multisine: amplitudes and phases must be finite")

    @property
    def frequencies_hz(self) -> np.ndarray:
        return self.harmonics / self.period_s

    @property
    def _omega(self) -> np.ndarray:
        return 2 * np.pi * self.frequencies_hz

    def _sum(self, t, weights, shift):
        t = np.asarray(t, dtype=float)
        arg = np.multiply.outer(t, self._omega) + self.phases + shift
        return np.cos(arg) @ (self.amplitudes * weights)

    def position(self, t):
        return self.offset + self._sum(t, 1.0, 0.0)

    def velocity(self, t):
        return self._sum(t, self._omega, np.pi / 2)

    def acceleration(self, t):
        return self._sum(t, self._omega ** 2, np.pi)

    def sample(self, sample_rate: float, periods: int = 1):
        """(t, x) over whole periods at an integer number of samples per period (rate rounded up)."""
        per = math.ceil(self.period_s * sample_rate - 1e-9)
        t = np.arange(per * int(periods)) * (self.period_s / per)
        return t, self.position(t)

    def _dense(self, derivative: int = 0, oversample: int = 16) -> np.ndarray:
        n = max(256, oversample * 2 * int(self.harmonics.max()))
        spec = np.zeros(n // 2 + 1, dtype=complex)
        w = self._omega ** derivative
        spec[self.harmonics] = 0.5 * n * self.amplitudes * w * np.exp(1j * (self.phases + derivative * np.pi / 2))
        return np.fft.irfft(spec, n)

    def peak(self, derivative: int = 0) -> float:
        """Peak of |x − offset| (0), |ẋ| (1) or |ẍ| (2) over a period, on a 16× oversampled grid
        (at most 0.5 % below the true peak: 32 samples per cycle of the highest line)."""
        return float(np.max(np.abs(self._dense(derivative))))

    def crest_factor(self, derivative: int = 0) -> float:
        x = self._dense(derivative)
        return float(np.max(np.abs(x)) / np.sqrt(np.mean(x ** 2)))

    def to_dict(self) -> dict:
        return {"kind": "multisine", "period_s": float(self.period_s), "offset": float(self.offset),
                "harmonics": [int(k) for k in self.harmonics],
                "frequencies_hz": [float(f) for f in self.frequencies_hz],
                "amplitudes": [float(a) for a in self.amplitudes],
                "phases": [float(p) for p in self.phases]}

    @classmethod
    def from_dict(cls, data: dict) -> Multisine:
        try:
            if data.get("kind", "multisine") != "multisine":
                raise IdentificationError(f"excitation kind {data.get('kind')!r} is not 'multisine'")
            return cls(float(data["period_s"]), data["harmonics"], data["amplitudes"], data["phases"],
                       float(data.get("offset", 0.0)))
        except KeyError as exc:
            raise IdentificationError(f"multisine description lacks '{exc.args[0]}'") from None

    def write(self, path: str | Path) -> None:
        import yaml

        Path(path).write_text(yaml.safe_dump({"excitation": self.to_dict()}, sort_keys=False))

    @classmethod
    def read(cls, path: str | Path) -> Multisine:
        import yaml

        try:
            data = yaml.safe_load(Path(path).read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise IdentificationError(f"cannot read excitation file '{path}': {exc}") from exc
        if not isinstance(data, dict) or not isinstance(data.get("excitation"), dict):
            raise IdentificationError(f"excitation file '{path}' has no 'excitation:' mapping")
        return cls.from_dict(data["excitation"])


@dataclass(frozen=True)
class ActuatorLimits:
    """What the excitation must respect: the actuator coordinate's range and its speed."""

    position_min: float
    position_max: float
    speed: float
    unit: str  # 'rad' (pulley angle) or 'm' (cylinder length)

    @property
    def centre(self) -> float:
        return 0.5 * (self.position_min + self.position_max)

    @property
    def half_range(self) -> float:
        return 0.5 * (self.position_max - self.position_min)


def actuator_limits(actuator) -> ActuatorLimits:
    """Limits for an excitation from a preset's `actuator:` section (or its
    `boom_slope.models.ActuatorCapability`): the stroke, and as speed half the no-load speed for a DC
    motor (it delivers its peak power there, so the excitation never asks more than the motor gives
    under load) or the flow-limited speed of a hydraulic cylinder."""
    from boom_slope.models.actuator import ActuatorCapability, actuator_capability

    if not isinstance(actuator, ActuatorCapability):
        try:
            actuator = actuator_capability(actuator)
        except ValueError as exc:  # ModelError, naming the key
            raise IdentificationError(f"actuator section: {exc}") from None
    cap = actuator
    speed = 0.5 * cap.no_load_speed if cap.kind == "dc_motor_pulley" else cap.no_load_speed
    if not (cap.position_max > cap.position_min) or not speed > 0 or not math.isfinite(speed):
        raise IdentificationError(f"actuator section: the range {cap.position_min}..{cap.position_max} and "
                                  f"speed {speed} must be increasing and positive")
    return ActuatorLimits(cap.position_min, cap.position_max, speed, cap.unit)


def log_harmonics(k_min: int, k_max: int, count: int, *, odd_only: bool = False) -> np.ndarray:
    """`count` distinct harmonics from k_min to k_max (both included), as evenly spaced in log k as
    whole numbers allow (consecutive at the low end where the log grid is finer than 1)."""
    candidates = np.arange(k_min, k_max + 1)
    if odd_only:
        candidates = candidates[candidates % 2 == 1]
    if candidates.size == 0:
        raise IdentificationError(f"no {'odd ' if odd_only else ''}harmonic between {k_min} and {k_max}")
    if count >= candidates.size:
        return candidates
    # Greedy from the bottom: each next line is the geometric step up or the next free harmonic.
    lo, hi = 1.0, float(candidates[-1]) / float(candidates[0])

    def build(ratio: float) -> list[int]:
        chosen = [int(candidates[0])]
        step = 2 if odd_only else 1
        while True:
            nxt = max(chosen[-1] + step, math.ceil(chosen[-1] * ratio - 1e-9))
            if odd_only and nxt % 2 == 0:
                nxt += 1
            if nxt > candidates[-1]:
                return chosen
            chosen.append(nxt)

    # the largest ratio that still fits `count` lines puts the last one just below k_max
    for _ in range(60):
        mid = math.sqrt(lo * hi)
        if len(build(mid)) >= count:
            lo = mid
        else:
            hi = mid
    lines = build(lo)[:count]
    if lines[-1] != candidates[-1]:
        lines[-1] = int(candidates[-1])  # the band's top line is part of the band asked for
    return np.asarray(lines, dtype=int)


def _dense_signal(harmonics, weight, phases, n):
    spec = np.zeros(n // 2 + 1, dtype=complex)
    spec[harmonics] = 0.5 * n * weight * np.exp(1j * phases)
    return np.fft.irfft(spec, n)


def _crest(x: np.ndarray) -> float:
    return float(np.max(np.abs(x)) / np.sqrt(np.mean(x ** 2)))


@dataclass(frozen=True)
class Constraint:
    """One signal the excitation must keep below `limit`: Σ_k A_k gain_k cos(ω_k t + φ_k + shift_k),
    e.g. the position (gain 1, shift 0), the speed (ω, π/2), the acceleration (ω², π), or the boom's
    roll through a prior model G (|G|, ∠G)."""

    name: str
    gain: np.ndarray
    shift: np.ndarray
    limit: float

    def peak(self, harmonics, amplitudes, phases, n: int) -> float:
        return float(np.max(np.abs(_dense_signal(harmonics, amplitudes * self.gain, phases + self.shift, n))))


def _dense_size(harmonics) -> int:
    return max(256, 16 * 2 * int(np.max(harmonics)))


def lower_crest_factor(harmonics, weight, phases, *, iterations: int = 30,
                       norms=(4, 16, 64, 256), constraints: list[Constraint] | None = None) -> np.ndarray:
    """Phases that lower the peak of Σ weight_k cos(2π k n / N + φ_k), or with `constraints` the
    largest of their peaks over their limits (the signals of a multisine of amplitudes `weight`):
    iterative clipping (Van der Ouderaa, Schoukens & Renneboog 1988) of the most binding signal,
    then the L_p-norm descent of Guillaume et al. (1991) with p rising towards the peak norm, over
    every constrained signal at once (their normalised samples in one L_p norm), by L-BFGS with the
    gradient from one FFT per signal."""
    from scipy.optimize import minimize

    harmonics = np.asarray(harmonics, dtype=int)
    weight = np.asarray(weight, dtype=float)
    if constraints is None:
        constraints = [Constraint("signal", np.ones(harmonics.size), np.zeros(harmonics.size), 1.0)]
    n = _dense_size(harmonics)

    def worst(phi) -> float:
        return max(c.peak(harmonics, weight, phi, n) / c.limit for c in constraints)

    best = np.asarray(phases, dtype=float)
    best_cost = worst(best)
    ph = best
    for _ in range(int(iterations)):
        # clip the signal that binds now; keep its lines' phases (shifted back to the position's)
        c = max(constraints, key=lambda c: c.peak(harmonics, weight, ph, n) / c.limit)
        x = _dense_signal(harmonics, weight * c.gain, ph + c.shift, n)
        peak = np.max(np.abs(x))
        ph = np.angle(np.fft.rfft(np.clip(x, -0.8 * peak, 0.8 * peak))[harmonics]) - c.shift
        clipped_cost = worst(ph)
        if clipped_cost < best_cost:
            best, best_cost = ph, clipped_cost
    ph = best
    for p in norms:
        # the signals within reach of binding (a signal at under half its limit will not get there
        # by the phase changes of one stage; the final check below takes them all)
        ratios = [c.peak(harmonics, weight, ph, n) / c.limit for c in constraints]
        active = [c for c, r in zip(constraints, ratios) if r >= 0.5 * max(ratios)]

        def cost(phi, p=p, active=active):
            xs = [_dense_signal(harmonics, weight * c.gain / c.limit, phi + c.shift, n) for c in active]
            peak = max(float(np.max(np.abs(x))) for x in xs)
            total = 0.0
            grad = np.zeros(harmonics.size)
            for c, x in zip(active, xs):
                xn = x / peak  # scaled so |xn|^p stays finite for large p
                total += np.mean(np.abs(xn) ** p)
                g = np.fft.rfft(np.abs(xn) ** (p - 1) * np.sign(xn))[harmonics]
                # ∂x_n/∂φ_k = −w_k sin(2π k n / N + φ_k + s_k); Σ_n g_n sin(...) = Im(e^{j(φ_k+s_k)} conj(G_k))
                grad -= weight * c.gain / c.limit * np.imag(np.exp(1j * (phi + c.shift)) * np.conj(g)) / n
            return peak * total ** (1 / p), total ** (1 / p - 1) * grad

        ph = minimize(cost, ph, jac=True, method="L-BFGS-B", options={"maxiter": 200}).x
        value = worst(ph)
        if value < best_cost:
            best, best_cost = ph, value
    return np.mod(best, 2 * np.pi)


def prior_shape(frequencies_hz: np.ndarray, response, tolerance: float = 0.15) -> np.ndarray:
    """Relative line amplitudes that hold the boom's response down where a prior model `response`
    (callable f -> complex G) amplifies: 1 / max(1, |G|max / |G(f_1)|), |G|max the largest |G| within
    ±`tolerance` of each line's frequency (the prior's resonance may be that far off: the paper's
    analytic model missed it by 15 %), f_1 the lowest line. Never more than 1: lines near the
    anti-resonance keep the full amplitude, they are the ones the output hardly sees."""
    f = np.asarray(frequencies_hz, dtype=float)
    ref = abs(complex(np.asarray(response(f[:1]))[0]))
    if not (math.isfinite(ref) and ref > 0):
        raise IdentificationError("prior model: its response at the lowest line is zero or not finite")
    out = np.empty(f.size)
    for i, fi in enumerate(f):
        window = np.geomspace(fi / (1 + tolerance), fi * (1 + tolerance), 41)
        g = np.abs(np.asarray(response(window)))
        if not np.all(np.isfinite(g)):
            raise IdentificationError(f"prior model: its response near {fi:.4g} Hz is not finite")
        out[i] = 1.0 / max(1.0, float(g.max()) / ref)
    return out


def design_multisine(f_min_hz: float, f_max_hz: float, period_s: float, *, lines: int = 60,
                     peak_position: float, peak_speed: float | None = None,
                     peak_acceleration: float | None = None, peak_output: float | None = None,
                     output_response=None, offset: float = 0.0, spacing: str = "log",
                     shape: str | np.ndarray = "flat", odd_only: bool = False, seed: int = 0, trials: int = 3,
                     iterations: int = 30, margin: float = 0.95, prior_tolerance: float = 0.15) -> Multisine:
    """A multisine from f_min to f_max with `lines` harmonics of `period_s` (module docstring).

    The amplitudes follow `shape` ('flat': equal position amplitudes; 'flat_velocity': ∝ 1/f, equal
    speed on every line; 'prior': flat but held down where the prior model amplifies, see
    `prior_shape`; or an array, one relative amplitude per line) and are scaled by the largest
    factor that keeps |x − offset| ≤ margin·peak_position, |ẋ| ≤ margin·peak_speed,
    |ẍ| ≤ margin·peak_acceleration and the output predicted by the prior model `output_response`
    (callable f -> complex response, output per input unit) ≤ margin·peak_output (those given); the
    phases minimise the largest of these ratios. Seeded: the same arguments give the same signal."""
    for name, value in (("f_min_hz", f_min_hz), ("f_max_hz", f_max_hz), ("period_s", period_s),
                        ("peak_position", peak_position)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise IdentificationError(f"multisine: {name} must be positive and finite, got {value!r}")
    for name, value in (("peak_speed", peak_speed), ("peak_acceleration", peak_acceleration),
                        ("peak_output", peak_output)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise IdentificationError(f"multisine: {name} must be positive and finite, got {value!r}")
    needs_prior = peak_output is not None or (isinstance(shape, str) and shape == "prior")
    if needs_prior and output_response is None:
        raise IdentificationError("multisine: peak_output and shape 'prior' need the prior model (output_response)")
    if not (0 < prior_tolerance < 1):
        raise IdentificationError(f"multisine: prior_tolerance must lie in (0, 1), got {prior_tolerance!r}")
    if f_max_hz <= f_min_hz:
        raise IdentificationError(f"multisine: f_max_hz {f_max_hz} must exceed f_min_hz {f_min_hz}")
    if not (0 < margin <= 1):
        raise IdentificationError(f"multisine: margin must lie in (0, 1], got {margin!r}")
    if int(lines) < 1:
        raise IdentificationError(f"multisine: lines must be at least 1, got {lines!r}")
    k_min = max(1, math.ceil(f_min_hz * period_s - 1e-9))
    k_max = math.floor(f_max_hz * period_s + 1e-9)
    if k_max < k_min:
        raise IdentificationError(
            f"multisine: no harmonic of a {period_s:g} s period lies in {f_min_hz:g}..{f_max_hz:g} Hz "
            f"(the line spacing is {1 / period_s:.4g} Hz); lengthen the period")
    if f_min_hz * period_s < 1 - 1e-9:
        raise IdentificationError(
            f"multisine: f_min {f_min_hz:g} Hz is below the period's first harmonic {1 / period_s:.4g} Hz; "
            f"use a period of at least {1 / f_min_hz:.4g} s")
    if spacing == "log":
        harmonics = log_harmonics(k_min, k_max, int(lines), odd_only=odd_only)
    elif spacing == "linear":
        cand = np.arange(k_min, k_max + 1)
        if odd_only:
            cand = cand[cand % 2 == 1]
        idx = np.unique(np.rint(np.linspace(0, cand.size - 1, min(int(lines), cand.size))).astype(int))
        harmonics = cand[idx]
    else:
        raise IdentificationError(f"multisine: spacing must be 'log' or 'linear', got {spacing!r}")
    freqs = harmonics / period_s
    prior = None
    if output_response is not None:
        prior = np.asarray(output_response(freqs), dtype=complex)
        if prior.shape != freqs.shape or not np.all(np.isfinite(prior)):
            raise IdentificationError("multisine: the prior model's response must be finite, one value per line")
    if isinstance(shape, str):
        if shape == "flat":
            rel = np.ones(harmonics.size)
        elif shape == "flat_velocity":
            rel = freqs[0] / freqs
        elif shape == "prior":
            rel = prior_shape(freqs, output_response, prior_tolerance)
        else:
            raise IdentificationError(f"multisine: shape must be 'flat', 'flat_velocity', 'prior' or an array, "
                                      f"got {shape!r}")
    else:
        rel = np.asarray(shape, dtype=float)
        if rel.shape != harmonics.shape or not np.all(np.isfinite(rel)) or (rel < 0).any() or not rel.any():
            raise IdentificationError(f"multisine: a shape array needs {harmonics.size} finite non-negative "
                                      "values, not all zero (one per line)")
    omega = 2 * np.pi * freqs
    zeros = np.zeros(harmonics.size)
    constraints = [Constraint("position", np.ones(harmonics.size), zeros, peak_position)]
    if peak_speed is not None:
        constraints.append(Constraint("speed", omega, zeros + np.pi / 2, peak_speed))
    if peak_acceleration is not None:
        constraints.append(Constraint("acceleration", omega ** 2, zeros + np.pi, peak_acceleration))
    if peak_output is not None:
        constraints.append(Constraint("output", np.abs(prior), np.angle(prior), peak_output))
    n = _dense_size(harmonics)
    rng = np.random.default_rng(seed)
    best = None
    for _ in range(max(1, int(trials))):
        phases = lower_crest_factor(harmonics, rel, rng.uniform(0, 2 * np.pi, harmonics.size),
                                    iterations=int(iterations), constraints=constraints)
        scale = min(margin * c.limit / c.peak(harmonics, rel, phases, n) for c in constraints)
        if best is None or scale > best[0]:
            best = (scale, phases)
    scale, phases = best
    return Multisine(period_s, harmonics, rel * scale, phases, offset)


def multisine_for_actuator(limits: ActuatorLimits, f_min_hz: float, f_max_hz: float, period_s: float, *,
                           amplitude_fraction: float = 0.25, centre: float | None = None, **options
                           ) -> Multisine:
    """A multisine around `centre` (default: the middle of the range) that uses at most
    `amplitude_fraction` of the distance to the nearer end stop, and stays below the actuator's
    speed. A quarter by default: identification wants the small-signal (linear) behaviour about
    rest, and the end stops must never be met. `options` as `design_multisine`, e.g. a prior model
    of the boom (`output_response`) with `peak_output` (the boom's predicted peak roll, rad) and
    `shape='prior'`: a long boom swinging at its resonance must not reach the ground."""
    if not (0 < amplitude_fraction <= 1):
        raise IdentificationError(f"amplitude_fraction must lie in (0, 1], got {amplitude_fraction!r}")
    c = limits.centre if centre is None else float(centre)
    room = min(c - limits.position_min, limits.position_max - c)
    if room <= 0:
        raise IdentificationError(f"centre {c} lies outside the actuator's range "
                                  f"{limits.position_min}..{limits.position_max} {limits.unit}")
    return design_multisine(f_min_hz, f_max_hz, period_s, peak_position=amplitude_fraction * room,
                            peak_speed=limits.speed, offset=c, **options)
