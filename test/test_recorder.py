"""`boom-slope record`: a real rosbag2 bag from raw subscriptions, readable by rosbags with our
typestore; stopped with SIGINT it closes cleanly, killed with SIGKILL it still reads up to its
last flush, and `--recover` repairs it (metadata.yaml rebuilt from the file). Waits are polls on
what the bag holds, never sleeps that assume the machine's speed."""
from __future__ import annotations

import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader
from rosgraph_harness import wait_until

from boom_slope.analysis.bag_recovery import mcap_has_footer, readable_path
from boom_slope.msgdefs import typestore

BIN = Path(sys.executable).parent


def read_bag(path):
    """topic -> list of deserialized messages (rosbags objects), recovering an unfinished bag."""
    scratch = tempfile.mkdtemp()
    real, note = readable_path(path, scratch)
    out: dict[str, list] = {}
    with AnyReader([real], default_typestore=typestore()) as reader:
        for conn, _t, raw in reader.messages():
            out.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    return out, note


def publish_rolls(probe, count: int, period: float = 0.01, start: int = 0):
    from boom_slope_msgs.msg import BoomRoll
    from std_msgs.msg import String

    from boom_slope.nodes.runtime import RELIABLE_QOS

    if not hasattr(probe, "_roll_pub"):
        probe._roll_pub = probe.node.create_publisher(BoomRoll, "/boom/roll/estimate", RELIABLE_QOS)
        probe._text_pub = probe.node.create_publisher(String, "/boom/note", 10)
    for i in range(start, start + count):
        probe._roll_pub.publish(BoomRoll(roll_to_ground=0.001 * i, valid=True, rejected_left=i))
        probe._text_pub.publish(String(data=f"note {i}"))
        time.sleep(period)  # pacing of the publisher, not a wait


def wait_recording(probe, topics: list[str]):
    """Until the recorder's subscriptions to all of `topics` are matched, seen from both sides."""
    wait_until(lambda: all(probe.node.get_subscriptions_info_by_topic(t) for t in topics), 30.0,
               f"recorder subscribed to {topics}")
    pubs = [p for p in (getattr(probe, "_roll_pub", None), getattr(probe, "_text_pub", None))
            if p is not None and p.topic_name in topics]
    wait_until(lambda: all(p.get_subscription_count() for p in pubs), 30.0, "publishers matched the recorder")


def wait_in_bag(bag, topic: str, last: int, timeout: float = 60.0):
    """Until a flush has put the BoomRoll numbered `last` on `topic` into the bag on disk."""
    def there():
        if not any(bag.glob("*.mcap")) and not any(bag.glob("*.db3")):
            return False
        try:
            messages, _ = read_bag(bag)
        except Exception:  # mid-write (sqlite3 locked, the first chunk not yet out)
            return False
        return any(m.rejected_left == last for m in messages.get(topic, []))

    wait_until(there, timeout, f"message {last} on {topic} flushed into {bag}")


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_records_every_topic_and_closes_on_sigint(storage, tmp_path, probe, start_node):
    bag = tmp_path / "bag"
    proc = start_node("boom-slope", "record", "-o", str(bag), "--storage", storage, "--flush-period", "0.3")
    publish_rolls(probe, 1)  # make the topics exist
    wait_recording(probe, ["/boom/roll/estimate", "/boom/note"])
    publish_rolls(probe, 50, start=1)
    wait_in_bag(bag, "/boom/roll/estimate", 50)
    assert proc.stop(signal.SIGINT) == 0, proc.stderr()
    messages, note = read_bag(bag)
    assert note is None
    rolls = messages["/boom/roll/estimate"]
    # Reliable QoS on loopback: none lost after the match; the content survives the round trip.
    assert [m.rejected_left for m in rolls][-50:] == list(range(1, 51))
    assert rolls[-1].roll_to_ground == pytest.approx(0.05) and rolls[-1].valid
    assert messages["/boom/note"][-1].data == "note 50"
    assert "/parameter_events" in messages or "/parameter_events" in _topics(bag)
    with Reader(bag) as reader:  # the closed bag's metadata.yaml agrees with its file
        assert reader.message_count == sum(len(v) for v in messages.values())
    assert "ros_distro: jazzy" in (bag / "metadata.yaml").read_text()


def _topics(bag):
    with AnyReader([bag], default_typestore=typestore()) as reader:
        return {c.topic for c in reader.connections}


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_killed_recorder_leaves_a_bag_that_reads_to_its_last_flush_and_recovers(storage, tmp_path, probe,
                                                                                   start_node):
    bag = tmp_path / "bag"
    proc = start_node("boom-slope", "record", "/boom/roll/estimate", "-o", str(bag), "--flush-period", "0.2",
                      "--storage", storage, "--metadata-period", "100")
    publish_rolls(probe, 1)
    wait_recording(probe, ["/boom/roll/estimate"])
    publish_rolls(probe, 40, start=1)
    wait_in_bag(bag, "/boom/roll/estimate", 40)
    assert proc.stop(signal.SIGKILL) == -signal.SIGKILL
    messages, note = read_bag(bag)
    if storage == "mcap":
        (mcap,) = bag.glob("*.mcap")
        assert not mcap_has_footer(mcap)  # really unfinished
        assert note and "not closed" in note
    assert [m.rejected_left for m in messages["/boom/roll/estimate"]][-40:] == list(range(1, 41))
    assert set(messages) == {"/boom/roll/estimate"}  # only the named topic (and the always-recorded ones)

    done = subprocess.run([str(BIN / "boom-slope"), "record", "--recover", str(bag)], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "metadata.yaml rebuilt" in done.stdout
    total = sum(len(v) for v in messages.values())
    assert f"{total} messages" in done.stdout
    with Reader(bag) as reader:  # repaired in place: rosbags reads it directly, metadata and file agree
        assert reader.message_count == total
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts["/boom/roll/estimate"] == len(messages["/boom/roll/estimate"])
        assert sum(1 for _ in reader.messages()) == total
    if storage == "mcap":
        assert mcap_has_footer(next(bag.glob("*.mcap")))


def test_recover_refuses_what_is_not_a_bag(tmp_path):
    done = subprocess.run([str(BIN / "boom-slope"), "record", "--recover", str(tmp_path / "nope")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert "cannot recover" in done.stderr and "not a bag directory" in done.stderr
