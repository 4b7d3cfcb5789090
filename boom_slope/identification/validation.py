"""Time-domain validation: the fitted model driven by a record's measured input, beside the measured
output (Ljung's fit and the residual's whiteness).

The model N(s)/D(s) e^(−sτ) is simulated (scipy.signal.lsim, the input linearly interpolated between
samples, delayed by τ) from rest with the input's mean removed; the measured output's mean is
removed too (offsets are not part of the model). The first settling time (four time constants of
the slowest pole, at most a third of the record) is left out of the figures: the model starts from
rest, the plant did not.

* fit = 100 (1 − ‖y − ŷ‖ / ‖y − ȳ‖) %: 100 % is perfect, 0 % no better than the mean.
* whiteness: the residual's normalised autocorrelation at lags 1 … LAGS; for white residuals each
  lies within ±2.58/√N with 99 % probability. A residual that is not white says that either the
  model misses dynamics or the noise is coloured (the estimators allow coloured noise: this is a
  check on the model only if the noise is known to be white).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

LAGS = 25
WHITE_BOUND = 2.58  # the 99 % two-sided normal quantile


@dataclass(frozen=True)
class Validation:
    name: str
    time_s: np.ndarray
    measured: np.ndarray
    simulated: np.ndarray
    used_from_s: float
    fit_percent: float
    autocorrelation: np.ndarray  # lags 1 … LAGS
    bound: float
    warnings: tuple[str, ...] = field(default=())

    @property
    def white(self) -> bool:
        return bool(np.mean(np.abs(self.autocorrelation) > self.bound) <= 0.05)

    def summary(self) -> dict:
        return {"record": self.name, "fit_percent": self.fit_percent,
                "max_autocorrelation": float(np.max(np.abs(self.autocorrelation))) if self.autocorrelation.size else None,
                "whiteness_bound": self.bound, "residual_white": self.white, "from_s": self.used_from_s}


def simulate(fit, t: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The model's response to `u` sampled at `t` (uniform), from rest."""
    from scipy import signal

    t = np.asarray(t, dtype=float) - float(t[0])
    u = np.asarray(u, dtype=float)
    if fit.delay_s:
        u = np.interp(t - fit.delay_s, t, u, left=0.0)
    _, y, _ = signal.lsim(signal.lti(fit.num, fit.den), u, t)
    return np.asarray(y, dtype=float)


def validate(fit, input_signal, output_signal, name: str = "record") -> Validation | None:
    """`Validation` of `fit` on one record's signals on their grid (`signals.UniformSignal`); None
    when the model cannot be simulated (more zeros than poles)."""
    na, nb = fit.orders
    if na > nb or nb == 0:
        return None
    u = input_signal.values
    y = output_signal.values
    t = input_signal.start + np.arange(u.size) / input_signal.sample_rate
    poles = fit.poles
    slowest = float(np.min(-poles.real)) if poles.size else math.inf
    settle = min(4.0 / slowest if slowest > 0 else math.inf, (t[-1] - t[0]) / 3)
    with np.errstate(all="ignore"):
        y_hat = simulate(fit, t, u - u.mean())
    use = (t - t[0]) >= settle
    warnings: list[str] = []
    if not np.all(np.isfinite(y_hat)) or use.sum() < 2 * LAGS:
        return None
    ym = y[use] - y[use].mean()
    ys = y_hat[use] - y_hat[use].mean()
    e = ym - ys
    denom = float(np.linalg.norm(ym))
    fit_pct = 100.0 * (1 - float(np.linalg.norm(e)) / denom) if denom > 0 else math.nan
    ec = e - e.mean()
    r0 = float(ec @ ec)
    lags = min(LAGS, ec.size // 4)
    acf = np.array([float(ec[:-k] @ ec[k:]) / r0 for k in range(1, lags + 1)]) if r0 > 0 else np.zeros(lags)
    bound = WHITE_BOUND / math.sqrt(ec.size)
    v = Validation(name, t, y - y[use].mean(), y_hat - y_hat[use].mean(), float(t[0] + settle), fit_pct, acf,
                   bound)
    if not v.white:
        warnings.append(f"{name}: the simulation residual is not white ({int(np.sum(np.abs(acf) > bound))} of {lags} "
                        f"autocorrelation lags beyond ±{bound:.3g}): missed dynamics, or coloured noise")
    return Validation(**{**v.__dict__, "warnings": tuple(warnings)})


def validate_records(fit, signals) -> tuple[Validation, ...]:
    """`validate` on every record's (input, output) signals; those that cannot be simulated are left out."""
    out = []
    for i, (su, sy) in enumerate(signals):
        v = validate(fit, su, sy, f"record {i + 1}")
        if v is not None:
            out.append(v)
    return tuple(out)
