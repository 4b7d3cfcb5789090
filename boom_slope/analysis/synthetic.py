"""Bags of known content: every boom_slope topic written from closed-form signals, so that each
metric `boom-slope analyze` computes has an expected value one can write down (tests) and a run of
any length and rate can be made without the node graph (benchmarks).

    spec = SyntheticRun(duration=42.0)
    write_run("runs/synthetic/bag", spec, storage="mcap")

The signals (time t in seconds from the first sample, all angles in rad):

* field slope: piecewise linear, each `slope_changes` entry (start, end, change) a ramp;
* roll to the field: the boom held while the slope ramps (−(slope − slope at the ramp's start)), then
  returning exponentially with `settle_tau`: −change · exp(−(t − end)/settle_tau);
* frame roll: the slope plus seeded low-pass noise of `frame_roll_std`; the boom's absolute roll
  adds that noise filtered by `transmissibility` (a python-control TF, e.g. a preset's θ/φ);
* roll to the ground: roll to the field plus `roll_amplitude` · sin(2π `roll_frequency` t) (the
  local ground's undulation; `roll_amplitude_after_change` from the parameter change on); sensor heights h = `sensor_height` + y · tan(roll to ground), tip
  heights `tip_height` ± `half_width` · tan(roll to ground) (one plane through sensors and tips);
* actuator: `actuator_centre` + `actuator_amplitude` · sin(2π `actuator_frequency` t), its power
  `power_amplitude` · sin(2π `actuator_frequency` t);
* ranges at `range_rate` per side (the right one half a period later), every `left_dropout_every`-th
  left sample +Inf (no echo), every `right_dropout_every`-th right one NaN and −Inf by turns;
* the estimate at every range sample, stamped with it, each side's age the time since that side's
  last distance (with `imu_fused`, also the boom's roll and the field's slope, plus `imu_noise`);
  the command answering each estimate,
  stamped with the estimate's stamp and received `latency` later (`slow_latency` for every
  `slow_every`-th one);
* controller status at `controller_rate`: OFF before `off_until`, HOLD in `hold` (reason given),
  else AUTO; velocity saturated in `saturated`; loop period 1/rate, every `slow_loop_every`-th
  twice that; estimate age: the step's time less the stamp of the newest estimate stamped
  `estimate_delay` or more before it; sensitivity changed by a parameter event at `parameter_change` time;
* diagnostics at 1 Hz, WARN from the roll estimator in `diagnostic_warn`, none from it after
  `estimator_silent_after` (a node that died).

Receive times are the stamps plus a per-topic delay, plus `recorder_clock_offset` (a recorder on
another clock). Stamps start at `t0` (0: simulated time; an epoch for a machine's wall clock);
`stamp_shift` puts one topic's stamps on another clock, or leaves them unset.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

import numpy as np

from boom_slope.topics import (
    ACTUATOR_COMMAND,
    ACTUATOR_STATE,
    CONTROLLER_STATUS,
    DIAGNOSTICS,
    ROLL_ESTIMATE,
    SIM_STATE,
    range_topic,
)

PARAMETER_EVENTS = "/parameter_events"

TYPES = {
    SIM_STATE: "boom_slope_msgs/msg/SuspensionState",
    ROLL_ESTIMATE: "boom_slope_msgs/msg/BoomRoll",
    range_topic("left"): "sensor_msgs/msg/Range",
    range_topic("right"): "sensor_msgs/msg/Range",
    ACTUATOR_COMMAND: "boom_slope_msgs/msg/ActuatorCommand",
    ACTUATOR_STATE: "sensor_msgs/msg/JointState",
    CONTROLLER_STATUS: "boom_slope_msgs/msg/ControllerStatus",
    DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
    PARAMETER_EVENTS: "rcl_interfaces/msg/ParameterEvent",
}
ALL_TOPICS = tuple(TYPES)


@dataclass(frozen=True)
class SyntheticRun:
    duration: float = 42.0
    t0: float = 0.0
    namespace: str = "/boom"
    topics: tuple[str, ...] = ALL_TOPICS  # relative names as in boom_slope.topics (absolute ones as is)
    scenario: str = "synthetic"
    preset: str = "lab_cable"
    state_rate: float = 50.0
    range_rate: float = 20.0
    controller_rate: float = 20.0
    actuator_rate: float = 50.0
    # geometry (lab_cable's): sensors at ±sensor_y, tips at ±half_width, tips `tip_height` at rest
    sensor_y: float = 1.8
    half_width: float = 2.0
    tip_height: float = 0.95
    sensor_height: float = 0.90
    slope_changes: tuple[tuple[float, float, float], ...] = (
        (10.0, 12.0, math.radians(6.0)), (25.0, 28.0, math.radians(-4.0)))
    settle_tau: float = 1.5
    roll_amplitude: float = math.radians(1.0)
    roll_frequency: float = 0.5
    roll_amplitude_after_change: float | None = None  # from `parameter_change` on
    frame_roll_std: float = 0.0
    frame_roll_cutoff: float = 2.0  # Hz, of the noise's low-pass
    transmissibility: object = None  # TF frame roll -> boom roll (python-control); None: 1
    seed: int = 0
    actuator_centre: float = 0.05
    actuator_amplitude: float = 0.1
    actuator_frequency: float = 0.25
    power_amplitude: float = 20.0
    left_dropout_every: int = 10
    right_dropout_every: int = 25
    range_delay: float = 0.002
    estimate_delay: float = 0.004
    latency: float = 0.010
    slow_latency: float = 0.030
    slow_every: int = 20
    off_until: float = 2.0
    hold: tuple[float, float] = (20.0, 21.5)
    hold_reason: str = "roll estimate stale"
    saturated: tuple[float, float] = (10.0, 11.0)
    slow_loop_every: int = 50
    sensitivity: tuple[float, float] = (5.0, 8.0)
    parameter_change: float = 30.0
    diagnostic_warn: tuple[float, float] = (20.0, 22.0)
    recorder_clock_offset: float = 0.0
    state_delay: float = 0.001
    # per relative topic: its header stamps shifted by this (another clock), or None: never set (zero)
    stamp_shift: dict = field(default_factory=dict, compare=False)
    estimator_silent_after: float = math.inf  # s: the roll estimator's diagnostics stop (a dead node)
    imu_fused: bool = False  # the estimate carries the boom's roll and the field's slope (a boom IMU)
    imu_noise: float = 0.0  # rad, white noise on the IMU's field slope

    def with_(self, **changes) -> SyntheticRun:
        return replace(self, **changes)

    def topic(self, name: str) -> str:
        return name if name.startswith("/") else f"{self.namespace.rstrip('/')}/{name}"

    # ---- the closed-form signals (t: seconds since the first sample) ------------------------
    def field_slope(self, t):
        t = np.asarray(t, dtype=float)
        out = np.zeros_like(t)
        for start, end, change in self.slope_changes:
            out += change * np.clip((t - start) / (end - start), 0.0, 1.0)
        return out

    def roll_to_field_settling(self, t):
        """The slope-following error alone (no noise response)."""
        t = np.asarray(t, dtype=float)
        out = np.zeros_like(t)
        for k, (start, end, change) in enumerate(self.slope_changes):
            nxt = self.slope_changes[k + 1][0] if k + 1 < len(self.slope_changes) else math.inf
            ramp = (t >= start) & (t < end)
            out[ramp] = -change * (t[ramp] - start) / (end - start)
            after = (t >= end) & (t < nxt)
            out[after] = -change * np.exp(-(t[after] - end) / self.settle_tau)
        return out

    def undulation(self, t):
        t = np.asarray(t, dtype=float)
        amplitude = self.roll_amplitude
        if self.roll_amplitude_after_change is not None:  # the parameter change retuned the loop
            amplitude = np.where(t < self.parameter_change, self.roll_amplitude, self.roll_amplitude_after_change)
        return amplitude * np.sin(2 * np.pi * self.roll_frequency * t)

    def actuator(self, t):
        w = 2 * np.pi * self.actuator_frequency
        t = np.asarray(t, dtype=float)
        return (self.actuator_centre + self.actuator_amplitude * np.sin(w * t),
                self.actuator_amplitude * w * np.cos(w * t))

    def power(self, t):
        return self.power_amplitude * np.sin(2 * np.pi * self.actuator_frequency * np.asarray(t, dtype=float))

    def frame_noise(self, t):
        """(frame-roll noise, the boom's response to it) on the uniform grid `t`."""
        t = np.asarray(t, dtype=float)
        if self.frame_roll_std == 0.0 or t.size < 2:
            return np.zeros_like(t), np.zeros_like(t)
        from scipy import signal

        rng = np.random.default_rng(self.seed)
        fs = 1.0 / float(t[1] - t[0])
        white = rng.standard_normal(t.size)
        b, a = signal.butter(2, self.frame_roll_cutoff / (fs / 2))
        noise = signal.lfilter(b, a, white)
        noise *= self.frame_roll_std / np.std(noise)
        if self.transmissibility is None:
            return noise, noise.copy()
        tf = self.transmissibility
        num = np.atleast_1d(np.squeeze(np.asarray(tf.num[0][0], dtype=float)))
        den = np.atleast_1d(np.squeeze(np.asarray(tf.den[0][0], dtype=float)))
        _, response, _ = signal.lsim((num, den), noise, t - t[0])
        return noise, np.asarray(response, dtype=float)


def _times(duration: float, rate: float, offset: float = 0.0) -> np.ndarray:
    n = math.floor((duration - offset) * rate + 1e-9)
    return offset + np.arange(n) / rate


class _Builder:
    def __init__(self, store):
        self.s = store
        self.T = store.types

    def stamp(self, t: float):
        sec = math.floor(t)
        ns = round((t - sec) * 1e9)
        if ns >= 1_000_000_000:
            sec, ns = sec + 1, ns - 1_000_000_000
        return self.T["builtin_interfaces/msg/Time"](sec=int(sec), nanosec=int(ns))

    def header(self, t: float, frame: str):
        return self.T["std_msgs/msg/Header"](stamp=self.stamp(t), frame_id=frame)

    def parameter(self, name: str, value):
        pv = self.T["rcl_interfaces/msg/ParameterValue"]
        empty = dict(byte_array_value=np.array([], dtype=np.uint8), bool_array_value=np.array([], dtype=bool),
                     integer_array_value=np.array([], dtype=np.int64),
                     double_array_value=np.array([], dtype=np.float64), string_array_value=[])
        kinds = {bool: (1, "bool_value"), int: (2, "integer_value"), float: (3, "double_value"),
                 str: (4, "string_value")}
        kind, slot = kinds[type(value)]
        values = dict(bool_value=False, integer_value=0, double_value=0.0, string_value="")
        values[slot] = value
        return self.T["rcl_interfaces/msg/Parameter"](name=name, value=pv(type=kind, **values, **empty))

    def parameter_event(self, t: float, node: str, new=(), changed=(), deleted=()):
        return self.T["rcl_interfaces/msg/ParameterEvent"](
            stamp=self.stamp(t), node=node, new_parameters=[self.parameter(n, v) for n, v in new],
            changed_parameters=[self.parameter(n, v) for n, v in changed],
            deleted_parameters=[self.parameter(n, v) for n, v in deleted])

    def diagnostics(self, t: float, statuses):
        st = self.T["diagnostic_msgs/msg/DiagnosticStatus"]
        kv = self.T["diagnostic_msgs/msg/KeyValue"]
        return self.T["diagnostic_msgs/msg/DiagnosticArray"](header=self.header(t, ""), status=[
            st(level=level, name=name, message=message, hardware_id=name.split(":")[0],
               values=[kv(key=k, value=str(v)) for k, v in values.items()])
            for level, name, message, values in statuses])


def messages(spec: SyntheticRun) -> list[tuple[float, str, str, object]]:
    """(receive time, absolute topic, type, message) of the whole run, sorted by receive time."""
    from boom_slope.msgdefs import typestore

    b = _Builder(typestore())
    T = b.T
    wanted = {spec.topic(n) for n in spec.topics}
    out: list[tuple[float, str, str, object]] = []
    off = spec.t0
    rec = spec.recorder_clock_offset

    def add(topic_rel: str, recv: float, msg) -> None:
        topic = spec.topic(topic_rel)
        if topic not in wanted:
            return
        if topic_rel in spec.stamp_shift:
            shift = spec.stamp_shift[topic_rel]
            stamp = msg.header.stamp
            msg.header.stamp = b.stamp(0.0 if shift is None else stamp.sec + 1e-9 * stamp.nanosec + shift)
        out.append((recv + rec, topic, TYPES[topic_rel], msg))

    # ground truth
    ts = _times(spec.duration, spec.state_rate)
    noise, response = spec.frame_noise(ts)
    slope = spec.field_slope(ts)
    rtf = spec.roll_to_field_settling(ts) + response
    rtg = rtf + spec.undulation(ts)
    u, du = spec.actuator(ts)
    power = spec.power(ts)
    tan = np.tan(rtg)
    for k, t in enumerate(ts):
        add(SIM_STATE, off + t + spec.state_delay, T[TYPES[SIM_STATE]](
            header=b.header(off + t, "base_link"), scenario=spec.scenario, distance=3.0 * t, speed=3.0,
            field_slope=slope[k], frame_roll=slope[k] + noise[k], frame_roll_rate=0.0,
            boom_roll=slope[k] + rtf[k], boom_roll_rate=0.0, roll_to_field=rtf[k], roll_to_ground=rtg[k],
            actuator_position=u[k], actuator_velocity=du[k], actuator_power=power[k],
            height_left=spec.sensor_height + spec.sensor_y * tan[k],
            height_right=spec.sensor_height - spec.sensor_y * tan[k],
            tip_height_left=spec.tip_height + spec.half_width * tan[k],
            tip_height_right=spec.tip_height - spec.half_width * tan[k],
            tip_contact_left=bool(spec.tip_height + spec.half_width * tan[k] <= 0.0),
            tip_contact_right=bool(spec.tip_height - spec.half_width * tan[k] <= 0.0),
            tip_contact_force_left=0.0, tip_contact_force_right=0.0,
            cable_tension_left=math.nan, cable_tension_right=math.nan))

    def truth_roll(t):  # roll to ground at any time (noise response interpolated from the grid)
        t = np.asarray(t, dtype=float)
        noise = np.interp(t, ts, response) if ts.size else 0.0
        return spec.roll_to_field_settling(t) + noise + spec.undulation(t)

    # ranges, estimates, commands
    period = 1.0 / spec.range_rate
    samples = []
    for side, offset, y in (("left", 0.0, spec.sensor_y), ("right", 0.5 * period, -spec.sensor_y)):
        tr = _times(spec.duration, spec.range_rate, offset)
        heights = spec.sensor_height + y * np.tan(truth_roll(tr))
        for k, t in enumerate(tr):
            value = float(heights[k])
            if side == "left" and k % spec.left_dropout_every == spec.left_dropout_every - 1:
                value = math.inf
            if side == "right" and k % spec.right_dropout_every == spec.right_dropout_every - 1:
                value = math.nan if (k // spec.right_dropout_every) % 2 == 0 else -math.inf
            add(range_topic(side), off + t + spec.range_delay, T["sensor_msgs/msg/Range"](
                header=b.header(off + t, f"sonar_{side}"), radiation_type=0, field_of_view=0.35, min_range=0.3,
                max_range=5.0, range=value, variance=0.0))
            samples.append((t, side, value))
    samples.sort()
    # each side's latest distance at or before each estimate: the age the estimate reports for it
    finite = {side: np.array([t for t, sd, v in samples if sd == side and math.isfinite(v)]) for side in ("left", "right")}

    def side_age(side: str, t: float) -> float:
        got = finite[side][finite[side] <= t + 1e-12]
        return float(t - got[-1]) if got.size else math.nan

    imu_rng = np.random.default_rng(spec.seed + 1)
    for k, (t, _, value) in enumerate(samples):
        dropped = not math.isfinite(value)
        roll = float(truth_roll(t))
        hl = spec.sensor_height + spec.sensor_y * math.tan(roll)
        hr = spec.sensor_height - spec.sensor_y * math.tan(roll)
        add(ROLL_ESTIMATE, off + t + spec.estimate_delay, T[TYPES[ROLL_ESTIMATE]](
            header=b.header(off + t, "boom_link"), valid=True, status=1 if dropped else 0, roll_to_ground=roll,
            roll_to_ground_rate=0.0, height_left=hl, height_right=hr, height_difference=hl - hr,
            height_mean=0.5 * (hl + hr), height_rate=0.0, age_left=side_age("left", t),
            age_right=side_age("right", t), rejected_left=0,
            rejected_right=0, imu_fused=spec.imu_fused,
            boom_roll=float(spec.field_slope(t) + spec.roll_to_field_settling(t)) if spec.imu_fused else math.nan,
            field_slope=float(spec.field_slope(t) + spec.imu_noise * imu_rng.standard_normal())
            if spec.imu_fused else math.nan,
            sources=3 if spec.imu_fused else 1, boom_roll_rate=math.nan, frame_roll=math.nan,
            frame_roll_rate=math.nan, tip_height_left=math.nan, tip_height_right=math.nan,
            sensor_ids=["left", "right"], sensor_y=np.array([spec.sensor_y, -spec.sensor_y]),
            sensor_heights=np.array([hl, hr]), sensor_used=np.array([not dropped, not dropped]),
            ground_fit_residual=0.0))
        delay = spec.slow_latency if k % spec.slow_every == spec.slow_every - 1 else spec.latency
        target, _ = spec.actuator(t + 0.1)
        add(ACTUATOR_COMMAND, off + t + delay, T[TYPES[ACTUATOR_COMMAND]](
            header=b.header(off + t, "base_link"), mode=0, position=float(target), velocity=0.0, max_velocity=1.0))

    # actuator state
    ta = _times(spec.duration, spec.actuator_rate)
    ua, dua = spec.actuator(ta)
    for k, t in enumerate(ta):
        add(ACTUATOR_STATE, off + t + spec.state_delay, T["sensor_msgs/msg/JointState"](
            header=b.header(off + t, "base_link"), name=["pulley"], position=np.array([ua[k]]),
            velocity=np.array([dua[k]]), effort=np.array([], dtype=float)))

    # controller status
    tc = _times(spec.duration, spec.controller_rate)
    # the estimate each step has: the newest one that had reached the controller (`estimate_delay`)
    estimate_stamps = np.array([t for t, _, _ in samples])
    h0, h1 = spec.hold
    s0, s1 = spec.saturated
    for k, t in enumerate(tc):
        mode, requested, reason = 1, 1, ""
        if t < spec.off_until:
            mode = requested = 0
        elif h0 <= t < h1:
            mode, reason = 3, spec.hold_reason
        loop = (2.0 if k % spec.slow_loop_every == spec.slow_loop_every - 1 else 1.0) / spec.controller_rate
        sens = spec.sensitivity[0] if t < spec.parameter_change else spec.sensitivity[1]
        roll = float(truth_roll(t))
        target, _ = spec.actuator(t + 0.1)
        arrived = estimate_stamps[estimate_stamps + spec.estimate_delay <= t + 1e-12]
        age = float(t - arrived[-1]) if arrived.size else math.nan
        add(CONTROLLER_STATUS, off + t + spec.state_delay, T[TYPES[CONTROLLER_STATUS]](
            header=b.header(off + t, ""), mode=mode, requested_mode=requested, reason=reason, design="synthetic",
            setpoint=0.0, roll_to_ground=roll, error=-roll, command_position=float(target), command_velocity=0.0,
            actuator_position=float(spec.actuator(t)[0]), saturated_position=False,
            saturated_velocity=bool(s0 <= t < s1), sensitivity=sens, loop_period=loop, estimate_age=age,
            tip_guard=0, tip_guard_reason="", min_tip_height=0.2, tip_height_left=math.nan,
            tip_height_right=math.nan, tip_predicted_left=math.nan, tip_predicted_right=math.nan))

    # parameter events: declarations at start, one change
    node = f"{spec.namespace.rstrip('/')}/slope_controller"
    add(PARAMETER_EVENTS, off + 0.05, b.parameter_event(
        off + 0.05, node, new=[("sensitivity", spec.sensitivity[0]), ("design", "synthetic"), ("enabled", True)]))
    simulator = SIM_STATE in spec.topics  # a machine's bag has no simulator to declare a preset
    if simulator:
        add(PARAMETER_EVENTS, off + 0.06, b.parameter_event(
            off + 0.06, f"{spec.namespace.rstrip('/')}/suspension_sim",
            new=[("preset", spec.preset), ("scenario", spec.scenario), ("seed", 1)]))
    if spec.parameter_change < spec.duration:
        add(PARAMETER_EVENTS, off + spec.parameter_change, b.parameter_event(
            off + spec.parameter_change, node, changed=[("sensitivity", spec.sensitivity[1])]))

    # diagnostics
    w0, w1 = spec.diagnostic_warn
    ns = spec.namespace.rstrip("/")
    for t in _times(spec.duration, 1.0, 0.5):
        warn = w0 <= t < w1
        statuses: list[tuple[int, str, str, dict[str, str]]] = []
        if t < spec.estimator_silent_after:
            statuses.append((1 if warn else 0, f"{ns}/roll_estimator: estimator",
                             "right sensor stale" if warn else "tracking", {}))
        if simulator:
            statuses.append((0, f"{ns}/suspension_sim: simulation", "running",
                             {"scenario": spec.scenario, "preset": spec.preset}))
        add(DIAGNOSTICS, off + t + spec.state_delay, b.diagnostics(off + t, statuses))
    out.sort(key=lambda item: item[0])
    return out


def write_run(path: str | Path, spec: SyntheticRun | None = None, storage: str = "mcap",
              flush_period: float = 1.0, plain: bool = False, version: Literal[8, 9] = 9) -> Path:
    """Write the run to a new rosbag2 directory `path` with the recorder's writer, flushed every
    `flush_period` seconds of receive time (as `boom-slope record` does), or with `plain` rosbags'
    Writer in one go (as other tools write them; `version` 8 or 9). Returns `path`."""
    from boom_slope.analysis.bag_writer import STORAGES, BagWriter
    from boom_slope.msgdefs import typestore

    spec = spec or SyntheticRun()
    store = typestore()
    items = messages(spec)
    path = Path(path)
    if plain:
        from rosbags.rosbag2 import Writer

        with Writer(path, version=version, storage_plugin=STORAGES[storage]) as writer:
            conns = {spec.topic(rel): writer.add_connection(spec.topic(rel), TYPES[rel], typestore=store)
                     for rel in spec.topics}
            for recv, topic, msgtype, msg in items:
                writer.write(conns[topic], round(recv * 1e9), store.serialize_cdr(msg, msgtype))
        return path
    with BagWriter(path, store, storage) as writer:
        for rel in spec.topics:
            writer.add_topic(spec.topic(rel), TYPES[rel])
        next_flush = items[0][0] + flush_period if items else 0.0
        for recv, topic, msgtype, msg in items:
            if recv >= next_flush:
                writer.flush()
                next_flush = recv + flush_period
            writer.write(topic, round(recv * 1e9), store.serialize_cdr(msg, msgtype))
    return path
