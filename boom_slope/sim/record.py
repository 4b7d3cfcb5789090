"""An in-process run written as the node graph would have recorded it: a rosbag2 bag (MCAP, the
recorder's writer) with the graph's topic names and message types, so that `boom-slope identify`
and `boom-slope analyze` read it as they read a bag of `boom-slope sim` or of the machine.

    /boom/sim/state               SuspensionState, the ground truth, at the loop's record rate
    /boom/actuator/state          JointState, the actuator driver's feedback        } when the run
    /boom/roll/estimate           BoomRoll, after every range, as the node publishes } kept them
    /boom/ultrasonic/<id>/range   Range, the drivers' samples (REP 117 codes),      } (ExcitationResult)
                                  every height sensor's, the inner ones' too

Receive times are the stamps (simulated time from 0): nothing crossed a process boundary.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from boom_slope.topics import (
    ACTUATOR_STATE,
    DEFAULT_NAMESPACE,
    FRAME_BASE,
    FRAME_BOOM,
    ROLL_ESTIMATE,
    SIM_STATE,
    range_topic,
    sonar_frame,
)

STATE_FIELDS = ("distance", "speed", "field_slope", "frame_roll", "frame_roll_rate", "boom_roll", "boom_roll_rate",
                "roll_to_field", "roll_to_ground", "actuator_position", "actuator_velocity", "actuator_power",
                "height_left", "height_right", "tip_height_left", "tip_height_right")
ESTIMATE_FLOATS = ("roll_to_ground", "roll_to_ground_rate", "height_left", "height_right", "height_difference",
                   "height_mean", "height_rate", "age_left", "age_right", "boom_roll", "field_slope",
                   "boom_roll_rate", "frame_roll", "frame_roll_rate", "tip_height_left", "tip_height_right",
                   "ground_fit_residual")
JOINT_NAME = "boom_tilt_actuator"  # the actuator driver's default joint_name


def _topic(name: str, namespace: str) -> str:
    return f"{namespace.rstrip('/')}/{name}"


def write_bag(result, path: str | Path, *, namespace: str = DEFAULT_NAMESPACE, storage: str = "mcap",
              joint_name: str = JOINT_NAME, sensor: dict | None = None) -> Path:
    """Write `result` (a SimResult; an ExcitationResult adds what the nodes would publish) to a new
    bag directory `path` and return it. `sensor`: the ranges' REP 117 fields (min_range, max_range,
    field_of_view) when known."""
    from boom_slope.analysis.bag_writer import BagWriter
    from boom_slope.msgdefs import typestore

    path = Path(path)
    if path.exists():
        raise FileExistsError(f"bag directory '{path}' exists already")
    store = typestore()
    T = store.types
    items: list[tuple[float, str, str, object]] = []

    def stamp(t: float):
        sec = math.floor(t)
        ns = round((t - sec) * 1e9)
        if ns >= 1_000_000_000:
            sec, ns = sec + 1, ns - 1_000_000_000
        return T["builtin_interfaces/msg/Time"](sec=int(sec), nanosec=int(ns))

    def header(t: float, frame: str):
        return T["std_msgs/msg/Header"](stamp=stamp(t), frame_id=frame)

    s = result.series
    state_type = "boom_slope_msgs/msg/SuspensionState"
    for k, t in enumerate(s["t"]):
        values = {name: float(s[name][k]) for name in STATE_FIELDS}
        for side in ("left", "right"):
            values[f"tip_contact_{side}"] = bool(s[f"tip_contact_{side}"][k] > 0.5) if f"tip_contact_{side}" in s \
                else bool(values[f"tip_height_{side}"] <= 0.0)
            values[f"tip_contact_force_{side}"] = float(s[f"tip_contact_force_{side}"][k]) \
                if f"tip_contact_force_{side}" in s else 0.0
            values[f"cable_tension_{side}"] = float(s[f"cable_tension_{side}"][k]) \
                if f"cable_tension_{side}" in s else math.nan
        items.append((float(t), _topic(SIM_STATE, namespace), state_type,
                      T[state_type](header=header(float(t), FRAME_BASE), scenario=result.scenario, **values)))
    measured = getattr(result, "measured", None) or {}
    if "actuator_state" in measured:
        a = measured["actuator_state"]
        joint = "sensor_msgs/msg/JointState"
        for t, p, v in zip(a["t"], a["position"], a["velocity"]):
            items.append((float(t), _topic(ACTUATOR_STATE, namespace), joint,
                          T[joint](header=header(float(t), ""), name=[joint_name], position=np.array([p]),
                                   velocity=np.array([v]), effort=np.array([], dtype=float))))
    if "roll_estimate" in measured:
        e = measured["roll_estimate"]
        roll = "boom_slope_msgs/msg/BoomRoll"
        sensor_y = (getattr(result, "machine", None) or {}).get("sensor_y", [math.nan, math.nan])
        for k, t in enumerate(e["t"]):
            items.append((float(t), _topic(ROLL_ESTIMATE, namespace), roll, T[roll](
                header=header(float(t), FRAME_BOOM), valid=bool(e["valid"][k] > 0.5), status=int(e["status"][k]),
                rejected_left=int(e["rejected_left"][k]), rejected_right=int(e["rejected_right"][k]),
                imu_fused=bool(e["imu_fused"][k] > 0.5), sources=int(e["sources"][k]),
                sensor_ids=["left", "right"], sensor_y=np.array(sensor_y, dtype=float),
                sensor_heights=np.array([e["height_left"][k], e["height_right"][k]], dtype=float),
                sensor_used=np.array([e["age_left"][k] == 0.0, e["age_right"][k] == 0.0], dtype=bool),
                **{name: float(e[name][k]) for name in ESTIMATE_FLOATS})))
    sensor = dict(sensor or {})
    # every height sensor's ranges on its own topic, the inner ones' too (BoomRoll's sensor arrays
    # above carry the outer pair: the estimate's recorded fields)
    inner = [key[len("range_"):] for key in measured if key.startswith("range_")]
    for side in ("left", "right", *(i for i in inner if i not in ("left", "right"))):
        rows = measured.get(f"range_{side}")
        if rows is None:
            continue
        rng = "sensor_msgs/msg/Range"
        for t, value in zip(rows["t"], rows["range"]):
            items.append((float(t), _topic(range_topic(side), namespace), rng, T[rng](
                header=header(float(t), sonar_frame(side)), radiation_type=0,
                field_of_view=float(sensor.get("field_of_view", 0.35)), min_range=float(sensor.get("min_range", 0.3)),
                max_range=float(sensor.get("max_range", 5.0)), range=float(value), variance=0.0)))
    items.sort(key=lambda item: item[0])
    with BagWriter(path, store, storage) as writer:
        for _, topic, msgtype, _ in items:
            writer.add_topic(topic, msgtype)
        for t, topic, msgtype, msg in items:
            writer.write(topic, round(max(t, 0.0) * 1e9), store.serialize_cdr(msg, msgtype))
    return path


__all__ = ["write_bag"]
