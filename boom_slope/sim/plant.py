"""The suspension plant as the simulator sees it.

The simulator needs of a suspension model (the nonlinear models of `boom_slope.models`, or the
reference pendulum below) only this, with state (θ, θ') the boom's absolute roll and its rate and
inputs the tuple (u, u', u'', φ, φ', φ'', a_y, a_z) (actuator coordinate and its rates, frame roll
and its rates, world acceleration of the frame's reference point without gravity):

    evaluate(state, inputs) -> (θ'', F)       F: generalized force the actuator delivers (N or N m)
    rest_state, rest_u                       the boom at rest with the frame level
    boom_pose(θ, u, roll, origin)            world positions of the sensors and tips (a BoomPose)
    kernel.closure(θr, u) (optional)         the boom's centre of gravity: a fast pose (world_points)
    energy(state, inputs, origin, frame_velocity)
    boom_points, frame_height, actuator_range, actuator_unit, name
    reset()                                  (optional) forget warm starts, called at every run's start

`RotaryPendulum` is a small exact model of its own (a slow-active pendulum whose actuator turns the
boom against the rod), used for the simulator's own tests beside the models issue's suspensions: its
linear model is eq. (11) of the reference paper with a1 = a2 = 1 in closed form,

    θ/u = (m r² s² + c s + m g r) / ((I + m r²) s² + c s + m g r),   θ/φ = c s / (same),

which makes it an independent check of the integrator and the closed loop.
"""
from __future__ import annotations

import math

from boom_slope.models.suspension import BoomPose

GRAVITY = 9.80665
POINT_ORDER = ("sensor_left", "sensor_right", "tip_left", "tip_right")  # of SimPlant.world_points


class RotaryPendulum:
    """Boom (mass m, inertia I about its centre of gravity) at the lower end of a massless rod of
    length r that hangs from a pivot on the frame (the frame's reference point); the actuator sets
    the boom's angle to the rod, u = θ - γ (rad). Joint damping c acts on the rod's swing relative to
    the frame, so frame roll reaches the boom only through it (as on a real pendulum)."""

    kind = "rotary_pendulum"
    actuator_unit = "rad"

    def __init__(self, mass: float = 25.0, inertia: float = 33.3, rod_length: float = 0.5,
                 joint_damping: float = 0.0, half_width: float = 2.0, sensor_y: float = 1.8,
                 sensor_z: float = -0.05, frame_height: float = 1.5, stroke: float = 0.35,
                 name: str = "rotary_pendulum", gravity: float = GRAVITY):
        for key, value in (("mass", mass), ("inertia", inertia), ("rod_length", rod_length)):
            if not value > 0.0:
                raise ValueError(f"RotaryPendulum: {key} must be positive, got {value!r}")
        self.m, self.inertia, self.r, self.c = float(mass), float(inertia), float(rod_length), float(joint_damping)
        self.g = float(gravity)
        self.name = name
        self.frame_height = float(frame_height)
        self.actuator_range = (-float(stroke), float(stroke))
        self.rest_u = 0.0
        self.rest_state = (0.0, 0.0)
        self.boom_points = {"tip_left": (half_width, 0.0), "tip_right": (-half_width, 0.0),
                            "sensor_left": (sensor_y, sensor_z), "sensor_right": (-sensor_y, sensor_z)}
        self._mr2 = self.m * self.r * self.r
        self._total = self.inertia + self._mr2

    def evaluate(self, state, inputs) -> tuple[float, float]:
        theta, theta_dot = state
        u, ud, udd, _phi, phid, _phidd, ay, az = inputs
        gamma = theta - u
        gamma_dot = theta_dot - ud
        mr = self.m * self.r
        gdd = (-mr * (ay * math.cos(gamma) + (az + self.g) * math.sin(gamma))
               - self.c * (gamma_dot - phid) - self.inertia * udd) / self._total
        thdd = gdd + udd
        return thdd, self.inertia * thdd

    def derivatives(self, t, state, inputs):
        return state[1], self.evaluate(state, inputs)[0]

    def linear_coefficients(self) -> dict[str, tuple[float, ...]]:
        """θ/u and θ/φ numerator and the common denominator, highest power first."""
        mgr = self.m * self.g * self.r
        return {"num_u": (self._mr2, self.c, mgr), "num_phi": (0.0, self.c, 0.0), "den": (self._total, self.c, mgr)}

    def energy(self, state, inputs, origin=(0.0, 0.0), frame_velocity=(0.0, 0.0)) -> float:
        theta, theta_dot = state
        u, ud = inputs[0], inputs[1]
        gamma, gamma_dot = theta - u, theta_dot - ud
        vy = frame_velocity[0] + self.r * math.cos(gamma) * gamma_dot
        vz = frame_velocity[1] + self.r * math.sin(gamma) * gamma_dot
        z = origin[1] - self.r * math.cos(gamma)
        return 0.5 * self.m * (vy * vy + vz * vz) + 0.5 * self.inertia * theta_dot ** 2 + self.m * self.g * z

    def boom_pose(self, theta: float, u: float, roll: float = 0.0, origin=(0.0, 0.0)) -> BoomPose:
        gamma = theta - u
        cy, cz = self.r * math.sin(gamma), -self.r * math.cos(gamma)
        cr, sr = math.cos(roll), math.sin(roll)
        frame_c = (cr * cy + sr * cz, -sr * cy + cr * cz)
        wy, wz = origin[0] + cy, origin[1] + cz
        ct, st = math.cos(theta), math.sin(theta)
        pts = {k: (wy + ct * py - st * pz, wz + st * py + ct * pz) for k, (py, pz) in self.boom_points.items()}
        return BoomPose(theta, frame_c, (wy, wz), **pts)


class SimPlant:
    """A suspension model prepared for the closed loop: its evaluation, rest, geometry and the
    actuator's effective inertia m_u = ∂F/∂u'' at rest (F is affine in u'')."""

    def __init__(self, model, name: str | None = None):
        self.model = model
        self.name = name or getattr(model, "name", type(model).__name__)
        # a boom_slope.models Suspension forwards evaluate() to its fast path: call that directly
        fast = getattr(model, "fast", None)
        self.evaluate = fast.evaluate if callable(getattr(fast, "evaluate", None)) else model.evaluate
        self.rest_state = tuple(model.rest_state)
        self.rest_u = float(model.rest_u)
        self.boom_pose = model.boom_pose
        points = model.boom_points
        self.sensor_y = (points["sensor_left"][0], points["sensor_right"][0])
        self.sensor_z = (points["sensor_left"][1], points["sensor_right"][1])
        self.tip_y = (points["tip_left"][0], points["tip_right"][0])
        self.frame_height = float(getattr(model, "frame_height", None) or model.params["frame_height"])
        self.actuator_range = tuple(model.actuator_range)
        self.actuator_unit = model.actuator_unit
        rest_inputs = (self.rest_u, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        f0 = model.evaluate(self.rest_state, rest_inputs)[1]
        f1 = model.evaluate(self.rest_state, (self.rest_u, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0))[1]
        self.load_inertia = abs(f1 - f0)
        self.rest_force = f0
        pose = model.boom_pose(self.rest_state[0], self.rest_u, 0.0, (0.0, self.frame_height))
        # the sensors' height over level ground at rest: the nominal height of their footprint
        self.sensor_rest_height = 0.5 * (pose.sensor_left[1] + pose.sensor_right[1])
        # world_points: the closure and the boom's points directly when the model has a kernel
        # (the same arithmetic as Suspension.boom_pose, without building the pose)
        kernel = getattr(model, "kernel", None)
        self._closure = kernel.closure if callable(getattr(kernel, "closure", None)) else None
        # a cable suspension's tensions in motion (boom_slope.models.cables), None for the others
        tensions = getattr(model, "cable_tensions", None)
        self.has_cables = getattr(model, "kind", None) == "cable" and callable(tensions)
        self.cable_tensions = tensions if self.has_cables else None
        # a look at the pose that leaves a warm-started kernel as it was (tip contact's every-step check)
        self._peek = getattr(kernel, "peek_closure", None) or self._closure
        self._points = tuple(complex(float(points[k][0]), float(points[k][1])) for k in POINT_ORDER)

    def world_points(self, theta: float, u: float, roll: float, origin_y: float, origin_z: float):
        """World positions y + i z of the left and right sensors and the left and right tips for boom
        roll θ, actuator u, frame roll φ and the frame's reference point; equal to `boom_pose`'s."""
        return self._points_through(self._closure, theta, u, roll, origin_y, origin_z)

    def peek_points(self, theta: float, u: float, roll: float, origin_y: float, origin_z: float):
        """`world_points` without touching the model's warm start: the later solves' bits stay as
        they would have been without this look."""
        return self._points_through(self._peek, theta, u, roll, origin_y, origin_z)

    def _points_through(self, closure, theta: float, u: float, roll: float, origin_y: float, origin_z: float):
        if closure is None:
            pose = self.boom_pose(theta, u, roll, (origin_y, origin_z))
            return tuple(complex(*getattr(pose, k)) for k in POINT_ORDER)
        c = closure(theta - roll, u)
        cg = complex(float(origin_y), float(origin_z)) + complex(math.cos(roll), math.sin(roll)) * c
        boom = complex(math.cos(theta), math.sin(theta))
        sl, sr, tl, tr = self._points
        return cg + boom * sl, cg + boom * sr, cg + boom * tl, cg + boom * tr

    def reset(self) -> None:
        """Forget the model's warm starts (its `reset()`, when it keeps any): the same calls then give
        the same bits. The simulator calls it at the start of every run."""
        reset = getattr(self.model, "reset", None)
        if reset is not None:
            reset()

    def energy(self, state, inputs, origin=(0.0, 0.0), frame_velocity=(0.0, 0.0)) -> float:
        return self.model.energy(state, inputs, origin, frame_velocity)
