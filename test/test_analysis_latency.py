"""Latency range sample → estimate → command from the messages' own stamps and ages, against an
independent computation: a pipeline (two sensors, an estimator that takes a few ms, a controller
stepping at 50 Hz) written with the rosbags library, its times kept in integer nanoseconds, and a
recorder that falls seconds behind. The latencies must be the pipeline's, never the recorder's lag."""
from __future__ import annotations

import math

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer

from boom_slope.analysis.report import analyze
from boom_slope.msgdefs import typestore

MS = 1_000_000  # ns
EPOCH = 1_765_000_000 * 1_000_000_000  # ns: a machine's wall clock
DURATION = 10_000 * MS
RANGE_PERIOD = 50 * MS  # 20 Hz per side, the right half a period after the left
TICK = 20 * MS  # the controller's 50 Hz
NO_ECHO_EVERY = 7  # every 7th left sample has no distance


def build(store, typename: str, **given):
    """A rosbags message of `typename` with `given` fields, every other one zero/empty."""
    _, fields = store.fielddefs[typename]
    return store.types[typename](**{name: given[name] if name in given else _default(store, *desc)
                                    for name, desc in fields})


def _default(store, nodetype, desc):
    kind = int(nodetype)
    if kind == 1:  # base type
        name = desc[0]
        return "" if name == "string" else False if name == "bool" else 0.0 if name.startswith("float") else 0
    if kind == 2:  # a message
        return build(store, desc)
    (subtype, subdesc), length = desc
    if int(subtype) == 1 and subdesc[0] != "string":
        return np.zeros(length, dtype=bool if subdesc[0] == "bool" else np.dtype(subdesc[0]))
    return [_default(store, subtype, subdesc) for _ in range(length)]


def stamp(store, t_ns: int):
    return build(store, "builtin_interfaces/msg/Time", sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def pipeline(store, t0: int, recorder_offset: int, seed: int = 3):
    """(messages as (receive ns, topic, type, msg), the expected values of each latency in s)."""
    rng = np.random.default_rng(seed)
    out = []

    def recorded(publish_ns: int, topic: str, msgtype: str, msg) -> None:
        # the recorder falls behind: 0.4 s, growing to 2.9 s, plus up to 0.3 s of jitter
        backlog = 400 * MS + (2500 * MS * (publish_ns - t0)) // DURATION + int(rng.integers(0, 300 * MS))
        out.append((publish_ns + backlog + recorder_offset, topic, msgtype, msg))

    samples = []  # (stamp ns, side, distance)
    for side, offset in (("left", 0), ("right", RANGE_PERIOD // 2)):
        for k in range((DURATION - offset) // RANGE_PERIOD):
            t = t0 + offset + k * RANGE_PERIOD
            distance = math.inf if side == "left" and k % NO_ECHO_EVERY == NO_ECHO_EVERY - 1 else 0.9
            samples.append((t, side, distance))
            header = build(store, "std_msgs/msg/Header", stamp=stamp(store, t), frame_id=f"sonar_{side}")
            recorded(t + 1 * MS, f"/boom/ultrasonic/{side}/range", "sensor_msgs/msg/Range",
                     build(store, "sensor_msgs/msg/Range", header=header, min_range=0.3, max_range=5.0, range=distance))
    samples.sort()
    last = {"left": None, "right": None}
    estimates = []  # (stamp ns, arrival at the controller ns, older side's age s)
    expected = {"range_to_estimate": []}
    for t, side, distance in samples:
        if math.isfinite(distance):
            last[side] = t
        ages = [math.nan if last[s] is None else (t - last[s]) / 1e9 for s in ("left", "right")]
        valid = all(math.isfinite(a) for a in ages)
        publish = t + int(rng.integers(1 * MS, 6 * MS))  # the estimator's own time
        header = build(store, "std_msgs/msg/Header", stamp=stamp(store, t), frame_id="boom_link")
        recorded(publish, "/boom/roll/estimate", "boom_slope_msgs/msg/BoomRoll", build(
            store, "boom_slope_msgs/msg/BoomRoll", header=header, valid=valid, status=0 if valid else 3,
            height_left=0.9, height_right=0.9, height_mean=0.9, age_left=ages[0], age_right=ages[1],
            boom_roll=math.nan, field_slope=math.nan, sources=1))
        if valid:
            expected["range_to_estimate"].append(max(ages))
        estimates.append((t, publish + MS // 2, max(ages)))
    expected.update(end_to_end=[], first_command=[], oldest_sample_to_command=[])
    seen = set()
    for k in range(DURATION // TICK):
        tick = t0 + 3 * MS + k * TICK
        since = tick - t0
        mode = 0 if since < 1000 * MS else 3 if 4000 * MS <= since < 5000 * MS else 1
        arrived = [e for e in estimates if e[1] <= tick]
        used = arrived[-1] if arrived else None
        age = math.nan if used is None else (tick - used[0]) / 1e9
        header = build(store, "std_msgs/msg/Header", stamp=stamp(store, tick), frame_id="boom_link")
        recorded(tick, "/boom/controller/status", "boom_slope_msgs/msg/ControllerStatus", build(
            store, "boom_slope_msgs/msg/ControllerStatus", header=header, mode=mode, requested_mode=1,
            reason="" if mode == 1 else "off" if mode == 0 else "held", design="lead", sensitivity=5.0,
            loop_period=TICK / 1e9, estimate_age=age, tip_height_left=math.nan, tip_height_right=math.nan,
            tip_predicted_left=math.nan, tip_predicted_right=math.nan))
        if used is not None:
            command_header = build(store, "std_msgs/msg/Header", stamp=stamp(store, used[0]), frame_id="boom_link")
            recorded(tick, "/boom/actuator/command", "boom_slope_msgs/msg/ActuatorCommand", build(
                store, "boom_slope_msgs/msg/ActuatorCommand", header=command_header, mode=0 if mode == 1 else 1,
                position=0.1, max_velocity=1.0))
        if mode == 1 and used is not None:
            expected["end_to_end"].append(age)
            expected["oldest_sample_to_command"].append(age + used[2])
            if used[0] not in seen:
                seen.add(used[0])
                expected["first_command"].append(age)
    out.sort(key=lambda item: item[0])
    return out, {k: np.array(v) for k, v in expected.items()}


def write(path, messages, store) -> None:
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {}
        for recv, topic, msgtype, msg in messages:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(conns[topic], recv, store.serialize_cdr(msg, msgtype))


@pytest.mark.parametrize("t0, recorder_offset", [(EPOCH, 0), (0, EPOCH)],
                         ids=["a machine's clock, the recorder seconds behind", "simulated time, the recorder on "
                                                                                "the wall clock"])
def test_latencies_are_the_pipelines_own_not_the_recorders_lag(tmp_path, t0, recorder_offset):
    store = typestore()
    messages, expected = pipeline(store, t0, recorder_offset)
    write(tmp_path / "bag", messages, store)
    a = analyze(tmp_path / "bag")
    lat = a.metrics["latency"]
    for key, values in expected.items():
        got = lat[key]
        assert got["count"] == values.size, key
        assert got["p50"] == pytest.approx(float(np.percentile(values, 50)), abs=1e-9), key
        assert got["p99"] == pytest.approx(float(np.percentile(values, 99)), abs=1e-9), key
        assert got["max"] == pytest.approx(float(values.max()), abs=1e-9), key
        assert got["mean"] == pytest.approx(float(values.mean()), abs=1e-9), key
        if key != "oldest_sample_to_command":  # what the timing figure draws
            np.testing.assert_allclose(np.sort(a.latency_series[key]), np.sort(values), atol=1e-9)
    assert lat["oldest_sample_to_command"]["matched_share"] == 1.0
    assert lat["commands_traced_to_a_range_sample"] == 1.0
    # the pipeline's figures are tens of ms; the recorder ran 0.4 to 3.2 s behind
    assert lat["end_to_end"]["max"] < 0.1
    if recorder_offset == 0:
        lag = a.metrics["recorder_lag"]["range_left"]
        assert 0.4 < lag["p50"] < lag["max"] < 3.3 and lag["max"] > 2.5
    else:
        assert "recorder_lag" not in a.metrics
        assert "different clocks" in a.not_computed["recorder_lag.range_left"]


def test_without_the_controllers_status_the_command_latency_says_why(tmp_path):
    store = typestore()
    messages, expected = pipeline(store, EPOCH, 0)
    write(tmp_path / "bag", [m for m in messages if m[1] != "/boom/controller/status"], store)
    a = analyze(tmp_path / "bag")
    assert "end_to_end" not in a.metrics["latency"]
    assert "estimate_age" in a.not_computed["latency.end_to_end"]
    assert a.metrics["latency"]["range_to_estimate"]["p99"] == pytest.approx(
        float(np.percentile(expected["range_to_estimate"], 99)), abs=1e-9)
