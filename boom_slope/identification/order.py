"""Model order and delay found from the data: a scan over (numerator, denominator) orders, with and
without an estimated delay, judged by a stated criterion.

For each candidate the ML fit starts from its own Sanathanan–Koerner solution and, to step over the
local minima that trap higher orders, from every nested lower-order fit already made with a pole and
a zero added at the band's bottom, middle and top (and, where the denominator gains more, poles
well above the band, gain kept): the lowest cost wins. A candidate is then *degenerate* and set
aside, with the reason, when its fit has a pole–zero cancellation, a pole or zero stuck far outside
the band (at 0 or at infinity to the data), or a pole on the stability boundary: each says the
order is higher than the data support.

Criteria (Pintelon & Schoukens, *System Identification*, 2nd ed., sec. 11.3), with V(θ̂) the ML cost
(normalised by the noise), F the lines and n_θ every free parameter (coefficients, delay, the
records' transient terms):

* `cost` (the default): the cost test. The candidate with the fewest free parameters whose cost
  passes the misfit test (within its 99.9 % quantile for a correct model, `rational.cost_quantile`);
  among those with as many, the lowest MDL. A correct model passes 999 times in 1000, and a smaller
  one that passes is all the data support; a larger one adds parameters the noise level cannot ask
  for. MDL and AIC, which trade a cost drop against a fixed penalty per parameter, take a needless
  pole (or delay) in a few per cent of records at a few dozen lines.
* `mdl`: the minimum description length V(θ̂) · (1 + n_θ ln(2F) / (2F)); `aic`: V(θ̂) · (1 + 2 n_θ / (2F));
  the lowest among the candidates that pass the misfit test.

If none passes, the lowest MDL (or AIC) overall wins, and the fit's own misfit warning says so.

The cost test needs a test that can fail. With variances from only M = 2 periods each line's term is
F(2, 2)-distributed (no finite mean): the 99.9 % quantile of a correct model's cost is about 150x its
median at 80 lines, so a model missing a pole or a zero, ten or thirty times the correct one's cost,
still passes, and the fewest parameters that pass would be a biased model (measured on a commissioning
bag of 2 periods of 50 s: (0, 2) at cost 6432 chosen over (2, 2) at 237, its resonance 5.6 % low,
the (2, 2) one's 0.2 % high). Where the quantile is more than `POWERLESS_RATIO` times the median
the test is said to have no power, and `cost` chooses as `mdl` does, with a warning.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from boom_slope.identification.errors import IdentificationError
from boom_slope.identification.frf import FrequencyResponse
from boom_slope.identification.rational import (
    RationalFit,
    cost_quantile,
    degenerate_pairs,
    fit_rational,
)

CRITERIA = ("cost", "mdl", "aic")
DEFAULT_MAX_ORDER = 4
# the misfit test's 99.9 % quantile over its median beyond which it cannot reject a missing pole or zero:
# about 150 with 2 periods, 5 with 3, 2.5 with 4, 1.4 with known variances (80 lines)
POWERLESS_RATIO = 20.0


def misfit_test_power(lines: int, dof: int | None) -> float:
    """The misfit test's 99.9 % quantile of a correct model's cost over its median (F lines, variances
    from `dof` periods or known): near 1 a test that rejects a misfit a few times the noise, large one
    that passes nearly anything."""
    n = min(6, 2 * lines - 1)  # a second-order model with a delay: the ratio hardly depends on it
    return cost_quantile(lines, n, dof) / max(cost_quantile(lines, n, dof, 0.5), 1e-300)


@dataclass(frozen=True)
class Candidate:
    orders: tuple[int, int]
    delay_estimated: bool
    cost: float
    expected_cost: float
    criterion: float
    passes: bool  # the cost within its 99.9 % quantile for a correct model
    note: str  # "" or why the candidate was set aside
    fit: RationalFit | None = None

    @property
    def label(self) -> str:
        return f"({self.orders[0]}, {self.orders[1]}){' + delay' if self.delay_estimated else ''}"


@dataclass(frozen=True)
class OrderScan:
    """The chosen fit, every candidate, and the criterion in words."""

    fit: RationalFit
    candidates: tuple[Candidate, ...]
    criterion: str
    summary: str
    warnings: tuple[str, ...] = field(default=())

    def table(self) -> list[dict]:
        return [{"orders": list(c.orders), "delay_estimated": c.delay_estimated, "cost": c.cost,
                 "expected_cost": c.expected_cost if math.isfinite(c.expected_cost) else None,
                 "criterion": c.criterion if math.isfinite(c.criterion) else None, "passes": c.passes,
                 "set_aside": c.note or None} for c in self.candidates]


def _criterion(fit: RationalFit, rows: int, kind: str) -> float:
    n = fit.free_parameters
    if kind == "aic":
        return fit.cost * (1 + 2 * n / (2 * rows))
    return fit.cost * (1 + n * math.log(2 * rows) / (2 * rows))


def _degenerate(fit: RationalFit) -> str:
    lo, hi = (2 * math.pi * f for f in fit.frequency_range_hz)
    if degenerate_pairs(fit):
        p = degenerate_pairs(fit)[0][0]
        return f"pole–zero cancellation at {abs(p) / (2 * math.pi):.4g} Hz"
    for kind, roots in (("pole", fit.poles), ("zero", fit.zeros)):
        for r in roots:
            if abs(r) < 1e-3 * lo or abs(r) > 1e3 * hi:
                return f"a {kind} stuck far outside the band ({abs(r) / (2 * math.pi):.3g} Hz)"
    poles = fit.poles
    if poles.size and np.min(-poles.real / np.maximum(np.abs(poles), 1e-300)) < 1e-6:
        return "a pole on the stability boundary"
    return ""


def _nested_starts(parent: RationalFit, na: int, nb: int) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """(num, den, delay) of orders (na, nb) with the response of `parent`: added zero–pole pairs (zero 5 %
    above the pole) at the band's bottom, middle and top, and extra poles a decade above the band
    with their gain restored."""
    pa, pb = parent.orders
    add_pairs = min(na - pa, nb - pb)
    extra_poles = (nb - pb) - add_pairs
    extra_zeros = (na - pa) - add_pairs
    if add_pairs < 0 or extra_poles < 0 or extra_zeros < 0:
        return []
    lo, hi = (2 * math.pi * f for f in parent.frequency_range_hz)
    starts = []
    for w in (lo, math.sqrt(lo * hi), hi):
        num, den = parent.num.copy(), parent.den.copy()
        for _ in range(add_pairs):
            num = np.polymul(num, [1.0, 1.05 * w])
            den = np.polymul(den, [1.0, w])
        far = 10 * hi
        for _ in range(extra_poles):
            num = num * far
            den = np.polymul(den, [1.0, far])
        for _ in range(extra_zeros):
            num = np.polymul(num, [1.0 / far, 1.0])
        starts.append((num, den, parent.delay_s))
    return starts


def scan_orders(frf: FrequencyResponse, *, max_order: int = DEFAULT_MAX_ORDER, orders=None,
                delay: float | str | None = "scan", criterion: str = "cost", stable: bool = True,
                noise_model: str = "auto", max_delay: float | None = None,
                proper: bool = True) -> OrderScan:
    """Fit every candidate and choose (module docstring). `orders`: a list of (na, nb) to try
    (default: every nb ≤ `max_order`, na ≤ nb when `proper`); `delay`: 'scan' (each order without and
    with an estimated delay), None (always estimated) or seconds (given)."""
    if criterion not in CRITERIA:
        raise IdentificationError(f"criterion must be one of {', '.join(CRITERIA)}, got {criterion!r}")
    parsimony = criterion == "cost"
    penalty = "aic" if criterion == "aic" else "mdl"
    scan_warnings = []
    if parsimony:
        ratio = misfit_test_power(frf.lines, frf.variance_dof)
        if ratio > POWERLESS_RATIO:
            parsimony = False
            scan_warnings.append(f"with variances from {frf.variance_dof} periods the misfit test passes nearly "
                                 f"any model (its 99.9 % quantile is {ratio:.0f}x a correct model's median cost): "
                                 "the order is chosen by MDL instead of the fewest parameters that pass; record "
                                 "at least 4 periods")
    if orders is None:
        if not (isinstance(max_order, int) and 1 <= max_order <= 8):
            raise IdentificationError(f"max_order must be 1..8, got {max_order!r}")
        orders = [(na, nb) for nb in range(1, max_order + 1) for na in range(0, (nb if proper else max_order) + 1)]
    if isinstance(delay, str):
        if delay != "scan":
            raise IdentificationError(f"delay must be 'scan', None or seconds, got {delay!r}")
        delays: list[float | None] = [None]  # every order with its delay estimated; the chosen one then also without
    else:
        delays = [delay]
    extra: dict[str, Any] = {} if max_delay is None else {"max_delay": max_delay}
    fitted: dict[tuple[tuple[int, int], bool], RationalFit] = {}
    candidates: list[Candidate] = []
    errors = []
    for na, nb in sorted(orders, key=lambda o: (o[0] + o[1], o[1])):
        for dly in delays:
            free = dly is None
            # from the best nested fit (lowest cost) of the same delay kind
            parents = [parent for (po, pfree), parent in fitted.items()
                       if pfree == free and po[0] <= na and po[1] <= nb and po != (na, nb)]
            starts = _nested_starts(min(parents, key=lambda p: p.cost), na, nb) if parents else []
            try:
                fit = fit_rational(frf, (na, nb), delay=dly, stable=stable, noise_model=noise_model,
                                   starts=starts, **extra)
            except IdentificationError as exc:
                errors.append(f"({na}, {nb}): {exc}")
                continue
            fitted[((na, nb), free)] = fit
            rows = _rows(frf, fit)
            note = _degenerate(fit)
            passes = fit.cost <= cost_quantile(rows, fit.free_parameters, frf.variance_dof)
            candidates.append(Candidate((na, nb), free, fit.cost, fit.expected_cost,
                                        _criterion(fit, rows, penalty), passes, note, fit))
    if delay == "scan":
        chosen = _choose([c for c in candidates if not c.note], parsimony)
        if chosen is not None:
            na, nb = chosen.orders
            try:
                fit = fit_rational(frf, (na, nb), delay=0.0, stable=stable, noise_model=noise_model)
                rows = _rows(frf, fit)
                candidates.append(Candidate((na, nb), False, fit.cost, fit.expected_cost,
                                            _criterion(fit, rows, penalty),
                                            fit.cost <= cost_quantile(rows, fit.free_parameters, frf.variance_dof),
                                            _degenerate(fit), fit))
            except IdentificationError as exc:
                errors.append(f"({na}, {nb}) without delay: {exc}")
    usable = [c for c in candidates if not c.note]
    if not usable:
        if not candidates and errors:
            raise IdentificationError(f"no model order fits these data; the smallest, {errors[0]}")
        raise IdentificationError("no model order fits these data: every candidate was degenerate ("
                                  + "; ".join(f"{c.label}: {c.note}" for c in candidates[:4]) + ")")
    passing = [c for c in usable if c.passes]
    best = _choose(usable, parsimony)
    name = {"cost": "the cost test (fewest parameters that pass, then MDL)" if parsimony else
            "MDL (the cost test has no power with these periods)"}.get(criterion, criterion.upper())
    summary = (f"orders {best.label} chosen by {name} among {len(candidates)} candidates"
               f" ({len(candidates) - len(usable)} set aside as degenerate"
               f"{', none passes the misfit test' if not passing else ''})")
    warnings = scan_warnings
    if not passing:
        warnings.append(f"no candidate order explains the data to the noise level; {best.label} has the lowest {penalty.upper()}")
    return OrderScan(best.fit, tuple(candidates), name, summary, tuple(warnings))


def _choose(usable: list[Candidate], parsimony: bool) -> Candidate | None:
    """The fewest free parameters among those passing the misfit test (`parsimony`; then the lowest
    criterion), or the lowest criterion among those passing; else the lowest criterion of all."""
    if not usable:
        return None
    passing = [c for c in usable if c.passes]
    if parsimony and passing:
        fewest = min(c.fit.free_parameters for c in passing)
        passing = [c for c in passing if c.fit.free_parameters == fewest]
    return min(passing or usable, key=lambda c: c.criterion)


def _rows(frf: FrequencyResponse, fit: RationalFit) -> int:
    if frf.experiments and fit.noise_model == "lpm":
        return sum(e.lines for e in frf.experiments)
    return frf.lines
