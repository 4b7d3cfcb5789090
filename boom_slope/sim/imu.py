"""Simulated MEMS IMUs: one on the tractor frame (centre section), one on the boom.

Each measures, at its own rate (on the plant step nearest its clock) and `latency` later reaching
the estimator:

* gyro x = the true roll rate of its body + bias + white noise. The white noise has the datasheet's
  noise density N [rad/s/sqrt(Hz)]: a sample averaged over 1/rate has sigma = N sqrt(rate). The bias
  is a turn-on offset (normal, sigma `gyro_initial_bias`, what is left after the start-up
  calibration) plus a first-order Gauss-Markov process of sigma `gyro_bias_instability` and
  correlation time `gyro_bias_time` (how a datasheet's bias instability is usually simulated).
* accelerometer y, z = the specific force at its mounting point in body axes: the point's world
  acceleration minus gravity, so at rest (0, g sin(roll), g cos(roll)) and on a curve or a swinging
  boom the lateral and centripetal accelerations tilt the apparent gravity; plus a constant bias per
  axis (normal, sigma `accel_bias`) and white noise of density `accel_noise_density`.

The frame IMU's point is the frame's boom pivot point plus `frame_mount` (frame axes); its
acceleration is analytic (the frame's motion is an input). The boom IMU sits on the boom's sensor
line at lateral position `boom_mount_y`; its acceleration is the central second difference of that
point's world position over three plant steps, so its sample describes the step before the one it
is taken on (stamped so: the measurement's own time).

Everything random is drawn before the loop from the run's seeded streams (`imu_frame`, `imu_boom`),
so a seed reproduces a run bit for bit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from boom_slope.params import ParameterError, ParamSpec
from boom_slope.sim.spec import build

GRAVITY = 9.80665
IMU_NAMES = ("frame", "boom")


@dataclass(frozen=True)
class ImuSpec:
    """Both units' error model (one MEMS part on both mounts) and which of them are fitted."""

    frame: bool = False
    boom: bool = False
    rate: float = 100.0
    latency: float = 0.005
    gyro_noise_density: float = 8.7e-5
    gyro_bias_instability: float = 5e-5
    gyro_bias_time: float = 100.0
    gyro_initial_bias: float = 2e-3
    accel_noise_density: float = 6e-4
    accel_bias: float = 0.02
    frame_mount: tuple[float, float] = (0.0, 0.0)
    boom_mount_y: float = 0.0

    SPECS = (
        ParamSpec("frame", False, "a frame (centre-section) IMU is fitted"),
        ParamSpec("boom", False, "a boom IMU is fitted"),
        ParamSpec("rate", 100.0, "output data rate (sampled on the plant step nearest its clock)", "Hz", 1.0, 2000.0),
        ParamSpec("latency", 0.005, "from the measurement to the sample reaching the estimator", "s", 0.0, 0.5),
        ParamSpec("gyro_noise_density", 8.7e-5, "gyro rate noise density", "rad/s/sqrt(Hz)", 0.0, 0.1),
        ParamSpec("gyro_bias_instability", 5e-5, "sigma of the gyro's slowly wandering bias", "rad/s", 0.0, 0.5),
        ParamSpec("gyro_bias_time", 100.0, "correlation time of the wandering bias", "s", 0.1, 1e6),
        ParamSpec("gyro_initial_bias", 2e-3, "sigma of the gyro's turn-on bias", "rad/s", 0.0, 0.5),
        ParamSpec("accel_noise_density", 6e-4, "accelerometer noise density", "m/s^2/sqrt(Hz)", 0.0, 1.0),
        ParamSpec("accel_bias", 0.02, "sigma of each accelerometer axis' constant bias", "m/s^2", 0.0, 2.0),
        ParamSpec("frame_mount", [0.0, 0.0], "frame IMU's position [y, z] from the boom's pivot point on the "
                  "frame, frame axes", "m"),
        ParamSpec("boom_mount_y", 0.0, "boom IMU's lateral position on the boom's sensor line", "m", -30.0, 30.0),
    )

    @classmethod
    def from_mapping(cls, values, path: str = "imu") -> ImuSpec:
        spec = build(cls, cls.SPECS, values, path)
        if len(spec.frame_mount) != 2 or not all(math.isfinite(float(v)) for v in spec.frame_mount):
            raise ParameterError(f"{path}.frame_mount", f"{list(spec.frame_mount)!r} is not [y, z] in metres")
        return spec

    @property
    def fitted(self) -> tuple[str, ...]:
        return tuple(name for name in IMU_NAMES if getattr(self, name))


def specific_force(acc_y: float, acc_z: float, roll: float) -> tuple[float, float]:
    """What an accelerometer rolled by `roll` measures [m/s^2], body y and z, for a world acceleration
    (acc_y, acc_z) of its point (z up): the acceleration minus gravity, in body axes."""
    s, c = math.sin(roll), math.cos(roll)
    up = acc_z + GRAVITY
    return acc_y * c + up * s, -acc_y * s + up * c


class SimulatedImu:
    """One unit's samples over a run: `steps` (plant steps it samples on), `measure(i, ...)`."""

    def __init__(self, spec: ImuSpec, name: str, n_steps: int, h: float, rng: np.random.Generator):
        self.spec, self.name, self.h = spec, name, h
        period = 1.0 / spec.rate
        # on the plant step nearest each sample time; at most one sample a step
        steps = np.unique(np.round(np.arange(0.0, n_steps * h + 0.5 * h, period) / h).astype(int))
        self.steps = [int(s) for s in steps if s <= n_steps]
        m = len(self.steps)
        rate = spec.rate
        dt = period
        self.gyro_noise = (spec.gyro_noise_density * math.sqrt(rate) * rng.standard_normal(m)).tolist()
        # Gauss-Markov bias: b[i+1] = a b[i] + sigma sqrt(1 - a^2) w[i], started stationary
        a = math.exp(-dt / spec.gyro_bias_time)
        w = rng.standard_normal(m)
        wander = np.empty(m)
        b = spec.gyro_bias_instability * w[0] if m else 0.0
        drive = spec.gyro_bias_instability * math.sqrt(1.0 - a * a)
        for i in range(m):
            wander[i] = b
            b = a * b + drive * w[i]
        initial = spec.gyro_initial_bias * float(rng.standard_normal())
        self.gyro_bias = (initial + wander).tolist()
        sigma_a = spec.accel_noise_density * math.sqrt(rate)
        self.accel_noise = (sigma_a * rng.standard_normal((m, 2))).tolist()
        self.accel_bias = tuple(spec.accel_bias * rng.standard_normal(2))
        self.latency = spec.latency

    def measure(self, i: int, rate: float, acc_y: float, acc_z: float, roll: float) -> tuple[float, float, float]:
        """Sample i: (gyro x [rad/s], accelerometer y, z [m/s^2]) of a body rolling at `rate`, rolled
        by `roll`, its point accelerating by (acc_y, acc_z) in the world."""
        f_y, f_z = specific_force(acc_y, acc_z, roll)
        n_y, n_z = self.accel_noise[i]
        return (rate + self.gyro_bias[i] + self.gyro_noise[i],
                f_y + self.accel_bias[0] + n_y, f_z + self.accel_bias[1] + n_z)


def frame_point_acceleration(acc_y: float, acc_z: float, roll: float, rate: float, roll_acc: float,
                             mount: tuple[float, float]) -> tuple[float, float]:
    """World acceleration of a point fixed to the frame at `mount` (frame axes) from the frame's pivot
    point, which accelerates by (acc_y, acc_z): a + roll'' x r - roll'^2 r."""
    ry, rz = mount
    if ry == 0.0 and rz == 0.0:
        return acc_y, acc_z
    s, c = math.sin(roll), math.cos(roll)
    wy, wz = c * ry - s * rz, s * ry + c * rz  # r in world axes
    return acc_y - roll_acc * wz - rate * rate * wy, acc_z + roll_acc * wy - rate * rate * wz




class ImuSampler:
    """The fitted IMUs of a run sampled from a `Physics`, one call a plant step (before it advances):
    `step()` returns the samples taken now as (name, gyro_x, accel_y, accel_z, stamp, arrival step)."""

    def __init__(self, physics, imus: dict[str, SimulatedImu]):
        self.physics = physics
        self.imus = imus
        self.h = physics.h
        plant = physics.plant
        y_left, y_right = plant.sensor_y
        boom = imus.get("boom")
        self._boom_w = 0.0 if boom is None else (boom.spec.boom_mount_y - y_right) / (y_left - y_right)
        # (due step, sample index) per unit; the boom's sample on step k describes step k - 1
        self._next = {name: 0 for name in imus}
        self._history: list = []  # the boom mount's (position, roll, rate) of the last three steps
        self._delay = {name: max(0, round(imu.latency / self.h)) for name, imu in imus.items()}

    def step(self) -> list[tuple[str, float, float, float, float, int]]:
        phys = self.physics
        k = phys.k
        out = []
        if "boom" in self.imus:
            p_left, p_right = phys._pose()[:2]
            mount = p_right + (p_left - p_right) * self._boom_w
            hist = self._history
            hist.append((mount, phys.theta, phys.omega))
            if len(hist) > 3:
                del hist[0]
        for name, imu in self.imus.items():
            i = self._next[name]
            if i >= len(imu.steps) or imu.steps[i] != k:
                continue
            self._next[name] = i + 1
            if name == "frame":
                j = 2 * k
                roll, rate = phys.roll[j], phys.roll_r[j]
                acc = frame_point_acceleration(phys.acc_y[j], phys.acc_z[j], roll, rate, phys.roll_a[j],
                                               imu.spec.frame_mount)
                measured_k = k
            else:
                if len(self._history) < 3:
                    continue  # the boom's acceleration needs the steps either side
                (p0, _, _), (p1, roll, rate), (p2, _, _) = self._history
                a = (p2 - 2.0 * p1 + p0) / (self.h * self.h)
                acc = (a.real, a.imag)
                measured_k = k - 1
            gyro, ay, az = imu.measure(i, rate, acc[0], acc[1], roll)
            out.append((name, gyro, ay, az, measured_k * self.h, max(k, measured_k + self._delay[name])))
        return out


def make_imus(spec: ImuSpec, n_steps: int, h: float, streams: dict) -> dict[str, SimulatedImu]:
    """The fitted units of `spec`, each with its own seeded stream (`imu_<name>`)."""
    return {name: SimulatedImu(spec, name, n_steps, h, streams[f"imu_{name}"]) for name in spec.fitted}


__all__ = ["GRAVITY", "IMU_NAMES", "ImuSampler", "ImuSpec", "SimulatedImu", "frame_point_acceleration",
           "make_imus", "specific_force"]
