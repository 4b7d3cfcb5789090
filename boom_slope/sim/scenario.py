"""Scenarios by name: `config/scenarios/<name>.yaml` (installed to share/boom_slope/config/scenarios).

A scenario file says what happens to the machine, not what the machine is (that is the preset):

    description: one line
    kind: field_drive | shaker | plates | slant
    duration: 120.0            # s
    seed: 1                    # default seed (`--seed` overrides)
    field: {...}               # field_drive: slope, route, roughness, canopy (boom_slope.sim.field)
    tractor: {...}             # field_drive: overrides of boom_slope.sim.tractor.Tractor
    shaker: {...}              # shaker: boom_slope.sim.rigs.Shaker
    plates: {...}              # plates: boom_slope.sim.rigs.PlateSegments
    slant: {...}               # slant: boom_slope.sim.rigs.Slant
    sensor: {...}              # overrides of every ultrasonic sensor (boom_slope.sim.ultrasonic); a
                               # sensor id's own mapping overrides that one only, e.g.
                               # {noise_std: 0.004, inner2: {dropout_probability: 0.2}}
    timing: {...}              # overrides of the loop's rates and delays (boom_slope.sim.loop)
    variants: [controller, passive, dampers]   # the runs `boom-slope simulate` compares
    start: rest                # or settled: the actuator set so that the boom rests parallel to the
                               # field at t = 0 (as an operator leaves it; clipped at the end stops)
    dampers: 200.0             # N s/m: each damper of the 'dampers' variant, or instead
    dampers_damping_ratio: 0.5 # the passive damping ratio the pair of dampers gives this machine
    excitation: {...}          # the motor controller's input plays a multisine: an identification
                               # experiment (boom_slope.sim.excitation; the duration defaults to its own)

Variants: `controller` runs the slope controller; `passive` holds the actuator (the suspension
alone); `dampers` holds it too and adds a pair of dampers (the reference paper's Fig. 11 compares
the three); `excitation` (needs the `excitation:` section, and is then the only variant: the graph's
simulator plays it whatever the controller does) switches the controller off and drives the
actuator open-loop along the multisine. Every value is checked against its range; an unknown key
is an error.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from boom_slope.config import ConfigError, config_dir
from boom_slope.params import ParameterError
from boom_slope.sim.field import Field
from boom_slope.sim.loop import LoopTiming
from boom_slope.sim.rigs import PlateSegments, Shaker, Slant
from boom_slope.sim.tractor import Tractor
from boom_slope.sim.ultrasonic import UltrasonicSensor

KINDS = ("field_drive", "shaker", "plates", "slant")
VARIANTS = ("controller", "passive", "dampers", "excitation")
SECTIONS = {"field_drive": ("field", "tractor"), "shaker": ("shaker",), "plates": ("plates",),
            "slant": ("slant",)}
TOP_KEYS = {"description", "kind", "duration", "seed", "sensor", "timing", "variants", "dampers",
            "dampers_damping_ratio", "start", "field", "tractor", "shaker", "plates", "slant", "excitation",
            "imu"}  # imu: overrides of the preset's imu: section (boom_slope.sim.imu.ImuSpec)
MAX_DURATION = 24 * 3600.0


class ScenarioError(ConfigError):
    """An unknown scenario name (the message lists the known ones) or an unreadable file."""


def scenario_dir() -> Path:
    return config_dir() / "scenarios"


def list_scenarios() -> list[str]:
    folder = scenario_dir()
    return sorted(p.stem for p in folder.glob("*.yaml")) if folder.is_dir() else []


def scenario_path(name_or_path: str | Path) -> Path:
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml") or candidate.exists():
        if not candidate.is_file():
            raise ScenarioError(f"scenario file '{candidate}' does not exist")
        return candidate
    path = scenario_dir() / f"{name_or_path}.yaml"
    if not path.is_file():
        raise ScenarioError(f"unknown scenario '{name_or_path}'; known scenarios: "
                            f"{', '.join(list_scenarios()) or '(none)'}")
    return path


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    kind: str
    duration: float
    seed: int
    setup: Any  # Field + Tractor, Shaker, PlateSegments or Slant
    sensor: UltrasonicSensor
    sensor_overrides: dict
    timing: LoopTiming
    variants: tuple[str, ...] = ("controller",)
    dampers: float = 0.0
    dampers_damping_ratio: float = 0.0
    start: str = "rest"
    tractor: Tractor | None = None
    excitation: Any = None  # boom_slope.sim.excitation.Excitation
    source: str = ""
    raw: dict = field(default_factory=dict, compare=False, repr=False)

    def with_(self, duration: float | None = None, seed: int | None = None) -> Scenario:
        """The same scenario with another duration or seed (checked like the file's)."""
        raw = dict(self.raw)
        if duration is not None:
            raw["duration"] = duration
        if seed is not None:
            raw["seed"] = seed
        return scenario_from_mapping(raw, self.name, self.source)


def load_scenario(name_or_path: str | Path) -> Scenario:
    path = scenario_path(name_or_path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ScenarioError(f"cannot read scenario file '{path}': {exc}") from exc
    if not isinstance(data, dict):
        raise ScenarioError(f"scenario file '{path}': expected a mapping at the top")
    return scenario_from_mapping(data, path.stem, str(path))


def _number(data: dict, key: str, default, lo: float, hi: float, integer: bool = False):
    value = data.get(key, default)
    ok = isinstance(value, int) if integer else isinstance(value, (int, float))
    if isinstance(value, bool) or not ok or not lo <= value <= hi:
        kind = "an integer" if integer else "a number"
        raise ParameterError(key, f"{value!r} is not {kind} in [{lo:g}, {hi:g}]")
    return int(value) if integer else float(value)


def scenario_from_mapping(data: dict, name: str, source: str = "") -> Scenario:
    """Validate a scenario mapping; ParameterError names the offending key (prefixed with the name)."""
    try:
        return _from_mapping(dict(data), name, source)
    except ParameterError as exc:
        raise ParameterError(f"{name}: {exc.name}", exc.reason) from None


def _from_mapping(data: dict, name: str, source: str) -> Scenario:
    unknown = set(data) - TOP_KEYS
    if unknown:
        raise ParameterError(sorted(unknown)[0], f"unknown key; known: {', '.join(sorted(TOP_KEYS))}")
    kind = data.get("kind")
    if kind not in KINDS:
        raise ParameterError("kind", f"{kind!r} is not one of {', '.join(KINDS)}")
    for section in ("field", "tractor", "shaker", "plates", "slant"):
        if section in data and section not in SECTIONS[kind]:
            raise ParameterError(section, f"a {kind} scenario has no '{section}' section "
                                 f"(it takes: {', '.join(SECTIONS[kind])})")
    duration = _number(data, "duration", 60.0, 0.1, MAX_DURATION)
    seed = _number(data, "seed", 0, 0, 2**63 - 1, integer=True)
    description = str(data.get("description", ""))
    sensor_overrides = dict(data.get("sensor") or {})
    common = {k: v for k, v in sensor_overrides.items() if not isinstance(v, dict)}
    sensor = UltrasonicSensor.from_mapping(common, "sensor")
    for sensor_id, own in sensor_overrides.items():
        if isinstance(own, dict):  # one sensor's own (its id is checked against the machine's at run time)
            UltrasonicSensor.from_mapping(common | own, f"sensor.{sensor_id}")
    timing = LoopTiming.from_mapping(data.get("timing"), "timing")
    if data.get("imu") is not None:  # checked here (names, ranges); merged over the preset's at run time
        from boom_slope.sim.imu import ImuSpec

        ImuSpec.from_mapping(data["imu"], "imu")
    variants = data.get("variants", ["controller"])
    if not isinstance(variants, list) or not variants or any(v not in VARIANTS for v in variants):
        raise ParameterError("variants", f"expected a list of {', '.join(VARIANTS)}, got {variants!r}")
    dampers = _number(data, "dampers", 0.0, 0.0, 1e7)
    ratio = _number(data, "dampers_damping_ratio", 0.0, 0.0, 2.0)
    if dampers > 0.0 and ratio > 0.0:
        raise ParameterError("dampers_damping_ratio", "give either dampers (N s/m) or dampers_damping_ratio")
    if "dampers" in variants and dampers <= 0.0 and ratio <= 0.0:
        raise ParameterError("dampers", "the 'dampers' variant needs a damper coefficient > 0 N s/m or a "
                             "dampers_damping_ratio > 0")
    excitation = None
    if data.get("excitation") is not None:
        from boom_slope.sim.excitation import Excitation

        base = Path(source).parent if source else ""
        excitation = Excitation.from_mapping(data["excitation"], "excitation", base)
        if "duration" not in data:
            duration = excitation.duration
    if "excitation" in variants and excitation is None:
        raise ParameterError("variants", "the 'excitation' variant needs an 'excitation:' section")
    if excitation is not None and list(variants) != ["excitation"]:
        # the graph's simulator plays the excitation whatever the controller does: one variant only
        raise ParameterError("variants", f"a scenario with an 'excitation:' section runs the 'excitation' variant "
                             f"alone, got {variants!r}")
    start = data.get("start", "rest")
    if start not in ("rest", "settled"):
        raise ParameterError("start", f"{start!r} is not one of 'rest', 'settled'")
    tractor = None
    setup: Field | Shaker | PlateSegments | Slant
    if kind == "field_drive":
        setup = Field.from_mapping(data.get("field"), "field")
        tractor = Tractor.from_mapping(data.get("tractor"), "tractor")
    elif kind == "shaker":
        setup = Shaker.from_mapping(data.get("shaker"), "shaker")
    elif kind == "plates":
        setup = PlateSegments.from_mapping(data.get("plates"), "plates")
        if abs(setup.total_duration - duration) > 1e-9 and "duration" not in data:
            duration = setup.total_duration
    else:
        setup = Slant.from_mapping(data.get("slant"), "slant")
    return Scenario(name, description, kind, duration, seed, setup, sensor, sensor_overrides, timing,
                    tuple(variants), dampers, ratio, start, tractor, excitation, source, data)
