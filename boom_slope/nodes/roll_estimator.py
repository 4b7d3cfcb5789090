"""`roll_estimator`: left and right ranges (+ optional boom IMU) -> roll/estimate (BoomRoll).

Publishes on every range sample (lowest latency) and at least at `min_publish_rate`, so that a
sensor falling silent shows as a stale, invalid estimate rather than as no news. The estimation
is `boom_slope.estimation.RollEstimator`'s; this node converts messages.
"""
from __future__ import annotations

import math
import sys

from boom_slope_msgs.msg import BoomRoll
from rclpy.node import Node
from sensor_msgs.msg import Imu, Range

from boom_slope.estimation.imu import ComplementaryRollFilter, quaternion_roll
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
    IMU,
    NODE_ROLL_ESTIMATOR,
    ROLL_ESTIMATE,
    SIDES,
    range_topic,
)

NODE_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("use_imu", False, "fuse a boom IMU (imu/data) for absolute boom roll and the field slope"),
    ParamSpec("imu_roll_offset", 0.0, "added to the IMU's roll: its mounting misalignment about x", unit="rad",
              minimum=-0.5, maximum=0.5),
    ParamSpec("imu_filter_tau", 1.0, "complementary filter time constant, for an IMU without orientation",
              unit="s", minimum=0.01, maximum=100.0),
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
        self.imu_filter = ComplementaryRollFilter(self.params["imu_filter_tau"])
        self.out_of_limits = {side: 0 for side in SIDES}
        self.imu_samples = 0
        self.imu_refused = 0
        self._last_publish = -math.inf
        self._pub = self.create_publisher(BoomRoll, ROLL_ESTIMATE, RELIABLE_QOS)
        for side in SIDES:
            self.create_subscription(Range, range_topic(side), lambda msg, s=side: self._on_range(s, msg),
                                     SENSOR_QOS)
        self._imu_sub = None
        self._set_imu(self.params["use_imu"])
        self._timer = self.create_timer(1.0 / self.params["min_publish_rate"], self._on_timer)
        self.diagnostics = Diagnostics(self, hardware_id="roll_estimator")
        self.diagnostics.add("estimate", self._diagnose)

    def _set_imu(self, enabled: bool) -> None:
        if enabled and self._imu_sub is None:
            self._imu_sub = self.create_subscription(Imu, IMU, self._on_imu, SENSOR_QOS)
        elif not enabled and self._imu_sub is not None:
            self.destroy_subscription(self._imu_sub)
            self._imu_sub = None

    def _apply(self, values: dict) -> None:
        """An accepted change: the estimator restarts with the new geometry and gates."""
        self.estimator = RollEstimator(RollEstimatorConfig.from_params(values))
        self.imu_filter = ComplementaryRollFilter(values["imu_filter_tau"])
        self._set_imu(values["use_imu"])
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

    def _on_imu(self, msg: Imu) -> None:
        stamp = stamp_to_seconds(msg.header.stamp)
        try:
            if msg.orientation_covariance[0] == -1.0:  # REP 145: no orientation estimate
                roll = self.imu_filter.update(msg.angular_velocity.x, msg.linear_acceleration.y,
                                              msg.linear_acceleration.z, stamp)
            else:
                o = msg.orientation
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
        est = self.estimator.estimate(now_seconds(self))
        counters = self.estimator.counters()
        values = {f"{side}_{k}": v for side, c in counters.items() for k, v in c.items()}
        values.update({f"{side}_out_of_limits": n for side, n in self.out_of_limits.items()})
        values.update(status=STATUS_NAMES[est.status], imu_samples=self.imu_samples,
                      imu_refused=self.imu_refused, imu_fused=est.imu_fused)
        if est.valid:
            values["roll_to_ground"] = f"{est.roll_to_ground:.4f}"
            text = f"{STATUS_NAMES[est.status]}: roll to ground {est.roll_to_ground:+.4f} rad"
            if self.params["use_imu"] and not est.imu_fused:
                return WARN, text + "; IMU enabled but no fresh IMU sample", values
            return (OK if est.status == 0 else WARN), text, values
        missing = [side for side, f in self.estimator.sides.items() if f.height is None]
        if missing:
            return ERROR, f"invalid: no accepted sample yet from {' and '.join(missing)}", values
        return ERROR, (f"invalid ({STATUS_NAMES[est.status]}): last samples {est.age_left:.2f} s / "
                       f"{est.age_right:.2f} s apart, newest {now_seconds(self) - est.stamp:.2f} s old"), values


def main(args: list[str] | None = None) -> int:
    return run(RollEstimatorNode, args)


if __name__ == "__main__":
    sys.exit(main())
