"""Open-loop signals: everything the closed loop does not change, computed vectorised before it runs.

The frame's motion (roll, its rates, the reference point's position and acceleration) on the grid of
half plant steps (the RK4 stages need the midpoints); the ground under each sensor and boom tip,
the field's slope, distance and speed on the plant steps; and each sensor's ping times and error
draws. All random numbers come from independent streams of one `numpy.random.SeedSequence`, so a
seed reproduces a run bit for bit and changing one part (e.g. the sensor noise) leaves the others'
draws alone.

Height sensors: the left and the right one, and those between them (`Geometry.inner`, the preset's
`sensors.inner`: 2 to 6 in all). Each inner sensor has its own streams (pings, canopy echoes, its
canopy line, its ground line), children of the seed's after the fixed ones, so adding sensors leaves
every draw of the two-sensor run as it was: its ground line is drawn given the others' (see
`field.Roughness.lines`), on the same field.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from boom_slope.sim.field import Field
from boom_slope.sim.rigs import PlateSegments, Shaker, Slant
from boom_slope.sim.tractor import Tractor, frame_kinematics
from boom_slope.sim.ultrasonic import UltrasonicSensor

SIDES = ("left", "right")
# appended streams leave the earlier ones as they were (SeedSequence.spawn children are by index)
STREAMS = ("roughness", "canopy", "canopy_echo", "sensor_left", "sensor_right", "potentiometer", "phases",
           "imu_frame", "imu_boom")


INNER_STREAMS = ("sensor", "canopy_echo", "canopy", "roughness")  # per inner sensor: `<part>_<id>`


def random_streams(seed: int, inner: tuple[str, ...] = ()) -> dict[str, np.random.Generator]:
    """One independent Generator per part of the simulation, from one seed; per inner sensor (ids
    `inner`, left to right) its own four, `<part>_<id>` for the parts of INNER_STREAMS."""
    children = np.random.SeedSequence(seed).spawn(len(STREAMS) + len(inner))
    out = {name: np.random.default_rng(child) for name, child in zip(STREAMS, children)}
    for sensor_id, child in zip(inner, children[len(STREAMS):]):
        out.update({f"{part}_{sensor_id}": np.random.default_rng(c)
                    for part, c in zip(INNER_STREAMS, child.spawn(len(INNER_STREAMS)))})
    return out


@dataclass(frozen=True)
class Geometry:
    """Where the boom's points are, laterally (boom frame, at rest), and how high the frame stands."""

    sensor_y: tuple[float, float]
    tip_y: tuple[float, float]
    frame_height: float
    sensor_height: float  # the sensors' height over level ground at rest
    # the height sensors between the left and the right one: (id, y), left to right, on the line
    # through the outer two sensors (the boom is rigid: their points follow from the outer two's)
    inner: tuple[tuple[str, float], ...] = ()

    @property
    def sensor_ids(self) -> tuple[str, ...]:
        """Every height sensor: left, right, then the inner ones (the order of OpenLoop.pings)."""
        return (*SIDES, *(sensor_id for sensor_id, _ in self.inner))

    def sensor_positions(self) -> dict[str, float]:
        return {"left": self.sensor_y[0], "right": self.sensor_y[1], **dict(self.inner)}


@dataclass
class Pings:
    """One sensor's pings: plant-step indices and, per ping, the error draws (see ultrasonic.py)."""

    steps: np.ndarray
    outcome: np.ndarray
    noise: np.ndarray
    fraction: np.ndarray
    canopy_echo: np.ndarray


@dataclass
class OpenLoop:
    h: float
    n_steps: int
    half: dict[str, np.ndarray]  # frame motion on the half-step grid (2 n + 1 samples)
    steps: dict[str, np.ndarray]  # per plant step (n + 1): field_slope, distance, speed, ground lines
    line_y: dict[str, float]  # lateral position of each ground line
    pings: dict[str, Pings]
    initial_roll: float | None = None  # boom's absolute roll at t = 0 (None: at equilibrium)
    notes: dict = field(default_factory=dict)

    @property
    def duration(self) -> float:
        return self.n_steps * self.h


def schedule_pings(sensor: UltrasonicSensor, n_steps: int, h: float, rng: np.random.Generator,
                   echo_rng: np.random.Generator, canopy_probability: float | None) -> Pings:
    """Free-running pings every 1/rate from a random phase, on the nearest plant step."""
    phase = rng.random() * sensor.period
    count = math.floor((n_steps * h - phase) / sensor.period) + 1 if n_steps * h >= phase else 0
    times = phase + np.arange(count) * sensor.period
    steps = np.minimum(np.round(times / h).astype(np.int64), n_steps)
    steps = np.unique(steps)
    outcome, noise, fraction = sensor.draw_errors(steps.size, rng)
    if canopy_probability is None:
        echo = np.zeros(steps.size, dtype=bool)
    else:
        echo = echo_rng.random(steps.size) < canopy_probability
    return Pings(steps, outcome, noise, fraction, echo)


def _ground_plane(slope: np.ndarray, through_y: float, through_z, y: float) -> np.ndarray:
    return through_z + (y - through_y) * np.tan(slope)


def field_drive(field_: Field, tractor: Tractor, geometry: Geometry, sensors: dict[str, UltrasonicSensor],
                duration: float, h: float, streams: dict[str, np.random.Generator]) -> OpenLoop:
    n = round(duration / h)
    t_half = np.arange(2 * n + 1) * (0.5 * h)
    kin = field_.kinematics(t_half)
    s = kin["distance"]
    offset = tractor.boom_offset
    b = tractor.half_track
    rough = field_.roughness
    names = ["wheel_left", "wheel_right", "sensor_left", "sensor_right", "tip_left", "tip_right"]
    lateral = np.array([b, -b, geometry.sensor_y[0], geometry.sensor_y[1], geometry.tip_y[0], geometry.tip_y[1]])
    start = -offset - 5.0  # the boom starts behind the tractor
    inner = geometry.inner
    names += [f"sensor_{sensor_id}" for sensor_id, _ in inner]
    added = tuple((y, streams[f"roughness_{sensor_id}"]) for sensor_id, y in inner)
    grid_s, z = rough.lines(lateral, float(s[-1]) - start + 5.0, streams["roughness"], added)
    lateral = np.concatenate([lateral, [y for _, y in inner]])
    grid_s = grid_s + start
    z[0] = tractor.wheel_filter(z[0], rough.spacing)
    z[1] = tractor.wheel_filter(z[1], rough.spacing)
    for i, sensor_id in ((2, "left"), (3, "right"), *((6 + j, sid) for j, (sid, _) in enumerate(inner))):
        z[i] = sensors[sensor_id].footprint_filter(z[i], rough.spacing, geometry.sensor_height)
    canopy = list(field_.canopy.lines(2, grid_s.size, rough.spacing, streams["canopy"]))
    canopy += [field_.canopy.lines(1, grid_s.size, rough.spacing, streams[f"canopy_{sensor_id}"])[0]
               for sensor_id, _ in inner]
    # cross-slope under the tractor and under the boom (the boom is `offset` behind)
    hill = field_.slope.at
    slope_tractor = np.arctan(np.tan(hill(s)) * np.cos(kin["heading"]))
    slope_boom = np.arctan(np.tan(hill(s - offset)) * np.cos(kin["heading"]))
    wheel = [np.interp(s, grid_s, z[i]) + lateral[i] * np.tan(slope_tractor) for i in (0, 1)]
    motion = tractor.motion(t_half, wheel[0], wheel[1], kin["lateral_acceleration"], geometry.frame_height)
    half = {k: motion[k] for k in ("frame_roll", "frame_roll_rate", "frame_roll_acceleration", "frame_y",
                                   "frame_z", "frame_acc_y", "frame_acc_z")}
    even = slice(0, None, 2)
    s_boom = s[even] - offset
    steps = {"field_slope": slope_boom[even], "distance": s[even], "speed": kin["speed"][even],
             "heading": kin["heading"][even]}
    line_y = {}
    for i, name in enumerate(names[2:], start=2):
        steps[f"{name}_z"] = np.interp(s_boom, grid_s, z[i]) + lateral[i] * np.tan(slope_boom[even])
        steps[f"{name}_slope"] = slope_boom[even]
        line_y[name] = float(lateral[i])
    for k, side in enumerate(geometry.sensor_ids):
        steps[f"canopy_{side}"] = np.interp(s_boom, grid_s, canopy[k]) if field_.canopy.present else np.zeros(n + 1)
    probability = field_.canopy.echo_probability if field_.canopy.present else None
    pings = {side: schedule_pings(sensors[side], n, h, streams[f"sensor_{side}"], streams["canopy_echo"], probability)
             for side in SIDES}
    pings.update({side: schedule_pings(sensors[side], n, h, streams[f"sensor_{side}"], streams[f"canopy_echo_{side}"],
                                       probability) for side, _ in inner})
    notes = {"tractor_roll_frequency": tractor.roll_frequency, "roughness_std": math.sqrt(rough.variance())}
    return OpenLoop(h, n, half, steps, line_y, pings, None, notes)


def _static_frame(n: int, geometry: Geometry, roll: np.ndarray, roll1: np.ndarray, roll2: np.ndarray,
                  axis_height: float) -> dict[str, np.ndarray]:
    zeros = np.zeros_like(roll)
    motion = frame_kinematics(roll, roll1, roll2, zeros + axis_height, zeros, zeros,
                              geometry.frame_height - axis_height)
    return {k: motion[k] for k in ("frame_roll", "frame_roll_rate", "frame_roll_acceleration", "frame_y",
                                   "frame_z", "frame_acc_y", "frame_acc_z")}


def _rig_lines(steps: dict, line_y: dict, geometry: Geometry, slope_at: np.ndarray, through_y, through_z,
               local_slope: dict | None = None) -> None:
    """Ground lines on a plane of slope `slope_at` through (through_y, through_z) (or, for the plates,
    the plate heights), with the canopy absent."""
    for name, y in (("sensor_left", geometry.sensor_y[0]), ("sensor_right", geometry.sensor_y[1]),
                    ("tip_left", geometry.tip_y[0]), ("tip_right", geometry.tip_y[1]),
                    *((f"sensor_{sensor_id}", y) for sensor_id, y in geometry.inner)):
        line_y[name] = float(y)
        if local_slope is not None and name in local_slope:
            steps[f"{name}_z"], steps[f"{name}_slope"] = local_slope[name]
        else:
            steps[f"{name}_z"] = _ground_plane(slope_at, through_y, through_z, y)
            steps[f"{name}_slope"] = slope_at
    n1 = slope_at.size
    for side in geometry.sensor_ids:
        steps[f"canopy_{side}"] = np.zeros(n1)


def _rig_pings(sensors, n, h, streams, geometry: Geometry):
    pings = {side: schedule_pings(sensors[side], n, h, streams[f"sensor_{side}"], streams["canopy_echo"], None)
             for side in SIDES}
    pings.update({side: schedule_pings(sensors[side], n, h, streams[f"sensor_{side}"], streams[f"canopy_echo_{side}"],
                                       None) for side, _ in geometry.inner})
    return pings


def shaker(rig: Shaker, geometry: Geometry, sensors, duration: float, h: float, streams) -> OpenLoop:
    n = round(duration / h)
    t_half = np.arange(2 * n + 1) * (0.5 * h)
    phi, phi1, phi2 = rig.roll(t_half, duration)
    half = _static_frame(n, geometry, phi, phi1, phi2, rig.roll_axis_height)
    even = slice(0, None, 2)
    p = phi[even]
    # the table's plane: the floor line z = 0 turned about the roll axis (0, z_a)
    za = rig.roll_axis_height
    through_y, through_z = za * np.sin(p), za - za * np.cos(p)
    steps = {"field_slope": p, "distance": np.zeros(n + 1), "speed": np.zeros(n + 1),
             "frequency": rig.frequency(t_half[even], duration)}
    line_y: dict[str, float] = {}
    _rig_lines(steps, line_y, geometry, p, through_y, through_z)
    return OpenLoop(h, n, half, steps, line_y, _rig_pings(sensors, n, h, streams, geometry))


def plates(rig: PlateSegments, geometry: Geometry, sensors, duration: float, h: float, streams) -> OpenLoop:
    n = round(duration / h)
    t_half = np.arange(2 * n + 1) * (0.5 * h)
    zeros = np.zeros_like(t_half)
    half = _static_frame(n, geometry, zeros, zeros, zeros, 0.0)
    t = t_half[::2]
    left, right = rig.heights(t)
    yl, yr = geometry.sensor_y
    slope = np.arctan2(left - right, yl - yr)  # the plane through both plates
    flat = np.zeros_like(t)
    steps = {"field_slope": slope, "distance": np.zeros(n + 1), "speed": np.zeros(n + 1)}
    line_y: dict[str, float] = {}
    _rig_lines(steps, line_y, geometry, slope, yr, right,
               local_slope={"sensor_left": (left, flat), "sensor_right": (right, flat)})
    return OpenLoop(h, n, half, steps, line_y, _rig_pings(sensors, n, h, streams, geometry))


def slant(rig: Slant, geometry: Geometry, sensors, duration: float, h: float, streams) -> OpenLoop:
    n = round(duration / h)
    t_half = np.arange(2 * n + 1) * (0.5 * h)
    phi, phi1, phi2 = rig.roll(t_half)
    half = _static_frame(n, geometry, phi, phi1, phi2, 0.0)  # rolling about its ground contact
    slope = phi[::2].copy()
    steps = {"field_slope": slope, "distance": np.zeros(n + 1), "speed": np.zeros(n + 1)}
    line_y: dict[str, float] = {}
    _rig_lines(steps, line_y, geometry, slope, 0.0, 0.0)
    released = rig.slope + rig.release_roll if rig.ramp_time <= 0.0 else None
    return OpenLoop(h, n, half, steps, line_y, _rig_pings(sensors, n, h, streams, geometry), initial_roll=released)
