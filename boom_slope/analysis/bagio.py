"""Named topics and fields out of a rosbag2 (MCAP or sqlite3) as numpy arrays.

    from boom_slope.analysis.bagio import read_topics
    data = read_topics("runs/x/bag", {"/boom/actuator/state": ["position[0]"],
                                      "/boom/roll/estimate": ["roll_to_ground", "valid"]})
    t, gamma = data["/boom/actuator/state"].time, data["/boom/actuator/state"]["position[0]"]

A field is a path into the message: `a.b.c`, with `[i]` to index an array (`position[0]`); a
`builtin_interfaces/Time` or `Duration` becomes float seconds. Each topic's time axis is the
messages' `header.stamp` when they have one (`time="header"`, or `"auto"`, the default, unless the
stamps are all zero, i.e. never set), else the bag's receive time (`time="receive"`), in seconds; samples are sorted by
it. Bags are read with rosbags' AnyReader; message types the bag does not carry definitions for come
from `boom_slope.msgdefs.typestore()` (ROS 2 Jazzy plus boom_slope_msgs). A missing bag, topic,
field or array element is a `BagError` naming it and listing what there is instead.
"""
from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

TIME_SOURCES = ("auto", "header", "receive")
_TOKEN = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[-?\d+\])*)$")


class BagError(ValueError):
    """A bag, topic or field is missing or unreadable; the message names it and what exists."""


@dataclass(frozen=True)
class TopicInfo:
    name: str
    msgtype: str | None
    count: int


@dataclass(frozen=True)
class Series:
    """One topic's samples: `time` (s) and one float array per requested field."""

    topic: str
    msgtype: str
    time: np.ndarray
    columns: dict[str, np.ndarray]
    time_source: str  # 'header' or 'receive'
    receive_time: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.columns[name]
        except KeyError:
            raise BagError(f"topic '{self.topic}': field '{name}' was not read; read: "
                           f"{', '.join(self.columns)}") from None

    def __len__(self) -> int:
        return int(self.time.size)


def bag_directory(path: str | Path) -> Path:
    """The rosbag2 directory for `path`: the directory itself, or the one holding a `.mcap`/`.db3`."""
    p = Path(path)
    if p.is_file() and p.suffix in (".mcap", ".db3") and (p.parent / "metadata.yaml").is_file():
        return p.parent
    if not p.exists():
        raise BagError(f"bag '{p}' does not exist")
    if not (p.is_dir() and (p / "metadata.yaml").is_file()):
        raise BagError(f"'{p}' is not a rosbag2 directory (no metadata.yaml in it)")
    return p


def _open(path: str | Path):
    from rosbags.highlevel import AnyReader

    from boom_slope.msgdefs import typestore

    directory = bag_directory(path)
    try:
        reader = AnyReader([directory], default_typestore=typestore())
        reader.open()
    except Exception as exc:  # rosbags raises its own error types for corrupt bags
        raise BagError(f"cannot read bag '{directory}': {exc}") from exc
    return reader, directory


def list_topics(path: str | Path) -> dict[str, TopicInfo]:
    """Topic name -> TopicInfo(name, msgtype, message count) of a bag."""
    reader, _ = _open(path)
    try:
        return {name: TopicInfo(name, info.msgtype, int(info.msgcount)) for name, info in reader.topics.items()}
    finally:
        reader.close()


def _describe(topics: Mapping[str, TopicInfo]) -> str:
    if not topics:
        return "(no topics)"
    return ", ".join(f"{t.name} ({t.msgtype}, {t.count} msgs)" for t in topics.values())


def _parse(path: str) -> list[tuple[str, list[int]]]:
    parts = []
    for token in path.split("."):
        m = _TOKEN.match(token)
        if not m:
            raise BagError(f"field path '{path}' is malformed at '{token}' (use a.b[0].c)")
        parts.append((m.group(1), [int(i) for i in re.findall(r"-?\d+", m.group(2))]))
    return parts


def _to_float(value, topic: str, path: str) -> float:
    if hasattr(value, "sec") and hasattr(value, "nanosec"):  # Time, Duration
        return value.sec + 1e-9 * value.nanosec
    if isinstance(value, (bool, np.bool_)):
        return float(value)
    try:
        return float(value)
    except (TypeError, ValueError):
        raise BagError(f"topic '{topic}': field '{path}' is not a number ({type(value).__name__})") from None


def _fields_of(msg) -> list[str]:
    return [name for name in getattr(msg, "__dataclass_fields__", {}) if not name.startswith("_")]


def _extract(msg, parts, topic: str, path: str, index: int, stamp: float) -> float:
    value = msg
    for name, indices in parts:
        if not hasattr(value, name) or name not in _fields_of(value):
            have = ", ".join(_fields_of(value)) or "(none)"
            raise BagError(f"topic '{topic}': message has no field '{name}' (in '{path}'); it has: {have}")
        value = getattr(value, name)
        for i in indices:
            try:
                value = value[i]
            except (IndexError, TypeError):
                size = len(value) if hasattr(value, "__len__") else "no"
                raise BagError(f"topic '{topic}': '{path}' index {i} out of range in message {index} "
                               f"(received at t = {stamp:.6g} s; the array has {size} elements)") from None
    return _to_float(value, topic, path)


def read_topics(path: str | Path, requests: Mapping[str, Sequence[str]], *, time: str = "auto",
                start: float | None = None, end: float | None = None) -> dict[str, Series]:
    """Read `requests` (topic -> field paths) from the bag at `path` in one pass; `start`, `end`:
    keep samples whose time (s) lies within. Returns topic -> Series."""
    if time not in TIME_SOURCES:
        raise BagError(f"time must be one of {', '.join(TIME_SOURCES)}, got {time!r}")
    if not requests:
        raise BagError("no topics requested")
    parsed = {topic: [(f, _parse(f)) for f in fields] for topic, fields in requests.items()}
    reader, directory = _open(path)
    try:
        topics = {name: TopicInfo(name, info.msgtype, int(info.msgcount)) for name, info in reader.topics.items()}
        missing = [t for t in requests if t not in topics]
        if missing:
            raise BagError(f"bag '{directory}' has no topic {', '.join(repr(m) for m in missing)}; it has: "
                           f"{_describe(topics)}")
        empty = [t for t in requests if topics[t].count == 0]
        if empty:
            raise BagError(f"bag '{directory}': topic {', '.join(repr(e) for e in empty)} has no messages")
        connections = [c for c in reader.connections if c.topic in requests]
        from boom_slope.msgdefs import typestore

        fallback = typestore()
        rows: dict[str, list] = {t: [] for t in requests}
        for conn, log_ns, raw in reader.messages(connections=connections):
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception:  # the bag's own definitions lack the type: ours know it
                msg = fallback.deserialize_cdr(raw, conn.msgtype)
            recv = log_ns * 1e-9
            header = getattr(msg, "header", None)
            stamp = (header.stamp.sec + 1e-9 * header.stamp.nanosec) if header is not None else None
            k = len(rows[conn.topic])
            values = [_extract(msg, parts, conn.topic, f, k, recv) for f, parts in parsed[conn.topic]]
            rows[conn.topic].append((stamp, recv, values))
    finally:
        reader.close()
    out = {}
    for topic, items in rows.items():
        stamps = [s for s, _, _ in items]
        recv = np.array([r for _, r, _ in items], dtype=float)
        has_header = all(s is not None for s in stamps)
        if time == "header" and not has_header:
            raise BagError(f"topic '{topic}' ({topics[topic].msgtype}) has no header stamp; use time='receive'")
        # 'auto': stamps all zero were never set (simulated time may well start at 0, so one zero is fine)
        use_header = has_header and (time == "header" or (time == "auto" and any(s != 0 for s in stamps)))
        t = np.array(stamps, dtype=float) if use_header else recv
        table = np.array([v for _, _, v in items], dtype=float).reshape(len(items), -1)
        order = np.argsort(t, kind="stable")
        t, recv, table = t[order], recv[order], table[order]
        keep = np.ones(t.size, dtype=bool)
        if start is not None:
            keep &= t >= start
        if end is not None:
            keep &= t <= end
        if not keep.any():
            raise BagError(f"topic '{topic}' has no samples between {start} and {end} s "
                           f"(it spans {t[0]:.6g}..{t[-1]:.6g} s)")
        columns = {f: table[keep, i] for i, (f, _) in enumerate(parsed[topic])}
        out[topic] = Series(topic, topics[topic].msgtype or "", t[keep], columns,
                            "header" if use_header else "receive", recv[keep])
    return out


def read_fields(path: str | Path, topic: str, fields: Sequence[str], **kwargs) -> Series:
    """One topic's fields (see `read_topics`)."""
    return read_topics(path, {topic: list(fields)}, **kwargs)[topic]
