"""Declarative parameter specifications, shared by the nodes and the offline tools (no rclpy here).

A node declares each `ParamSpec` as a ROS parameter with a descriptor (description, unit, range),
and refuses any value that `ParamSpec.check` rejects, with the reason, before anything changes.
"""
from __future__ import annotations

import array
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

Scalar = bool | int | float | str

# YAML 1.1 (which ROS's command line and parameter files follow) reads these words as booleans, so a
# choice spelled OFF reaches a node as `false` (`-p mode_on_start:=OFF`, `ros2 param set ... OFF`).
_YAML_FALSE = frozenset(("n", "no", "off", "false"))
_YAML_TRUE = frozenset(("y", "yes", "on", "true"))


class ParameterError(ValueError):
    """A parameter value was refused; the message names the parameter and says why."""

    def __init__(self, name: str, reason: str):
        super().__init__(f"parameter '{name}': {reason}")
        self.name = name
        self.reason = reason


def interval_text(lo: float | None, hi: float | None, unit: str = "", number=repr) -> str:
    """'[lo, hi] unit', a missing bound as -inf / inf, each bound written by `number`."""
    lo_text = "-inf" if lo is None else number(lo)
    hi_text = "inf" if hi is None else number(hi)
    return f"[{lo_text}, {hi_text}]{' ' + unit if unit else ''}"


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: Any
    description: str
    unit: str = ""
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple = ()
    read_only: bool = False
    # Extra constraint on the single value: returns a reason to refuse, or None.
    constraint: Any = field(default=None, compare=False)
    # Other spellings of the choices: (alias, choice) pairs, e.g. a mode's number.
    aliases: tuple = ()

    @property
    def kind(self) -> type:
        d = self.default
        if isinstance(d, bool):
            return bool
        if isinstance(d, (list, tuple)):
            return list
        return type(d)

    def full_description(self) -> str:
        text = self.description
        if self.unit:
            text += f" [{self.unit}]"
        if self.choices:
            text += f" (one of: {', '.join(map(str, self.choices))}"
            if all(isinstance(c, str) for c in self.choices):
                text += "; any case"
            if self.aliases:
                text += "; or " + ", ".join(f"{a!r} for {c}" for a, c in self.aliases)
            text += ")"
        return text

    def coerce(self, value: Any) -> Any:
        """The declared type's value for what ROS's YAML made of the text given: an int where a float
        is declared (`-p sensitivity:=7`); for a string with choices, a choice in any case, a
        boolean that YAML read from a choice's name (OFF -> false) and the aliases. Nothing else
        is guessed."""
        if self.kind is float and isinstance(value, int) and not isinstance(value, bool):
            return float(value)
        if self.kind is list and isinstance(value, (list, tuple, array.array)):
            value = list(value)  # rclpy hands array parameters over as array.array
            if (self.default and all(isinstance(d, float) for d in self.default)
                    and all(isinstance(v, int) and not isinstance(v, bool) for v in value)):
                value = [float(v) for v in value]  # `-p imu.frame_mount:=[0, 1]` for an array of floats
            return value
        if self.kind is str and self.choices:
            return self._choice(value)
        return value

    def _choice(self, value: Any) -> Any:
        if isinstance(value, bool):
            words = _YAML_TRUE if value else _YAML_FALSE
            matches = [c for c in self.choices if isinstance(c, str) and c.lower() in words]
            return matches[0] if len(matches) == 1 else value
        for alias, choice in self.aliases:
            if type(alias) is type(value) and alias == value:
                return choice
        if isinstance(value, str) and value not in self.choices:
            matches = [c for c in self.choices if isinstance(c, str) and c.lower() == value.lower()]
            if len(matches) == 1:
                return matches[0]
        return value

    def range_text(self) -> str:
        """' (allowed range [lo, hi] unit)', or '' when the parameter has no bounds."""
        if self.minimum is None and self.maximum is None:
            return ""
        return f" (allowed range {interval_text(self.minimum, self.maximum, self.unit)})"

    def check(self, value: Any) -> str | None:
        """Reason to refuse `value`, or None when it is acceptable."""
        value = self.coerce(value)
        kind = self.kind
        if kind is bool:
            ok = isinstance(value, bool)
        elif kind is int:
            ok = isinstance(value, int) and not isinstance(value, bool)
        elif kind is float:
            ok = isinstance(value, float)
        elif kind is list:
            ok = isinstance(value, list)
        else:
            ok = isinstance(value, kind)
        if not ok:
            return f"expected {kind.__name__}, got {type(value).__name__} {value!r}"
        if kind is float and not math.isfinite(value):
            return f"must be finite, got {value!r}"
        if self.minimum is not None and value < self.minimum:
            return f"{value!r} is below the minimum {self.minimum!r}{' ' + self.unit if self.unit else ''}" + \
                self.range_text()
        if self.maximum is not None and value > self.maximum:
            return f"{value!r} is above the maximum {self.maximum!r}{' ' + self.unit if self.unit else ''}" + \
                self.range_text()
        if self.choices and value not in self.choices:
            return f"{value!r} is not one of {', '.join(map(repr, self.choices))}"
        if self.constraint is not None:
            return self.constraint(value)
        return None


def check_values(specs: Iterable[ParamSpec], values: Mapping[str, Any]) -> dict[str, Any]:
    """Validate `values` (name -> value) against `specs`; returns the coerced values or raises
    ParameterError for the first refused one. Unknown names are refused too."""
    by_name = {s.name: s for s in specs}
    out = {}
    for name, value in values.items():
        spec = by_name.get(name)
        if spec is None:
            raise ParameterError(name, f"unknown parameter; known: {', '.join(sorted(by_name))}")
        reason = spec.check(value)
        if reason is not None:
            raise ParameterError(name, reason)
        out[name] = spec.coerce(value)
    return out


def defaults(specs: Iterable[ParamSpec]) -> dict[str, Any]:
    return {s.name: s.default for s in specs}
