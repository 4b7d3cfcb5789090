"""Absolute boom roll from a boom IMU (sensor_msgs/Imu), pure.

An IMU that fuses its own orientation gives the roll directly (`quaternion_roll`). One that gives
only rates and accelerations (orientation_covariance[0] == -1, REP 145) goes through
`ComplementaryRollFilter`: the gyro's roll rate integrated, pulled towards the accelerometer's
gravity direction with time constant `tau`, so the boom's own swinging (which tilts the apparent
gravity) is trusted to the gyro and only the slow part to the accelerometer.

REP 103: a roll of phi about x (forward) lifts the left side. At rest an accelerometer measures
the reaction to gravity, (0, g sin phi, g cos phi) in the body frame, so phi = atan2(a_y, a_z).
"""
from __future__ import annotations

import math


def quaternion_roll(x: float, y: float, z: float, w: float) -> float:
    """Roll (rotation about x, Z-Y-X Euler convention) of the unit quaternion (x, y, z, w)."""
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not norm > 0 or not math.isfinite(norm):
        raise ValueError(f"not an orientation: quaternion ({x}, {y}, {z}, {w})")
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))


def accelerometer_roll(a_y: float, a_z: float) -> float:
    return math.atan2(a_y, a_z)


class ComplementaryRollFilter:
    """Roll from gyro x-rate and accelerometer (y, z); `update` returns the roll after the sample.

    `lever` (y, z) [m, body axes] is where the IMU sits from the axis its body rolls about. Rolling
    there moves the IMU: its accelerometer adds the tangential (roll acceleration x lever) and the
    centripetal (-rate^2 lever) acceleration to gravity, which tilts the apparent gravity by
    lever_z roll''/g (a frame IMU 1.5 m above a tractor's tyres, rocking by 1 mrad at 1 Hz, reads
    6 mrad). Both are taken out with the gyro's rate and its difference between samples: that
    difference is the roll acceleration half a sample back, so the accelerometer is read there too
    (the mean of its last two samples; a half-sample delay of the slow gravity pull, nothing else)."""

    def __init__(self, tau: float = 1.0, lever: tuple[float, float] = (0.0, 0.0)):
        if not tau > 0:
            raise ValueError(f"tau must be > 0 s, got {tau!r}")
        self.tau = tau
        self.lever = (float(lever[0]), float(lever[1]))
        self.roll: float | None = None
        self.stamp: float | None = None
        self._previous: tuple[float, float, float] | None = None  # the last sample's gyro x, a_y, a_z

    def update(self, gyro_x: float, a_y: float, a_z: float, stamp: float) -> float:
        r_y, r_z = self.lever
        previous, self._previous = self._previous, (gyro_x, a_y, a_z)
        if (r_y or r_z) and previous is not None and self.stamp is not None and stamp > self.stamp:
            # half a sample back: the roll acceleration's difference, the rate's and the forces' means
            rate0, a_y0, a_z0 = previous
            roll_acc = (gyro_x - rate0) / (stamp - self.stamp)
            rate = 0.5 * (gyro_x + rate0)
            a_y = 0.5 * (a_y + a_y0) + roll_acc * r_z + rate * rate * r_y
            a_z = 0.5 * (a_z + a_z0) - roll_acc * r_y + rate * rate * r_z
        measured = accelerometer_roll(a_y, a_z)
        if self.roll is None or self.stamp is None or stamp <= self.stamp:
            if self.roll is None:
                self.roll = measured
            self.stamp = stamp if self.stamp is None else max(self.stamp, stamp)
            return self.roll
        dt = stamp - self.stamp
        alpha = self.tau / (self.tau + dt)
        self.roll = alpha * (self.roll + gyro_x * dt) + (1.0 - alpha) * measured
        self.stamp = stamp
        return self.roll


SOURCE_RANGES = 1     # boom_slope_msgs/BoomRoll.SOURCE_RANGES
SOURCE_BOOM_IMU = 2   # BoomRoll.SOURCE_BOOM_IMU
SOURCE_FRAME_IMU = 4  # BoomRoll.SOURCE_FRAME_IMU
IMU_SOURCES = {"boom": SOURCE_BOOM_IMU, "frame": SOURCE_FRAME_IMU}


class InertialChannel:
    """One IMU's raw samples (gyro x, accelerometer y and z) as the estimator keeps them: the latest
    roll rate and its stamp, the absolute roll from `ComplementaryRollFilter`, and what was refused.

    A sample is refused (counted, nothing changes) when a value is not finite or its stamp is older
    than the latest accepted one."""

    def __init__(self, tau: float = 1.0, lever: tuple[float, float] = (0.0, 0.0)):
        self.filter = ComplementaryRollFilter(tau, lever)
        self.rate: float | None = None
        self.roll: float | None = None
        self.stamp: float | None = None
        self.accepted = 0
        self.invalid = 0
        self.out_of_order = 0

    def update(self, gyro_x: float, accel_y: float, accel_z: float, stamp: float) -> bool:
        if not all(math.isfinite(v) for v in (gyro_x, accel_y, accel_z, stamp)):
            self.invalid += 1
            return False
        if self.stamp is not None and stamp <= self.stamp:
            self.out_of_order += 1
            return False
        if accel_y == 0.0 and accel_z == 0.0:
            self.invalid += 1  # no gravity at all: not an accelerometer reading
            return False
        self.roll = self.filter.update(gyro_x, accel_y, accel_z, stamp)
        self.rate = gyro_x
        self.stamp = stamp
        self.accepted += 1
        return True

    def fresh(self, t: float, timeout: float) -> bool:
        return self.stamp is not None and abs(t - self.stamp) <= timeout

    def counters(self) -> dict[str, int]:
        return {"accepted": self.accepted, "invalid": self.invalid, "out_of_order": self.out_of_order}


class ImuInputGate:
    """What the roll estimator node checks of a sensor_msgs/Imu before it reaches the estimator: every
    refusal counted by its reason (`refused`) and the latest reason kept (`last_reason`), nothing else
    changes. `expected_frame_id` empty accepts any frame."""

    REASONS = ("not_finite", "wrong_frame_id", "from_the_future", "too_old")

    def __init__(self, expected_frame_id: str = "", max_future: float = 0.1, max_age: float = 1.0):
        self.expected_frame_id = expected_frame_id
        self.max_future = max_future
        self.max_age = max_age
        self.refused = {reason: 0 for reason in self.REASONS}
        self.accepted = 0
        self.last_reason = ""

    def check(self, frame_id: str, stamp: float, now: float, values) -> str | None:
        """The reason to drop the sample, or None (then it is counted as accepted)."""
        reason = None
        if self.expected_frame_id and frame_id != self.expected_frame_id:
            reason = "wrong_frame_id"
            text = f"frame_id {frame_id!r}, expected {self.expected_frame_id!r}"
        elif not all(math.isfinite(v) for v in values) or not math.isfinite(stamp):
            reason, text = "not_finite", "a value is NaN or infinite"
        elif stamp > now + self.max_future:
            reason, text = "from_the_future", f"stamped {stamp - now:.3f} s in the future"
        elif stamp < now - self.max_age:
            reason, text = "too_old", f"stamped {now - stamp:.3f} s in the past"
        if reason is None:
            self.accepted += 1
            return None
        self.refused[reason] += 1
        self.last_reason = text
        return text
