"""`roll_estimator`: 2 to 6 ranges (+ optional frame and boom IMUs) -> roll/estimate (BoomRoll).

The height sensors: left and right (ultrasonic/left/range, ultrasonic/right/range) and those of
`sensors.inner` between them (ultrasonic/<id>/range each), fitted robustly by the estimator core (a
dropout or a false echo on one of four or more does not move the ground line).

IMUs (sensor_msgs/Imu, REP 145) on imu/frame and imu/boom, each optional (`use_frame_imu`,
`use_imu`): one without orientation (orientation_covariance[0] == -1) gives its gyro x and
accelerometer y, z to the estimator raw (the boom's gyro is fused into roll_to_ground, the frame's
gives frame_roll and its rate); a boom IMU with an orientation gives boom_roll (and field_slope).
A sample with a NaN, another frame_id than `<imu>_frame_id` (empty: any), a stamp more than
`imu_max_future` ahead of the node's clock or more than `imu_max_age` behind it is counted by its
reason, dropped and reported on /diagnostics; an IMU that stops drops out of `sources` after the
estimator's `imu_timeout`, the estimate falling back to the other sources without a jump.

Publishes once per input sample, a range or an IMU sample of an IMU it uses (lowest latency: the
fused roll reaches the controller at the IMU's rate, 100-200 Hz, not only at the ranges' 10-20 Hz,
as the in-process loop reads it at each controller tick), stamped with the newest sample taken;
ranges only, that is today's one estimate per range. Not decimated to the controller's 50 Hz:
one answer per input is what lets the simulator's lockstep order the IMU samples (it counts the
answers, `boom_slope.sim.lockstep`), and a BoomRoll at 200-400 Hz is a few tens of kB/s. Also at
least at `min_publish_rate`, so that a sensor falling silent shows as a stale, invalid estimate
rather than as no news. The estimation is `boom_slope.estimation.RollEstimator`'s; this node
converts messages.
"""
from __future__ import annotations

import functools
import math
import sys

from boom_slope_msgs.msg import BoomRoll
from rclpy.node import Node
from sensor_msgs.msg import Imu, Range

from boom_slope.estimation.imu import ImuInputGate, quaternion_roll
from boom_slope.estimation.roll import PARAMS as ESTIMATOR_PARAMS
from boom_slope.estimation.roll import STATUS_NAMES, RollEstimator, RollEstimatorConfig, validate
from boom_slope.nodes.runtime import (
    ERROR,
    OK,
    RELIABLE_QOS,
    SENSOR_QOS,
    WARN,
    Diagnostics,
    ValidatedParameters,
    now_seconds,
    run,
    seconds_to_stamp,
    stamp_to_seconds,
)
from boom_slope.params import ParamSpec
from boom_slope.topics import (
    DEFAULT_NAMESPACE,
    FRAME_BOOM,
    FRAME_IMU,
    IMU_TOPICS,
    NODE_ROLL_ESTIMATOR,
    ROLL_ESTIMATE,
    SIDES,
    range_topic,
)

NODE_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("use_imu", True, "fuse a boom IMU (imu/boom): its gyro into roll_to_ground, absolute boom roll and "
              "the field slope"),
    ParamSpec("use_frame_imu", True, "use a frame IMU (imu/frame): frame_roll and frame_roll_rate"),
    ParamSpec("boom_imu_frame_id", FRAME_IMU["boom"], "frame_id a boom IMU sample must carry (empty: any)"),
    ParamSpec("frame_imu_frame_id", FRAME_IMU["frame"], "frame_id a frame IMU sample must carry (empty: any)"),
    ParamSpec("imu_max_future", 0.1, "an IMU sample stamped further ahead of the node's clock is dropped",
              unit="s", minimum=0.0, maximum=10.0),
    ParamSpec("imu_max_age", 1.0, "an IMU sample stamped further behind the node's clock is dropped", unit="s",
              minimum=0.001, maximum=60.0),
    ParamSpec("imu_roll_offset", 0.0, "added to the IMU's roll: its mounting misalignment about x", unit="rad",
              minimum=-0.5, maximum=0.5),
    ParamSpec("frame_id", FRAME_BOOM, "frame_id of the estimate"),
    ParamSpec("min_publish_rate", 10.0, "publish at least this often, even with no new samples", unit="Hz",
              minimum=0.1, maximum=1000.0),
)


class RollEstimatorNode(Node):
    def __init__(self):
        super().__init__(NODE_ROLL_ESTIMATOR, namespace=DEFAULT_NAMESPACE)
        self.params = ValidatedParameters(self, ESTIMATOR_PARAMS + NODE_PARAMS,
                                          validate=validate, apply=self._apply)
        self.estimator = RollEstimator(RollEstimatorConfig.from_params(self.params.values()))
        # the height sensors: left, those between (sensors.inner, each on ultrasonic/<id>/range), right
        self.sensor_ids = tuple(self.estimator.positions)
        self.out_of_limits = dict.fromkeys(self.sensor_ids, 0)
        self.imu_samples = 0
        self.imu_refused = 0
        self.gates = {}
        self._last_publish = -math.inf
        for side in self.sensor_ids:
            self.create_subscription(Range, range_topic(side), lambda msg, s=side: self._on_range(s, msg),
                                     SENSOR_QOS)
        self._imu_subs = {}
        self._set_imus(self.params.values())
        # Last: a simulator in lockstep that sees this publisher sees the subscriptions too (which IMU
        # samples this node answers, boom_slope.nodes.suspension_sim)
        self._pub = self.create_publisher(BoomRoll, ROLL_ESTIMATE, RELIABLE_QOS)
        self._timer = self.create_timer(1.0 / self.params["min_publish_rate"], self._on_timer)
        self.diagnostics = Diagnostics(self, hardware_id="roll_estimator")
        self.diagnostics.add("estimate", self._diagnose)

    def _set_imus(self, values: dict) -> None:
        wanted = {"boom": values["use_imu"], "frame": values["use_frame_imu"]}
        for name, enabled in wanted.items():
            old = self.gates.get(name)
            gate = ImuInputGate(values[f"{name}_imu_frame_id"], values["imu_max_future"], values["imu_max_age"])
            if old is not None:  # the counts survive a change of the checks
                gate.refused, gate.accepted, gate.last_reason = old.refused, old.accepted, old.last_reason
            self.gates[name] = gate
            sub = self._imu_subs.get(name)
            if enabled and sub is None:
                self._imu_subs[name] = self.create_subscription(
                    Imu, IMU_TOPICS[name], functools.partial(self._on_imu, name), SENSOR_QOS)
            elif not enabled and sub is not None:
                self.destroy_subscription(sub)
                del self._imu_subs[name]

    def _apply(self, values: dict) -> None:
        """An accepted change: the estimator restarts with the new geometry and gates."""
        self.estimator = RollEstimator(RollEstimatorConfig.from_params(values))
        self._set_imus(values)
        self.destroy_timer(self._timer)
        self._timer = self.create_timer(1.0 / values["min_publish_rate"], self._on_timer)
        self.get_logger().info("parameters changed: estimator restarted")

    def _on_range(self, side: str, msg: Range) -> None:
        value = float(msg.range)
        # REP 117: a finite reading outside [min_range, max_range] is invalid.
        if math.isfinite(value) and not (msg.min_range <= value <= msg.max_range):
            self.out_of_limits[side] += 1
            value = math.nan
        self.estimator.update(side, value, stamp_to_seconds(msg.header.stamp), float(msg.min_range))
        self._publish(now_seconds(self))

    def _on_imu(self, name: str, msg: Imu) -> None:
        self._take_imu(name, msg)
        self._publish(now_seconds(self))  # one answer per sample, refused or not (as for a range)

    def _take_imu(self, name: str, msg: Imu) -> None:
        stamp = stamp_to_seconds(msg.header.stamp)
        raw = msg.orientation_covariance[0] == -1.0  # REP 145: no orientation estimate
        o, w, a = msg.orientation, msg.angular_velocity, msg.linear_acceleration
        values = (w.x, a.y, a.z) if raw else (o.x, o.y, o.z, o.w)
        reason = self.gates[name].check(msg.header.frame_id, stamp, now_seconds(self), values)
        if reason is not None:
            self.imu_refused += 1
            self.get_logger().warning(f"{name} IMU sample dropped: {reason}", throttle_duration_sec=5.0)
            return
        if raw:
            self.imu_samples += 1
            self.estimator.update_inertial(name, w.x, a.y, a.z, stamp)
            return
        if name != "boom":
            self.imu_refused += 1
            self.get_logger().warning("frame IMU: only raw samples (no orientation) are used",
                                      throttle_duration_sec=5.0)
            return
        try:
            roll = quaternion_roll(o.x, o.y, o.z, o.w)
        except ValueError as exc:
            self.imu_refused += 1
            self.get_logger().warning(f"IMU sample refused: {exc}", throttle_duration_sec=5.0)
            return
        self.imu_samples += 1
        self.estimator.update_imu(roll + self.params["imu_roll_offset"], stamp)

    def _on_timer(self) -> None:
        t = now_seconds(self)
        if t - self._last_publish >= 0.9 / self.params["min_publish_rate"]:
            self._publish(t)

    def _publish(self, t: float) -> None:
        est = self.estimator.estimate(t)
        self._last_publish = t
        msg = BoomRoll()
        msg.header.stamp = seconds_to_stamp(est.stamp)
        msg.header.frame_id = self.params["frame_id"]
        msg.valid = est.valid
        msg.status = est.status
        for name in ("roll_to_ground", "roll_to_ground_rate", "height_left", "height_right",
                     "height_difference", "height_mean", "height_rate", "age_left", "age_right",
                     "boom_roll", "field_slope", "boom_roll_rate", "frame_roll", "frame_roll_rate",
                     "tip_height_left", "tip_height_right", "ground_fit_residual"):
            setattr(msg, name, float(getattr(est, name)))
        msg.sources = int(est.sources)
        msg.sensor_ids = list(est.sensor_ids)
        msg.sensor_y = [float(v) for v in est.sensor_y]
        msg.sensor_heights = [float(v) for v in est.sensor_heights]
        msg.sensor_used = [bool(v) for v in est.sensor_used]
        msg.rejected_left = est.rejected_left
        msg.rejected_right = est.rejected_right
        msg.imu_fused = est.imu_fused
        self._pub.publish(msg)

    def _diagnose(self):
        t = now_seconds(self)
        est = self.estimator.estimate(t)
        counters = self.estimator.counters()
        values = {f"{side}_{k}": v for side, c in counters.items() for k, v in c.items()}
        values.update({f"{side}_out_of_limits": n for side, n in self.out_of_limits.items()})
        values.update(status=STATUS_NAMES[est.status], imu_samples=self.imu_samples,
                      imu_refused=self.imu_refused, imu_fused=est.imu_fused, sources=_sources_text(est.sources))
        for name, gate in self.gates.items():
            values.update({f"{name}_imu_{reason}": n for reason, n in gate.refused.items()})
            values[f"{name}_imu_accepted"] = gate.accepted
            if gate.last_reason:
                values[f"{name}_imu_last_refusal"] = gate.last_reason
        silent = self.estimator.silent_sensors(t)
        values["sensors_silent"] = " ".join(silent) or "none"
        fusion = self.estimator.fusion
        values["gyro_faults"] = fusion.faults
        if fusion.fault is not None:
            values["gyro_fault"] = fusion.fault
        if est.valid:
            values["roll_to_ground"] = f"{est.roll_to_ground:.4f}"
            text = f"{STATUS_NAMES[est.status]}: roll to ground {est.roll_to_ground:+.4f} rad"
            text += f" from {_sources_text(est.sources)}"
            stopped = [f"boom gyro left out: {fusion.fault}"] if fusion.fault is not None else []
            stopped += [f"{name} IMU stopped {t - c.stamp:.2f} s ago" for name, c in self.estimator.inertial.items()
                       if c.stamp is not None and t - c.stamp > self.estimator.config.imu_timeout]
            # an inner sensor gone quiet (dead driver, stalled or unplugged sensor, garbled line) leaves
            # the fit silently otherwise: the estimate goes on from the others, and says so
            stopped += [f"sensor {sid} silent {_age_text(age)}: left out of the ground fit"
                        for sid, age in silent.items()]
            if stopped:
                return WARN, text + "; " + ", ".join(stopped), values
            return (OK if est.status == 0 else WARN), text, values
        missing = [side for side in SIDES if self.estimator.sides[side].height is None]
        if missing:
            return ERROR, f"invalid: no accepted sample yet from {' and '.join(missing)}", values
        outer = [f"{side} {_age_text(silent[side])}" for side in SIDES if side in silent]
        why = f"no accepted sample from {' and '.join(outer)}; " if outer else ""
        return ERROR, (f"invalid ({STATUS_NAMES[est.status]}): {why}last samples {est.age_left:.2f} s / "
                       f"{est.age_right:.2f} s apart, newest {t - est.stamp:.2f} s old"), values


def _age_text(age: float) -> str:
    return "since start" if math.isinf(age) else f"for {age:.1f} s"


def _sources_text(sources: int) -> str:
    names = [name for bit, name in ((1, "ranges"), (2, "boom IMU"), (4, "frame IMU")) if sources & bit]
    return " + ".join(names) or "nothing"


def main(args: list[str] | None = None) -> int:
    return run(RollEstimatorNode, args)


if __name__ == "__main__":
    sys.exit(main())
