"""A rosbag2 writer (rosbags) that stays readable after a crash and keeps up on a busy machine.

rosbags' Writer keeps the MCAP chunk in memory and writes metadata.yaml only on close, and its
SQLite storage commits only on close; a recorder killed with SIGKILL would leave nothing readable.

* `BagWriter` is the storage: `flush()` closes the pending MCAP chunk (or commits the SQLite
  transaction) and fsyncs, so a bag cut off at any moment reads up to its last flush
  (`boom_slope.analysis.bag_recovery` finishes an MCAP file that never got its footer and rebuilds
  metadata.yaml from the file). `write_metadata()` rewrites metadata.yaml atomically at a cost that
  does not grow with the QoS text: each topic's block is rendered once, only counts change.
* `BackgroundWriter` owns a `BagWriter` on its own thread: the subscriber's callback only queues
  (topic, receive time, bytes), the thread writes, flushes every `flush_period` and rewrites
  metadata.yaml every `metadata_period` and when a topic was added (not per flush: it is only a
  summary, rebuilt on recovery).

What is written is what Jazzy's rosbag2 writes: MCAP channels carry `offered_qos_profiles` and
`topic_type_hash`, a chunk without messages is indexed 0..0, `ros_distro` says jazzy.
"""
from __future__ import annotations

import os
import queue
import threading
import time
from io import StringIO
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

from rosbags.interfaces import Connection, ConnectionExtRosbag2, Qos
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.metadata import dump_qos_v9
from ruamel.yaml import YAML

if TYPE_CHECKING:  # rosbags declares it for type checkers only
    from rosbags.rosbag2.metadata import QosDict

STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
ROS_DISTRO = "jazzy"
BAG_VERSION: Final = 9


def _yaml_text(data) -> str:
    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    text = StringIO()
    yaml.dump(data, text)
    return text.getvalue()


def _indent(text: str, spaces: int) -> str:
    pad = " " * spaces
    return "".join(pad + line if line.strip() else line for line in text.splitlines(keepends=True))


def topic_block(name: str, msgtype: str, offered_qos: str | list[QosDict], type_hash: str) -> dict:
    """One entry of topics_with_message_count, without its count. `offered_qos`: rosbags' QoS dicts
    (a bag written here) or the storage's own YAML text of them (a bag recovered from its file)."""
    return {"name": name, "type": msgtype, "serialization_format": "cdr",
            "offered_qos_profiles": offered_qos, "type_description_hash": type_hash}


def metadata_info(storage: str, file_name: str, topics: list[tuple[dict, int]], start_ns: int,
                  duration_ns: int) -> dict:
    """rosbag2_bagfile_information (version 9) for one storage file; `topics` are (topic_block, count)."""
    count = sum(n for _, n in topics)
    start = start_ns if count else 0
    duration = duration_ns if count else 0
    return {
        "version": BAG_VERSION,
        "storage_identifier": storage,
        "relative_file_paths": [file_name],
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": [{"topic_metadata": block, "message_count": n} for block, n in topics],
        "compression_format": "",
        "compression_mode": "",
        "files": [{"path": file_name, "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": duration}, "message_count": count}],
        "custom_data": None,
        "ros_distro": ROS_DISTRO,
    }


def write_metadata_file(bag_dir: Path, info: dict) -> None:
    """metadata.yaml, replaced atomically."""
    tmp = bag_dir / "metadata.yaml.tmp"
    tmp.write_text(_yaml_text({"rosbag2_bagfile_information": info}))
    tmp.replace(bag_dir / "metadata.yaml")


def _mcap_string(value: str) -> bytes:
    raw = value.encode()
    return len(raw).to_bytes(4, "little") + raw


def _offered_qos(conn: Connection) -> list[Qos]:
    """A rosbag2 connection's offered QoS profiles (a rosbag2 Writer makes only rosbag2 connections)."""
    assert isinstance(conn.ext, ConnectionExtRosbag2), conn.ext
    return conn.ext.offered_qos_profiles


class BagWriter:
    def __init__(self, path: str | Path, typestore, storage: str = "mcap"):
        if storage not in STORAGES:
            raise ValueError(f"unknown storage '{storage}'; choose one of {', '.join(STORAGES)}")
        self.path = Path(path)
        self.storage = storage
        self._typestore = typestore
        self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=STORAGES[storage])
        self._writer.open()
        if storage == "mcap":
            self._jazzy_channels(self._storage())
        else:
            self._storage().cursor.execute("UPDATE schema SET ros_distro = ?", (ROS_DISTRO,))
        self._connections: dict[str, Connection] = {}
        self._rendered: dict[int, str] = {}  # connection id -> its topic_metadata YAML, rendered once
        self._closed = False

    def _storage(self) -> Any:
        """rosbags' concrete storage writer (MCAP or SQLite3). What this writer does beyond rosbags'
        Writer (Jazzy's channel metadata, periodic chunks, fsync) uses its internals (chunk, bio,
        cursor, conn), which rosbags' StorageWriter protocol does not declare."""
        return self._writer.storage

    @staticmethod
    def _jazzy_channels(storage) -> None:
        """Channels as Jazzy's MCAP writer has them: offered_qos_profiles and topic_type_hash."""
        from rosbags.rosbag2.storage_mcap import Channel, write_channel

        def add_connection(connection, offered_qos_profiles: str) -> None:
            entries = (("offered_qos_profiles", offered_qos_profiles), ("topic_type_hash", connection.digest))
            body = b"".join(_mcap_string(k) + _mcap_string(v) for k, v in entries)
            channel = Channel(connection.id, connection.msgtype, connection.topic,
                              connection.ext.serialization_format, body)
            storage.channels.append(channel)
            storage.channel_stats[connection.id] = 0
            write_channel(storage.chunk.bio, channel, storage.schemas)

        storage.add_connection = add_connection

    @property
    def topics(self) -> dict[str, str]:
        return {topic: conn.msgtype for topic, conn in self._connections.items()}

    def counts(self) -> dict[str, int]:
        return {topic: self._writer.counts[conn.id] for topic, conn in self._connections.items()}

    def add_topic(self, topic: str, msgtype: str, offered_qos: list[Qos] | None = None) -> None:
        if topic in self._connections:
            return
        conn = self._writer.add_connection(topic, msgtype, typestore=self._typestore,
                                           offered_qos_profiles=offered_qos or [])
        self._connections[topic] = conn
        self._rendered[conn.id] = _yaml_text(
            [{"topic_metadata": topic_block(topic, msgtype, dump_qos_v9(_offered_qos(conn)), conn.digest),
              "message_count": 0}])

    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        self._writer.write(self._connections[topic], int(timestamp_ns), data)

    def _close_chunk(self) -> None:
        chunk = self._storage().chunk
        if chunk.bio.tell():
            if not chunk.msgs:  # schemas and channels only: Jazzy indexes such a chunk as 0..0
                chunk.message_start_time = chunk.message_end_time = 0
            self._storage().close_chunk()

    def flush(self) -> None:
        """Make everything written so far durable."""
        storage = self._storage()
        if self.storage == "mcap":
            self._close_chunk()
            storage.bio.flush()
            os.fsync(storage.bio.fileno())
        else:
            storage.conn.commit()

    def info(self) -> dict:
        """This bag's metadata (rosbag2_bagfile_information) as written so far."""
        w = self._writer
        topics = [(topic_block(c.topic, c.msgtype, dump_qos_v9(_offered_qos(c)), c.digest),
                   w.counts[c.id]) for c in w.connections]
        return metadata_info(self.storage, w.storage.path.name, topics, w.min_timestamp,
                             max(0, w.max_timestamp - w.min_timestamp))

    def write_metadata(self) -> None:
        """metadata.yaml from the counts so far; its cost is string joins, the YAML of each topic was
        rendered when the topic was added."""
        w = self._writer
        count = sum(w.counts.values())
        start = w.min_timestamp if count else 0
        duration = max(0, w.max_timestamp - w.min_timestamp) if count else 0
        head = metadata_info(self.storage, w.storage.path.name, [], start, duration)
        head["message_count"] = count
        head["files"][0]["message_count"] = count
        blocks = [self._rendered[c.id].replace("message_count: 0\n", f"message_count: {w.counts[c.id]}\n")
                  for c in w.connections]
        text = _yaml_text({"rosbag2_bagfile_information": head})
        marker = "  topics_with_message_count: []\n"
        if marker not in text:  # cannot happen with ruamel's safe dumper; say so if it ever does
            raise RuntimeError("metadata.yaml layout not as expected")
        text = text.replace(marker, "  topics_with_message_count:\n" + "".join(_indent(b, 2) for b in blocks)
                            if blocks else marker)
        tmp = self.path / "metadata.yaml.tmp"
        tmp.write_text(text)
        tmp.replace(self.path / "metadata.yaml")

    def close(self) -> None:
        """Finish the bag: MCAP summary (or SQLite metadata row) and the final metadata.yaml."""
        if self._closed:
            return
        self._closed = True
        w = self._writer
        info = self.info()
        if self.storage == "mcap":
            self._close_chunk()
        serialized = _yaml_text(info).strip()
        w.storage.close(w.version, serialized)
        w.storage = None
        write_metadata_file(self.path, info)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


_STOP = object()


class BackgroundWriter:
    """A `BagWriter` on its own thread. `add_topic` and `write` only queue; errors of the thread
    (disk full, ...) are raised by the next call. `stats()` says how far behind the writing was."""

    def __init__(self, path: str | Path, typestore, storage: str = "mcap", flush_period: float = 0.5,
                 metadata_period: float = 5.0):
        if not flush_period > 0:
            raise ValueError(f"flush_period must be > 0 s, got {flush_period!r}")
        if not metadata_period > 0:
            raise ValueError(f"metadata_period must be > 0 s, got {metadata_period!r}")
        self.path = Path(path)
        self.flush_period = float(flush_period)
        self.metadata_period = float(metadata_period)
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._error: BaseException | None = None
        self._opened = threading.Event()
        self._topics: dict[str, str] = {}
        self._counts: dict[str, int] = {}
        self._durable_lag_max = 0.0  # s from queueing to durable, worst seen
        self._metadata_cost_max = 0.0
        self._flushes = 0
        self._thread = threading.Thread(target=self._run, args=(path, typestore, storage),
                                        name="bag-writer", daemon=True)
        self._thread.start()
        self._opened.wait()  # a bad path or storage fails here, in the caller
        self._raise()

    def _raise(self) -> None:
        if self._error is not None:
            error, self._error = self._error, None
            raise RuntimeError(f"bag writer for {self.path} failed: {error}") from error

    @property
    def topics(self) -> dict[str, str]:
        return dict(self._topics)

    def counts(self) -> dict[str, int]:
        return dict(self._counts)

    def add_topic(self, topic: str, msgtype: str, offered_qos: list[Qos] | None = None) -> None:
        self._raise()
        if topic not in self._topics:
            self._topics[topic] = msgtype
            self._counts[topic] = 0
            self._queue.put(("topic", topic, msgtype, offered_qos))

    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        self._raise()
        self._queue.put((topic, int(timestamp_ns), bytes(data), time.monotonic()))

    def stats(self) -> dict[str, float]:
        return {"durable_lag_max": self._durable_lag_max, "metadata_cost_max": self._metadata_cost_max,
                "flushes": self._flushes, "queued": self._queue.qsize()}

    def close(self) -> None:
        if self._thread.is_alive():
            self._queue.put(_STOP)
            self._thread.join()
        self._raise()

    def _run(self, path, typestore, storage) -> None:
        try:
            writer = BagWriter(path, typestore, storage)  # SQLite wants the thread that opened it
        except BaseException as exc:
            self._error = exc
            self._opened.set()
            return
        self._opened.set()
        next_flush = time.monotonic() + self.flush_period
        next_metadata = time.monotonic() + self.metadata_period
        oldest_unflushed: float | None = None
        try:
            while True:
                timeout = max(0.0, next_flush - time.monotonic())
                try:
                    item = self._queue.get(timeout=timeout)
                except queue.Empty:
                    item = None
                if item is _STOP:
                    break
                if item is not None:
                    if item[0] == "topic":
                        writer.add_topic(*item[1:])
                        next_metadata = min(next_metadata, next_flush)  # a new topic: said at the next flush
                    else:
                        topic, stamp, data, queued = item
                        writer.write(topic, stamp, data)
                        self._counts[topic] += 1
                        if oldest_unflushed is None:
                            oldest_unflushed = queued
                now = time.monotonic()
                if now >= next_flush:
                    writer.flush()
                    self._flushes += 1
                    done = time.monotonic()
                    if oldest_unflushed is not None:
                        self._durable_lag_max = max(self._durable_lag_max, done - oldest_unflushed)
                        oldest_unflushed = None
                    next_flush = done + self.flush_period
                    if done >= next_metadata:
                        writer.write_metadata()
                        self._metadata_cost_max = max(self._metadata_cost_max, time.monotonic() - done)
                        next_metadata = done + self.metadata_period
        except BaseException as exc:
            self._error = exc
        finally:
            try:
                writer.close()
            except BaseException as exc:
                self._error = self._error or exc
