"""Bags holding what rclpy itself serialized (the bytes a recorder receives from the graph), and any
mix of topics, lengths and rates the graph may leave: read and analysed without a crash, every
figure either computed or said why not, the JSON always valid."""
from __future__ import annotations

import json
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.serialization import serialize_message

from boom_slope.analysis.bag_writer import BagWriter
from boom_slope.analysis.bagio import BagError
from boom_slope.analysis.evaluate import AnalysisError
from boom_slope.analysis.report import analyze, render_text
from boom_slope.analysis.synthetic import ALL_TOPICS, SyntheticRun, write_run
from boom_slope.msgdefs import typestore


def stamp(t: float):
    from builtin_interfaces.msg import Time

    sec = math.floor(t)
    return Time(sec=sec, nanosec=round((t - sec) * 1e9))


def test_messages_serialized_by_rclpy(tmp_path):
    from boom_slope_msgs.msg import ActuatorCommand, BoomRoll, ControllerStatus, SuspensionState
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rcl_interfaces.msg import Parameter, ParameterEvent, ParameterType, ParameterValue
    from sensor_msgs.msg import JointState, Range

    bag = tmp_path / "bag"
    writer = BagWriter(bag, typestore(), "mcap")
    topics = {"/boom/sim/state": "boom_slope_msgs/msg/SuspensionState", "/boom/roll/estimate":
              "boom_slope_msgs/msg/BoomRoll", "/boom/ultrasonic/left/range": "sensor_msgs/msg/Range",
              "/boom/actuator/command": "boom_slope_msgs/msg/ActuatorCommand",
              "/boom/actuator/state": "sensor_msgs/msg/JointState", "/boom/controller/status":
              "boom_slope_msgs/msg/ControllerStatus", "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
              "/parameter_events": "rcl_interfaces/msg/ParameterEvent"}
    for name, msgtype in topics.items():
        writer.add_topic(name, msgtype)
    n = 500  # 10 s at 50 Hz
    for k in range(n):
        t = k / 50.0
        roll = 0.01 * (1 if (k // 50) % 2 else -1)  # a ±0.01 rad square wave of 2 s period
        rec = round((t + 0.003) * 1e9)
        s = SuspensionState(scenario="rclpy", field_slope=0.05, frame_roll=0.05, boom_roll=0.05 + roll,
                            roll_to_field=roll, roll_to_ground=roll, actuator_position=0.1, actuator_power=-3.0,
                            tip_height_left=0.95 + 2 * roll, tip_height_right=0.95 - 2 * roll)
        s.header.stamp = stamp(t)
        writer.write("/boom/sim/state", rec, serialize_message(s))
        r = Range(radiation_type=Range.ULTRASOUND, min_range=0.3, max_range=5.0,
                  range=math.inf if k % 5 == 4 else 0.9)
        r.header.stamp = stamp(t)
        writer.write("/boom/ultrasonic/left/range", rec, serialize_message(r))
        e = BoomRoll(valid=True, roll_to_ground=roll, height_left=0.9, height_right=0.9, boom_roll=math.nan,
                     field_slope=math.nan, age_left=0.0, age_right=0.005)
        e.header.stamp = stamp(t)
        writer.write("/boom/roll/estimate", rec + 2_000_000, serialize_message(e))
        c = ActuatorCommand(mode=ActuatorCommand.MODE_POSITION, position=0.1, max_velocity=1.0)
        c.header.stamp = stamp(t)
        writer.write("/boom/actuator/command", rec + 7_000_000, serialize_message(c))
        j = JointState(name=["pulley"], position=[0.1], velocity=[0.0])
        j.header.stamp = stamp(t)
        writer.write("/boom/actuator/state", rec, serialize_message(j))
        cs = ControllerStatus(mode=3 if 200 <= k < 250 else 1, requested_mode=1,
                              reason="stale estimate" if 200 <= k < 250 else "", design="lead", sensitivity=5.0,
                              loop_period=0.02, saturated_velocity=k < 100, estimate_age=0.010)
        cs.header.stamp = stamp(t)
        writer.write("/boom/controller/status", rec, serialize_message(cs))
        if k % 50 == 25:
            d = DiagnosticArray(status=[DiagnosticStatus(level=DiagnosticStatus.ERROR if k == 275 else DiagnosticStatus.OK,
                                                         name="/boom/actuator_driver: device", message="m",
                                                         values=[KeyValue(key="preset", value="x")])])
            d.header.stamp = stamp(t)
            writer.write("/diagnostics", rec, serialize_message(d))
    event = ParameterEvent(node="/boom/slope_controller", changed_parameters=[
        Parameter(name="sensitivity", value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=7.5))])
    event.stamp = stamp(5.0)
    writer.write("/parameter_events", round(5.003e9), serialize_message(event))
    writer.close()

    m = analyze(bag, preset="lab_cable").metrics
    assert m["scenario"] == "rclpy"
    assert m["roll_to_ground"]["rms"] == pytest.approx(0.01) and m["roll_to_ground"]["max"] == pytest.approx(0.01)
    assert m["tip_height"]["rmsd"] == pytest.approx(0.02) and m["tip_height"]["f10"] == 1.0
    assert m["actuator"]["power_mean"] == pytest.approx(3.0)
    assert m["modes"]["seconds"]["HOLD"] == pytest.approx(1.0) and m["modes"]["not_as_requested"] == {
        "stale estimate": pytest.approx(1.0)}
    assert m["sensors"]["left"]["dropout_rate"] == pytest.approx(0.2)
    assert m["latency"]["end_to_end"]["p50"] == pytest.approx(0.010, abs=1e-9)  # the controller's estimate_age
    assert m["latency"]["range_to_estimate"]["p99"] == pytest.approx(0.005, abs=1e-9)  # age_right
    assert m["recorder_lag"]["estimate"]["p99"] == pytest.approx(0.005, abs=1e-6)  # received 5 ms after the stamp
    assert m["parameter_changes"] == [{"time": pytest.approx(5.0), "node": "/boom/slope_controller",
                                       "name": "sensitivity", "value": 7.5, "kind": "changed"}]
    (episode,) = m["diagnostics"]["episodes"]
    assert episode["level"] == "ERROR" and episode["start"] == pytest.approx(5.5) and episode["end"] == pytest.approx(6.5)
    assert m["actuator"]["time_saturated"] == pytest.approx(0.0)  # saturated only before 2 s: the warm-up


TOPIC_SETS = st.sets(st.sampled_from(ALL_TOPICS), min_size=1)


@settings(max_examples=int(__import__("os").environ.get("ANALYSIS_EXAMPLES", "12")), deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(topics=TOPIC_SETS, duration=st.floats(0.3, 8.0), rate=st.sampled_from([1.0, 7.0, 20.0, 50.0]),
       storage=st.sampled_from(["mcap", "sqlite3"]), warmup=st.floats(0.0, 3.0))
def test_any_mix_of_topics_and_rates_is_analysed_or_refused_clearly(tmp_path_factory, topics, duration, rate,
                                                                     storage, warmup):
    spec = SyntheticRun(duration=duration, topics=tuple(sorted(topics)), state_rate=rate, range_rate=rate,
                        controller_rate=rate, actuator_rate=rate, slope_changes=((0.5 * duration, 0.7 * duration, 0.1),))
    bag = write_run(tmp_path_factory.mktemp("mix") / "bag", spec, storage=storage)
    try:
        a = analyze(bag, warmup=warmup)
    except (BagError, AnalysisError) as exc:
        message = str(exc)
        assert any(k in message for k in ("none of the topics", "metrics window", "single instant")), message
        return
    json.dumps(a.metrics, allow_nan=False)
    text = render_text([a])
    assert a.label in text
    for key in a.not_computed:
        assert isinstance(a.not_computed[key], str) and a.not_computed[key]
