"""Read and repair a bag whose recorder never closed it (killed, power lost).

The MCAP file then has its chunks but no summary and no footer, and rosbags refuses it; its
metadata.yaml is the last periodic one, behind the file. `finish_mcap` copies every complete record
up to the cut and appends a DataEnd record and a footer without summary, which readers handle by
scanning the file (MCAP spec: the summary section is optional). `recover_bag` is what `ros2 bag
reindex` does: the storage file finished where needed and metadata.yaml rebuilt from what the file
holds (MCAP: a scan of its records; sqlite3: the committed rows)."""
from __future__ import annotations

import sqlite3
import struct
from dataclasses import dataclass
from pathlib import Path

MAGIC = b"\x89MCAP0\r\n"
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_FOOTER = 0x02
OP_DATA_END = 0x0F


def mcap_has_footer(path: str | Path) -> bool:
    path = Path(path)
    size = path.stat().st_size
    if size < len(MAGIC) * 2 + 29:
        return False
    with path.open("rb") as f:
        f.seek(-len(MAGIC) - 29, 2)
        tail = f.read()
    return tail.endswith(MAGIC) and tail[0] == OP_FOOTER


def complete_records_end(path: str | Path) -> tuple[int, int]:
    """(offset just after the last complete record, number of complete records), scanning the file."""
    path = Path(path)
    data = path.read_bytes()
    if not data.startswith(MAGIC):
        raise ValueError(f"{path} is not an MCAP file (bad magic)")
    pos = len(MAGIC)
    records = 0
    while pos + 9 <= len(data):
        opcode = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        end = pos + 9 + length
        if end > len(data) or opcode in (OP_FOOTER, OP_DATA_END):
            break
        pos = end
        records += 1
    return pos, records


def finish_mcap(src: str | Path, dst: str | Path) -> int:
    """Write a readable copy of an unfinished MCAP file to `dst`; returns the records kept."""
    end, records = complete_records_end(src)
    with Path(src).open("rb") as fin, Path(dst).open("wb") as fout:
        fout.write(fin.read(end))
        fout.write(bytes([OP_DATA_END]) + struct.pack("<QI", 4, 0))  # data section CRC: 0 = not computed
        fout.write(bytes([OP_FOOTER]) + struct.pack("<QQQI", 20, 0, 0, 0))  # no summary section
        fout.write(MAGIC)
    return records


def readable_path(bag: str | Path, scratch: str | Path) -> tuple[Path, str | None]:
    """The path to hand to rosbags for `bag`, and a note when it had to be recovered.

    A finished bag is returned as is. An unfinished MCAP bag (no footer) is finished into a copy
    under `scratch`, and read from there; the bag itself is never changed."""
    bag = Path(bag)
    files = sorted(bag.glob("*.mcap")) if bag.is_dir() else [bag] if bag.suffix == ".mcap" else []
    if len(files) != 1 or mcap_has_footer(files[0]):
        return bag, None
    dst = Path(scratch) / files[0].name
    kept = finish_mcap(files[0], dst)
    return dst, (f"{files[0]} was not closed (recorder killed?): read the {kept} records "
                 f"written up to its last flush (`boom-slope record --recover {bag}` repairs it in place)")


@dataclass
class TopicContent:
    name: str
    msgtype: str
    offered_qos: str
    type_hash: str
    count: int = 0


@dataclass
class BagContent:
    """What a storage file holds: its topics with counts, and its time span."""

    topics: list[TopicContent]
    start_ns: int
    end_ns: int

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics)


def _string(buf: bytes, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    return buf[pos + 4:pos + 4 + n].decode(), pos + 4 + n


def _string_map(buf: bytes) -> dict[str, str]:
    out, pos = {}, 0
    while pos < len(buf):
        key, pos = _string(buf, pos)
        out[key], pos = _string(buf, pos)
    return out


class _McapScan:
    def __init__(self):
        self.schemas: dict[int, str] = {}
        self.channels: dict[int, TopicContent] = {}
        self.start = 2**63 - 1
        self.end = 0

    def records(self, data: bytes, pos: int, end: int) -> None:
        while pos + 9 <= end:
            opcode = data[pos]
            (length,) = struct.unpack_from("<Q", data, pos + 1)
            body_start, body_end = pos + 9, pos + 9 + length
            if body_end > end or opcode in (OP_FOOTER, OP_DATA_END):
                return
            body = data[body_start:body_end]
            if opcode == OP_SCHEMA:
                (sid,) = struct.unpack_from("<H", body, 0)
                self.schemas[sid], _ = _string(body, 2)
            elif opcode == OP_CHANNEL:
                cid, sid = struct.unpack_from("<HH", body, 0)
                topic, p = _string(body, 4)
                _encoding, p = _string(body, p)
                (n,) = struct.unpack_from("<I", body, p)
                meta = _string_map(body[p + 4:p + 4 + n])
                if cid not in self.channels:
                    self.channels[cid] = TopicContent(topic, self.schemas.get(sid, ""),
                                                      meta.get("offered_qos_profiles", ""),
                                                      meta.get("topic_type_hash", ""))
            elif opcode == OP_MESSAGE:
                cid, _seq, log_time = struct.unpack_from("<HIQ", body, 0)
                self.channels[cid].count += 1
                self.start = min(self.start, log_time)
                self.end = max(self.end, log_time)
            elif opcode == OP_CHUNK:
                p = 8 + 8 + 8 + 4
                compression, p = _string(body, p)
                (size,) = struct.unpack_from("<Q", body, p)
                if compression:
                    raise ValueError(f"chunk compressed with '{compression}': not supported by the recovery")
                self.records(body, p + 8, p + 8 + size)
            pos = body_end


def scan_mcap(path: str | Path) -> BagContent:
    """Topics, counts and span of an MCAP file (finished or not), from its records alone."""
    path = Path(path)
    data = path.read_bytes()
    if not data.startswith(MAGIC):
        raise ValueError(f"{path} is not an MCAP file (bad magic)")
    scan = _McapScan()
    scan.records(data, len(MAGIC), len(data))
    topics = list(scan.channels.values())
    count = sum(t.count for t in topics)
    return BagContent(topics, scan.start if count else 0, scan.end if count else 0)


def scan_sqlite(path: str | Path) -> BagContent:
    """Topics, counts and span of a rosbag2 SQLite file, from its committed rows."""
    conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        rows = conn.execute("SELECT id, name, type, offered_qos_profiles, type_description_hash FROM topics "
                            "ORDER BY id").fetchall()
        counts = dict(conn.execute("SELECT topic_id, COUNT(*) FROM messages GROUP BY topic_id").fetchall())
        start, end = conn.execute("SELECT MIN(timestamp), MAX(timestamp) FROM messages").fetchone()
    finally:
        conn.close()
    topics = [TopicContent(name, msgtype, qos, digest, counts.get(tid, 0)) for tid, name, msgtype, qos, digest in rows]
    return BagContent(topics, start or 0, end or 0)


def _fill_hashes(content: BagContent, typestore) -> None:
    for topic in content.topics:
        if not topic.type_hash and typestore is not None:
            try:
                topic.type_hash = typestore.hash_rihs01(topic.msgtype)
            except Exception:  # an unknown type keeps no hash rather than a wrong one
                topic.type_hash = ""


def recover_bag(bag: str | Path, typestore=None) -> str:
    """Repair a bag in place: finish an unfinished MCAP file and rewrite metadata.yaml from the
    storage file's content. Returns a one-line account of what was found."""
    from boom_slope.analysis.bag_writer import metadata_info, topic_block, write_metadata_file

    bag = Path(bag)
    if not bag.is_dir():
        raise ValueError(f"'{bag}' is not a bag directory")
    files = sorted(bag.glob("*.mcap")) + sorted(bag.glob("*.db3"))
    if len(files) != 1:
        raise ValueError(f"'{bag}' holds {len(files)} storage files (*.mcap, *.db3); expected one")
    (file,) = files
    note = ""
    if file.suffix == ".mcap":
        storage = "mcap"
        if not mcap_has_footer(file):
            size = file.stat().st_size
            tmp = file.with_name(file.name + ".recovering")
            kept = finish_mcap(file, tmp)
            end, _ = complete_records_end(file)
            tmp.replace(file)
            note = f"finished {file.name} after {kept} complete records ({size - end} bytes of a cut record dropped); "
        content = scan_mcap(file)
    else:
        storage = "sqlite3"
        content = scan_sqlite(file)
    _fill_hashes(content, typestore)
    topics = [(topic_block(t.name, t.msgtype, t.offered_qos, t.type_hash), t.count) for t in content.topics]
    info = metadata_info(storage, file.name, topics, content.start_ns, max(0, content.end_ns - content.start_ns))
    write_metadata_file(bag, info)
    span = (content.end_ns - content.start_ns) * 1e-9 if content.message_count else 0.0
    return (f"{note}metadata.yaml rebuilt from {file.name}: {content.message_count} messages on "
            f"{len(content.topics)} topics over {span:.2f} s")
