"""The package's layers, checked over its import graph: every `import` and `from ... import` in every
module of boom_slope (function-local ones included, relative ones resolved), read with `ast`, so
that an import hidden inside a function cannot climb a layer unseen.

LAYERS is the one declared order (CONTRIBUTING.md shows it): an area may import its own tier and the
tiers below it, never one above. On top of the order: rclpy only in the shells (nodes, commands); sim
takes a controller and knows no design, so of control it imports only the runtime cores the graph
runs too (SIM_MAY_IMPORT_FROM_CONTROL).
"""
from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "boom_slope"

# Lowest first. Areas in one tier may import each other: identification.sources reads bags with
# analysis.bagio and analysis.evaluate identifies; sim writes its bags with analysis's writer and
# counts tip strikes with its metrics, while analysis reads a preset through the simulator's one
# Machine (sim.compose.load_machine) rather than a second reading of its own.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("core",),  # the shared value types and message constants: imports nothing of the package
    ("params", "files", "topics", "msgdefs", "config", "graph"),
    ("models", "drivers", "estimation"),
    ("control",),
    ("identification", "analysis", "sim"),
    ("tuning",),
    ("nodes",),
    ("commands", "commission"),  # commission runs the identify and design commands
    ("cli", "__init__"),
)
SHELLS = ("nodes", "commands")  # the only areas that may import rclpy
SIM_MAY_IMPORT_FROM_CONTROL = ("boom_slope.control.runtime", "boom_slope.control.params")

TIER = {area: rank for rank, areas in enumerate(LAYERS) for area in areas}


def _area(module: str) -> str:
    """'boom_slope.sim.compose' -> 'sim'; 'boom_slope.config' -> 'config'; 'boom_slope' -> '__init__'."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in one file, at any depth."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            out.append((node.lineno, module))
            # `from boom_slope.sim import compose` imports the module boom_slope.sim.compose
            out += [(node.lineno, f"{module}.{alias.name}") for alias in node.names
                    if (PACKAGE.parent / Path(*f"{module}.{alias.name}".split("."))).with_suffix(".py").is_file()]
    return out


def violations(files=None) -> list[str]:
    """Every import that breaks the declared layers, as 'file:line: what'."""
    found = []
    for path in sorted(files or PACKAGE.rglob("*.py")):
        source = _module_name(path)
        area = _area(source)
        if area not in TIER:
            found.append(f"{path}: area '{area}' is in no tier of LAYERS")
            continue
        for line, module in imports(path):
            where = f"{path.relative_to(PACKAGE.parent)}:{line}"
            top = module.split(".")[0]
            if top == "rclpy" and area not in SHELLS:
                found.append(f"{where}: {source} (a core) imports rclpy")
            if top != "boom_slope" or module == "boom_slope":
                continue
            target = _area(module)
            if target not in TIER:
                continue  # a module that does not exist: the import itself fails in the suite
            if TIER[target] > TIER[area]:
                found.append(f"{where}: {source} (tier {TIER[area]}, {area}) imports {module} "
                             f"(tier {TIER[target]}, {target}): a lower layer imports a higher one")
            if area == "sim" and target == "control" and module != "boom_slope.control" \
                    and not module.startswith(SIM_MAY_IMPORT_FROM_CONTROL):
                found.append(f"{where}: {source} imports {module}: sim takes control's runtime cores only "
                             f"({', '.join(SIM_MAY_IMPORT_FROM_CONTROL)})")
    return found


def test_every_area_of_the_package_is_in_a_tier():
    areas = {_area(_module_name(p)) for p in PACKAGE.rglob("*.py")}
    assert areas - set(TIER) == set(), "add the new area to LAYERS (and CONTRIBUTING.md)"
    assert len(TIER) == sum(len(t) for t in LAYERS), "an area is declared twice"


def test_no_module_imports_above_its_layer():
    assert violations() == []


def test_control_knows_no_simulator_and_sim_no_design():
    """The two rules the tuning layer exists for, spelled out (the order above implies them)."""
    assert TIER["control"] < TIER["sim"] < TIER["tuning"]
    for path in (PACKAGE / "control").rglob("*.py"):
        assert not [m for _, m in imports(path) if _area(m) in ("sim", "tuning", "analysis")
                    and m.startswith("boom_slope.")], path
    for path in (PACKAGE / "sim").rglob("*.py"):
        assert not [m for _, m in imports(path) if m.startswith("boom_slope.tuning")], path


def test_core_imports_nothing_of_the_package():
    """The shared vocabulary is the bottom: a type there that needed another area would drag it in
    everywhere."""
    for path in (PACKAGE / "core").rglob("*.py"):
        assert [m for _, m in imports(path) if m.startswith("boom_slope") and _area(m) != "core"] == [], path


@pytest.mark.parametrize("source, line, expected", [
    ("boom_slope/control", "def f():\n    from boom_slope.sim.compose import load_machine\n", "imports a higher"),
    ("boom_slope/control", "from boom_slope.tuning import plant\n", "imports a higher"),
    ("boom_slope/sim", "def f():\n    import boom_slope.tuning.controllers\n", "imports a higher"),
    ("boom_slope/sim", "from boom_slope.control import design\n", "runtime cores only"),
    ("boom_slope/estimation", "def f():\n    import rclpy\n", "imports rclpy"),
    ("boom_slope/models", "from ..sim import compose\n", "imports a higher"),
    ("boom_slope/core", "from boom_slope.sim import compose\n", "imports a higher"),
])
def test_the_check_catches_a_climbing_import(tmp_path, monkeypatch, source, line, expected):
    """The checker itself: a function-local, a relative and a plain import that climb are all found
    (on a copy of the file layout, so that the package is not touched)."""
    package = tmp_path / "boom_slope"
    target = package.joinpath(*Path(source).parts[1:])
    target.mkdir(parents=True)
    (package / "__init__.py").write_text("")
    (target / "__init__.py").write_text("")
    for area in ("sim", "tuning", "control"):
        (package / area).mkdir(exist_ok=True)
        (package / area / "__init__.py").write_text("")
    (package / "sim" / "compose.py").write_text("")
    (package / "control" / "design.py").write_text("")
    bad = target / "bad.py"
    bad.write_text(line)
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE", package)
    found = violations([bad])
    assert found and all(expected in f for f in found), found
