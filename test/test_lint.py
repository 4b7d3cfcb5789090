"""The package, tests, benchmarks and tools pass ruff, and the package mypy (both configured in
pyproject.toml)."""
from __future__ import annotations

import subprocess
from pathlib import Path

from rosgraph_harness import BIN

REPO = Path(__file__).resolve().parent.parent


def test_ruff_is_clean():
    targets = [t for t in ("boom_slope", "test", "bench", "tools") if (REPO / t).exists()]
    out = subprocess.run([str(BIN / "ruff"), "check", *targets], cwd=REPO, capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


def test_mypy_is_clean():
    """mypy on the package with pyproject.toml's settings (what is off there says why); its cache in
    the venv, so that a second run only checks what changed."""
    out = subprocess.run([str(BIN / "mypy"), "--cache-dir", str(BIN.parent / ".mypy_cache")], cwd=REPO,
                         capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stdout + out.stderr
