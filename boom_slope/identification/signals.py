"""Measured time series: checks, and resampling onto one uniform grid before any FFT.

On the machine the actuator position (motor controller, ~50 Hz) and the boom roll (roll estimator,
~20 Hz) arrive at different rates, with jitter, sometimes with dropouts. The FFT needs both on one
uniform grid, so each signal is linearly interpolated at its own true sample times onto a common
grid (the span both signals cover; the faster signal's rate, or an integer number of samples per
excitation period). This is said plainly because it is not free:

* Linear interpolation of a signal sampled every T seconds acts, in the band well below 1/T, on
  average as the zero-phase filter sinc²(f T) (the spectrum of the triangle kernel), and images
  of the signal at k/T ± f fold back onto f wherever the grid's rate and 1/T are commensurate.
  Two signals at different native rates are therefore attenuated differently, which would bias the
  FRF by sinc²(f T_y) / sinc²(f T_u) (18 % at 5 Hz for 20 Hz vs 100 Hz), plus the folded images
  (0.1 % at 2 Hz for 20 Hz onto 50 Hz).
* For a periodic experiment the correction is exact: `UniformSignal.tone_response` interpolates a
  unit tone at each excited frequency from the signal's own sample times exactly as the signal was
  interpolated, and measures what reaches that line of the grid's DFT (attenuation, folded images,
  fractional offsets and jitter included); the periodic FRF divides each line's spectra by it.
  Welch (random excitation) divides by the mean response sinc²(f T) instead, a first-order
  correction (`UniformSignal.interpolation_response`).
* A signal already sampled on the grid (a uniform CSV, the simulator at a fixed rate) is taken as
  it is: no interpolation, no correction.
* A gap longer than `max_gap` (default five median intervals) is refused rather than bridged by a
  straight line that would invent data; the periodic estimator instead drops the periods it falls
  in (`allow_gaps`: the gaps are reported, and every period is a complete experiment of its own).
* A sample need not be the signal at its own time stamp. The roll estimator pairs the latest left
  and right ranges, which were taken up to a ping period apart, stamps the pair with the newer one,
  and each range was taken a sensor latency before its stamp: its roll is
  w_L θ(t − a_L − λ) + w_R θ(t − a_R − λ) with the ages a_L, a_R it publishes. Left uncorrected
  that is a delay of about half a ping period plus the latency (40 ms on the lab set-up) and an
  attenuation cos(ω (a_L − a_R) / 2): enough to put the anti-resonance's zeros into the right
  half-plane. A `SampleComposition` (per sample the lags, and the weights) describes it; the tone
  responses above then sample each tone as the signal was composed, so the FRF is that of the
  underlying signal. A known transport delay is the one-lag case (`SampleComposition.delay`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from boom_slope.identification.errors import IdentificationError


def check_series(name: str, t, x) -> tuple[np.ndarray, np.ndarray]:
    """`(t, x)` as float arrays after checking what every estimator needs: 1-D, equal lengths, at
    least 8 samples, all finite, time strictly increasing. The error names the signal and where."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if t.ndim != 1 or x.ndim != 1:
        raise IdentificationError(f"signal '{name}': time and values must be 1-D, got shapes {t.shape} "
                                  f"and {x.shape}")
    if t.size != x.size:
        raise IdentificationError(f"signal '{name}': {t.size} time stamps but {x.size} values "
                                  "(unequal lengths)")
    if t.size < 8:
        raise IdentificationError(f"signal '{name}': only {t.size} samples; need at least 8")
    for what, arr in (("time", t), ("value", x)):
        bad = ~np.isfinite(arr)
        if bad.any():
            i = int(np.argmax(bad))
            when = f" (t = {t[i]:.6g} s)" if what == "value" and math.isfinite(t[i]) else ""
            raise IdentificationError(
                f"signal '{name}': {int(bad.sum())} non-finite {what} sample(s), the first at index {i}"
                f"{when}: {arr[i]!r}; remove or repair them before identifying")
    dt = np.diff(t)
    if (dt <= 0).any():
        i = int(np.argmax(dt <= 0))
        raise IdentificationError(f"signal '{name}': time does not increase at index {i + 1} "
                                  f"(t = {t[i]:.6g} s then {t[i + 1]:.6g} s)")
    return t, x


@dataclass(frozen=True)
class SampleComposition:
    """How each sample of a signal is made of the underlying signal x: sample i is
    Σ_m weights[m] · x(t_i − lags[i, m]), t_i its time stamp (module docstring). `weights` sum to 1
    for a signal in the same unit as x."""

    lags: np.ndarray  # s, shape (samples, terms)
    weights: np.ndarray  # shape (terms,)
    description: str = ""

    def __post_init__(self):
        lags = np.asarray(self.lags, dtype=float)
        if lags.ndim == 1:
            lags = lags[:, None]
        weights = np.atleast_1d(np.asarray(self.weights, dtype=float))
        object.__setattr__(self, "lags", lags)
        object.__setattr__(self, "weights", weights)
        if lags.ndim != 2 or lags.shape[1] != weights.size:
            raise IdentificationError(f"sample composition: lags of shape {lags.shape} do not match "
                                      f"{weights.size} weight(s)")
        if not (np.all(np.isfinite(lags)) and np.all(np.isfinite(weights))):
            bad = int(np.argmax(~np.isfinite(lags).all(axis=1))) if not np.all(np.isfinite(lags)) else None
            where = f" (the first at sample {bad})" if bad is not None else ""
            raise IdentificationError(f"sample composition: non-finite lags or weights{where}")

    @classmethod
    def delay(cls, samples: int, delay: float) -> SampleComposition:
        """Every sample is the signal `delay` seconds before its stamp (a known transport delay)."""
        return cls(np.full((int(samples), 1), float(delay)), np.ones(1), f"delayed {delay:.4g} s")

    def delayed(self, delay: float) -> SampleComposition:
        """The same composition with every lag `delay` seconds longer."""
        return SampleComposition(self.lags + float(delay), self.weights,
                                 f"{self.description}, delayed {delay:.4g} s" if self.description
                                 else f"delayed {delay:.4g} s")

    def select(self, keep) -> SampleComposition:
        return SampleComposition(self.lags[keep], self.weights, self.description)

    def tone(self, omega: float, t: np.ndarray, t_ref: float) -> np.ndarray:
        """The samples a unit tone exp(jω (τ − t_ref)) gives at stamps `t`."""
        return np.exp(1j * omega * (t - t_ref)) * (np.exp(-1j * omega * self.lags) @ self.weights)

    def mean_response(self, frequency_hz) -> np.ndarray:
        """The composition's average response at `frequency_hz`: mean_i Σ_m w_m exp(−jω lag_im)."""
        f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
        return np.array([np.mean(np.exp(-2j * np.pi * fi * self.lags) @ self.weights) for fi in f])


@dataclass(frozen=True)
class UniformSignal:
    """A signal on a uniform grid `start + k / sample_rate`, and how it got there."""

    name: str
    start: float
    sample_rate: float
    values: np.ndarray
    native_rate: float  # Hz, 1 / median interval of the original samples
    jitter: float  # std of the original intervals over their median
    interpolated: bool  # False when the original samples already lay on the grid
    native_times: np.ndarray | None = None  # s, the original sample times when interpolated
    composition: SampleComposition | None = None  # how each original sample was made (None: x(t_i))
    gaps: tuple[tuple[float, float], ...] = ()  # s, intervals without samples longer than max_gap

    def interpolation_response(self, frequency_hz) -> np.ndarray:
        """Mean frequency response of the resampling at `frequency_hz`: sinc²(f / native_rate) when
        interpolated linearly (else 1), times the composition's mean response (complex) if any."""
        f = np.asarray(frequency_hz, dtype=float)
        out = np.sinc(f / self.native_rate) ** 2 if self.interpolated else np.ones_like(f)
        if self.composition is not None:
            out = out * self.composition.mean_response(f).reshape(np.shape(f))
        return out

    def tone_response(self, frequency_hz, first, count: int) -> np.ndarray:
        """Exact response of the resampling to a unit tone at each of `frequency_hz`, as seen by the
        DFT of grid samples first … first+count−1 (whole periods of those tones; `first` may be a
        sequence of such starts, `count` samples each): the tone is sampled at the native times
        (composed as the samples were), interpolated onto the grid as the signal was, and correlated
        with the tone on the grid. 1 for a signal taken as it was."""
        f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
        if not self.interpolated and self.composition is None:
            return np.ones(f.size, dtype=complex)
        index = np.concatenate([np.arange(a, a + count) for a in np.atleast_1d(first)])
        grid_t = self.start + index / self.sample_rate
        tn = self.native_times if self.interpolated else grid_t
        comp = self.composition
        if comp is not None and not self.interpolated:
            comp = comp.select(index)
        out = np.empty(f.size, dtype=complex)
        for i, fi in enumerate(f):
            w = 2 * np.pi * fi
            # relative to the grid's first sample, so the phases stay accurate for long records
            tone = np.exp(1j * w * (tn - grid_t[0])) if comp is None else comp.tone(w, tn, grid_t[0])
            if self.interpolated:
                tone = np.interp(grid_t, tn, tone.real) + 1j * np.interp(grid_t, tn, tone.imag)
            out[i] = np.mean(tone * np.exp(-1j * w * (grid_t - grid_t[0])))
        return out


@dataclass(frozen=True)
class Grid:
    start: float
    sample_rate: float
    samples: int

    @property
    def times(self) -> np.ndarray:
        return self.start + np.arange(self.samples) / self.sample_rate


def native_rate(t: np.ndarray) -> float:
    return 1.0 / float(np.median(np.diff(t)))


def common_grid(series: list[tuple[str, np.ndarray]], *, sample_rate: float | None = None,
                period: float | None = None) -> Grid:
    """A uniform grid over the span every series covers. Its rate is `sample_rate`, else the fastest
    native rate; with an excitation `period` the rate is raised to a whole number of samples per
    period so the periods can be cut exactly."""
    start = max(float(t[0]) for _, t in series)
    end = min(float(t[-1]) for _, t in series)
    if end <= start:
        spans = ", ".join(f"'{n}' {t[0]:.6g}..{t[-1]:.6g} s" for n, t in series)
        raise IdentificationError(f"the signals do not overlap in time ({spans})")
    fs = float(sample_rate) if sample_rate else max(native_rate(t) for _, t in series)
    if not (math.isfinite(fs) and fs > 0):
        raise IdentificationError(f"sample rate must be positive and finite, got {fs!r}")
    if period is not None:
        if not (math.isfinite(period) and period > 0):
            raise IdentificationError(f"excitation period must be positive and finite, got {period!r}")
        per_period = math.ceil(period * fs * (1 - 1e-7))  # a rate from median intervals is rounded
        fs = per_period / period
    # tolerance: a sample that sits at the very end of the span up to rounding still counts
    samples = math.floor((end - start) * fs * (1 + 1e-12) + 1e-9) + 1
    return Grid(start, fs, samples)


def resample(name: str, t: np.ndarray, x: np.ndarray, grid: Grid, *, max_gap: float | None = None,
             composition: SampleComposition | None = None, allow_gaps: bool = False) -> UniformSignal:
    """`x(t)` on `grid`: taken as it is when its samples already lie on the grid, else linearly
    interpolated at its true sample times (module docstring). `composition`: how each sample was
    made, one row of lags per sample of `t`. A gap longer than `max_gap` is refused, or with
    `allow_gaps` listed in the result (the caller must not use the grid samples within it)."""
    t, x = check_series(name, t, x)
    if composition is not None and composition.lags.shape[0] != t.size:
        raise IdentificationError(f"signal '{name}': its sample composition has {composition.lags.shape[0]} "
                                  f"rows for {t.size} samples")
    dt = np.diff(t)
    median_dt = float(np.median(dt))
    rate = 1.0 / median_dt
    jitter = float(np.std(dt) / median_dt)
    grid_end = grid.start + (grid.samples - 1) / grid.sample_rate
    limit = 5.0 * median_dt if max_gap is None else float(max_gap)
    lo = max(int(np.searchsorted(t, grid.start, side="right")) - 1, 0)
    hi = min(int(np.searchsorted(t, grid_end, side="left")), t.size - 1)
    inside = dt[lo:hi]
    gaps: tuple[tuple[float, float], ...] = ()
    if inside.size and inside.max() > limit and allow_gaps:
        gaps = tuple((float(t[i]), float(t[i + 1])) for i in lo + np.flatnonzero(inside > limit))
    elif inside.size and inside.max() > limit:
        i = lo + int(np.argmax(inside))
        raise IdentificationError(
            f"signal '{name}' has a gap of {dt[i]:.3g} s at t = {t[i]:.6g} s ({dt[i] / median_dt:.0f}× "
            f"its median interval {median_dt:.3g} s): interpolating across it would invent data; "
            f"use a record without it (start/end) or allow gaps up to that length (max_gap)")
    position = (t - grid.start) * grid.sample_rate
    index = np.rint(position)
    on_grid = np.abs(position - index) < 1e-6
    # Already uniform at the grid's rate: take the samples, no interpolation and no correction.
    first = int(np.searchsorted(index, 0))
    sel = index[first:first + grid.samples]
    if (sel.size == grid.samples and on_grid[first:first + grid.samples].all()
            and np.array_equal(sel, np.arange(grid.samples))):
        comp = None if composition is None else composition.select(slice(first, first + grid.samples))
        return UniformSignal(name, grid.start, grid.sample_rate, x[first:first + grid.samples].copy(),
                             rate, jitter, interpolated=False, composition=comp, gaps=gaps)
    values = np.interp(grid.times, t, x)
    return UniformSignal(name, grid.start, grid.sample_rate, values, rate, jitter, interpolated=True,
                         native_times=t, composition=composition, gaps=gaps)
