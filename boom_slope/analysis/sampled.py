"""Shapes and statistics of sampled series the analysis sections share: percentile summaries,
message rates, time-weighted RMS, the spans where a condition holds, a moving average. Pure numpy;
each sample holds until the next (boom_slope.analysis.metrics.sample_weights)."""
from __future__ import annotations

import math

import numpy as np

from boom_slope.analysis import metrics as mx
from boom_slope.analysis.jsonable import json_float


def stats(values) -> dict:
    """count, median, 99th percentile, maximum and mean of the finite values (None when there are none)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if not v.size:
        return {"count": 0, "p50": None, "p99": None, "max": None, "mean": None}
    p = mx.percentiles(v, (50, 99))
    return {"count": int(v.size), "p50": p["p50"], "p99": p["p99"], "max": float(v.max()), "mean": float(v.mean())}


def message_rate(t: np.ndarray) -> float | None:
    """Messages per second: 1 / the median step between distinct times (a repeated stamp, as a
    recorder that got a message twice or a clock that stood still gives, is no step of zero)."""
    dt = np.diff(np.asarray(t, dtype=float))
    dt = dt[dt > 0]
    return json_float(1.0 / np.median(dt)) if dt.size else None


def weighted_rms(weights: np.ndarray, values: np.ndarray) -> float:
    return math.sqrt(float(np.sum(weights * values * values) / np.sum(weights))) if values.size else math.nan


def spans(t: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """(start, end) of the runs of True in `mask`, each sample holding until the next."""
    if not mask.any():
        return []
    w = mx.sample_weights(t)
    m = np.concatenate([[False], mask, [False]]).astype(int)
    edges = np.flatnonzero(np.diff(m))
    return [(float(t[a]), float(t[b - 1] + w[b - 1])) for a, b in zip(edges[::2], edges[1::2])]


def moving_average(t: np.ndarray, x: np.ndarray, span: float) -> np.ndarray:
    """Centred moving average over `span` seconds (for a measured, noisy slope)."""
    steps = np.diff(t)
    steps = steps[steps > 0]  # a repeated time is no step
    if t.size < 3 or not steps.size:
        return x
    dt = float(np.median(steps))
    n = max(1, round(span / dt))  # dt is a Python float: round gives an int
    if n < 2:
        return x
    kernel = np.ones(n) / n
    padded = np.pad(x, (n // 2, n - 1 - n // 2), mode="edge")
    return np.convolve(padded, kernel, mode="valid")
