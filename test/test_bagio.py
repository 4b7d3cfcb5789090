"""The bag reader on real rosbag2 files (MCAP and sqlite3) written with rosbags' Writer: fields,
time axes, windows, and errors that name the missing bag, topic, field or element."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer

from boom_slope.analysis.bagio import BagError, bag_directory, list_topics, read_fields, read_topics
from boom_slope.msgdefs import typestore

STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}


def _stamp(store, t: float):
    sec = int(np.floor(t))
    return store.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=round((t - sec) * 1e9))


def _header(store, t: float, frame: str = "boom_link"):
    return store.types["std_msgs/msg/Header"](stamp=_stamp(store, t), frame_id=frame)


def joint_state(store, t: float, position: float, velocity: float = 0.0):
    return store.types["sensor_msgs/msg/JointState"](
        header=_header(store, t, "base_link"), name=["pulley"], position=np.array([position]),
        velocity=np.array([velocity]), effort=np.array([], dtype=float))


def boom_roll(store, t: float, roll: float, valid: bool = True):
    fields = {name: 0.0 for name in ("roll_to_ground", "roll_to_ground_rate", "height_left", "height_right",
                                     "height_difference", "height_mean", "height_rate", "age_left", "age_right")}
    fields.update(roll_to_ground=roll, height_left=0.5, height_right=0.5)
    return store.types["boom_slope_msgs/msg/BoomRoll"](
        header=_header(store, t), valid=valid, status=0 if valid else 2, rejected_left=0, rejected_right=0,
        imu_fused=False, boom_roll=float("nan"), field_slope=float("nan"), sources=1, boom_roll_rate=float("nan"),
        frame_roll=float("nan"), frame_roll_rate=float("nan"), tip_height_left=float("nan"),
        tip_height_right=float("nan"), sensor_ids=["left", "right"], sensor_y=np.array([1.0, -1.0]),
        sensor_heights=np.array([0.5, 0.5]), sensor_used=np.array([True, True]), ground_fit_residual=0.0, **fields)


def suspension_state(store, t: float, actuator: float, roll: float):
    names = ("distance", "speed", "field_slope", "frame_roll", "frame_roll_rate", "boom_roll", "boom_roll_rate",
             "roll_to_field", "roll_to_ground", "actuator_position", "actuator_velocity", "actuator_power",
             "height_left", "height_right", "tip_height_left", "tip_height_right")
    fields = dict.fromkeys(names, 0.0)
    fields.update(actuator_position=actuator, boom_roll=roll, tip_contact_left=False, tip_contact_right=False,
                  tip_contact_force_left=0.0, tip_contact_force_right=0.0, cable_tension_left=math.nan,
                  cable_tension_right=math.nan)
    return store.types["boom_slope_msgs/msg/SuspensionState"](
        header=_header(store, t, "base_link"), scenario="multisine", **fields)


def write_bag(path: Path, streams: dict[str, tuple[str, list]], storage: str = "mcap",
              receive_delay: float = 0.004) -> Path:
    """streams: topic -> (msgtype, [(t, message), ...]); received `receive_delay` after the stamp."""
    store = typestore()
    with Writer(path, version=9, storage_plugin=STORAGES[storage]) as writer:
        conns = {topic: writer.add_connection(topic, msgtype, typestore=store)
                 for topic, (msgtype, _) in streams.items()}
        events = sorted((t, topic, msg) for topic, (_, items) in streams.items() for t, msg in items)
        for t, topic, msg in events:
            writer.write(conns[topic], round((t + receive_delay) * 1e9),
                         store.serialize_cdr(msg, streams[topic][0]))
    return path


@pytest.fixture(params=sorted(STORAGES))
def bag(request, tmp_path):
    store = typestore()
    t_a = np.arange(0, 2, 0.02)
    t_r = np.arange(0.01, 2, 0.05)
    return write_bag(tmp_path / "bag", {
        "/boom/actuator/state": ("sensor_msgs/msg/JointState",
                                 [(t, joint_state(store, t, np.sin(t), np.cos(t))) for t in t_a]),
        "/boom/roll/estimate": ("boom_slope_msgs/msg/BoomRoll",
                                [(t, boom_roll(store, t, 0.1 * t, valid=k % 7 != 3)) for k, t in enumerate(t_r)]),
        "/boom/diag": ("std_msgs/msg/Float64", [(0.5, store.types["std_msgs/msg/Float64"](data=2.5))]),
        "/boom/empty": ("std_msgs/msg/Float64", []),
    }, storage=request.param)


def test_fields_of_several_topics_in_one_pass(bag):
    data = read_topics(bag, {"/boom/actuator/state": ["position[0]", "velocity[0]"],
                             "/boom/roll/estimate": ["roll_to_ground", "valid", "header.stamp"]})
    act, roll = data["/boom/actuator/state"], data["/boom/roll/estimate"]
    t_a = np.arange(0, 2, 0.02)
    np.testing.assert_allclose(act.time, t_a, atol=1e-9)
    np.testing.assert_allclose(act["position[0]"], np.sin(t_a), atol=1e-12)
    np.testing.assert_allclose(act["velocity[0]"], np.cos(t_a), atol=1e-12)
    assert act.time_source == "header" and act.msgtype == "sensor_msgs/msg/JointState"
    np.testing.assert_allclose(roll["roll_to_ground"], 0.1 * roll.time, atol=1e-12)
    np.testing.assert_allclose(roll["header.stamp"], roll.time, atol=1e-9)  # Time becomes seconds
    assert set(np.unique(roll["valid"])) == {0.0, 1.0}
    assert len(roll) == np.arange(0.01, 2, 0.05).size


def test_receive_time_and_window(bag):
    s = read_fields(bag, "/boom/actuator/state", ["position[0]"], time="receive", start=0.5, end=1.0)
    assert s.time_source == "receive"
    assert s.time[0] >= 0.5 and s.time[-1] <= 1.0
    # received 4 ms after the stamp
    np.testing.assert_allclose(s["position[0]"], np.sin(s.time - 0.004), atol=1e-9)


def test_topics_without_header_use_receive_time_in_auto(bag):
    s = read_fields(bag, "/boom/diag", ["data"])
    assert s.time_source == "receive" and s["data"][0] == 2.5
    with pytest.raises(BagError, match="has no header stamp"):
        read_fields(bag, "/boom/diag", ["data"], time="header")


def test_list_topics(bag):
    topics = list_topics(bag)
    assert topics["/boom/actuator/state"].count == 100
    assert topics["/boom/roll/estimate"].msgtype == "boom_slope_msgs/msg/BoomRoll"


def test_a_storage_file_inside_the_bag_is_accepted(tmp_path):
    store = typestore()
    path = write_bag(tmp_path / "b", {"/x": ("std_msgs/msg/Float64",
                                             [(0.1, store.types["std_msgs/msg/Float64"](data=1.0))])})
    storage_file = next(p for p in path.iterdir() if p.suffix in (".mcap", ".db3"))
    assert bag_directory(storage_file) == path
    assert read_fields(storage_file, "/x", ["data"])["data"][0] == 1.0


def test_samples_are_sorted_by_their_stamps(tmp_path):
    store = typestore()
    items = [(t, joint_state(store, t, t)) for t in (0.3, 0.1, 0.2)]
    # received in that (wrong) order: written by receive time = stamp order is what write_bag does,
    # so shift receive times to invert it
    path = tmp_path / "b"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/a", "sensor_msgs/msg/JointState", typestore=store)
        for k, (_, msg) in enumerate(items):
            writer.write(conn, (k + 1) * 10**9, store.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
    s = read_fields(path, "/a", ["position[0]"])
    np.testing.assert_allclose(s.time, [0.1, 0.2, 0.3])
    np.testing.assert_allclose(s["position[0]"], [0.1, 0.2, 0.3])


@pytest.mark.parametrize("requests, match", [
    ({"/boom/roll/estimat": ["roll_to_ground"]},
     r"has no topic '/boom/roll/estimat'; it has: /boom/actuator/state \(sensor_msgs/msg/JointState, 100 msgs\)"),
    ({"/boom/actuator/state": ["positon[0]"]}, r"no field 'positon'.*it has: header, name, position, velocity, effort"),
    ({"/boom/actuator/state": ["position[1]"]}, r"'position\[1\]' index 1 out of range in message 0.*1 elements"),
    ({"/boom/actuator/state": ["name"]}, r"field 'name' is not a number"),
    ({"/boom/actuator/state": ["position..x"]}, "malformed"),
    ({"/boom/empty": ["data"]}, "'/boom/empty' has no messages"),
])
def test_errors_name_what_is_missing(bag, requests, match):
    with pytest.raises(BagError, match=match):
        read_topics(bag, requests)


def test_missing_or_non_bag_paths_are_refused(tmp_path):
    with pytest.raises(BagError, match="does not exist"):
        read_topics(tmp_path / "nope", {"/a": ["b"]})
    (tmp_path / "dir").mkdir()
    with pytest.raises(BagError, match="not a rosbag2 directory"):
        list_topics(tmp_path / "dir")


def test_window_with_no_samples_is_refused(bag):
    with pytest.raises(BagError, match=r"no samples between 5.0 and 6.0 s"):
        read_fields(bag, "/boom/actuator/state", ["position[0]"], start=5.0, end=6.0)
