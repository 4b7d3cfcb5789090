"""The metrics as JSON takes them: plain numbers, None for what could not be computed."""
from __future__ import annotations

import math

import numpy as np


def json_float(x) -> float | None:
    """A float for JSON: None for NaN/inf (the reason is in not_computed)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def clean(obj):
    """Nested dict/list with numpy scalars made plain and non-finite floats None (valid JSON)."""
    if isinstance(obj, dict):
        return {str(k): clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [clean(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return json_float(obj)
    return obj


def lookup(metrics: dict, path: str):
    """metrics['a']['b'] for 'a.b' (None when absent)."""
    node = metrics
    for part in path.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node
