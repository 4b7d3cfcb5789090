"""Validated construction of the simulator's configuration objects from mappings (scenario files).

Every configuration dataclass of `boom_slope.sim` lists its fields once as `ParamSpec`s (default,
description, unit, range): `build` checks a mapping against them, names the first offending key with
its full dotted path and its range, refuses unknown keys (a typo is an error, not a silently ignored
value) and only then constructs the object. Nothing is half-built.
"""
from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from typing import Any

from boom_slope.params import ParameterError, ParamSpec, interval_text


def build(cls, specs: tuple[ParamSpec, ...], values: Mapping[str, Any] | None, path: str, **extra):
    """`cls(**checked values)`: defaults for what is missing, ParameterError naming `path.key` for a
    value out of range or of the wrong type, or a key that is not one of `specs`."""
    values = dict(values or {})
    by_name = {s.name: s for s in specs}
    out = {}
    for key, value in values.items():
        spec = by_name.get(key)
        if spec is None:
            raise ParameterError(_join(path, key), f"unknown key; known: {', '.join(sorted(by_name))}")
        out[key] = checked(spec, value, _join(path, key))
    for spec in specs:
        out.setdefault(spec.name, spec.coerce(spec.default))
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in out.items()}, **extra)


def checked(spec: ParamSpec, value: Any, name: str) -> Any:
    """`value` coerced to the spec's type, or ParameterError(name, reason with the range)."""
    if spec.kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    reason = spec.check(value)
    if reason is not None:
        range_text = spec.range_text()
        raise ParameterError(name, reason if range_text in reason else reason + range_text)
    return spec.coerce(value)


def float_list(name: str, values, minimum: float | None = None, maximum: float | None = None,
               increasing: bool = False, length: int | None = None, unit: str = "",
               scale: tuple[float, str] | None = None) -> tuple[float, ...]:
    """A list of finite floats within [minimum, maximum] (in `unit`), optionally strictly increasing.
    `scale` (factor, unit) also states a refused value and the range in a unit people think in
    (km/h for a speed in m/s)."""
    if not isinstance(values, (list, tuple)) or not values:
        raise ParameterError(name, f"expected a non-empty list of numbers, got {values!r}")
    out = []
    for i, v in enumerate(values):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ParameterError(name, f"element {i} is {v!r}, not a finite number")
        if (minimum is not None and v < minimum) or (maximum is not None and v > maximum):
            # the bound exactly (a value a hair beyond it must not read as equal), the range rounded
            side = f"below the minimum {minimum!r}" if minimum is not None and v < minimum else \
                f"above the maximum {maximum!r}"
            raise ParameterError(name, f"element {i} = {v!r} is {side}" + _interval(minimum, maximum, unit, v, scale))
        out.append(float(v))
    if increasing and any(b <= a for a, b in itertools.pairwise(out)):
        raise ParameterError(name, f"must be strictly increasing, got {out!r}")
    if length is not None and len(out) != length:
        raise ParameterError(name, f"expected {length} elements, got {len(out)}")
    return tuple(out)


def _interval(lo: float | None, hi: float | None, unit: str, value: float,
              scale: tuple[float, str] | None) -> str:
    def text(lo, hi, unit):
        return interval_text(lo, hi, unit, lambda v: f"{v:.6g}")

    out = f" (allowed range {text(lo, hi, unit)}"
    if scale is not None:
        factor, other = scale
        lo_other = None if lo is None else lo * factor
        hi_other = None if hi is None else hi * factor
        out += f", that is {text(lo_other, hi_other, other)}; {value * factor:.6g} {other} given"
    return out + ")"


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key
