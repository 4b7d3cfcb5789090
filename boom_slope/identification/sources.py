"""From a recorded file to the signals the identification takes: a rosbag2 (the actuator position and
the boom roll topics) or a table (CSV or text: commas, semicolons, tabs or spaces, `#` comments).
What `boom-slope identify` reads, and what a script (commissioning) calls: every reader returns a
`MeasuredSignals` (typed, with where each signal came from), never a nested dictionary.

A bag's roll estimates are taken as the roll estimator made them: each is the left and right
ranges at their own ages (a `SampleComposition`), samples flagged invalid are dropped, repeated
stamps (a republished estimate) keep the last. A bag with the slope controller's status in AUTO or
MANUAL for part of the window is closed-loop data: the actuator follows the roll, and u → y is not the
plant; it is refused unless a reference signal (an excitation added inside the loop, e.g. the
setpoint in MANUAL) is named, which the LPM then estimates through.

A table's first row names the columns (`name`, or `name [unit]` / `name (unit)`); a file whose
first row is numbers has no header and is refused unless `header=False` (the columns are then named
1, 2, …). Default columns by name: time is `t`, `time`, `time_s`, `stamp` (else the first column),
the input and output the first columns named like the actuator and the roll (else the first two other
columns that are not a sample counter: integers stepping by one).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from boom_slope.core.types import MODE_AUTO, MODE_MANUAL
from boom_slope.estimation.imu import SOURCE_BOOM_IMU
from boom_slope.identification.errors import IdentificationError
from boom_slope.identification.signals import SampleComposition
from boom_slope.topics import ACTUATOR_STATE, CONTROLLER_STATUS, DEFAULT_NAMESPACE, ROLL_ESTIMATE, SIM_STATE


def resolve(name: str) -> str:
    """A graph topic under the default namespace, as a bag records it."""
    return f"{DEFAULT_NAMESPACE}/{name}"


BOOM_IMU_SOURCE = SOURCE_BOOM_IMU  # boom_slope_msgs/BoomRoll.SOURCE_BOOM_IMU
BOOM_ROLL_TYPE = "boom_slope_msgs/msg/BoomRoll"
CONTROLLER_STATUS_TYPE = "boom_slope_msgs/msg/ControllerStatus"
BAG_SUFFIXES = (".mcap", ".db3")
TIME_NAMES = ("t", "time", "time_s", "times", "stamp", "timestamp", "t_s", "seconds")
INPUT_NAMES = ("actuator_position", "position", "gamma", "input", "u", "x", "actuator", "pulley", "cylinder",
               "command")
OUTPUT_NAMES = ("boom_roll", "roll", "theta", "output", "y", "roll_to_ground", "angle")
COUNTER_NAMES = ("n", "i", "k", "index", "sample", "samples", "count", "counter", "seq", "frame")
CLOSED_MODES = (MODE_AUTO, MODE_MANUAL)  # ControllerStatus.mode: the loop closed


@dataclass(frozen=True)
class MeasuredSignals:
    """One record's input and output (each at its own times), optionally a reference (closed loop),
    how the output samples were made, their names and units, and where they came from."""

    t_u: np.ndarray
    u: np.ndarray
    t_y: np.ndarray
    y: np.ndarray
    input_name: str
    output_name: str
    input_unit: str | None
    output_unit: str | None
    source: str
    t_r: np.ndarray | None = None
    r: np.ndarray | None = None
    output_composition: SampleComposition | None = None
    notes: dict = field(default_factory=dict)  # what was done to the samples (dropped, pairing, time axis)

    def record(self, name: str | None = None):
        from boom_slope.identification.pipeline import Record

        return Record(self.t_u, self.u, self.t_y, self.y, self.t_r, self.r,
                      output_composition=self.output_composition, name=name or self.source)

    def window(self, start: float | None, end: float | None) -> MeasuredSignals:
        """The samples within start..end (s; None: open)."""
        def cut(t, x):
            if t is None:
                return t, x
            keep = np.ones(t.size, dtype=bool)
            if start is not None:
                keep &= t >= start
            if end is not None:
                keep &= t <= end
            return t[keep], x[keep]

        t_u, u = cut(self.t_u, self.u)
        t_y, y = cut(self.t_y, self.y)
        t_r, r = cut(self.t_r, self.r)
        comp = self.output_composition
        if comp is not None:
            keep = np.ones(self.t_y.size, dtype=bool)
            if start is not None:
                keep &= self.t_y >= start
            if end is not None:
                keep &= self.t_y <= end
            comp = comp.select(keep)
        return MeasuredSignals(t_u, u, t_y, y, self.input_name, self.output_name, self.input_unit, self.output_unit,
                               self.source, t_r, r, comp, dict(self.notes))


def is_bag(path: str | Path) -> bool:
    """A rosbag2 directory or its .mcap/.db3 file; any other file is a table."""
    path = Path(path)
    return path.is_dir() or path.suffix.lower() in BAG_SUFFIXES


# -- tables ------------------------------------------------------------------------------------------

_UNIT = re.compile(r"^\s*(.*?)\s*(?:\[([^\]]*)\]|\(([^)]*)\))\s*$")


def _split_header(cell: str) -> tuple[str, str | None]:
    m = _UNIT.match(cell)
    if m:
        return m.group(1), (m.group(2) if m.group(2) is not None else m.group(3)).strip() or None
    return cell.strip(), None


def _number(cell: str) -> float | None:
    try:
        return float(cell)
    except ValueError:
        return None


def _rows(path: Path) -> tuple[list[list[str]], list[int]]:
    """The non-empty, non-comment rows split on the file's delimiter, and each row's line number."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise IdentificationError(f"cannot read table '{path}': {exc}") from exc
    lines = []
    for number, line in enumerate(text.splitlines(), start=1):
        body = line.split("#", 1)[0].strip()
        if body:
            lines.append((number, body))
    if not lines:
        raise IdentificationError(f"table '{path}' has no rows (only comments or blank lines)")
    first = lines[0][1]
    if "\t" in first:
        split = lambda s: [c.strip() for c in s.split("\t")]  # noqa: E731
    elif "," in first:
        split = lambda s: [c.strip() for c in s.split(",")]  # noqa: E731
    elif ";" in first:
        split = lambda s: [c.strip() for c in s.split(";")]  # noqa: E731
    else:
        split = lambda s: s.split()  # noqa: E731
    return [split(body) for _, body in lines], [n for n, _ in lines]


def _is_counter(x: np.ndarray) -> bool:
    return x.size > 2 and bool(np.all(x == np.round(x))) and bool(np.all(np.diff(x) == 1))


def read_table(path: str | Path, *, input_column: str | None = None, output_column: str | None = None,
               time_column: str | None = None, header: bool | None = None) -> MeasuredSignals:
    """A table's time, input and output columns (module docstring). `*_column`: a header name (with or
    without its unit) or a 1-based column number; `header`: None (detect, and refuse a headerless
    file), True, or False (no header: columns named 1, 2, …)."""
    path = Path(path)
    rows, line_numbers = _rows(path)
    first_numeric = all(_number(c) is not None for c in rows[0])
    if header is None and first_numeric:
        raise IdentificationError(
            f"table '{path}' has no header row (its first row, line {line_numbers[0]}, is numbers): name the "
            "columns in a first row (e.g. 't, actuator_position [rad], boom_roll [rad]'), or read it without one "
            "(--no-header: columns 1, 2, 3 are time, input, output unless --time/--input/--output say otherwise)")
    if header is True and first_numeric:
        raise IdentificationError(f"table '{path}': the first row (line {line_numbers[0]}) is numbers, not a header")
    if header is False:
        names = [str(i + 1) for i in range(len(rows[0]))]
        units: list[str | None] = [None] * len(names)
        data_rows, data_lines = rows, line_numbers
    else:
        parsed = [_split_header(c) for c in rows[0]]
        names = [n for n, _ in parsed]
        units = [u for _, u in parsed]
        data_rows, data_lines = rows[1:], line_numbers[1:]
    if len(names) < 2:
        raise IdentificationError(f"table '{path}' has {len(names)} column(s); need time and at least one signal")
    if not data_rows:
        raise IdentificationError(f"table '{path}' has a header but no data rows")
    data = np.empty((len(data_rows), len(names)))
    for r, (row, line) in enumerate(zip(data_rows, data_lines)):
        if len(row) != len(names):
            raise IdentificationError(f"table '{path}' row {line}: {len(row)} cells, the header has {len(names)}")
        for j, cell in enumerate(row):
            value = _number(cell)
            if value is None:
                raise IdentificationError(f"table '{path}' row {line}, column '{names[j]}': {cell!r} is not a number")
            data[r, j] = value
    lowered = [n.lower() for n in names]

    def pick(given: str | None, candidates: tuple[str, ...], what: str, taken: list[int]) -> int:
        if given is not None:
            g = _split_header(given)[0].lower()
            if g in lowered:
                return lowered.index(g)
            if given.isdigit() and 1 <= int(given) <= len(names):
                return int(given) - 1
            raise IdentificationError(f"table '{path}' has no column '{given}' for the {what}; columns: "
                                      f"{', '.join(names)}")
        for c in candidates:
            if c in lowered and lowered.index(c) not in taken:
                return lowered.index(c)
        for j in range(len(names)):
            if j not in taken and lowered[j] not in COUNTER_NAMES and not _is_counter(data[:, j]):
                return j
        raise IdentificationError(f"table '{path}' has no column left for the {what} (columns: {', '.join(names)}; "
                                  "sample counters are skipped); name it")

    it = pick(time_column, TIME_NAMES, "time", []) if time_column or any(c in lowered for c in TIME_NAMES) else 0
    iu = pick(input_column, INPUT_NAMES, "input", [it])
    iy = pick(output_column, OUTPUT_NAMES, "output", [it, iu])
    if len({it, iu, iy}) < 3:
        raise IdentificationError(f"table '{path}': time, input and output must be three different columns, got "
                                  f"'{names[it]}', '{names[iu]}', '{names[iy]}'")
    t = data[:, it]
    if units[it] not in (None, "s"):
        scale = {"ms": 1e-3, "us": 1e-6, "µs": 1e-6, "ns": 1e-9, "min": 60.0}.get(units[it])
        if scale is None:
            raise IdentificationError(f"table '{path}': time column '{names[it]}' is in '{units[it]}'; give it in s")
        t = t * scale
    kind = "csv" if path.suffix.lower() == ".csv" else "table"
    notes = {"input": f"{kind} column '{names[iu]}'", "output": f"{kind} column '{names[iy]}'",
             "time": f"{kind} column '{names[it]}'", "input_samples": int(t.size), "output_samples": int(t.size)}
    return MeasuredSignals(t, data[:, iu], t.copy(), data[:, iy], names[iu], names[iy], units[iu], units[iy],
                           str(path), notes=notes)


# -- bags --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class BagSelection:
    """Which signals to take from a bag, and how."""

    input_topic: str = resolve(ACTUATOR_STATE)
    input_field: str = "position[0]"
    output_topic: str = resolve(ROLL_ESTIMATE)
    output_field: str = "roll_to_ground"
    reference: str | None = None  # "topic:field" of the loop's reference (closed loop)
    sim_truth: bool = False  # the simulator's ground truth (actuator_position, boom_roll)
    time: str = "auto"  # header | receive | auto
    start: float | None = None
    end: float | None = None
    keep_invalid: bool = False
    pairing_correction: bool = True
    preset: str | None = None  # for the sensors' positions (the pairing's weights)
    allow_closed_loop: bool = False  # take closed-loop data without a reference (biased: you were told)


def _last_of_equal_stamps(t):
    """Which samples to keep for strictly increasing time: of equal stamps the last (a node that
    republishes its latest estimate at a minimum rate repeats its stamp)."""
    t = np.asarray(t, dtype=float)
    return np.concatenate([np.diff(t) > 0, [True]]) if t.size else np.ones(0, dtype=bool)


def sensor_weights(preset: str | None) -> tuple[float, float, str]:
    """Weights of the left and right samples in a roll estimate: y_left / b and -y_right / b, from the
    preset's sensors section (b = y_left - y_right), else a symmetric pair."""
    if preset is None:
        return 0.5, 0.5, "sensors assumed symmetric (no preset)"
    from boom_slope.config import ConfigError, preset_path, shared_section

    try:
        sensors = shared_section(preset_path(preset), "sensors")
        y_left, y_right = float(sensors["left_y"]), float(sensors["right_y"])
    except (ConfigError, KeyError, TypeError, ValueError) as exc:
        raise IdentificationError(f"preset {preset}: cannot read sensors.left_y / right_y ({exc})") from exc
    if not y_left > y_right:
        raise IdentificationError(f"preset {preset}: sensors.left_y {y_left} must be left of right_y {y_right}")
    b = y_left - y_right
    return y_left / b, -y_right / b, f"sensors at y = {y_left:g}, {y_right:g} m ({preset})"


def read_bag(path: str | Path, selection: BagSelection = BagSelection()) -> MeasuredSignals:
    """The input, output (and reference) of a bag (module docstring)."""
    from boom_slope.analysis.bagio import BagError, list_topics, read_topics

    path = Path(path)
    sel = selection
    if sel.sim_truth:
        sim = resolve(SIM_STATE)
        in_topic, in_field, out_topic, out_field = sim, "actuator_position", sim, "boom_roll"
    else:
        in_topic, in_field = sel.input_topic, sel.input_field
        out_topic, out_field = sel.output_topic, sel.output_field
    requests: dict[str, list[str]] = {in_topic: [in_field]}
    requests.setdefault(out_topic, [])
    if out_field not in requests[out_topic]:
        requests[out_topic].append(out_field)
    ref_topic = ref_field = None
    if sel.reference is not None:
        if ":" not in sel.reference:
            raise IdentificationError(f"reference must be TOPIC:FIELD, got {sel.reference!r}")
        ref_topic, ref_field = sel.reference.rsplit(":", 1)
        requests.setdefault(ref_topic, [])
        if ref_field not in requests[ref_topic]:
            requests[ref_topic].append(ref_field)
    status_topic = resolve(CONTROLLER_STATUS)
    try:
        types = {name: info.msgtype for name, info in list_topics(path).items()}
        is_roll = types.get(out_topic) == BOOM_ROLL_TYPE
        drop_invalid = is_roll and not sel.keep_invalid
        pairs = is_roll and out_field == "roll_to_ground" and sel.pairing_correction
        if drop_invalid:
            requests[out_topic].append("valid")
        if pairs:
            requests[out_topic] += ["age_left", "age_right", "sources"]
        check_loop = types.get(status_topic) == CONTROLLER_STATUS_TYPE and not sel.sim_truth
        if check_loop:
            requests.setdefault(status_topic, [])
            requests[status_topic].append("mode")
        data = read_topics(path, requests, time=sel.time, start=sel.start, end=sel.end)
    except BagError as exc:
        raise IdentificationError(str(exc)) from exc
    notes: dict = {}
    if check_loop and data[status_topic].time.size:
        modes = np.asarray(data[status_topic]["mode"])
        closed = float(np.mean(np.isin(np.round(modes), CLOSED_MODES)))
        if closed > 0:
            notes["closed_loop_share"] = closed
            if sel.reference is None and not sel.allow_closed_loop:
                raise IdentificationError(
                    f"'{status_topic}' shows the slope controller in AUTO or MANUAL for {100 * closed:.0f} % of the "
                    "record: the loop is closed, the actuator follows the roll, and the input-output estimate is biased "
                    "towards the controller's inverse (−1/C), not the plant. Record with the controller off (mode OFF), "
                    "or name the loop's reference (an excitation added inside the loop, e.g. "
                    f"{status_topic}:setpoint in MANUAL) for the indirect estimate")
    su, sy = data[in_topic], data[out_topic]
    t_y, y = sy.time, sy[out_field]
    if is_roll and out_field in ("boom_roll", "field_slope") and np.isnan(y).all():
        raise IdentificationError(f"'{out_topic}:{out_field}' is NaN throughout: it is set only when a boom IMU is "
                                  "fused; use --output-field roll_to_ground")
    keep_y = np.ones(t_y.size, dtype=bool)
    dropped = 0
    if drop_invalid:
        keep_y = sy["valid"] > 0.5
        dropped = int((~keep_y).sum())
        if not keep_y.any():
            raise IdentificationError(f"every sample on '{out_topic}' is flagged invalid; nothing to identify")
    index_y = np.flatnonzero(keep_y)
    index_y = index_y[_last_of_equal_stamps(t_y[index_y])]
    keep_u = _last_of_equal_stamps(su.time)
    t_u, u = su.time[keep_u], su[in_field][keep_u]
    notes.update({"input": f"{in_topic}:{in_field}", "output": f"{out_topic}:{out_field}",
                  "time": su.time_source if su.time_source == sy.time_source else f"{su.time_source}/{sy.time_source}",
                  "input_samples": int(t_u.size), "output_samples": int(index_y.size)})
    repeated = (su.time.size - t_u.size, int(keep_y.sum()) - index_y.size)
    if any(repeated):
        notes["repeated_stamps_dropped"] = list(repeated)
    if drop_invalid:
        notes["invalid_dropped"] = dropped
    composition = None
    if pairs and np.any(np.asarray(sy["sources"])[index_y].astype(int) & BOOM_IMU_SOURCE):
        # the boom gyro gives the estimate's fast part at its stamp: no left/right ages to undo
        pairs = False
        notes["pairing"] = "none: the estimate fuses the boom gyro, whose sample is at the estimate's stamp"
    if pairs:
        w_left, w_right, how = sensor_weights(sel.preset)
        ages = np.column_stack([sy["age_left"][index_y], sy["age_right"][index_y]])
        if not np.all(np.isfinite(ages)):
            raise IdentificationError(f"'{out_topic}' has non-finite age_left/age_right on valid samples; take each "
                                      "estimate at its stamp (no pairing correction)")
        composition = SampleComposition(ages, np.array([w_left, w_right]), "left and right samples at their ages")
        notes["pairing"] = (f"each estimate the left and right samples at their ages (mean {1000 * ages[:, 0].mean():.0f} "
                            f"and {1000 * ages[:, 1].mean():.0f} ms), weights {w_left:.3g}/{w_right:.3g}: {how}")
    t_r = r = None
    if ref_topic is not None:
        sr = data[ref_topic]
        keep_r = _last_of_equal_stamps(sr.time)
        t_r, r = sr.time[keep_r], sr[ref_field][keep_r]
        notes["reference"] = f"{ref_topic}:{ref_field}"
    return MeasuredSignals(t_u, u, t_y[index_y], y[index_y], "actuator_position", "boom_roll", None, "rad", str(path),
                           t_r, r, composition, notes)


def read_signals(path: str | Path, *, selection: BagSelection = BagSelection(), input_column: str | None = None,
                 output_column: str | None = None, time_column: str | None = None,
                 header: bool | None = None) -> MeasuredSignals:
    """A bag (`read_bag`) or a table (`read_table`, then windowed by the selection's start/end)."""
    path = Path(path)
    if not path.exists():
        raise IdentificationError(f"input '{path}' does not exist")
    if is_bag(path):
        return read_bag(path, selection)
    sig = read_table(path, input_column=input_column, output_column=output_column, time_column=time_column,
                     header=header)
    if selection.start is not None or selection.end is not None:
        sig = sig.window(selection.start, selection.end)
    return sig


def finite_delay(value: float, name: str) -> float:
    if not (math.isfinite(value) and -1.0 <= value <= 10.0):
        raise IdentificationError(f"{name} must be a delay within -1..10 s, got {value!r}")
    return float(value)
