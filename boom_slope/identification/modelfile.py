"""The identified-model file: what `boom-slope identify` writes and `boom-slope design` reads.

YAML, SI units and radians; every number finite (a missing value is `null`, never NaN):

```yaml
model:
  kind: transfer_function
  input: actuator_position      # what drives the model: the actuator coordinate
  output: boom_roll             # the boom's roll (rad)
  input_unit: rad               # rad (pulley angle) or m (cylinder length)
  output_unit: rad
  num: [a2, a1, a0]             # numerator, descending powers of s
  den: [1.0, b1, b0]            # denominator, descending powers of s, monic
  num_std: [...]                # 1σ of each numerator coefficient
  den_std: [0.0, ...]           # 1σ of each denominator coefficient (0 for the fixed leading 1)
  covariance: [[...]]           # over the free parameters, in the order of `parameters`
  parameters: [a2, a1, a0, b1, b0]
  natural_frequency_hz: ...     # dominant pole pair (null if none)
  natural_frequency_std_hz: ...
  damping_ratio: ...
  damping_ratio_std: ...
  antiresonance_hz: ...         # dominant zero pair (null if none)
  antiresonance_std_hz: ...
  antiresonance_damping: ...
  antiresonance_damping_std: ...
  dc_gain: ...                  # output unit per input unit (null when b0 is within 2σ of 0: an integrator)
  dc_gain_std: ...              # its 1σ (null with it)
  delay_s: 0.0                  # the model's pure delay: G(s) = num/den · e^(−s delay_s) (0: none)
  delay_std_s: ...              # its 1σ when estimated (null when given or none)
  zeros: [[re, im], ...]
  poles: [[re, im], ...]
fit:                            # how the model was found, and how well it explains the data
  method: ml                    # levy | sk | ml
  noise_model: eiv              # eiv (input and output noise) | frf (noise on the FRF)
  cost: ...                     # the ML cost at the optimum
  expected_cost: ...            # its expectation for a correct model; cost_std: its spread
  cost_std: ...
  lines: ...                    # FRF lines fitted
  frequency_range_hz: [lo, hi]
  estimator: periodic           # periodic | H1 | H2 | given
  averages: ...                 # periods (or equivalent Welch segments)
  iterations: ...
  converged: true
  stable_enforced: true
  warnings: [...]
source: {file: ..., input: ..., output: ..., excitation: ...}
preset: lab_cable               # optional: the machine whose actuator limits apply
```

`read_model_file` checks all of it (kind, orders, a monic denominator, matching lengths, a
symmetric positive semi-definite covariance, finite numbers) and refuses a bad file with its path
and the offending key.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from boom_slope.files import replacing
from boom_slope.identification.rational import RationalFit, modal_values, parameter_names


class ModelFileError(ValueError):
    """A model file is missing, unreadable or malformed; the message names the file and the key."""


def _finite_or_none(value) -> float | None:
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _pairs(roots) -> list[list[float]]:
    return [[float(r.real), float(r.imag)] for r in np.asarray(roots, dtype=complex)]


def model_document(fit: RationalFit, *, input_name: str = "actuator_position", output_name: str = "boom_roll",
                   input_unit: str = "rad", output_unit: str = "rad", source: dict | None = None,
                   preset: str | None = None, fit_extra: dict | None = None) -> dict:
    """The model file's content as a plain dictionary (see the module docstring)."""
    res = fit.resonance
    anti = fit.antiresonance
    model = {
        "kind": "transfer_function",
        "input": input_name,
        "output": output_name,
        "input_unit": input_unit,
        "output_unit": output_unit,
        "num": [float(v) for v in fit.num],
        "den": [float(v) for v in fit.den],
        "num_std": [float(v) for v in fit.num_std],
        "den_std": [float(v) for v in fit.den_std],
        "covariance": [[float(v) for v in row] for row in fit.covariance],
        "parameters": list(fit.parameters),
        "natural_frequency_hz": None if res is None else float(res.frequency_hz),
        "natural_frequency_std_hz": None if res is None else _finite_or_none(res.frequency_std_hz),
        "damping_ratio": None if res is None else float(res.damping_ratio),
        "damping_ratio_std": None if res is None else _finite_or_none(res.damping_std),
        "antiresonance_hz": None if anti is None else float(anti.frequency_hz),
        "antiresonance_std_hz": None if anti is None else _finite_or_none(anti.frequency_std_hz),
        "antiresonance_damping": None if anti is None else float(anti.damping_ratio),
        "antiresonance_damping_std": None if anti is None else _finite_or_none(anti.damping_std),
        "dc_gain": _finite_or_none(fit.dc_gain),
        "dc_gain_std": _finite_or_none(fit.dc_gain_sigma),
        "delay_s": float(fit.delay_s),
        "delay_std_s": _finite_or_none(fit.delay_std_s),
        "zeros": _pairs(fit.zeros),
        "poles": _pairs(fit.poles),
    }
    fit_info: dict[str, Any] = {
        "method": fit.method,
        "noise_model": fit.noise_model,
        "cost": float(fit.cost),
        "expected_cost": _finite_or_none(fit.expected_cost),
        "cost_std": _finite_or_none(fit.cost_std),
        "lines": fit.lines,
        "frequency_range_hz": [float(v) for v in fit.frequency_range_hz],
        "iterations": int(fit.iterations),
        "converged": bool(fit.converged),
        "stable_enforced": bool(fit.stable_enforced),
        "free_parameters": int(fit.free_parameters),
        "covariance_scale": float(fit.covariance_scale),
    }
    fit_info.update(fit_extra or {})
    fit_info["warnings"] = list(fit_info.get("warnings", [])) + [w for w in fit.warnings
                                                                if w not in fit_info.get("warnings", [])]
    doc: dict[str, Any] = {"model": model, "fit": fit_info, "source": dict(source or {})}
    if preset is not None:
        doc["preset"] = str(preset)
    return doc


def write_model_file(path: str | Path, fit: RationalFit, **kwargs) -> Path:
    """Write the model file for `fit` (keywords as `model_document`). The file appears whole or not
    at all: written to a temporary file beside it, then renamed."""
    import yaml

    doc = model_document(fit, **kwargs)
    validate_document(doc, str(path))  # never write what read_model_file would refuse
    path = Path(path)
    text = "# boom_slope identified model (boom_slope.identification.modelfile)\n" + yaml.safe_dump(
        doc, sort_keys=False, default_flow_style=None, width=100)
    with replacing(path) as tmp:
        tmp.write_text(text)
    return path


@dataclass(frozen=True)
class IdentifiedModel:
    """A model file, read and checked."""

    num: np.ndarray
    den: np.ndarray
    parameters: tuple[str, ...]
    covariance: np.ndarray
    num_std: np.ndarray
    den_std: np.ndarray
    input: str
    output: str
    input_unit: str
    output_unit: str
    natural_frequency_hz: float | None
    damping_ratio: float | None
    zeros: np.ndarray
    poles: np.ndarray
    fit: dict = field(default_factory=dict)
    source: dict = field(default_factory=dict)
    preset: str | None = None
    path: str | None = None
    delay_s: float = 0.0

    @property
    def orders(self) -> tuple[int, int]:
        return self.num.size - 1, self.den.size - 1

    def response(self, frequency_hz) -> np.ndarray:
        s = 2j * np.pi * np.asarray(frequency_hz, dtype=float)
        return np.polyval(self.num, s) / np.polyval(self.den, s) * np.exp(-s * self.delay_s)

    def to_control(self):
        """The rational part num/den as a python-control TransferFunction (the delay is `delay_s`)."""
        import control

        return control.tf(self.num, self.den)

    def sample_parameters(self, count: int, rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray]]:
        """`count` (num, den) drawn from the parameters' Gaussian uncertainty, e.g. for a robustness
        check of a controller design."""
        values = np.concatenate([self.num, self.den[1:]])
        draws = rng.multivariate_normal(values, self.covariance, size=int(count), method="eigh")
        na = self.num.size
        return [(d[:na].copy(), np.concatenate([[1.0], d[na:]])) for d in draws]


def _need(mapping: dict, key: str, where: str, path: str):
    if not isinstance(mapping, dict) or key not in mapping:
        raise ModelFileError(f"model file '{path}': '{where}{key}' is missing")
    return mapping[key]


def _vector(value, key: str, path: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ModelFileError(f"model file '{path}': 'model.{key}' must be a list of numbers, got {value!r}") from None
    if arr.ndim != 1 or arr.size == 0:
        raise ModelFileError(f"model file '{path}': 'model.{key}' must be a non-empty list of numbers")
    if not np.all(np.isfinite(arr)):
        raise ModelFileError(f"model file '{path}': 'model.{key}' has a non-finite value: {value!r}")
    return arr


def _roots(value, key: str, path: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1, 2) if len(value) else np.zeros((0, 2))
    except (TypeError, ValueError):
        raise ModelFileError(f"model file '{path}': 'model.{key}' must be a list of [re, im] pairs") from None
    if not np.all(np.isfinite(arr)):
        raise ModelFileError(f"model file '{path}': 'model.{key}' has a non-finite value")
    return arr[:, 0] + 1j * arr[:, 1]


def validate_document(doc: Any, path: str = "<model>") -> IdentifiedModel:
    """Check a model document (module docstring) and return it as an IdentifiedModel."""
    if not isinstance(doc, dict):
        raise ModelFileError(f"model file '{path}': expected a mapping with 'model:' at the top")
    model = _need(doc, "model", "", path)
    if not isinstance(model, dict):
        raise ModelFileError(f"model file '{path}': 'model' must be a mapping")
    kind = _need(model, "kind", "model.", path)
    if kind != "transfer_function":
        raise ModelFileError(f"model file '{path}': 'model.kind' is {kind!r}; only 'transfer_function' is known")
    num = _vector(_need(model, "num", "model.", path), "num", path)
    den = _vector(_need(model, "den", "model.", path), "den", path)
    if den[0] != 1.0:
        raise ModelFileError(f"model file '{path}': 'model.den' must be monic (leading 1.0), got {den[0]!r}")
    na, nb = num.size - 1, den.size - 1
    params = _need(model, "parameters", "model.", path)
    if not isinstance(params, list) or list(params) != list(parameter_names(na, nb)):
        raise ModelFileError(f"model file '{path}': 'model.parameters' must be {list(parameter_names(na, nb))} "
                             f"for num of order {na} and den of order {nb}, got {params!r}")
    n = len(params)
    try:
        cov = np.asarray(_need(model, "covariance", "model.", path), dtype=float)
    except (TypeError, ValueError):
        raise ModelFileError(f"model file '{path}': 'model.covariance' must be a square list of lists") from None
    if cov.shape != (n, n):
        raise ModelFileError(f"model file '{path}': 'model.covariance' must be {n}×{n} (one row per parameter), "
                             f"got shape {cov.shape}")
    if not np.all(np.isfinite(cov)):
        raise ModelFileError(f"model file '{path}': 'model.covariance' has a non-finite value")
    scale = max(float(np.max(np.abs(cov))), 1e-300)
    if not np.allclose(cov, cov.T, rtol=1e-9, atol=1e-12 * scale):
        raise ModelFileError(f"model file '{path}': 'model.covariance' is not symmetric")
    if np.linalg.eigvalsh(cov).min() < -1e-9 * scale:
        raise ModelFileError(f"model file '{path}': 'model.covariance' is not positive semi-definite")
    num_std = _vector(model.get("num_std", np.sqrt(np.diag(cov))[: na + 1]), "num_std", path)
    den_std = _vector(model.get("den_std", np.concatenate([[0.0], np.sqrt(np.diag(cov))[na + 1:]])),
                      "den_std", path)
    if num_std.size != num.size or den_std.size != den.size:
        raise ModelFileError(f"model file '{path}': 'model.num_std' and 'model.den_std' must match num and den")
    for key in ("input", "output", "input_unit"):
        value = _need(model, key, "model.", path)
        if not isinstance(value, str) or not value:
            raise ModelFileError(f"model file '{path}': 'model.{key}' must be a non-empty string, got {value!r}")
    if model["input_unit"] not in ("rad", "m"):
        raise ModelFileError(f"model file '{path}': 'model.input_unit' must be 'rad' or 'm', got {model['input_unit']!r}")
    fn = model.get("natural_frequency_hz")
    zeta = model.get("damping_ratio")
    for key, value in (("natural_frequency_hz", fn), ("damping_ratio", zeta)):
        if value is not None and not (isinstance(value, (int, float)) and math.isfinite(value)):
            raise ModelFileError(f"model file '{path}': 'model.{key}' must be a finite number or null, got {value!r}")
    if fn is None and zeta is None:  # a hand-written file: derive them from den
        modal = modal_values(den)
        fn, zeta = (None, None) if modal is None else (modal.frequency_hz, modal.damping_ratio)
    zeros = _roots(model.get("zeros", []), "zeros", path) if "zeros" in model else (
        np.roots(np.trim_zeros(num, "f")) if np.trim_zeros(num, "f").size > 1 else np.zeros(0, complex))
    poles = _roots(model.get("poles", []), "poles", path) if "poles" in model else (
        np.roots(den) if den.size > 1 else np.zeros(0, complex))
    fit = doc.get("fit", {}) or {}
    source = doc.get("source", {}) or {}
    if not isinstance(fit, dict) or not isinstance(source, dict):
        raise ModelFileError(f"model file '{path}': 'fit' and 'source' must be mappings")
    preset = doc.get("preset")
    if preset is not None and not isinstance(preset, str):
        raise ModelFileError(f"model file '{path}': 'preset' must be a preset name or path, got {preset!r}")
    delay = model.get("delay_s", 0.0)
    if delay is None:
        delay = 0.0
    if not (isinstance(delay, (int, float)) and not isinstance(delay, bool) and math.isfinite(delay) and delay >= 0):
        raise ModelFileError(f"model file '{path}': 'model.delay_s' must be a finite number ≥ 0 (seconds), got {delay!r}")
    return IdentifiedModel(num, den, tuple(params), cov, num_std, den_std, model["input"], model["output"],
                           model["input_unit"], str(model.get("output_unit", "rad")),
                           None if fn is None else float(fn), None if zeta is None else float(zeta),
                           zeros, poles, fit, source, preset, path, float(delay))


def read_model_file(path: str | Path) -> IdentifiedModel:
    """Read and check a model file written by `write_model_file` (or by hand in the same format)."""
    import yaml

    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ModelFileError(f"cannot read model file '{path}': {exc.strerror or exc}") from exc
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ModelFileError(f"model file '{path}' is not valid YAML: {exc}") from exc
    return validate_document(doc, str(path))
