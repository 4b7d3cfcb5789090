"""Non-parametric frequency response functions (FRF) from input/output samples on a uniform grid.

Two estimators, for the two kinds of experiment:

* **Periodic excitation** (multisine or periodic sweep, whole periods): each period is transformed
  exactly (no window, no leakage at the excited lines), the spectra are averaged over the M periods,
  and the period-to-period scatter gives, for every line, the sample variances of the input and
  output means and their covariance. The FRF is Ȳ/Ū with variance, to first order,

      σ²_G = (σ²_Y + |G|² σ²_U − 2 Re(conj(G) σ²_YU)) / |Ū|²,

  and Ū, Ȳ, σ²_U, σ²_Y, σ²_YU are kept for the errors-in-variables maximum-likelihood fit. The lines
  the input does not excite show what is not linear-periodic: output power there above the noise is
  nonlinear distortion or a periodic disturbance, and is reported.
* **Random excitation**: Welch averaging (Hann window, 50 % overlap) of the auto and cross spectra;
  H1 = S_uy/S_uu (unbiased by output noise) or H2 = S_yy/S_yu (unbiased by input noise), the
  coherence γ², and the variance of each line from the coherence (Bendat & Piersol):
  σ²_G = |G|² (1 − γ²) / (γ² n), with n the number of segments corrected for their overlap.

Spectra are scaled to the amplitude of a cosine (2/N · DFT), so |Ū| is the line's amplitude.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from boom_slope.identification.errors import IdentificationError

LOW_COHERENCE = 0.6
# A resonance's half-power bandwidth should hold this many frequency lines for the damping to be
# resolved; a Hann window's peak bias is about -(B_e / B_r)² / 3 (Bendat & Piersol), 2 % at 0.245.
MAX_BIAS = 0.02


@dataclass(frozen=True)
class FrequencyResponse:
    """A measured FRF: per line the frequency, the response G and the variance of its estimate
    (E|Ĝ − G|², circular complex). `averages` is the number of periods (or equivalent segments)
    behind an estimated variance, `variance_dof` the number of periods M when the variances are
    sample variances over M periods (the fit's cost test and covariance account for that), None when
    they are treated as known."""

    frequency_hz: np.ndarray
    response: np.ndarray
    variance: np.ndarray
    method: str = "given"
    averages: float | None = None
    variance_dof: int | None = None
    resolution_hz: float | None = None
    input_spectrum: np.ndarray | None = None
    output_spectrum: np.ndarray | None = None
    input_variance: np.ndarray | None = None
    output_variance: np.ndarray | None = None
    cross_variance: np.ndarray | None = None  # E[(Y - Ȳ) conj(U - Ū)] of the means
    coherence: np.ndarray | None = None
    harmonics: np.ndarray | None = None
    warnings: tuple[str, ...] = field(default=())
    input_name: str = "input"
    output_name: str = "output"
    # the records' DFT lines with their noise (co)variances (`lpm.Experiment`), for the ML fit with a
    # transient per record: the FRF above is then the records' combined LPM estimate, for view and export
    experiments: tuple | None = None

    def __post_init__(self):
        f = np.asarray(self.frequency_hz, dtype=float)
        g = np.asarray(self.response, dtype=complex)
        v = np.asarray(self.variance, dtype=float)
        object.__setattr__(self, "frequency_hz", f)
        object.__setattr__(self, "response", g)
        object.__setattr__(self, "variance", v)
        if f.ndim != 1 or g.shape != f.shape or v.shape != f.shape:
            raise IdentificationError(f"FRF: frequency, response and variance must be 1-D of one length, "
                                      f"got {f.shape}, {g.shape}, {v.shape}")
        if f.size == 0:
            raise IdentificationError("FRF has no frequency lines")
        for what, arr in (("frequency", f), ("response", g), ("variance", v)):
            bad = ~np.isfinite(arr)
            if bad.any():
                i = int(np.argmax(bad))
                raise IdentificationError(f"FRF: {int(bad.sum())} non-finite {what} value(s), the first "
                                          f"at line {i} ({f[i]!r} Hz)")
        if (f < 0).any() or (np.diff(f) <= 0).any():
            raise IdentificationError("FRF: frequencies must be non-negative and strictly increasing")
        if (v <= 0).any():
            i = int(np.argmax(v <= 0))
            raise IdentificationError(f"FRF: the variance must be positive on every line; line {i} "
                                      f"({f[i]:.6g} Hz) has {v[i]!r}")

    @classmethod
    def from_response(cls, frequency_hz, response, *, variance=None, std=None, **kwargs
                      ) -> FrequencyResponse:
        """An FRF known line by line (a simulation, another tool): give `variance` or `std`."""
        if (variance is None) == (std is None):
            raise IdentificationError("FRF: give exactly one of variance or std of the response")
        v = np.asarray(variance, dtype=float) if variance is not None else np.asarray(std, float) ** 2
        return cls(frequency_hz, response, v, **kwargs)

    @property
    def lines(self) -> int:
        return int(self.frequency_hz.size)

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(self.variance)

    @property
    def has_input_output(self) -> bool:
        return self.input_spectrum is not None and self.input_variance is not None

    def select(self, frequency_range: tuple[float, float] | None) -> FrequencyResponse:
        """The lines within `frequency_range` (Hz, inclusive)."""
        if frequency_range is None:
            return self
        lo, hi = frequency_range
        if not (lo < hi):
            raise IdentificationError(f"frequency range must be (low, high) with low < high, got {lo}, {hi}")
        keep = (self.frequency_hz >= lo) & (self.frequency_hz <= hi)
        if not keep.any():
            raise IdentificationError(
                f"no FRF line within {lo:.4g}..{hi:.4g} Hz (lines span {self.frequency_hz[0]:.4g}.."
                f"{self.frequency_hz[-1]:.4g} Hz)")
        changes: dict[str, Any] = {}
        for name in ("frequency_hz", "response", "variance", "input_spectrum", "output_spectrum",
                     "input_variance", "output_variance", "cross_variance", "coherence", "harmonics"):
            value = getattr(self, name)
            if value is not None:
                changes[name] = np.asarray(value)[keep]
        if self.experiments:
            exps = tuple(e.select((e.frequency_hz >= lo) & (e.frequency_hz <= hi)) for e in self.experiments)
            changes["experiments"] = tuple(e for e in exps if e.lines)
        return replace(self, **changes)


def _floor_variance(variance: np.ndarray, scale: np.ndarray) -> tuple[np.ndarray, bool]:
    """Noise-free data (a simulation) give variances at rounding level; keep them positive so the
    weights stay finite, and say so."""
    floor = (1e-12 * np.maximum(scale, np.finfo(float).tiny)) ** 2
    low = variance < floor
    return np.where(low, floor, variance), bool(low.any())


# Detected lines: a drop of this much between consecutive powers (sorted) that also puts the lines
# below it this far under the median of those above separates the excitation from the actuator's
# distortion (a servo's dead zone and a worm gear's stops at reversal put periodic power 25-40 dB
# below the excitation's on lines it never excited).
DISTORTION_STEP_DB = 10.0
DISTORTION_GAP_DB = 20.0


def excitation_lines(power: np.ndarray) -> np.ndarray:
    """Which of the lines with periodic input power `power` are the excitation's (bool mask): all,
    unless the sorted powers drop by DISTORTION_STEP_DB at a point below which every line lies
    DISTORTION_GAP_DB under the median of the lines above it."""
    power = np.asarray(power, dtype=float)
    level = 10 * np.log10(np.maximum(power, np.finfo(float).tiny))
    order = np.argsort(level)[::-1]
    ranked = level[order]
    for i in range(ranked.size - 1):
        if (ranked[i] - ranked[i + 1] >= DISTORTION_STEP_DB
                and ranked[i + 1] <= np.median(ranked[: i + 1]) - DISTORTION_GAP_DB):
            keep = np.zeros(power.size, dtype=bool)
            keep[order[: i + 1]] = True
            return keep
    return np.ones(power.size, dtype=bool)


def periodic_frf(u, y, sample_rate: float, period_samples: int, *, harmonics=None, skip_periods: int = 0,
                 input_response=None, output_response=None, min_snr: float = 100.0,
                 input_floor: float = 0.0, output_floor: float = 0.0,
                 input_name: str = "input", output_name: str = "output") -> FrequencyResponse:
    """The FRF of a periodic experiment on a uniform grid (module docstring).

    `u`, `y`: samples at `sample_rate`; `period_samples`: samples per excitation period;
    `harmonics`: the excited DFT lines of one period (integers, k / period Hz), else detected as the
    lines whose input amplitude stands `min_snr` (power ratio) above its period-to-period scatter;
    `skip_periods`: leading periods dropped (transient); `input_response`, `output_response`: callables
    f -> (complex) response of the resampling at the excited lines, divided out of the spectra there
    (the lines are detected first: the detection compares each line with its own scatter, which no
    scale changes); `input_floor`, `output_floor`: a variance of every line's mean spectrum that the
    averaging over periods does not lower, added to the scatter's (a converter's resolution: a
    periodic signal quantized the same way every period has the same error every period)."""
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if u.shape != y.shape or u.ndim != 1:
        raise IdentificationError(f"'{input_name}' has {u.size} samples and '{output_name}' {y.size}: "
                                  "periodic FRF needs both on one grid (unequal lengths)")
    n = int(period_samples)
    if n < 4:
        raise IdentificationError(f"a period of {n} samples is too short; need at least 4")
    total = u.size // n
    m = total - int(skip_periods)
    period = n / sample_rate
    if m < 2:
        raise IdentificationError(
            f"only {total} whole period(s) of {period:.6g} s in {u.size / sample_rate:.6g} s of data, "
            f"{int(skip_periods)} skipped as transient: need at least 2 more (4 or more for a reliable "
            "uncertainty and cost test); record longer")
    start = int(skip_periods) * n
    up = u[start:start + m * n].reshape(m, n)
    yp = y[start:start + m * n].reshape(m, n)
    if np.ptp(up) == 0:
        raise IdentificationError(f"input '{input_name}' is constant ({up[0, 0]:.6g}) over the periods "
                                  "used: there is no excitation")
    scale = 2.0 / n
    uk = np.fft.rfft(up, axis=1) * scale
    yk = np.fft.rfft(yp, axis=1) * scale
    freqs = np.fft.rfftfreq(n, 1.0 / sample_rate)
    u_mean = uk.mean(axis=0)
    y_mean = yk.mean(axis=0)
    du = uk - u_mean
    dy = yk - y_mean
    var_u = (np.abs(du) ** 2).sum(axis=0) / (m - 1) / m
    var_y = (np.abs(dy) ** 2).sum(axis=0) / (m - 1) / m
    cov_yu = (dy * np.conj(du)).sum(axis=0) / (m - 1) / m
    nyquist = n // 2
    warnings: list[str] = []
    if harmonics is None:
        candidates = np.arange(1, nyquist if n % 2 == 0 else nyquist + 1)
        power = np.abs(u_mean[candidates]) ** 2
        excited = (power > min_snr * var_u[candidates]) & (power > 1e-10 * power.max())
        lines = candidates[excited]
        if lines.size == 0:
            raise IdentificationError(
                f"input '{input_name}' carries no periodic excitation with period {period:.6g} s: no line "
                f"stands {10 * math.log10(min_snr):.0f} dB above its period-to-period scatter; check the "
                "period, and that the excitation was running")
        keep = excitation_lines(np.abs(u_mean[lines]) ** 2)
        if not keep.all():
            warnings.append(
                f"{int((~keep).sum())} line(s) with periodic input power {DISTORTION_GAP_DB:.0f} dB or more below "
                "the excitation's (the actuator's own distortion, periodic like the excitation) are not used as "
                "excited lines; give the excitation's description (--excitation) to name its lines exactly")
            lines = lines[keep]
    else:
        lines = np.unique(np.asarray(harmonics, dtype=int))
        if lines.size == 0 or lines[0] < 1 or lines[-1] >= (nyquist if n % 2 == 0 else nyquist + 1):
            raise IdentificationError(
                f"excited harmonics must lie in 1..{nyquist - 1 if n % 2 == 0 else nyquist} for a period "
                f"of {n} samples, got {lines.min() if lines.size else 'none'}..{lines.max() if lines.size else ''}")
        power = np.abs(u_mean[lines]) ** 2
        dead = power <= 1e-10 * max(power.max(), np.finfo(float).tiny)
        if dead.all():
            raise IdentificationError(f"input '{input_name}' has no power at the given excited lines "
                                      "(zero excitation)")
        if dead.any():
            warnings.append(f"{int(dead.sum())} of the given excited lines carry no input power; dropped")
            lines = lines[~dead]
    uu, yy = u_mean[lines], y_mean[lines]
    for name, value in (("input_floor", input_floor), ("output_floor", output_floor)):
        if not (math.isfinite(value) and value >= 0):
            raise IdentificationError(f"{name} must be a finite variance ≥ 0, got {value!r}")
    vu, vy, cyu = var_u[lines] + input_floor, var_y[lines] + output_floor, cov_yu[lines]
    ru = np.ones(lines.size) if input_response is None else np.asarray(input_response(freqs[lines]))
    ry = np.ones(lines.size) if output_response is None else np.asarray(output_response(freqs[lines]))
    uu, yy = uu / ru, yy / ry
    vu, vy = vu / np.abs(ru) ** 2, vy / np.abs(ry) ** 2
    cyu = cyu / (ry * np.conj(ru))
    g = yy / uu
    var_g = (vy + np.abs(g) ** 2 * vu - 2 * np.real(np.conj(g) * cyu)) / np.abs(uu) ** 2
    var_g = np.maximum(var_g, 0.0)
    var_g, floored = _floor_variance(var_g, np.abs(g))
    vu, _ = _floor_variance(vu, np.abs(uu))
    vy, _ = _floor_variance(vy, np.abs(yy))
    if floored:
        warnings.append("the period-to-period scatter is at rounding level on some lines (noise-free "
                        "data?): their variance is floored and the uncertainties there mean little")
    if m < 4:
        warnings.append(f"only {m} periods: the noise variances rest on {m - 1} degrees of freedom; "
                        "record at least 4 (better 6 or more) periods for a reliable uncertainty")
    # What the input does not excite, within the excited band, tells of distortion or disturbances.
    band = np.arange(lines[0], lines[-1] + 1)
    quiet = np.setdiff1d(band, lines)
    if quiet.size >= 10 and m >= 3:
        ratio = np.abs(y_mean[quiet]) ** 2 / np.maximum(var_y[quiet], np.finfo(float).tiny)
        above = ratio > 10.0  # pure noise exceeds this with probability < 2 % for M >= 3
        if above.mean() > 0.1:
            level = np.sqrt(np.mean(np.abs(y_mean[quiet[above]]) ** 2) / np.mean(np.abs(y_mean[lines]) ** 2))
            warnings.append(
                f"the output has periodic power above the noise at {int(above.sum())} of {quiet.size} "
                f"non-excited lines ({20 * math.log10(level):.0f} dB below the excited lines): nonlinear "
                "distortion or a periodic disturbance; lower the amplitude, or read the uncertainty as "
                "a lower bound")
    # A transient (the boom still ringing from the start) makes the first period used stand out.
    if m >= 3 and lines.size >= 10:
        spread = np.sum(np.abs(dy[:, lines]) ** 2, axis=1)  # per period, over the excited lines
        ratio = spread[0] / max(float(np.median(spread[1:])), np.finfo(float).tiny)
        if ratio > 2.5:  # each spread is ~χ² with 2F degrees of freedom: 2.5× is > 4σ for F ≥ 10
            warnings.append(f"the first period used differs from the mean {ratio:.1f}× more than the others do: "
                            "a transient; skip more periods (skip_periods, --skip-periods)")
    periodic_power = float(np.sum(np.abs(u_mean[lines]) ** 2))
    scatter = float(np.sum(var_u[lines])) * m  # per-period variance
    if scatter > 0.1 * periodic_power:
        warnings.append(f"input '{input_name}' varies from period to period ({100 * scatter / periodic_power:.0f} % "
                        f"of its periodic power): is the period {period:.6g} s right?")
    return FrequencyResponse(
        freqs[lines], g, var_g, method="periodic", averages=float(m), variance_dof=m,
        resolution_hz=1.0 / period, input_spectrum=uu, output_spectrum=yy, input_variance=vu,
        output_variance=vy, cross_variance=cyu, harmonics=lines, warnings=tuple(warnings),
        input_name=input_name, output_name=output_name)


def equivalent_averages(window: np.ndarray, step: int, segments: int) -> float:
    """Welch's number of independent averages for `segments` overlapping by `len(window) - step`:
    K / (1 + 2 Σ_j (1 − j/K) c(j)²), c(j) the window's correlation with itself shifted j steps."""
    w2 = float(np.sum(window ** 2))
    total = 0.0
    for j in range(1, segments):
        shift = j * step
        if shift >= window.size:
            break
        c = float(np.sum(window[:-shift] * window[shift:])) / w2
        total += (1 - j / segments) * c * c
    return segments / (1 + 2 * total)


def welch_frf(u, y, sample_rate: float, segment_samples: int, *, estimator: str = "H1",
              overlap: float = 0.5, frequency_range: tuple[float, float] | None = None,
              input_response=None, output_response=None, input_name: str = "input",
              output_name: str = "output") -> FrequencyResponse:
    """The FRF of a random-excitation experiment by Welch averaging (module docstring). Lines with
    f > 0 within `frequency_range`, else those where the input's spectrum lies within 30 dB of its
    peak."""
    from scipy import signal

    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if u.shape != y.shape or u.ndim != 1:
        raise IdentificationError(f"'{input_name}' has {u.size} samples and '{output_name}' {y.size}: "
                                  "the Welch FRF needs both on one grid (unequal lengths)")
    est = estimator.upper()
    if est not in ("H1", "H2"):
        raise IdentificationError(f"estimator must be H1 or H2, got {estimator!r}")
    nper = int(segment_samples)
    if nper < 16:
        raise IdentificationError(f"segments of {nper} samples are too short; need at least 16")
    if u.size < 2 * nper:
        raise IdentificationError(
            f"{u.size / sample_rate:.6g} s of data hold fewer than two segments of {nper / sample_rate:.6g} s; "
            "record longer or use shorter segments")
    if np.ptp(u) == 0:
        raise IdentificationError(f"input '{input_name}' is constant ({u[0]:.6g}): there is no excitation")
    noverlap = round(overlap * nper)
    kwargs = dict(fs=sample_rate, window="hann", nperseg=nper, noverlap=noverlap, detrend="constant")
    f, puu = signal.welch(u, **kwargs)
    _, pyy = signal.welch(y, **kwargs)
    _, puy = signal.csd(u, y, **kwargs)  # E[conj(U) Y]
    # a measured U' = r_u U (resampling, sample composition: complex) gives S_u'u' = |r_u|² S_uu and
    # S_u'y = conj(r_u) S_uy; likewise for the output
    if input_response is not None:
        ru = np.asarray(input_response(f))
        puu, puy = puu / np.abs(ru) ** 2, puy / np.conj(ru)
    if output_response is not None:
        ry = np.asarray(output_response(f))
        pyy, puy = pyy / np.abs(ry) ** 2, puy / ry
    if frequency_range is None:
        keep = (f > 0) & (puu >= 1e-3 * puu[1:].max())
    else:
        lo, hi = frequency_range
        keep = (f > 0) & (f >= lo) & (f <= hi)
    if not keep.any():
        raise IdentificationError("no Welch line with f > 0 in the frequency range")
    f, puu, pyy, puy = f[keep], puu[keep], pyy[keep], puy[keep]
    if (puu <= 0).all():
        raise IdentificationError(f"input '{input_name}' has no power in the band: there is no excitation")
    with np.errstate(divide="ignore", invalid="ignore"):
        coherence = np.clip(np.abs(puy) ** 2 / (puu * pyy), 0.0, 1.0)
        g = puy / puu if est == "H1" else pyy / np.conj(puy)
    if not np.isfinite(g).all():
        raise IdentificationError(f"the {est} estimate is undefined on some lines (no input or output power "
                                  "there); narrow the frequency range")
    step = nper - noverlap
    segments = 1 + (u.size - nper) // step
    n_eff = equivalent_averages(signal.get_window("hann", nper), step, segments)
    with np.errstate(divide="ignore"):
        var_g = np.abs(g) ** 2 * (1 - coherence) / (np.maximum(coherence, 1e-300) * n_eff)
    var_g, floored = _floor_variance(var_g, np.abs(g))
    warnings: list[str] = []
    if floored:
        warnings.append("the coherence is 1 to rounding on some lines (noise-free data?): their variance "
                        "is floored and the uncertainties there mean little")
    low = coherence < LOW_COHERENCE
    if low.mean() > 0.2:
        warnings.append(
            f"the coherence is below {LOW_COHERENCE} on {int(low.sum())} of {low.size} lines "
            f"({f[low][0]:.3g}..{f[low][-1]:.3g} Hz): raise the excitation there, average more segments "
            "(a longer record), or use a periodic multisine; with the loop closed H1 is biased")
    return FrequencyResponse(
        f, g, var_g, method=est, averages=n_eff, variance_dof=None, resolution_hz=sample_rate / nper,
        coherence=coherence, warnings=tuple(warnings), input_name=input_name, output_name=output_name)


def resolution_warnings(frf: FrequencyResponse, natural_frequency_hz: float | None,
                        damping_ratio: float | None) -> list[str]:
    """Warnings when the FRF's lines cannot resolve a resonance at `natural_frequency_hz` with
    `damping_ratio` (from the fit): Welch leakage biases the peak, and too few periodic lines in the
    half-power band leave the damping poorly determined. Each says what to change."""
    if natural_frequency_hz is None or damping_ratio is None or frf.resolution_hz is None:
        return []
    if frf.experiments and any(getattr(e, "transient", False) for e in frf.experiments):
        return []  # the fit uses each record's DFT lines and its leakage model: no window, no line count
    if not (0 < damping_ratio < 1) or natural_frequency_hz <= 0:
        return []
    bandwidth = 2 * damping_ratio * natural_frequency_hz  # half-power bandwidth B_r
    df = frf.resolution_hz
    out = []
    if frf.method in ("H1", "H2"):
        enbw = 1.5 * df  # Hann window
        bias = (enbw / bandwidth) ** 2 / 3
        if bias > MAX_BIAS:
            need_s = 1.5 / (math.sqrt(3 * MAX_BIAS) * bandwidth)
            out.append(
                f"frequency resolution {df:.3g} Hz (Hann window, {enbw:.3g} Hz noise bandwidth) is too coarse "
                f"for the resonance at {natural_frequency_hz:.3g} Hz with ζ ≈ {damping_ratio:.3g} (half-power "
                f"bandwidth {bandwidth:.3g} Hz): leakage flattens the peak by about {100 * bias:.0f} % and "
                f"overstates the damping; use segments of at least {need_s:.0f} s, or a periodic multisine")
    else:
        lo, hi = natural_frequency_hz - bandwidth / 2, natural_frequency_hz + bandwidth / 2
        inside = int(np.sum((frf.frequency_hz >= lo) & (frf.frequency_hz <= hi)))
        if inside < 2:
            need_s = 2.0 / bandwidth
            out.append(
                f"only {inside} excited line(s) within the resonance's half-power band {lo:.3g}..{hi:.3g} Hz "
                f"(ζ ≈ {damping_ratio:.3g}): the damping rests on few lines; use a period of at least "
                f"{need_s:.0f} s or put more lines near {natural_frequency_hz:.3g} Hz")
    return out
