"""One run out of a bag: every boom_slope topic the analysis uses, read in one pass into numpy
arrays on one time axis.

    run = load_run("runs/demo/bag")           # RunData
    run.series("estimate").time, run.series("estimate")["roll_to_ground"]

Bags come from `boom-slope record` or `ros2 bag record`, MCAP or sqlite3; a bag whose recorder was
killed (an MCAP file without footer) is read up to its last flush (`bag_recovery`), with a note.
Topics are found by role (`ROLES`: relative names under the namespace, default /boom, and the
message type each must have); a role whose topic is absent is simply missing, a topic of another
type is left out with a note.

Time: each topic's time axis is its messages' header stamps (ParameterEvent: its `stamp`), sorted.
All stamps are expected on one clock (simulated time, or the machine's): the reference is the first
of sim/state, roll/estimate, the ranges, ... present. A topic whose stamps are never set, or set on
another clock (its receive-minus-stamp offset differs from the reference's by more than
`CLOCK_TOLERANCE`), is placed on the reference clock by its receive time, with a note. The offset
is the low percentile `OFFSET_PERCENTILE` of receive − stamp, not the median: a recorder that falls
behind adds its backlog to the median (seconds, on a busy machine) but rarely to its quickest
receptions, while another clock shifts every message alike. Times are
kept as they are when they look like simulated time (the reference starts before `SIM_TIME_LIMIT`),
else counted from the reference's first sample (`origin`).
"""
from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from boom_slope.analysis.bagio import BagError
from boom_slope.topics import (
    ACTUATOR_COMMAND,
    ACTUATOR_STATE,
    CONTROLLER_STATUS,
    DEFAULT_NAMESPACE,
    DIAGNOSTICS,
    ROLL_ESTIMATE,
    SIM_STATE,
    range_topic,
)

PARAMETER_EVENTS = "/parameter_events"
CLOCK_TOLERANCE = 1.0  # s: receive-minus-stamp offsets further apart than this are different clocks
SIM_TIME_LIMIT = 86400.0  # s: stamps below a day are simulated (or boot) time, kept as they are

# role -> (topic relative to the namespace, or absolute; message type)
ROLES: dict[str, tuple[str, str]] = {
    "sim_state": (SIM_STATE, "boom_slope_msgs/msg/SuspensionState"),
    "estimate": (ROLL_ESTIMATE, "boom_slope_msgs/msg/BoomRoll"),
    "range_left": (range_topic("left"), "sensor_msgs/msg/Range"),
    "range_right": (range_topic("right"), "sensor_msgs/msg/Range"),
    "command": (ACTUATOR_COMMAND, "boom_slope_msgs/msg/ActuatorCommand"),
    "actuator_state": (ACTUATOR_STATE, "sensor_msgs/msg/JointState"),
    "status": (CONTROLLER_STATUS, "boom_slope_msgs/msg/ControllerStatus"),
    "diagnostics": (DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray"),
    "parameter_events": (PARAMETER_EVENTS, "rcl_interfaces/msg/ParameterEvent"),
}
REFERENCE_ORDER = ("sim_state", "estimate", "range_left", "range_right", "status", "actuator_state", "command")

SIM_FIELDS = ("distance", "speed", "field_slope", "frame_roll", "frame_roll_rate", "boom_roll", "boom_roll_rate",
              "roll_to_field", "roll_to_ground", "actuator_position", "actuator_velocity", "actuator_power",
              "height_left", "height_right", "tip_height_left", "tip_height_right")
ESTIMATE_FIELDS = ("valid", "status", "roll_to_ground", "roll_to_ground_rate", "height_left", "height_right",
                   "height_mean", "imu_fused", "boom_roll", "field_slope", "age_left", "age_right")
RANGE_FIELDS = ("range", "min_range", "max_range")
COMMAND_FIELDS = ("mode", "position", "velocity", "max_velocity")
STATUS_FIELDS = ("mode", "requested_mode", "setpoint", "roll_to_ground", "error", "command_position",
                 "command_velocity", "actuator_position", "saturated_position", "saturated_velocity", "sensitivity",
                 "loop_period", "estimate_age")


OFFSET_PERCENTILE = 1.0  # %: receive − stamp of a topic's quickest receptions, its clock's offset


def _clock_offset(stamp: np.ndarray, recv: np.ndarray) -> float:
    """The offset of a topic's stamps from the recorder's clock, robust to the recorder's backlog."""
    return float(np.percentile(recv - stamp, OFFSET_PERCENTILE))


def _stamp(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def _first(values, default=math.nan) -> float:
    return float(values[0]) if len(values) else default


def _row_sim(m):
    return [getattr(m, f) for f in SIM_FIELDS], (m.scenario,)


def _row_estimate(m):
    # which height sensors entered the ground fit, as 'left=1 centre=0 right=1' (the arrays' lengths
    # follow the machine's sensors)
    used = " ".join(f"{sid}={int(bool(u))}" for sid, u in zip(m.sensor_ids, m.sensor_used))
    return [getattr(m, f) for f in ESTIMATE_FIELDS], (used,)


def _row_range(m):
    return [m.range, m.min_range, m.max_range], ()


def _row_command(m):
    return [m.mode, m.position, m.velocity, m.max_velocity], ()


def _row_joint(m):
    return [_first(m.position), _first(m.velocity)], (m.name[0] if len(m.name) else "",)


def _row_status(m):
    return [getattr(m, f) for f in STATUS_FIELDS], (m.reason, m.design)


EXTRACT = {
    "sim_state": (SIM_FIELDS, ("scenario",), _row_sim),
    "estimate": (ESTIMATE_FIELDS, ("sensor_used",), _row_estimate),
    "range_left": (RANGE_FIELDS, (), _row_range),
    "range_right": (RANGE_FIELDS, (), _row_range),
    "command": (COMMAND_FIELDS, (), _row_command),
    "actuator_state": (("position", "velocity"), ("joint",), _row_joint),
    "status": (STATUS_FIELDS, ("reason", "design"), _row_status),
}


@dataclass
class Series:
    """One topic: `time` (s, on the run's axis), `stamp` and `receive` (s, as in the bag), numeric
    `columns` and string `labels`, all sorted by time."""

    role: str
    topic: str
    msgtype: str
    time: np.ndarray
    stamp: np.ndarray
    receive: np.ndarray
    columns: dict[str, np.ndarray]
    labels: dict[str, list[str]] = field(default_factory=dict)
    placed_by_receive: bool = False

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.columns[name]
        except KeyError:
            raise BagError(f"topic '{self.topic}': no column '{name}'; have {', '.join(self.columns)}") from None

    def __len__(self) -> int:
        return int(self.time.size)


@dataclass(frozen=True)
class ParameterChange:
    time: float
    node: str
    name: str
    value: object
    kind: str  # 'declared', 'changed' or 'deleted'


@dataclass(frozen=True)
class DiagnosticSample:
    time: float
    name: str
    level: int
    message: str
    values: dict


@dataclass
class RunData:
    bag: Path
    storage: str
    topics: dict[str, tuple[str, int]]  # every topic in the bag: name -> (type, count)
    namespace: str
    series_by_role: dict[str, Series]
    parameters: list[ParameterChange]
    diagnostics: list[DiagnosticSample]
    notes: list[str]
    missing: dict[str, str]  # role -> its topic, for roles absent from the bag
    origin: float  # stamp (s) of t = 0
    time_base: str
    recovered: str | None = None

    def has(self, role: str) -> bool:
        return role in self.series_by_role and len(self.series_by_role[role]) > 0

    def series(self, role: str) -> Series:
        if not self.has(role):
            raise BagError(f"bag '{self.bag}' has no {role_topic(role, self.namespace)} messages")
        return self.series_by_role[role]

    @property
    def span(self) -> tuple[float, float]:
        """(first, last) time of any sample on the run's axis."""
        times = [s.time for s in self.series_by_role.values() if len(s)]
        if not times:
            return (0.0, 0.0)
        return (min(float(t[0]) for t in times), max(float(t[-1]) for t in times))


def role_topic(role: str, namespace: str = DEFAULT_NAMESPACE) -> str:
    rel = ROLES[role][0]
    return rel if rel.startswith("/") else f"{namespace.rstrip('/')}/{rel}"


def _storage_files(directory: Path) -> list[Path]:
    return sorted([*directory.glob("*.mcap"), *directory.glob("*.db3")])


def open_bag(path: str | Path, scratch: str | Path):
    """(rosbags AnyReader, bag directory, storage, note) for a rosbag2 directory, one of its storage
    files, or an MCAP file on its own; an unfinished MCAP file is finished into `scratch` first."""
    from rosbags.highlevel import AnyReader

    from boom_slope.analysis.bag_recovery import readable_path
    from boom_slope.msgdefs import typestore

    p = Path(path)
    if not p.exists():
        raise BagError(f"bag '{p}' does not exist")
    directory = p if p.is_dir() else p.parent
    files = _storage_files(directory) if p.is_dir() else [p]
    if not files or any(f.suffix not in (".mcap", ".db3") for f in files):
        raise BagError(f"'{p}' is not a rosbag2 bag (no .mcap or .db3 file in it)")
    storage = "mcap" if files[0].suffix == ".mcap" else "sqlite3"
    has_metadata = (directory / "metadata.yaml").is_file()
    note = None
    target: Path = directory
    if storage == "mcap" and len(files) == 1:
        try:
            real, note = readable_path(files[0], scratch)
        except (OSError, ValueError) as exc:
            raise BagError(f"cannot read bag '{p}': {exc}") from exc
        if note is not None or not has_metadata:
            target = real
            if note is None:
                note = f"{directory} has no metadata.yaml: read {files[0].name} on its own"
    elif not has_metadata:
        raise BagError(f"'{directory}' is not a rosbag2 directory (no metadata.yaml in it)")
    try:
        reader = AnyReader([target], default_typestore=typestore())
        reader.open()
    except Exception as exc:  # rosbags raises its own error types for corrupt bags
        raise BagError(f"cannot read bag '{p}': {exc}") from exc
    return reader, directory, storage, note


def deserialize_lenient(store, raw, msgtype: str):
    """rosbags' CDR deserialization, accepting trailing bytes after a complete message: rclpy's
    typesupport sends some messages (rcl_interfaces/ParameterEvent, for one) in a buffer a few
    bytes longer than the message, which rosbags' size check refuses although every field reads."""
    from rosbags.serde import SerdeError

    try:
        return store.deserialize_cdr(raw, msgtype)
    except SerdeError as exc:
        if "size mismatch" not in str(exc):
            raise
        data = memoryview(raw)
        msgdef = store.get_msgdef(msgtype)
        func = msgdef.deserialize_cdr_le if data[1] else msgdef.deserialize_cdr_be
        message, pos = func(data[4:], 0, msgdef.cls, store)
        if pos > len(data) - 4:
            raise
        return message


def _parameter_value(v):
    kinds = {1: "bool_value", 2: "integer_value", 3: "double_value", 4: "string_value",
             5: "byte_array_value", 6: "bool_array_value", 7: "integer_array_value", 8: "double_array_value",
             9: "string_array_value"}
    slot = kinds.get(int(v.type))
    if slot is None:
        return None
    value = getattr(v, slot)
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.bool_, np.integer, np.floating)):
        return value.item()
    return list(value) if isinstance(value, (list, tuple)) else value


def _values_dict(items) -> dict:
    return {kv.key: kv.value for kv in items}


def load_run(path: str | Path, namespace: str = DEFAULT_NAMESPACE) -> RunData:
    """Read the run in `path` (see the module docstring). A missing or unreadable bag, or one
    holding none of the topics the analysis uses, is a BagError naming it and what it has."""
    with tempfile.TemporaryDirectory(prefix="boom_slope_analyze_") as scratch:
        reader, directory, storage, recovered = open_bag(path, scratch)
        try:
            return _read(reader, Path(path), directory, storage, recovered, namespace)
        finally:
            reader.close()


def _read(reader, path: Path, directory: Path, storage: str, recovered: str | None, namespace: str) -> RunData:
    from boom_slope.msgdefs import typestore

    topics = {name: (info.msgtype or "", int(info.msgcount)) for name, info in reader.topics.items()}
    notes: list[str] = []
    if recovered:
        notes.append(recovered)
    wanted: dict[str, str] = {}  # topic -> role
    missing: dict[str, str] = {}
    for role, (_, msgtype) in ROLES.items():
        topic = role_topic(role, namespace)
        if topic not in topics:
            missing[role] = topic
        elif topics[topic][0] != msgtype:
            notes.append(f"{topic} has type {topics[topic][0]}, not {msgtype}: left out")
            missing[role] = topic
        else:
            wanted[topic] = role
    # an inner height sensor's ranges (the preset's sensors.inner: ultrasonic/<id>/range) under a role
    # of its own, range_<id>, read as the outer pair's
    extract = dict(EXTRACT)
    inner_topics: dict[str, str] = {}  # role -> topic
    prefix, suffix = f"{namespace.rstrip('/')}/ultrasonic/", "/range"
    for name, (msgtype, _) in topics.items():
        sensor_id = name[len(prefix):-len(suffix)] if name.startswith(prefix) and name.endswith(suffix) else ""
        role = f"range_{sensor_id}"
        if sensor_id and "/" not in sensor_id and role not in ROLES and msgtype == ROLES["range_left"][1]:
            wanted[name], inner_topics[role], extract[role] = role, name, EXTRACT["range_left"]

    def topic_of(role: str) -> str:
        return inner_topics.get(role) or role_topic(role, namespace)

    if not any(role in EXTRACT for role in wanted.values()):
        have = ", ".join(f"{n} ({t}, {c} msgs)" for n, (t, c) in topics.items()) or "(no topics)"
        hint = ""
        others = sorted({name[: -len(rel) - 1] or "/" for name in topics for role, (rel, _) in ROLES.items()
                         if role in EXTRACT and name.endswith("/" + rel) and name != role_topic(role, namespace)})
        if others:
            hint = f" (the graph's topics are there under {', '.join(others)}: give that namespace)"
        raise BagError(f"bag '{path}' has none of the topics boom-slope analyze reads "
                       f"({', '.join(role_topic(r, namespace) for r in EXTRACT)}){hint}; it has: {have}")
    connections = [c for c in reader.connections if c.topic in wanted]
    fallback = typestore()
    rows: dict[str, list] = {role: [] for role in wanted.values() if role in extract}
    # (stamp, receive time, the deserialized message: rosbags' dataclass of its type, untyped here)
    params_raw: list[tuple[float, float, Any]] = []
    diags_raw: list[tuple[float, float, Any]] = []
    undecodable: dict[str, int] = {}
    for conn, log_ns, raw in reader.messages(connections=connections):
        role = wanted[conn.topic]
        try:
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception:  # the bag's definitions lack the type, or rclpy padded it: ours read it
                msg = deserialize_lenient(fallback, raw, conn.msgtype)
        except Exception:
            undecodable[conn.topic] = undecodable.get(conn.topic, 0) + 1
            continue
        recv = log_ns * 1e-9
        if role == "parameter_events":
            params_raw.append((_stamp(msg.stamp), recv, msg))
        elif role == "diagnostics":
            diags_raw.append((_stamp(msg.header.stamp), recv, msg))
        else:
            values, labels = extract[role][2](msg)
            rows[role].append((_stamp(msg.header.stamp), recv, values, labels))
    for topic, count in undecodable.items():
        notes.append(f"{topic}: {count} message(s) could not be decoded and were left out")

    series: dict[str, Series] = {}
    for role, items in rows.items():
        if not items:
            continue
        names, label_names, _ = extract[role]
        stamp = np.array([r[0] for r in items], dtype=float)
        recv = np.array([r[1] for r in items], dtype=float)
        values = np.array([r[2] for r in items], dtype=float).reshape(len(items), len(names))
        labels = {n: [r[3][i] for r in items] for i, n in enumerate(label_names)}
        msgtype = ROLES[role][1] if role in ROLES else ROLES["range_left"][1]
        series[role] = Series(role, topic_of(role), msgtype, stamp.copy(), stamp, recv,
                              {n: values[:, i] for i, n in enumerate(names)}, labels)
    for role in ("parameter_events", "diagnostics"):
        if role in wanted and not (params_raw if role == "parameter_events" else diags_raw):
            missing.setdefault(role, role_topic(role, namespace))
    for role in list(wanted.values()):
        if role in extract and role not in series:
            notes.append(f"{topic_of(role)} is in the bag but holds no messages")
            missing.setdefault(role, topic_of(role))

    # one clock: the reference topic's; topics on another (or none) are placed by receive time
    ref_role = next((r for r in REFERENCE_ORDER if r in series), None)
    ref_offset = 0.0
    if ref_role is not None:
        ref = series[ref_role]
        if np.all(ref.stamp == 0):
            ref.time = ref.receive.copy()
            ref.placed_by_receive = True
            notes.append(f"{ref.topic}: header stamps never set; its receive times are used")
        else:
            ref_offset = _clock_offset(ref.stamp, ref.receive)

    def place(stamp: np.ndarray, recv: np.ndarray, topic: str) -> tuple[np.ndarray, bool]:
        if np.all(stamp == 0):
            notes.append(f"{topic}: stamps never set; placed by its receive times")
            return recv - ref_offset, True
        offset = _clock_offset(stamp, recv)
        if abs(offset - ref_offset) > CLOCK_TOLERANCE:
            notes.append(f"{topic} is stamped on another clock than {series[ref_role].topic} (receive − stamp "
                         f"{offset:.6g} s against {ref_offset:.6g} s): placed by its receive times")
            return recv - ref_offset, True
        return stamp.copy(), False

    for role, s in series.items():
        if role != ref_role:
            s.time, s.placed_by_receive = place(s.stamp, s.receive, s.topic)
        order = np.argsort(s.time, kind="stable")
        if np.any(order != np.arange(order.size)):
            s.time, s.stamp, s.receive = s.time[order], s.stamp[order], s.receive[order]
            s.columns = {k: v[order] for k, v in s.columns.items()}
            s.labels = {k: [v[i] for i in order] for k, v in s.labels.items()}

    start = float(series[ref_role].time[0]) if ref_role else 0.0
    origin = 0.0 if start < SIM_TIME_LIMIT else start
    if ref_role is None:
        time_base = "receive time"
    elif origin == 0.0:
        time_base = f"the stamps' own time ({series[ref_role].topic}; simulated time when it starts near 0)"
    else:
        time_base = f"seconds since the first sample of {series[ref_role].topic} (stamp {origin:.3f} s)"
    for s in series.values():
        s.time = s.time - origin

    parameters: list[ParameterChange] = []
    if params_raw:
        stamps = np.array([p[0] for p in params_raw])
        recvs = np.array([p[1] for p in params_raw])
        times, _ = place(stamps, recvs, PARAMETER_EVENTS) if ref_role else (recvs, True)
        for t, (_, _, msg) in sorted(zip(times - origin, params_raw), key=lambda x: x[0]):
            for kind, items in (("declared", msg.new_parameters), ("changed", msg.changed_parameters),
                                ("deleted", msg.deleted_parameters)):
                for p in items:
                    parameters.append(ParameterChange(float(t), msg.node, p.name, _parameter_value(p.value), kind))
    diagnostics: list[DiagnosticSample] = []
    if diags_raw:
        stamps = np.array([d[0] for d in diags_raw])
        recvs = np.array([d[1] for d in diags_raw])
        times, _ = place(stamps, recvs, role_topic("diagnostics", namespace)) if ref_role else (recvs, True)
        for t, (_, _, msg) in sorted(zip(times - origin, diags_raw), key=lambda x: x[0]):
            for st in msg.status:
                level = st.level if isinstance(st.level, int) else int.from_bytes(bytes(st.level), "little")
                diagnostics.append(DiagnosticSample(float(t), st.name, int(level), st.message,
                                                    _values_dict(st.values)))
    return RunData(bag=path, storage=storage, topics=topics, namespace=namespace, series_by_role=series,
                   parameters=parameters, diagnostics=diagnostics, notes=notes, missing=missing, origin=origin,
                   time_base=time_base, recovered=recovered)
