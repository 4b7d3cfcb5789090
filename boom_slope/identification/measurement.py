"""From measurement files to a fitted model, for `boom-slope identify` and scripts alike: one or more
bags or tables of one plant read into `Record`s with their names and units (`read_measurement`), the
input's quantisation from a preset (`preset_input_resolution`), and `identify_files`, all of it with
the options of `pipeline.identify_records`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from boom_slope.identification.errors import IdentificationError
from boom_slope.identification.pipeline import Identification, Record, identify_records
from boom_slope.identification.sources import BagSelection, MeasuredSignals, read_signals

MODEL_INPUT_UNITS = ("rad", "m")  # what a model file's input may be in (what `boom-slope design` reads)


@dataclass(frozen=True)
class Measurement:
    """The records of one plant, each file's signals, and the units and names they agree on."""

    signals: tuple[MeasuredSignals, ...]
    records: tuple[Record, ...]
    input_unit: str
    output_unit: str
    input_name: str
    output_name: str


def read_measurement(sources, selection: BagSelection | None = None, *, input_unit: str | None = None,
                     default_unit: str = "rad", input_column: str | None = None, output_column: str | None = None,
                     time_column: str | None = None, header: bool | None = None) -> Measurement:
    """Bags or tables (`sources.read_signals` each) as one Measurement. The input unit is
    `input_unit` if given, else the records' own (they must agree, in rad or m), else `default_unit`
    (the machine's actuator's, where known)."""
    selection = selection or BagSelection()
    paths = [Path(p) for p in ([sources] if isinstance(sources, (str, Path)) else sources)]
    if not paths:
        raise IdentificationError("no input: give one or more bags or tables")
    signals = tuple(read_signals(p, selection=selection, input_column=input_column, output_column=output_column,
                                 time_column=time_column, header=header) for p in paths)
    if input_unit is None:
        units = {s.input_unit for s in signals if s.input_unit}
        if len(units) > 1:
            raise IdentificationError(f"the records' input units differ ({', '.join(sorted(units))})")
        input_unit = units.pop() if units else default_unit
        if input_unit not in MODEL_INPUT_UNITS:
            raise IdentificationError(f"the input column is in '{input_unit}'; the model file (what design reads) "
                                      "needs rad or m: convert it, or give its unit (--input-unit, input_unit=) "
                                      "to say what its numbers are")
    output_units = {s.output_unit for s in signals if s.output_unit}
    output_unit = output_units.pop() if len(output_units) == 1 else "rad"
    records = tuple(s.record(str(p)) for s, p in zip(signals, paths))
    return Measurement(signals, records, input_unit, output_unit, signals[0].input_name, signals[0].output_name)


def preset_input_resolution(preset: str | None) -> float:
    """The actuator position's quantisation on a preset's machine: the potentiometer's step (range /
    2^bits) of a DC motor's pulley, a cylinder's position_resolution; 0 without a preset."""
    if preset is None:
        return 0.0
    from boom_slope.models import load_suspension

    try:
        act = load_suspension(preset).actuator
    except ValueError as exc:
        raise IdentificationError(f"preset {preset}: {exc}") from exc
    if act.get("type", "dc_motor_pulley") == "dc_motor_pulley":
        return float(act["potentiometer_range"]) / 2 ** int(act["potentiometer_bits"])
    return float(act.get("position_resolution", 0.0))


def identify_files(sources, *, excitation=None, period: float | None = None, preset: str | None = None,
                   selection: BagSelection | None = None, input_resolution: float | None = None,
                   **options) -> Identification:
    """Bags or tables of one plant -> the fitted model, as `boom-slope identify` fits it (without
    its files: `modelfile.write_model_file(path, result.fit, ...)` writes one). `excitation` a
    `Multisine` or its file gives the period and the excited lines; `preset` the sensors' positions
    (a bag's pairing correction) and the input's quantisation; `options` those of
    `pipeline.identify_records` (orders, delay, estimator, frequency_range, output_delay, ...)."""
    from boom_slope.identification.excitation import Multisine

    harmonics = None
    if excitation is not None:
        ms = excitation if isinstance(excitation, Multisine) else Multisine.read(excitation)
        if period is not None and abs(period - ms.period_s) > 1e-9 * ms.period_s:
            raise IdentificationError(f"period {period} disagrees with the excitation's period {ms.period_s}")
        period, harmonics = ms.period_s, ms.harmonics
    selection = selection or BagSelection(preset=preset)
    if input_resolution is None:
        input_resolution = 0.0 if selection.sim_truth else preset_input_resolution(preset)
    if not (math.isfinite(input_resolution) and input_resolution >= 0):
        raise IdentificationError(f"input_resolution must be ≥ 0, got {input_resolution!r}")
    m = read_measurement(sources, selection)
    return identify_records(list(m.records), period=period, harmonics=harmonics, input_resolution=input_resolution,
                            input_name=m.input_name, output_name=m.output_name, **options)
