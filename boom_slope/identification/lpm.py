"""The Local Polynomial Method (Pintelon & Schoukens, *System Identification: a Frequency Domain
Approach*, 2nd ed., ch. 7): the FRF and the noise variance of an experiment with *arbitrary*
excitation (a swept sine, a step, noise, operating data), one record or several, from the DFT of
each whole record.

Around every DFT line k the response and the leakage (transient) term are smooth, so on the
2n + 1 lines k + r, r = −n … n,

    Y(k + r) = Σ_(i≤R) g_i r^i · D(k + r) + Σ_(i≤R) t_i r^i + V(k + r)

with D the driving signal (the input, or a known reference in closed loop), and the 2(R + 1)
complex g_i, t_i are found by linear least squares. Ĝ(k) = g_0; the residuals, with
q = 2n + 1 − 2(R + 1) degrees of freedom, give the noise variance σ̂²_V(k) = eᴴe / q (unbiased when
the noise is locally white), and var Ĝ(k) = σ̂²_V(k) [(KᴴK)⁻¹]_00.

In closed loop the input is correlated with the output noise and Y/U is biased towards −1/C. With a
reference r (the excitation added to the loop, uncorrelated with the noise) both Y and U are
regressed on R (the joint input-output, or indirect, estimate): Ĝ = Ĝ_yr / Ĝ_ur, and the residuals
give the 2 × 2 noise covariance of (Y, U), which the errors-in-variables fit then weighs.

The DFT lines themselves (U(k), Y(k), σ̂²_Y(k), σ̂²_U(k), σ̂²_YU(k)) are kept as an `Experiment` for
the maximum-likelihood fit, which models the transient as I(Ω)/D(Ω) (a polynomial per record) beside
the plant N(Ω)/D(Ω): the parametric fit then uses every line once, with the LPM's noise variances
and not its (correlated, smoothed) FRF.

Spectra are scaled to the amplitude of a cosine (2/N · DFT), as in `frf`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from boom_slope.identification.errors import IdentificationError

DEFAULT_DEGREE = 2
# q = 2n + 1 − 2(R + 1) = 5 residual degrees of freedom with R = 2: the sample-ML efficiency loss
# (q + 1 − 2)/(q + 1 − 3) = 4/3 in variance stays small, and the window (11 lines) is narrow enough
# for a resonance a few lines wide.
DEFAULT_HALF_WIDTH = 5


@dataclass(frozen=True)
class Experiment:
    """One record's DFT lines for the fit: frequency (Hz), input and output spectra and the noise
    (co)variances of each line (E|V_Y|², E|V_U|², E[V_Y conj(V_U)]), and the residual degrees of
    freedom of those variance estimates (None: known)."""

    frequency_hz: np.ndarray
    input_spectrum: np.ndarray
    output_spectrum: np.ndarray
    output_variance: np.ndarray
    input_variance: np.ndarray
    cross_variance: np.ndarray
    dof: int | None
    name: str = "record"
    transient: bool = True  # a record of arbitrary excitation: its leakage is fitted; False: periodic steady state

    def select(self, keep) -> Experiment:
        return Experiment(self.frequency_hz[keep], self.input_spectrum[keep], self.output_spectrum[keep],
                          self.output_variance[keep], self.input_variance[keep], self.cross_variance[keep],
                          self.dof, self.name, self.transient)

    @classmethod
    def from_periodic(cls, frf, name: str = "record") -> Experiment:
        """A periodic FRF's averaged spectra and their variances (steady state: no transient term)."""
        if not frf.has_input_output:
            raise IdentificationError("a periodic experiment needs the FRF's input and output spectra")
        cross = frf.cross_variance if frf.cross_variance is not None else np.zeros(frf.lines, dtype=complex)
        return cls(frf.frequency_hz, frf.input_spectrum, frf.output_spectrum, frf.output_variance,
                   frf.input_variance, cross, frf.variance_dof, name, transient=False)

    @property
    def lines(self) -> int:
        return int(self.frequency_hz.size)


@dataclass(frozen=True)
class LocalPolynomialEstimate:
    """The LPM of one record on the lines `line` (DFT indices): Ĝ, its variance, the output and input
    noise (co)variances, the transient's estimate, and the coherence-like share of the output line
    that the input explains, |ĜU|² / (|ĜU|² + σ̂²_Y)."""

    frequency_hz: np.ndarray
    line: np.ndarray
    response: np.ndarray
    variance: np.ndarray
    experiment: Experiment
    transient: np.ndarray
    coherence: np.ndarray
    dof: int  # of the noise variances (the smoothed estimate's equivalent)
    model_error: np.ndarray  # lines whose local residual is the polynomial's misfit, not noise


# The noise spectrum is taken as smooth over this many lines either side: near a resonance a few
# lines wide the local polynomial cannot follow G (or the transient) and its residual there is model
# error, not noise, by orders of magnitude; left in, it would take the weight off exactly the lines
# that carry the resonance, which may be most of a short record's band.
NOISE_HALF_WINDOW = 15
# a local estimate beyond this quantile of σ² χ²(2q)/2q is model error (a false flag in 1000)
OUTLIER_QUANTILE = 0.999
# the first level, before anything is flagged: this quantile of the window, robust to up to 75 %
# of its lines being model error
FIRST_QUANTILE = 0.25
MIN_CLEAN_LINES = 5


def smooth_variance(local: np.ndarray, q: int, half_window: int = NOISE_HALF_WINDOW
                    ) -> tuple[np.ndarray, np.ndarray, int]:
    """The noise variance of each line from the local estimates `local` (each σ² χ²(2q)/2q where
    the polynomial follows the data): a first level from the lower quartile of the lines within
    ±`half_window` (scaled by the quartile of χ²(2q)/2q), lines beyond the OUTLIER_QUANTILE of that
    level flagged as model error, then the median of the unflagged lines in the window (scaled by
    the median of χ²(2q)/2q), flagging again until nothing changes. A window with fewer than
    MIN_CLEAN_LINES unflagged lines takes the whole band's. Returns (variance, flagged lines, the
    equivalent degrees of freedom of the smoothed estimate)."""
    from scipy import stats

    local = np.asarray(local, dtype=float)
    if half_window <= 0:
        return local, np.zeros(local.size, dtype=bool), q
    x = stats.chi2(2 * q, scale=1.0 / (2 * q))
    first, median, limit = float(x.ppf(FIRST_QUANTILE)), float(x.median()), float(x.ppf(OUTLIER_QUANTILE))
    windows = [(max(0, i - half_window), min(local.size, i + half_window + 1)) for i in range(local.size)]
    level = np.array([np.quantile(local[lo:hi], FIRST_QUANTILE) for lo, hi in windows]) / first
    flagged = local > limit * level
    for _ in range(6):
        clean_all = local[~flagged] if (~flagged).any() else local
        new_level = np.empty(local.size)
        for i, (lo, hi) in enumerate(windows):
            pool = local[lo:hi][~flagged[lo:hi]]
            new_level[i] = np.median(pool if pool.size >= MIN_CLEAN_LINES else clean_all) / median
        level = new_level
        new = local > limit * level
        if np.array_equal(new, flagged):
            break
        flagged = new
    # a median of m values has about 2/π of the mean's information: 2q m (2/π) real dof
    used = max(1, min(int((~flagged).sum()), 2 * half_window + 1))
    dof = max(q, int(q * used * 2 / math.pi))
    return level, flagged, dof


def _dft(x: np.ndarray) -> np.ndarray:
    return np.fft.rfft(x) * (2.0 / x.size)


def _windows(lines: np.ndarray, first: int, last: int, n: int) -> np.ndarray:
    """For each centre line, the 2n + 1 DFT indices of its window, shifted inside first..last."""
    lo = np.clip(lines - n, first, last - 2 * n)
    return lo[:, None] + np.arange(2 * n + 1)[None, :]


def local_polynomial(u, y, sample_rate: float, *, reference=None, degree: int = DEFAULT_DEGREE,
                     half_width: int = DEFAULT_HALF_WIDTH, frequency_range: tuple[float, float] | None = None,
                     min_input_power: float = 1e-4, noise_half_width: int = NOISE_HALF_WINDOW,
                     input_response=None, output_response=None, name: str = "record") -> LocalPolynomialEstimate:
    """The LPM (module docstring) of input `u` to output `y` sampled at `sample_rate` on one uniform
    grid; with `reference` (same grid) the joint input-output estimate for closed-loop data.

    Lines: those within `frequency_range` (Hz), else those whose driving power is at least
    `min_input_power` times the largest (DC and Nyquist never). `noise_half_width`: the lines either
    side over which the noise spectrum is taken as smooth (`smooth_variance`; 0: the local estimates).
    `input_response`, `output_response`: callables f -> the resampling's mean response, divided out
    of the spectra (as `frf.welch_frf` does)."""
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if u.ndim != 1 or u.shape != y.shape:
        raise IdentificationError(f"LPM: input and output must be 1-D of one length, got {u.shape} and {y.shape}")
    r_deg, n = int(degree), int(half_width)
    if r_deg < 0 or n < 1:
        raise IdentificationError(f"LPM: degree must be ≥ 0 and half width ≥ 1, got {degree}, {half_width}")
    q = 2 * n + 1 - 2 * (r_deg + 1)
    if q < 1:
        raise IdentificationError(f"LPM: a window of {2 * n + 1} lines leaves no degree of freedom for the "
                                  f"noise with degree {r_deg}; widen it to at least {2 * r_deg + 3} lines")
    size = u.size
    top = (size - 1) // 2  # the last line below Nyquist
    if top - 1 < 2 * n:
        raise IdentificationError(
            f"LPM: {size} samples give {top} lines, fewer than one window of {2 * n + 1}; record longer")
    uk, yk = _dft(u - u.mean()), _dft(y - y.mean())
    closed = reference is not None
    if closed:
        rr = np.asarray(reference, dtype=float)
        if rr.shape != u.shape:
            raise IdentificationError(f"LPM: the reference has {rr.size} samples, the input {u.size}")
        dk = _dft(rr - rr.mean())
    else:
        dk = uk
    f_all = np.fft.rfftfreq(size, 1.0 / sample_rate)
    def divided(x, response):
        if response is None:
            return x
        h = np.asarray(response(f_all), dtype=complex)
        return x / np.where((f_all > 0) & (np.abs(h) > 1e-6), h, 1.0)  # beyond the signal's band: left as is

    uk, yk = divided(uk, input_response), divided(yk, output_response)
    if not closed:
        dk = uk
    candidates = np.arange(1, top + 1)
    if frequency_range is not None:
        lo, hi = frequency_range
        candidates = candidates[(f_all[candidates] >= lo) & (f_all[candidates] <= hi)]
    else:
        power = np.abs(dk[candidates]) ** 2
        candidates = candidates[power >= min_input_power * power.max()]
    if candidates.size == 0:
        raise IdentificationError("LPM: no line in the band carries excitation")
    win = _windows(candidates, 1, top, n)
    r = (win - candidates[:, None]) / n  # scaled offsets, for conditioning
    powers = r[:, :, None] ** np.arange(r_deg + 1)[None, None, :]  # (L, W, R+1)
    dw = dk[win]
    kmat = np.concatenate([powers * dw[:, :, None], powers.astype(complex)], axis=2)  # (L, W, 2(R+1))
    scale = np.linalg.norm(kmat, axis=1)  # column norms
    scale[scale == 0] = 1.0
    ks = kmat / scale[:, None, :]
    gram = np.einsum("lwi,lwj->lij", ks.conj(), ks)
    try:
        inv = np.linalg.inv(gram)
    except np.linalg.LinAlgError:
        raise IdentificationError("LPM: a local regression is singular (no excitation on some window); "
                                  "narrow the band to where the input has power") from None
    targets = [yk] + ([uk] if closed else [])
    estimates, residuals = [], []
    for z in targets:
        zw = z[win]
        theta = np.einsum("lij,lwj,lw->li", inv, ks.conj(), zw)
        residuals.append(zw - np.einsum("lwi,li->lw", ks, theta))
        estimates.append(theta / scale)
    h00 = np.real(inv[:, 0, 0]) / scale[:, 0] ** 2  # [(KᴴK)⁻¹]_00 in unscaled units
    var_y = np.sum(np.abs(residuals[0]) ** 2, axis=1) / q
    g_yd, t_y = estimates[0][:, 0], estimates[0][:, r_deg + 1]
    freq = f_all[candidates]
    tiny = np.finfo(float).tiny
    if closed:
        var_u = np.sum(np.abs(residuals[1]) ** 2, axis=1) / q
        cov_yu = np.sum(residuals[0] * residuals[1].conj(), axis=1) / q
        g_ud = estimates[1][:, 0]
        if np.any(np.abs(g_ud) == 0):
            raise IdentificationError("LPM: the reference does not reach the input on some line")
        g = g_yd / g_ud
    else:
        var_u = np.zeros(candidates.size)
        cov_yu = np.zeros(candidates.size, dtype=complex)
        g = g_yd
    local_var_y = var_y
    var_y, flagged, dof = smooth_variance(var_y, q, noise_half_width)
    if closed:
        var_u_s = smooth_variance(var_u, q, noise_half_width)[0]
        cov_yu = cov_yu * np.sqrt(var_y * var_u_s / np.maximum(local_var_y * var_u, tiny))
        var_u = var_u_s
        var_g = h00 * (var_y + np.abs(g) ** 2 * var_u - 2 * np.real(np.conj(g) * cov_yu)) / np.abs(g_ud) ** 2
    else:
        var_g = h00 * var_y
    floor = (1e-12 * np.maximum(np.abs(yk[candidates]), tiny)) ** 2
    var_y = np.maximum(var_y, floor)
    var_g = np.maximum(var_g, (1e-12 * np.maximum(np.abs(g), tiny)) ** 2)
    explained = np.abs(g * uk[candidates]) ** 2
    coherence = explained / (explained + var_y)
    exp = Experiment(freq, uk[candidates], yk[candidates], var_y, var_u, cov_yu, dof + 1, name)
    return LocalPolynomialEstimate(freq, candidates, g, var_g, exp, t_y, coherence, dof, flagged)


def combine(estimates: list[LocalPolynomialEstimate]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Several records' LPM estimates on one frequency grid: the inverse-variance weighted mean of Ĝ,
    its variance, the mean coherence and the lines' frequencies. Records of different lengths are
    put on the first record's lines by nearest line (within half a line)."""
    ref = estimates[0]
    f = ref.frequency_hz
    df = f[1] - f[0] if f.size > 1 else math.inf
    num = np.zeros(f.size, dtype=complex)
    wsum = np.zeros(f.size)
    coh = np.zeros(f.size)
    count = np.zeros(f.size)
    for est in estimates:
        idx = np.searchsorted(est.frequency_hz, f)
        idx = np.clip(idx, 0, est.frequency_hz.size - 1)
        prev = np.clip(idx - 1, 0, est.frequency_hz.size - 1)
        near = np.where(np.abs(est.frequency_hz[prev] - f) < np.abs(est.frequency_hz[idx] - f), prev, idx)
        ok = np.abs(est.frequency_hz[near] - f) <= 0.5 * df
        w = np.where(ok, 1.0 / est.variance[near], 0.0)
        num += w * est.response[near]
        wsum += w
        coh += np.where(ok, est.coherence[near], 0.0)
        count += ok
    keep = wsum > 0
    return f[keep], num[keep] / wsum[keep], 1.0 / wsum[keep], coh[keep] / count[keep]


def local_polynomial_frf(records, sample_rate: float, *, degree: int = DEFAULT_DEGREE,
                         half_width: int = DEFAULT_HALF_WIDTH, frequency_range: tuple[float, float] | None = None,
                         input_name: str = "input", output_name: str = "output"):
    """The FRF of one or several records (repeats of an experiment, or different experiments of
    one plant), each `(u, y)` or `(u, y, reference)` on one uniform grid at `sample_rate`: every
    record's LPM, their inverse-variance combination as the FRF (with the coherence-like share), and
    every record's DFT lines as `experiments` for the ML fit. The band is `frequency_range`, else the
    first record's excited lines (driving power ≥ 1e-4 of its largest); every record uses it."""
    from boom_slope.identification.frf import LOW_COHERENCE, FrequencyResponse

    if not records:
        raise IdentificationError("LPM: no record given")
    estimates = []
    band = frequency_range
    for i, rec in enumerate(records):
        if len(rec) not in (2, 3):
            raise IdentificationError(f"record {i + 1}: give (u, y) or (u, y, reference)")
        u, y = rec[0], rec[1]
        ref = rec[2] if len(rec) == 3 else None
        try:
            est = local_polynomial(u, y, sample_rate, reference=ref, degree=degree, half_width=half_width,
                                   frequency_range=band, name=f"record {i + 1}")
        except IdentificationError as exc:
            raise IdentificationError(f"record {i + 1}: {exc}") from None
        if band is None:
            band = (float(est.frequency_hz[0]), float(est.frequency_hz[-1]))
        estimates.append(est)
    f, g, var, coh = combine(estimates)
    warnings = []
    low = coh < LOW_COHERENCE
    if low.mean() > 0.2:
        warnings.append(f"the output's share explained by the input is below {LOW_COHERENCE} on {int(low.sum())} "
                        f"of {low.size} lines: raise the excitation there or add records")
    lengths = sorted({int(np.asarray(r[0]).size) for r in records})
    resolution = sample_rate / lengths[0]
    closed = any(len(r) == 3 for r in records)
    return FrequencyResponse(
        f, g, var, method="LPM" + (" (reference)" if closed else ""), averages=float(len(records)),
        variance_dof=estimates[0].dof + 1, resolution_hz=resolution, coherence=coh, warnings=tuple(warnings),
        input_name=input_name, output_name=output_name, experiments=tuple(e.experiment for e in estimates))
