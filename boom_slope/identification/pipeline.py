"""From two measured signals to a fitted model: checks → common uniform grid → FRF → rational fit →
warnings. What `boom-slope identify` runs, and what a simulator experiment calls directly."""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from boom_slope.identification.errors import IdentificationError
from boom_slope.identification.frf import FrequencyResponse, periodic_frf, resolution_warnings, welch_frf
from boom_slope.identification.rational import RationalFit, fit_rational
from boom_slope.identification.signals import (
    SampleComposition,
    UniformSignal,
    check_series,
    common_grid,
    resample,
)

if TYPE_CHECKING:  # for the annotation only: the scan is imported where it runs
    from boom_slope.identification.order import OrderScan


@dataclass(frozen=True)
class Identification:
    frf: FrequencyResponse
    fit: RationalFit
    input: UniformSignal
    output: UniformSignal
    excitation: str  # one line: what experiment the FRF came from
    warnings: tuple[str, ...] = field(default=())
    scan: OrderScan | None = None  # when the order was found by the scan
    validation: tuple = ()  # validation.Validation per record
    signals: tuple = ()  # every record's (input, output) on its grid


def _composition(name: str, samples: int, composition: SampleComposition | None, delay: float
                 ) -> SampleComposition | None:
    if not math.isfinite(delay):
        raise IdentificationError(f"the delay of '{name}' must be finite, got {delay!r}")
    if composition is None:
        return SampleComposition.delay(samples, delay) if delay != 0.0 else None
    return composition.delayed(delay) if delay != 0.0 else composition


def estimate_frf(t_u, u, t_y, y, *, period: float | None = None, harmonics=None, skip_periods: int = 1,
                 estimator: str = "auto", segment_s: float | None = None, sample_rate: float | None = None,
                 frequency_range: tuple[float, float] | None = None, max_gap: float | None = None,
                 input_composition: SampleComposition | None = None,
                 output_composition: SampleComposition | None = None, input_delay: float = 0.0,
                 output_delay: float = 0.0, input_resolution: float = 0.0, output_resolution: float = 0.0,
                 input_name: str = "input", output_name: str = "output"
                 ) -> tuple[FrequencyResponse, UniformSignal, UniformSignal, str]:
    """The FRF from u(t_u) to y(t_y), each sampled at its own times.

    With an excitation `period` (seconds): the periodic estimator over the record's last whole
    periods but `skip_periods` transient ones (`harmonics`: excited lines, else detected). Without: Welch H1
    (`estimator` 'H2' for H2) over segments of `segment_s` (default: an eighth of the record, so
    about 15 averages with 50 % overlap). Both signals are first put on one uniform grid
    (`boom_slope.identification.signals`) and the resampling's response divided out, with how
    each sample was made (`*_composition`: e.g. the roll estimator's pairs of ranges) and a known
    delay between the quantity and its time stamps (`*_delay`, seconds: e.g. a sensor's latency).
    `*_resolution`: the step of the signal's converter (e.g. the potentiometer's, in its unit). A
    periodic signal is quantized the same way every period, so that error does not average out and
    the periods' scatter cannot see it; its variance on each line of one period's spectrum,
    Δ²/(3 N) for N native samples per period (white noise of Δ²/12), is added to the periodic
    estimator's variances (the errors-in-variables fit then weighs it)."""
    t_u, u = check_series(input_name, t_u, u)
    t_y, y = check_series(output_name, t_y, y)
    comp_u = _composition(input_name, t_u.size, input_composition, float(input_delay))
    comp_y = _composition(output_name, t_y.size, output_composition, float(output_delay))
    est = estimator.lower()
    if est not in ("auto", "periodic", "h1", "h2"):
        raise IdentificationError(f"estimator must be auto, periodic, H1 or H2 here, got {estimator!r} "
                                  "(the LPM: estimate_frf_records)")
    if est == "periodic" and period is None:
        raise IdentificationError("the periodic estimator needs the excitation period")
    if est in ("h1", "h2"):
        period_for_grid = None
    else:
        period_for_grid = period
    grid = common_grid([(input_name, t_u), (output_name, t_y)], sample_rate=sample_rate, period=period_for_grid)
    periodic = period_for_grid is not None
    su = resample(input_name, t_u, u, grid, max_gap=max_gap, composition=comp_u, allow_gaps=periodic)
    sy = resample(output_name, t_y, y, grid, max_gap=max_gap, composition=comp_y, allow_gaps=periodic)
    if np.ptp(su.values) == 0:
        raise IdentificationError(f"input '{input_name}' is constant ({su.values[0]:.6g}): there is no excitation")
    gap_note = ""
    if periodic:
        per = round(period * grid.sample_rate)
        total = grid.samples // per
        # the periods are cut back from the record's end: the part of a period left over goes to the
        # transient at the start, not to the settled end
        lead = grid.samples - total * per
        starts = [lead + j * per for j in range(skip_periods, total)]
        gaps = [(sig.name, a, b) for sig in (su, sy) for a, b in sig.gaps]
        if gaps:
            # a period with a gap in either signal is dropped whole: the others are experiments of their own
            def hit(start: int) -> bool:
                t0 = grid.start + start / grid.sample_rate
                t1 = grid.start + (start + per) / grid.sample_rate
                return any(a < t1 and b > t0 for _, a, b in gaps)

            kept = [a for a in starts if not hit(a)]
            name, a, b = max(gaps, key=lambda g: g[2] - g[1])
            more = f" (and {len(gaps) - 1} shorter)" if len(gaps) > 1 else ""
            limit = f"{max_gap:g} s" if max_gap is not None else "five median intervals"
            where = f"signal '{name}' has a gap of {b - a:.3g} s at t = {a:.6g} s{more}, beyond max_gap ({limit})"
            if len(kept) < 2:
                raise IdentificationError(
                    f"{where}: only {len(kept)} of the {len(starts)} periods after the {skip_periods} skipped hold no "
                    "gap; the estimate needs 2 or more (better 4): record again, or allow longer gaps (max_gap)")
            if len(kept) < len(starts):
                gap_note = f"{len(starts) - len(kept)} of {len(starts)} periods dropped: {where}"
            starts = kept
        used = len(starts)
        index = np.concatenate([np.arange(a, a + per) for a in starts]) if starts else np.zeros(0, dtype=int)
        floors = []
        for what, step, sig in (("input", input_resolution, su), ("output", output_resolution, sy)):
            if not (math.isfinite(step) and step >= 0):
                raise IdentificationError(f"the {what} resolution must be finite and ≥ 0, got {step!r}")
            floors.append(step ** 2 / (3.0 * sig.native_rate * period))
        if used < 2:
            index = np.arange(lead, grid.samples)  # too few: periodic_frf says so, with the numbers
            skip, starts = skip_periods, [lead]
        else:
            skip = 0
        frf = periodic_frf(su.values[index], sy.values[index], grid.sample_rate, per, harmonics=harmonics,
                           skip_periods=skip, input_floor=floors[0], output_floor=floors[1],
                           input_response=lambda f: su.tone_response(f, starts, per),
                           output_response=lambda f: sy.tone_response(f, starts, per),
                           input_name=input_name, output_name=output_name)
        if gap_note:
            frf = replace(frf, warnings=(*frf.warnings, gap_note))
        desc = (f"periodic, period {period:.6g} s, {used} periods averaged ({skip_periods} skipped"
                f"{f', {total - skip_periods - used} with gaps dropped' if gap_note else ''}), "
                f"{frf.lines} excited lines")
    else:
        seg = segment_s if segment_s is not None else grid.samples / grid.sample_rate / 8
        nper = round(seg * grid.sample_rate)
        frf = welch_frf(su.values, sy.values, grid.sample_rate, nper, estimator="H2" if est == "h2" else "H1",
                        frequency_range=frequency_range, input_response=su.interpolation_response,
                        output_response=sy.interpolation_response, input_name=input_name,
                        output_name=output_name)
        desc = (f"random, Welch {frf.method}, segments of {nper / grid.sample_rate:.6g} s, "
                f"{frf.averages:.1f} equivalent averages")
    if frequency_range is not None and frf.method == "periodic":
        frf = frf.select(frequency_range)
    # aliasing: the resampled signals carry nothing above their native Nyquist frequency
    top = float(frf.frequency_hz[-1])
    for sig in (su, sy):
        if top > 0.5 * sig.native_rate:
            raise IdentificationError(
                f"signal '{sig.name}' is sampled at {sig.native_rate:.4g} Hz, too slowly for the FRF up to "
                f"{top:.4g} Hz (its Nyquist frequency is {0.5 * sig.native_rate:.4g} Hz); lower the band's "
                "top or record it faster")
    return frf, su, sy, desc


def identify(t_u, u, t_y, y, *, orders: tuple[int, int] = (2, 2), stable: bool = True,
             method: str = "ml", noise_model: str = "auto", **frf_options) -> Identification:
    """Estimate the FRF (`estimate_frf` options) and fit the rational model; the warnings of every
    step, and those on the frequency resolution against the fitted resonance, are collected."""
    frf, su, sy, desc = estimate_frf(t_u, u, t_y, y, **frf_options)
    fit = fit_rational(frf, orders, method=method, stable=stable, noise_model=noise_model)
    warnings = list(frf.warnings) + list(fit.warnings)
    res = fit.resonance
    if res is not None and res.damping_std is not None and res.damping_std < 0.5 * res.damping_ratio:
        # only for a damping the data determine; otherwise the poor-determination warning says it
        warnings += resolution_warnings(frf, res.frequency_hz, res.damping_ratio)
    for sig in (su, sy):
        loss = 1 - float(np.min(np.sinc(frf.frequency_hz / sig.native_rate) ** 2)) if sig.interpolated else 0.0
        if loss > 0.1:
            warnings.append(f"signal '{sig.name}' is sampled at only {sig.native_rate:.3g} Hz: its linear "
                            f"interpolation attenuates the top line by {100 * loss:.0f} % (corrected, to first "
                            "order); record it faster to depend less on the correction")
        if sig.interpolated and sig.jitter > 0.2:
            warnings.append(f"signal '{sig.name}' was sampled with {100 * sig.jitter:.0f} % jitter; the "
                            "interpolation correction is first-order only")
    if not all(math.isfinite(v) for v in fit.values):
        raise IdentificationError("the fit gave non-finite parameters")
    return Identification(frf, fit, su, sy, desc, tuple(warnings))


@dataclass(frozen=True)
class Record:
    """One measured experiment: the input u(t_u) and the output y(t_y), each at its own sample
    times, optionally a reference r(t_r) (an excitation added inside a closed loop, uncorrelated
    with the noise), and how the samples were made (`signals.SampleComposition`)."""

    t_u: np.ndarray
    u: np.ndarray
    t_y: np.ndarray
    y: np.ndarray
    t_r: np.ndarray | None = None
    r: np.ndarray | None = None
    input_composition: SampleComposition | None = None
    output_composition: SampleComposition | None = None
    name: str = "record"

    @property
    def closed_loop(self) -> bool:
        return self.r is not None


ESTIMATORS = ("auto", "periodic", "lpm", "h1", "h2")


def estimate_frf_records(records, *, period: float | None = None, harmonics=None, skip_periods: int = 1,
                         estimator: str = "auto", sample_rate: float | None = None,
                         frequency_range: tuple[float, float] | None = None, max_gap: float | None = None,
                         input_delay: float = 0.0, output_delay: float = 0.0, input_resolution: float = 0.0,
                         output_resolution: float = 0.0, segment_s: float | None = None,
                         lpm_degree: int | None = None, lpm_half_width: int | None = None,
                         input_name: str = "input", output_name: str = "output"
                         ) -> tuple[FrequencyResponse, list[tuple[UniformSignal, UniformSignal]], str]:
    """The FRF of one or several `Record`s (repeats, or other experiments of one plant).

    `estimator`: 'periodic' (with `period`: each record's periods averaged, the records then
    combined; each keeps its own spectra and variances for the fit), 'lpm' (the Local Polynomial
    Method over each whole record: sweeps, steps, noise, operating data), 'H1'/'H2' (Welch, one
    record), or 'auto': periodic with a period, else the LPM. A record with a reference is
    estimated through it (closed loop, `lpm`). Returns the FRF, each record's signals on its grid,
    and a one-line description."""
    from boom_slope.identification.lpm import (
        DEFAULT_DEGREE,
        DEFAULT_HALF_WIDTH,
        Experiment,
        local_polynomial,
    )
    from boom_slope.identification.lpm import combine as combine_lpm

    records = list(records)
    if not records:
        raise IdentificationError("no record to identify from")
    est = estimator.lower()
    if est not in ESTIMATORS:
        raise IdentificationError(f"estimator must be one of auto, periodic, LPM, H1, H2; got {estimator!r}")
    if est == "auto":
        est = "periodic" if period is not None else "lpm"
    closed = [rec.name for rec in records if rec.closed_loop]
    if closed and est != "lpm":
        raise IdentificationError(f"{', '.join(closed)}: closed-loop records (with a reference) need the LPM "
                                  "estimator (the indirect estimate through the reference)")
    common: dict[str, Any] = dict(max_gap=max_gap, input_delay=input_delay, output_delay=output_delay,
                  input_resolution=input_resolution, output_resolution=output_resolution,
                  input_name=input_name, output_name=output_name)
    if est in ("periodic", "h1", "h2"):
        if est != "periodic" and len(records) > 1:
            raise IdentificationError("Welch (H1/H2) takes one record; give several records to the LPM "
                                      "(estimator 'lpm' or 'auto')")
        out = []
        for rec in records:
            try:
                frf, su, sy, desc = estimate_frf(
                    rec.t_u, rec.u, rec.t_y, rec.y, period=period, harmonics=harmonics, skip_periods=skip_periods,
                    estimator=est, segment_s=segment_s, sample_rate=sample_rate, frequency_range=frequency_range,
                    input_composition=rec.input_composition, output_composition=rec.output_composition, **common)
            except IdentificationError as exc:
                raise IdentificationError(f"{rec.name}: {exc}" if len(records) > 1 else str(exc)) from None
            out.append((frf, su, sy, desc))
        if len(out) == 1:
            frf, su, sy, desc = out[0]
            return frf, [(su, sy)], desc
        # several periodic records: each a steady-state experiment of its own, combined line by line
        first = out[0][0]
        shared = first.frequency_hz
        for frf, *_ in out[1:]:
            shared = shared[np.isin(np.round(shared, 9), np.round(frf.frequency_hz, 9))]
        if shared.size == 0:
            raise IdentificationError("the periodic records share no excited line; give the excitation (its lines)")
        exps, weights, total = [], np.zeros(shared.size), np.zeros(shared.size, dtype=complex)
        for (frf, *_), rec in zip(out, records):
            part = frf.select((shared[0], shared[-1]))
            keep = np.isin(np.round(part.frequency_hz, 9), np.round(shared, 9))
            exps.append(Experiment.from_periodic(part, rec.name).select(keep))
            weights += 1.0 / part.variance[keep]
            total += part.response[keep] / part.variance[keep]
        dof = min(frf.variance_dof or 0 for frf, *_ in out) or None
        warnings = tuple(w for frf, *_ in out for w in frf.warnings)
        combined = FrequencyResponse(shared, total / weights, 1.0 / weights, method="periodic",
                                     averages=float(sum(f.averages or 0 for f, *_ in out)), variance_dof=dof,
                                     resolution_hz=first.resolution_hz, warnings=warnings, input_name=input_name,
                                     output_name=output_name, experiments=tuple(exps))
        desc = f"{len(out)} periodic records combined ({'; '.join(d for *_, d in out)})"
        return combined, [(su, sy) for _, su, sy, _ in out], desc
    # the LPM, record by record on grids of one rate
    degree = DEFAULT_DEGREE if lpm_degree is None else int(lpm_degree)
    half = DEFAULT_HALF_WIDTH if lpm_half_width is None else int(lpm_half_width)
    estimates, signals_out = [], []
    band = frequency_range
    rate = sample_rate
    for rec in records:
        try:
            t_u, u = check_series(input_name, rec.t_u, rec.u)
            t_y, y = check_series(output_name, rec.t_y, rec.y)
            series = [(input_name, t_u), (output_name, t_y)]
            if rec.closed_loop:
                t_r, rr = check_series("reference", rec.t_r, rec.r)
                series.append(("reference", t_r))
            grid = common_grid(series, sample_rate=rate)
            rate = grid.sample_rate
            comp_u = _composition(input_name, t_u.size, rec.input_composition, float(input_delay))
            comp_y = _composition(output_name, t_y.size, rec.output_composition, float(output_delay))
            su = resample(input_name, t_u, u, grid, max_gap=max_gap, composition=comp_u)
            sy = resample(output_name, t_y, y, grid, max_gap=max_gap, composition=comp_y)
            reference = resample("reference", t_r, rr, grid, max_gap=max_gap).values if rec.closed_loop else None
            if np.ptp(su.values) == 0:
                raise IdentificationError(f"input '{input_name}' is constant ({su.values[0]:.6g}): there is no "
                                          "excitation")
            est_k = local_polynomial(su.values, sy.values, grid.sample_rate, reference=reference, degree=degree,
                                     half_width=half, frequency_range=band, name=rec.name,
                                     input_response=su.interpolation_response,
                                     output_response=sy.interpolation_response)
        except IdentificationError as exc:
            raise IdentificationError(f"{rec.name}: {exc}" if len(records) > 1 else str(exc)) from None
        if band is None:
            band = (float(est_k.frequency_hz[0]), float(est_k.frequency_hz[-1]))
        estimates.append(est_k)
        signals_out.append((su, sy))
    f, g, var, coh = combine_lpm(estimates)
    from boom_slope.identification.frf import LOW_COHERENCE

    lpm_warnings: list[str] = []
    low = coh < LOW_COHERENCE
    if low.mean() > 0.2:
        lpm_warnings.append(f"the output's share explained by the input (coherence) is below {LOW_COHERENCE} on "
                        f"{int(low.sum())} of {low.size} lines ({f[low][0]:.3g}..{f[low][-1]:.3g} Hz): raise the "
                        "excitation there, or add records")
    flagged = sum(int(e.model_error.sum()) for e in estimates)
    lengths = [e_sig[0].values.size for e_sig in signals_out]
    frf = FrequencyResponse(
        f, g, var, method="LPM", averages=float(len(estimates)), variance_dof=estimates[0].dof + 1,
        resolution_hz=rate / min(lengths), coherence=coh, warnings=tuple(lpm_warnings), input_name=input_name,
        output_name=output_name, experiments=tuple(e.experiment for e in estimates))
    span = ", ".join(f"{n / rate:.4g} s" for n in lengths)
    desc = (f"arbitrary excitation, local polynomial method (degree {degree}, {2 * half + 1} lines, noise "
            f"from {estimates[0].dof} equivalent dof) over {len(estimates)} record(s) of {span} at {rate:.4g} Hz"
            f"{', through the reference (closed loop)' if closed else ''}; {frf.lines} lines"
            + (f", {flagged} line(s) of local model error left to the fit" if flagged else ""))
    return frf, signals_out, desc


def identify_records(records, *, orders: tuple[int, int] | None = None, delay: float | str | None = "scan",
                     max_order: int = 4, criterion: str = "cost", stable: bool = True, method: str = "ml",
                     noise_model: str = "auto", max_delay: float | None = None, validate: bool = True,
                     **frf_options) -> Identification:
    """From one or several `Record`s to a fitted model: the FRF (`estimate_frf_records` options),
    then the order and the delay found by `order.scan_orders` (or forced: `orders` (na, nb),
    `delay` in seconds; `delay=None` estimates it at the given orders), then a time-domain
    validation of the model driven by each record's measured input (`validation`)."""
    from boom_slope.identification.order import scan_orders
    from boom_slope.identification.validation import validate_records

    frf, signals, desc = estimate_frf_records(records, **frf_options)
    scan = None
    extra: dict[str, Any] = {} if max_delay is None else {"max_delay": max_delay}
    if orders is None:
        if method != "ml":
            raise IdentificationError("the order scan uses the ML fit; give the orders for levy or sk")
        scan = scan_orders(frf, max_order=max_order, delay=delay, criterion=criterion, stable=stable,
                           noise_model=noise_model, **extra)
        fit = scan.fit
    else:
        if isinstance(delay, str):
            delay = None if method == "ml" else 0.0  # 'scan' at forced orders: estimate it
        # a caller's pair, a list too: fit_rational refuses anything but two integer orders
        fit = fit_rational(frf, tuple(orders), method=method, stable=stable,  # type: ignore[arg-type]
                           noise_model=noise_model, delay=delay, **extra)
    warnings = list(frf.warnings) + list(fit.warnings) + (list(scan.warnings) if scan else [])
    res = fit.resonance
    if res is not None and res.damping_std is not None and res.damping_std < 0.5 * res.damping_ratio:
        warnings += resolution_warnings(frf, res.frequency_hz, res.damping_ratio)
    if not all(math.isfinite(v) for v in fit.values):
        raise IdentificationError("the fit gave non-finite parameters")
    checks = validate_records(fit, signals) if validate else ()
    for v in checks:
        warnings += list(v.warnings)
    su, sy = signals[0]
    return Identification(frf, fit, su, sy, desc if scan is None else f"{desc}; {scan.summary}", tuple(warnings),
                          scan=scan, validation=tuple(checks), signals=tuple(signals))
