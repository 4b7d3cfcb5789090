"""The MCAP files the recorder's writer leaves are what Jazzy's rosbag2 writes, as an independent
reader (the `mcap` and `mcap-ros2-support` libraries) sees them: channels carry
`offered_qos_profiles` and `topic_type_hash`, a chunk without messages is indexed 0..0, the rosbag2
metadata record and metadata.yaml say `ros_distro: jazzy`, and every message decodes to what was
written. A bag cut off mid-write and repaired by `recover_bag` reads the same way."""
from __future__ import annotations

import pytest
import yaml

from boom_slope.analysis.bag_recovery import recover_bag
from boom_slope.analysis.bag_writer import BagWriter
from boom_slope.msgdefs import typestore

mcap_reader = pytest.importorskip("mcap.reader", reason="the test-only mcap library (requirements.txt)")
mcap_ros2_decoder = pytest.importorskip("mcap_ros2.decoder", reason="mcap-ros2-support (requirements.txt)")

TOPICS = {"/boom/roll/estimate": "boom_slope_msgs/msg/BoomRoll", "/boom/note": "std_msgs/msg/String"}


def write_bag(path, store, count: int = 30, close: bool = True) -> BagWriter:
    from boom_slope_msgs.msg import BoomRoll
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    writer = BagWriter(path, store, "mcap")
    for topic, msgtype in TOPICS.items():
        writer.add_topic(topic, msgtype)
    writer.flush()  # a chunk with the schemas and channels only, as a recorder's first flush
    for i in range(count):
        t = 1_000_000_000 + i * 10_000_000
        writer.write("/boom/roll/estimate", t,
                     serialize_message(BoomRoll(rejected_left=i, roll_to_ground=0.001 * i, valid=True)))
        writer.write("/boom/note", t + 1, serialize_message(String(data=f"note {i}")))
        if i % 10 == 9:
            writer.flush()
    if close:
        writer.close()
    return writer


def test_channels_chunks_and_metadata_are_jazzys(tmp_path):
    store = typestore()
    write_bag(tmp_path / "bag", store)
    (path,) = (tmp_path / "bag").glob("*.mcap")
    with path.open("rb") as f:
        reader = mcap_reader.make_reader(f)
        summary = reader.get_summary()
        channels = {c.topic: c for c in summary.channels.values()}
        assert set(channels) == set(TOPICS)
        for topic, msgtype in TOPICS.items():
            meta = channels[topic].metadata
            assert meta["topic_type_hash"] == store.hash_rihs01(msgtype)
            assert meta["topic_type_hash"].startswith("RIHS01_")
            assert "offered_qos_profiles" in meta
            assert summary.schemas[channels[topic].schema_id].name == msgtype
        indexes = summary.chunk_indexes
        empty = [c for c in indexes if c.message_start_time == c.message_end_time == 0]
        assert len(empty) == 1, [(c.message_start_time, c.message_end_time) for c in indexes]
        full = [c for c in indexes if c not in empty]
        assert all(0 < c.message_start_time <= c.message_end_time for c in full)
        assert summary.statistics.message_count == 60
        (record,) = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
        info = yaml.safe_load(record.metadata["serialized_metadata"])
        assert info["ros_distro"] == "jazzy" and info["message_count"] == 60
    meta = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["ros_distro"] == "jazzy" and meta["version"] == 9
    hashes = {t["topic_metadata"]["name"]: t["topic_metadata"]["type_description_hash"]
              for t in meta["topics_with_message_count"]}
    assert hashes == {topic: store.hash_rihs01(msgtype) for topic, msgtype in TOPICS.items()}


def test_messages_decode_with_the_independent_ros2_decoder(tmp_path):
    write_bag(tmp_path / "bag", typestore())
    (path,) = (tmp_path / "bag").glob("*.mcap")
    with path.open("rb") as f:
        reader = mcap_reader.make_reader(f, decoder_factories=[mcap_ros2_decoder.DecoderFactory()])
        got: dict[str, list] = {}
        for _schema, channel, _message, decoded in reader.iter_decoded_messages():
            got.setdefault(channel.topic, []).append(decoded)
    assert [m.rejected_left for m in got["/boom/roll/estimate"]] == list(range(30))
    assert got["/boom/roll/estimate"][-1].roll_to_ground == pytest.approx(0.029)
    assert [m.data for m in got["/boom/note"]] == [f"note {i}" for i in range(30)]


def test_a_cut_bag_repaired_by_recover_reads_with_the_independent_reader(tmp_path):
    bag = tmp_path / "bag"
    writer = write_bag(bag, typestore(), close=False)  # flushed up to message 29, never closed
    writer._writer.storage.bio.flush()
    (path,) = bag.glob("*.mcap")
    data = path.read_bytes()
    import struct

    path.write_bytes(data + b"\x06" + struct.pack("<Q", 1000) + bytes(20))  # a chunk cut off mid-way
    note = recover_bag(bag, typestore())
    assert "60 messages on 2 topics" in note and "dropped" in note
    with path.open("rb") as f:
        reader = mcap_reader.make_reader(f, decoder_factories=[mcap_ros2_decoder.DecoderFactory()])
        seqs = [m.rejected_left for _s, c, _m, m in reader.iter_decoded_messages() if c.topic == "/boom/roll/estimate"]
    assert seqs == list(range(30))
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == 60 and meta["ros_distro"] == "jazzy"
    assert {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]} == \
        {"/boom/roll/estimate": 30, "/boom/note": 30}
