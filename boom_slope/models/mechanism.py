"""The generic planar mechanism: bodies, joints, closure solved numerically, Lagrange's equations.

This is the reference every suspension is built on, and what the linear model comes from. It is
written for clarity and independence, not speed (numpy, Newton on the full coordinate set, exact
derivatives from Taylor jets): the fast kernels in `kernels.py` are tested against it.

Coordinates and frames. Everything lives in the vertical plane across the direction of travel,
(y, z) with y to the left and z up (REP 103); angles are positive from +y towards +z, so a positive
roll lifts the left tip. The tractor's frame is a body whose motion is imposed: its reference point
O and its roll φ. Every other body k has world coordinates q_k = (y_k, z_k, angle_k) of its own
origin; the boom's origin is its centre of gravity and its angle is the absolute boom roll θ.

Equations (index-1 form of the constrained Lagrange equations, holonomic and rheonomic):

    M q'' + C_q(q, t)ᵀ λ = Q(q, q')           (Lagrange with multipliers)
    C_q q''             = -γ                   (the closure C(q, t) = 0 differentiated twice)

with M the diagonal mass matrix (massless links have zero rows, the constraints carry them), Q
gravity plus damping, and γ the part of C'' that does not contain q'': the time dependence enters
through the frame's motion and the actuator coordinate u(t), both imposed. γ, C_q and C_t come from
evaluating C on second-order jets. The generalized force the actuator delivers is F = C_uᵀ λ: the
multipliers' virtual work when only u varies.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from . import jet
from .jet import Jet

FRAME = -1  # body index of the tractor's frame (motion imposed)
GRAVITY = 9.80665


class ClosureError(ValueError):
    """The kinematic chain cannot close for the requested actuator coordinate and boom roll."""


@dataclass(frozen=True)
class Body:
    name: str
    mass: float
    inertia: float
    rest_pose: tuple[float, float, float]  # (y, z, angle) of the body's origin in frame coordinates at rest


@dataclass(frozen=True)
class Revolute:
    """Point `pa` of body a coincides with point `pb` of body b (local coordinates)."""
    a: int
    pa: tuple[float, float]
    b: int
    pb: tuple[float, float]
    size = 2


@dataclass(frozen=True)
class Distance:
    """|point pb of b - point pa of a| = length: a massless link, or the actuated cylinder when
    `length` is None (then the distance is the actuator coordinate u)."""
    a: int
    pa: tuple[float, float]
    b: int
    pb: tuple[float, float]
    length: float | None
    size = 1


@dataclass(frozen=True)
class Cable:
    """One half of a cable clamped on a pulley fixed to the frame. The pulley (centre `centre` and
    radius `radius` in frame coordinates) is turned by the actuator: the clamp sits at rim angle
    `clamp_angle + u` relative to the frame. From the clamp the cable wraps the rim in the sense
    `sense` (+1: positive angles) up to the point where it leaves tangentially, then runs straight
    to point `point` of `body`. Its length (wrap plus free part) is `length`. `wrap_rest` is the
    wrap angle at rest, used only to pick the right turn of the angle."""
    centre: tuple[float, float]
    radius: float
    sense: int
    clamp_angle: float
    body: int
    point: tuple[float, float]
    length: float
    wrap_rest: float
    size = 1


@dataclass(frozen=True)
class Damper:
    """A linear viscous damper between point pa of body a and point pb of body b [N s/m]."""
    a: int
    pa: tuple[float, float]
    b: int
    pb: tuple[float, float]
    coefficient: float


def cable_length(v_y, v_z, radius: float, sense: int, clamp, wrap_rest: float):
    """Wrapped plus free length of a cable half whose attachment point is at v from the pulley
    centre and whose clamp is at rim angle `clamp` (floats or jets)."""
    rho2 = v_y * v_y + v_z * v_z
    free = jet.sqrt(rho2 - radius * radius) if isinstance(rho2, Jet) else math.sqrt(rho2 - radius * radius)
    if isinstance(rho2, Jet):
        leave = jet.atan2(v_z, v_y) - sense * jet.acos(radius / jet.sqrt(rho2))
    else:
        leave = math.atan2(v_z, v_y) - sense * math.acos(radius / math.sqrt(rho2))
    wrap = sense * (leave - clamp)
    # the same turn of the angle as at rest (the value only; derivatives are unaffected)
    turn = round((_value(wrap) - wrap_rest) / (2.0 * math.pi)) * 2.0 * math.pi
    return free + radius * (wrap - turn), wrap - turn


def _value(x) -> float:
    return x.v if isinstance(x, Jet) else float(x)


class Mechanism:
    """A one-degree-of-freedom planar mechanism hanging from the tractor's frame.

    `bodies[boom]` is the boom. The closure constraints plus the imposed actuator coordinate leave
    exactly one degree of freedom, parametrised by the boom's absolute roll θ."""

    def __init__(self, bodies: Sequence[Body], constraints: Sequence, boom: int = 0,
                 dampers: Sequence[Damper] = (), joint_damping: float = 0.0, gravity: float = GRAVITY,
                 centring_stiffness: float = 0.0):
        self.bodies = list(bodies)
        self.constraints = list(constraints)
        self.boom = boom
        self.dampers = list(dampers)
        self.joint_damping = float(joint_damping)
        self.centring_stiffness = float(centring_stiffness)  # torsion spring on the boom's relative roll
        self.centring_free_angle = 0.0                       # the relative roll at which it is relaxed
        self.gravity = float(gravity)
        self.n = 3 * len(self.bodies)
        m = sum(c.size for c in self.constraints)
        if m != self.n - 1:
            raise ValueError(f"mechanism has {self.n} coordinates and {m} constraint equations; "
                             "one degree of freedom needs n - 1")
        self.mass_diag = np.array([x for b in self.bodies for x in (b.mass, b.mass, b.inertia)])

    # ---- kinematics on jets ------------------------------------------------------------------
    def _point(self, body: int, local, q, frame):
        if body == FRAME:
            oy, oz, phi = frame
        else:
            oy, oz, phi = q[3 * body], q[3 * body + 1], q[3 * body + 2]
        c: Jet | float
        s: Jet | float
        if isinstance(phi, Jet):
            c, s = jet.cos(phi), jet.sin(phi)
        else:
            c, s = math.cos(phi), math.sin(phi)
        return oy + c * local[0] - s * local[1], oz + s * local[0] + c * local[1]

    def residuals(self, q, frame, u) -> list:
        out = []
        for con in self.constraints:
            if isinstance(con, Revolute):
                ay, az = self._point(con.a, con.pa, q, frame)
                by, bz = self._point(con.b, con.pb, q, frame)
                out += [by - ay, bz - az]
            elif isinstance(con, Distance):
                ay, az = self._point(con.a, con.pa, q, frame)
                by, bz = self._point(con.b, con.pb, q, frame)
                dy, dz = by - ay, bz - az
                length = u if con.length is None else con.length
                # squared form: smooth, and its multiplier times 2·length is the link force
                out.append((dy * dy + dz * dz - length * length) * 0.5)
            elif isinstance(con, Cable):
                cy, cz = self._point(FRAME, con.centre, q, frame)
                py, pz = self._point(con.body, con.point, q, frame)
                clamp = frame[2] + con.clamp_angle + u  # the pulley turns with the frame and the motor
                length, _ = cable_length(py - cy, pz - cz, con.radius, con.sense, clamp, con.wrap_rest)
                out.append(length - con.length)
            else:  # pragma: no cover - construction guards this
                raise TypeError(f"unknown constraint {con!r}")
        return out

    @staticmethod
    def _jets(values, d1=None, d2=None) -> list[Jet]:
        n = len(values)
        d1 = np.zeros(n) if d1 is None else d1
        d2 = np.zeros(n) if d2 is None else d2
        return [Jet(values[i], d1[i], d2[i]) for i in range(n)]

    def jacobian(self, q, frame, u) -> tuple[np.ndarray, np.ndarray]:
        """C_q (n-1 × n) and C_u at a configuration (frame and u as floats)."""
        cols = []
        for j in range(self.n):
            seed = np.zeros(self.n)
            seed[j] = 1.0
            cols.append([r.d1 for r in self.residuals(self._jets(q, seed), frame, u)])
        cq = np.array(cols).T
        cu = np.array([r.d1 for r in self.residuals(self._jets(q), frame, Jet(u, 1.0))])
        return cq, cu

    # ---- the three levels of the closure -----------------------------------------------------
    def rest_guess(self, theta: float, phi: float = 0.0, origin=(0.0, 0.0)) -> np.ndarray:
        """The rest drawing carried by the frame's roll φ and with the boom turned to θ."""
        q = np.zeros(self.n)
        c, s = math.cos(phi), math.sin(phi)
        for k, b in enumerate(self.bodies):
            y, z, a = b.rest_pose
            q[3 * k: 3 * k + 3] = (origin[0] + c * y - s * z, origin[1] + s * y + c * z, a + phi)
        q[3 * self.boom + 2] = theta
        return q

    def solve_positions(self, theta: float, u: float, phi: float = 0.0, origin=(0.0, 0.0),
                        guess: np.ndarray | None = None, tol: float = 1e-13) -> np.ndarray:
        """World coordinates of every body with the boom at absolute roll θ (Newton, analytic
        Jacobian from jets)."""
        frame = (origin[0], origin[1], phi)
        q = self.rest_guess(theta, phi, origin) if guess is None else np.array(guess, dtype=float)
        q[3 * self.boom + 2] = theta
        keep = [j for j in range(self.n) if j != 3 * self.boom + 2]
        for _ in range(60):
            r = np.array([_value(x) for x in self.residuals(list(q), frame, u)])
            if not np.all(np.isfinite(r)):
                break
            if np.max(np.abs(r)) < tol:
                return q
            cq, _ = self.jacobian(q, frame, u)
            try:
                step = np.linalg.solve(cq[:, keep], -r)
            except np.linalg.LinAlgError as exc:
                raise ClosureError(f"singular closure at θ={theta!r}, u={u!r}") from exc
            q[keep] += step
        raise ClosureError(f"the chain does not close at θ={theta!r} rad, u={u!r}")

    def _augment(self, cq: np.ndarray) -> np.ndarray:
        row = np.zeros((1, self.n))
        row[0, 3 * self.boom + 2] = 1.0
        return np.vstack([cq, row])

    def solve_velocities(self, q, theta_dot, u, u_dot, phi, phi_dot, frame_velocity=(0.0, 0.0), origin=(0.0, 0.0)):
        frame_j = (Jet(origin[0], frame_velocity[0]), Jet(origin[1], frame_velocity[1]), Jet(phi, phi_dot))
        ct = np.array([r.d1 for r in self.residuals(self._jets(q), frame_j, Jet(u, u_dot))])
        cq, _ = self.jacobian(q, (origin[0], origin[1], phi), u)
        return np.linalg.solve(self._augment(cq), np.append(-ct, theta_dot))

    def gamma(self, q, qdot, u, u_dot, u_ddot, frame_jets) -> np.ndarray:
        """The part of C'' without q'': C evaluated along q + q' t with the inputs' full expansion."""
        return np.array([r.d2 for r in self.residuals(self._jets(q, qdot), frame_jets, Jet(u, u_dot, u_ddot))])

    # ---- dynamics ----------------------------------------------------------------------------
    def generalized_forces(self, q, qdot, frame_jets) -> np.ndarray:
        """Gravity, joint damping and the centring spring of the boom relative to the frame, and the
        dampers."""
        g = self.gravity
        Q = np.zeros(self.n)
        for k, b in enumerate(self.bodies):
            Q[3 * k + 1] -= b.mass * g
        Q[3 * self.boom + 2] -= self.joint_damping * (qdot[3 * self.boom + 2] - frame_jets[2].d1)
        if self.centring_stiffness:
            Q[3 * self.boom + 2] -= self.centring_stiffness * (q[3 * self.boom + 2] - frame_jets[2].v
                                                               - self.centring_free_angle)
        frame_v = (Jet(frame_jets[0].v, frame_jets[0].d1), Jet(frame_jets[1].v, frame_jets[1].d1),
                   Jet(frame_jets[2].v, frame_jets[2].d1))
        for d in self.dampers:
            def length(qj, fj, d=d):
                ay, az = self._point(d.a, d.pa, qj, fj)
                by, bz = self._point(d.b, d.pb, qj, fj)
                return jet.sqrt((by - ay) * (by - ay) + (bz - az) * (bz - az))
            rate = length(self._jets(q, qdot), frame_v).d1
            frame_f = tuple(x.v for x in frame_v)
            for j in range(self.n):
                seed = np.zeros(self.n)
                seed[j] = 1.0
                Q[j] -= d.coefficient * rate * length(self._jets(q, seed), frame_f).d1
        return Q

    def accelerations(self, q, qdot, u, u_dot, u_ddot, frame_jets):
        """(q'', λ, F): accelerations, multipliers and the actuator's generalized force."""
        frame_f = tuple(x.v for x in frame_jets)
        cq, cu = self.jacobian(q, frame_f, u)
        m = self.n - 1
        A = np.zeros((self.n + m, self.n + m))
        A[: self.n, : self.n] = np.diag(self.mass_diag)
        A[: self.n, self.n:] = cq.T
        A[self.n:, : self.n] = cq
        rhs = np.concatenate([self.generalized_forces(q, qdot, frame_jets),
                              -self.gamma(q, qdot, u, u_dot, u_ddot, frame_jets)])
        x = np.linalg.solve(A, rhs)
        lam = x[self.n:]
        return x[: self.n], lam, float(cu @ lam)

    def energy(self, q, qdot, phi: float = 0.0) -> float:
        """Kinetic plus potential energy (gravity, and the centring spring with the frame rolled by φ)."""
        g = self.gravity
        e = 0.0
        for k, b in enumerate(self.bodies):
            vy, vz, w = qdot[3 * k: 3 * k + 3]
            e += 0.5 * b.mass * (vy * vy + vz * vz) + 0.5 * b.inertia * w * w + b.mass * g * q[3 * k + 1]
        if self.centring_stiffness:
            e += 0.5 * self.centring_stiffness * (q[3 * self.boom + 2] - phi - self.centring_free_angle) ** 2
        return e


class ReferenceModel:
    """The one-degree-of-freedom model on top of a `Mechanism`: state (θ, θ'), inputs as for the
    fast model. Slow, exact, used for the linear model and as the tests' reference."""

    def __init__(self, mechanism: Mechanism):
        self.mech = mechanism
        self._guess: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the warm start of the position solve."""
        self._guess = None

    def configuration(self, theta, theta_dot, u, u_dot, phi, phi_dot, origin=(0.0, 0.0), frame_velocity=(0.0, 0.0)):
        q = self.mech.solve_positions(theta, u, phi, origin, guess=self._guess)
        self._guess = q
        qdot = self.mech.solve_velocities(q, theta_dot, u, u_dot, phi, phi_dot, frame_velocity, origin)
        return q, qdot

    def derivatives(self, t, state, inputs):
        """(θ', θ'') and the actuator's generalized force F; inputs as `kernels.Inputs`."""
        theta, theta_dot = state
        u, u_dot, u_ddot, phi, phi_dot, phi_ddot, acc_y, acc_z = inputs
        q, qdot = self.configuration(theta, theta_dot, u, u_dot, phi, phi_dot)
        frame = (Jet(0.0, 0.0, acc_y), Jet(0.0, 0.0, acc_z), Jet(phi, phi_dot, phi_ddot))
        qdd, _, force = self.mech.accelerations(q, qdot, u, u_dot, u_ddot, frame)
        return theta_dot, float(qdd[3 * self.mech.boom + 2]), force

    def energy(self, state, u, u_dot=0.0, phi=0.0, phi_dot=0.0, origin=(0.0, 0.0), frame_velocity=(0.0, 0.0)):
        q, qdot = self.configuration(state[0], state[1], u, u_dot, phi, phi_dot, origin, frame_velocity)
        return self.mech.energy(q, qdot, phi)

    def boom_kinematics(self, theta_rel: float, u: float) -> dict[str, np.ndarray]:
        """The boom's centre of gravity p in frame coordinates as a function of its roll relative to
        the frame and of u, with first and second partial derivatives (frame at rest, level)."""
        mech = self.mech
        q = mech.solve_positions(theta_rel, u, guess=self._guess)
        b = 3 * mech.boom
        cq, _ = mech.jacobian(q, (0.0, 0.0, 0.0), u)
        aug = mech._augment(cq)
        zero = (Jet(0.0), Jet(0.0), Jet(0.0))
        out = {"p": q[b: b + 2].copy()}
        qd = {}
        for name, (th, ud) in {"theta": (1.0, 0.0), "u": (0.0, 1.0), "both": (1.0, 1.0)}.items():
            ct = np.array([r.d1 for r in mech.residuals(mech._jets(q), zero, Jet(u, ud))])
            qd[name] = np.linalg.solve(aug, np.append(-ct, th))
            gam = mech.gamma(q, qd[name], u, ud, 0.0, zero)
            qdd = np.linalg.solve(aug, np.append(-gam, 0.0))
            out["dd_" + name] = qdd[b: b + 2]
        out["p_theta"] = qd["theta"][b: b + 2]
        out["p_u"] = qd["u"][b: b + 2]
        out["p_theta_theta"] = out.pop("dd_theta")
        out["p_u_u"] = out.pop("dd_u")
        out["p_theta_u"] = 0.5 * (out.pop("dd_both") - out["p_theta_theta"] - out["p_u_u"])
        return out
