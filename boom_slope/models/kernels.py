"""Fast evaluation of the suspension dynamics: scalar `math`/complex code, no numpy.

Points of the plane are complex numbers y + i z (y left, z up); a rotation by θ is a product with
e^{iθ}. Every suspension's closure reduces to two equations in the boom's centre of gravity c (frame
coordinates), given the boom's roll relative to the frame θr and the actuator coordinate u:

* circle constraints |n c + e^{iθr} b - A(u)| = L(u), i.e. c lies on a circle: pendulum (rod and
  cylinder), trapezium (two arms, one hung from an actuated crank), curved profile (roller on the
  arc of an actuated profile, connecting rod). Closed form: intersection of two circles.
* cable halves wrapped on a pulley: no closed form; Newton with the analytic Jacobian (the unit
  vectors along the free cable parts), started from a predictor (the last solution moved along its
  derivatives), stopped by a bound from its quadratic convergence (see CLOSURE_TOL).

First derivatives of c (∂c/∂θr, ∂c/∂u) and the velocity-product part of its second derivative
follow by implicit differentiation of the same two equations. With them, the boom's equation of
motion is Kane's (equivalently Lagrange's) equation for the single coordinate θ, written in the
moving frame (the frame's roll and the acceleration of its reference point enter as inputs):

    (I + m|c_θ|²) θ'' = -m c_θ · w + Q_θ
    w = a_O - g - φ'² c + 2φ' J c' + φ'' J c + c_vv + c_u u'' - c_θ φ''    (frame coordinates)
    F = m c_u · (w + c_θ θ'') - Q_u       (generalized force the actuator delivers)

with J the rotation by +90°, c' = c_θ θr' + c_u u', c_vv the velocity-product term, Q the damping.
The tests prove this equal to the generic mechanism (`mechanism.py`) to 1e-9.
"""
from __future__ import annotations

import cmath
import math
import sys
from typing import NamedTuple

from .mechanism import GRAVITY, ClosureError

TWO_PI = 2.0 * math.pi


class Inputs(NamedTuple):
    """What the simulator imposes: the actuator coordinate (rad or m) and its rates, the frame's roll
    (rad) and its rates, and the world acceleration of the frame's reference point (m/s², y left, z
    up; gravity not included)."""
    u: float
    u_dot: float = 0.0
    u_ddot: float = 0.0
    roll: float = 0.0
    roll_rate: float = 0.0
    roll_accel: float = 0.0
    accel_y: float = 0.0
    accel_z: float = 0.0


class CrankAnchor:
    """A point carried by a body that turns about a frame pivot E, the body's angle set by a cylinder
    of length u from frame point F to the body's point K (a triangle, solved in closed form)."""

    def __init__(self, pivot: complex, cyl_frame: complex, cyl_body: complex, point: complex):
        self.pivot = pivot
        self.k = abs(cyl_body - pivot)
        self.f = abs(cyl_frame - pivot)
        self.base = cmath.phase(cyl_frame - pivot)
        self.arm = point - pivot  # at rest
        u0 = abs(cyl_body - cyl_frame)
        eta0 = math.acos(self._cos_eta(u0))
        rest_angle = cmath.phase(cyl_body - pivot)
        diff = math.remainder(rest_angle - self.base, TWO_PI)
        self.sign = 1.0 if diff >= 0.0 else -1.0
        self.rest_delta = self.base + self.sign * eta0
        self.rest_u = u0
        self._at: float | None = None  # the last u and its (A, A', A''): a pure function's memo, not state
        self._last = (0j, 0j, 0j)

    def _cos_eta(self, u: float) -> float:
        return (self.k * self.k + self.f * self.f - u * u) / (2.0 * self.k * self.f)

    def closes(self, u: float) -> bool:
        return -1.0 < self._cos_eta(u) < 1.0

    def __call__(self, u: float) -> tuple[complex, complex, complex]:
        """A(u), A'(u), A''(u)."""
        if u == self._at:  # the integrator asks for the same u several times (stages, poses)
            return self._last
        ce = self._cos_eta(u)
        if not -1.0 < ce < 1.0:
            raise ClosureError(f"the actuated crank cannot close at u={u!r} m")
        eta = math.acos(ce)
        se = math.sin(eta)
        kf = self.k * self.f
        d1 = u / (kf * se)
        d2 = 1.0 / (kf * se) - u * ce * d1 / (kf * se * se)
        d1 *= self.sign
        d2 *= self.sign
        rel = self.arm * cmath.exp(1j * (self.base + self.sign * eta - self.rest_delta))
        self._last = (self.pivot + rel, 1j * rel * d1, complex(-d1 * d1, d2) * rel)
        self._at = u
        return self._last


class CircleKernel:
    """Two circle constraints |n_i c + e^{iθr} b_i - A_i(u)| = L_i(u) (L_i = u for the cylinder).
    Closed form: no state (`reset()` is there for the kernels' common protocol)."""

    def __init__(self, constraints, rest_c: complex, rest_u: float):
        # constraints: sequences (n, b, anchor, length) with anchor a complex point or a CrankAnchor,
        # length a float or None (= u)
        self.cons = []
        for n, b, anchor, length in constraints:
            fixed = not callable(anchor)
            self.cons.append((complex(n), complex(b), anchor if fixed else None, None if fixed else anchor,
                              length))
        if len(self.cons) != 2:
            raise ValueError("a circle kernel has two constraints")
        (self._n1, self._b1, self._fix1, self._crank1, self._len1), \
            (self._n2, self._b2, self._fix2, self._crank2, self._len2) = self.cons
        self._an1, self._an2 = abs(self._n1), abs(self._n2)
        self._cyl1, self._cyl2 = self._len1 is None, self._len2 is None
        self._u_at: float | None = None
        self._anchors_at: tuple = ()
        self.sigma = 1.0
        c = self.closure(0.0, rest_u)
        if abs(c - rest_c) > 1e-9 * (1.0 + abs(rest_c)):
            self.sigma = -1.0
        self.rest_c = rest_c

    def reset(self) -> None:
        """Nothing to forget: the closure is in closed form."""

    def _anchors(self, u: float):
        """(A1, A1', A1'', L1, A2, A2', A2'', L2) at u (memo of the last u: a pure function)."""
        if u == self._u_at:
            return self._anchors_at
        if self._crank1 is None:
            A1, A1d, A1dd = self._fix1, 0j, 0j
        else:
            A1, A1d, A1dd = self._crank1(u)
        if self._crank2 is None:
            A2, A2d, A2dd = self._fix2, 0j, 0j
        else:
            A2, A2d, A2dd = self._crank2(u)
        out = (A1, A1d, A1dd, u if self._cyl1 else self._len1, A2, A2d, A2dd, u if self._cyl2 else self._len2)
        self._u_at, self._anchors_at = u, out
        return out

    def closure(self, th_r: float, u: float) -> complex:
        r = complex(math.cos(th_r), math.sin(th_r))
        A1, _, _, L1, A2, _, _, L2 = self._anchors(u)
        return self._intersect(self._b1 * r, A1, L1, self._b2 * r, A2, L2)

    def _intersect(self, rb1, A1, L1, rb2, A2, L2) -> complex:
        x1 = (A1 - rb1) / self._n1
        x2 = (A2 - rb2) / self._n2
        r1 = L1 / self._an1
        r2 = L2 / self._an2
        d = x2 - x1
        dd = d.real * d.real + d.imag * d.imag
        if dd == 0.0:
            raise ClosureError("singular: the boom's roll does not fix the chain (the two closure circles "
                               "coincide, e.g. parallel arms)")
        r11 = r1 * r1
        a = (r11 - r2 * r2 + dd) / (2.0 * dd)
        h2 = r11 / dd - a * a
        if h2 < 0.0:
            raise ClosureError("the chain cannot close: the links do not reach")
        return x1 + d * complex(a, self.sigma * math.sqrt(h2))

    def kin(self, th_r: float, u: float, thd: float, ud: float):
        """(c, ∂c/∂θr, ∂c/∂u, velocity-product part of c'') for relative roll θr, actuator u."""
        r = complex(math.cos(th_r), math.sin(th_r))
        A1, A1d, A1dd, L1, A2, A2d, A2dd, L2 = self._anchors(u)
        n1, n2 = self._n1, self._n2
        rb1 = self._b1 * r
        rb2 = self._b2 * r
        c = self._intersect(rb1, A1, L1, rb2, A2, L2)
        v1 = (n1 * c + rb1 - A1).conjugate()
        v2 = (n2 * c + rb2 - A2).conjugate()
        w1 = v1 * n1
        w2 = v2 * n2
        # the three solves share the matrix [Re w1 ·; Re w2 ·]: invert it once
        det = w1.imag * w2.real - w1.real * w2.imag
        if det == 0.0:
            raise ClosureError("singular configuration: the two closure constraints are parallel")
        inv = 1.0 / det
        w1r, w1i, w2r, w2i = w1.real * inv, w1.imag * inv, w2.real * inv, w2.imag * inv
        # ∂/∂θr: Re(w c_θ) = -Re(v̄ i r b) = Im(v̄ r b)
        r1 = (v1 * rb1).imag
        r2 = (v2 * rb2).imag
        c_th = complex(w1i * r2 - w2i * r1, w1r * r2 - w2r * r1)
        # ∂/∂u: Re(w c_u) = L L' + Re(v̄ A')
        r1 = (v1 * A1d).real
        r2 = (v2 * A2d).real
        if self._cyl1:
            r1 += u
        if self._cyl2:
            r2 += u
        c_u = complex(w1i * r2 - w2i * r1, w1r * r2 - w2r * r1)
        cd = c_th * thd + c_u * ud
        vd1 = n1 * cd + 1j * rb1 * thd - A1d * ud
        vd2 = n2 * cd + 1j * rb2 * thd - A2d * ud
        t2 = thd * thd
        u2 = ud * ud
        r1 = (v1 * (rb1 * t2 + A1dd * u2)).real - (vd1.real * vd1.real + vd1.imag * vd1.imag)
        r2 = (v2 * (rb2 * t2 + A2dd * u2)).real - (vd2.real * vd2.real + vd2.imag * vd2.imag)
        if self._cyl1:
            r1 += u2
        if self._cyl2:
            r2 += u2
        return c, c_th, c_u, complex(w1i * r2 - w2i * r1, w1r * r2 - w2r * r1)


# The cable's closure is solved by Newton's method to CLOSURE_TOL of the kernel's size (R + the
# attachments' reach). Newton converges quadratically here, with a bound that costs nothing: the
# Jacobian's rows are the unit vectors e_i along the free cable parts (so |J⁻¹| <= √2 / |det J|) and
# each length's curvature is at most 1 / (its free length w_i), so after a step δ the error left in
# c is at most |δ|² / (|det J| min w_i) (to third order). The iteration stops on the first step whose
# bound is within CLOSURE_TOL, or that is within the residual's own rounding floor (a few ulp of the
# cable length over |det J|), below which no step can be resolved: the former test, |δ| < 1e-15 ·
# scale, asked for less than that floor and could leave the iteration hopping between two
# neighbouring floats, refusing a chain that does close.
CLOSURE_TOL = 1e-14
NEWTON_MAX_ITER = 30
EPS = sys.float_info.epsilon


class CableKernel:
    """Two cable halves over a pulley of radius R centred at Q (frame coordinates).

    The closure is solved by Newton's method from a predictor: the last solution moved along its
    first derivatives to the new (θr, u) (c + c_θ Δθr + c_u Δu), which usually leaves one Newton
    step to take. That warm start is the kernel's only state: `reset()` returns it to the drawn
    rest configuration, after which the same calls give the same bits. When Newton fails from the
    predictor it restarts from the last solution, then from rest, before refusing the chain."""

    def __init__(self, centre: complex, radius: float, halves, rest_c: complex, rest_u: float = 0.0):
        # halves: (boom point a, sense s, clamp angle at rest, length, wrap at rest)
        self.q = complex(centre)
        self.R = float(radius)
        self.halves = [(complex(a), float(s), float(k), float(length), float(w)) for a, s, k, length, w in halves]
        if len(self.halves) != 2:
            raise ValueError("a cable suspension has two cable halves")
        (a1, s1, k1, l1, w1), (a2, s2, k2, l2, w2) = self.halves
        R = self.R
        self._a1, self._a2, self._s1, self._s2 = a1, a2, s1, s2
        self._sr1, self._sr2 = s1 * R, s2 * R
        self._free1, self._free2 = l1 - R * w1, l2 - R * w2  # free lengths at rest
        self._wrap1, self._wrap2 = w1, w2
        # e^{-i(clamp + s·wrap)}: turns the direction of the point where the cable leaves the pulley
        # at rest onto the real axis, so that the wrap's change is one atan2 near zero (accurate)
        self._k1 = cmath.exp(-1j * (k1 + s1 * w1))
        self._k2 = cmath.exp(-1j * (k2 + s2 * w2))
        self.scale = R + max(abs(a1), abs(a2))
        self._tol = CLOSURE_TOL * self.scale
        self._floor = 16.0 * EPS * max(l1, l2)
        self.rest_c = complex(rest_c)
        self.rest_u = float(rest_u)
        self.solves = 0  # statistics (the benchmark's): closures solved and Newton steps taken
        self.iterations = 0
        self._eu_at: float | None = None
        self._eu = 1.0 + 0j
        self.reset()

    def reset(self) -> None:
        """Forget the warm start: the next solve starts from the drawn rest configuration."""
        self._c = self.rest_c
        self._th = 0.0
        self._u = self.rest_u
        self._c_th = 0j
        self._c_u = 0j
        self._c_vv = 0j  # c'' of the last solve along its velocities (θr', u') = self._vel
        self._vel = (0.0, 0.0)

    @property
    def last_c(self) -> complex:
        """The last solution (the warm start of the next solve)."""
        return self._c

    def _newton(self, c: complex, b1: complex, b2: complex, eu: complex):
        """Newton from c for the centre of gravity; b_i = e^{iθr} a_i - Q, eu = e^{-iu}. Returns
        (c, v1, e1, free1, ρ1², v2, e2, free2, ρ2², det) at the solution, or None when it did not
        converge."""
        R = self.R
        R2 = R * R
        s1, s2, sr1, sr2 = self._s1, self._s2, self._sr1, self._sr2
        f1, f2 = self._free1, self._free2
        k1, k2 = self._k1 * eu, self._k2 * eu
        tol, floor = self._tol, self._floor
        sqrt, atan2 = math.sqrt, math.atan2
        self.solves += 1
        for iteration in range(1, NEWTON_MAX_ITER + 1):
            v1 = c + b1
            v2 = c + b2
            p1 = v1.real * v1.real + v1.imag * v1.imag
            p2 = v2.real * v2.real + v2.imag * v2.imag
            if p1 <= R2 or p2 <= R2:
                raise ClosureError("a cable attachment point has entered the pulley")
            l1 = sqrt(p1 - R2)
            l2 = sqrt(p2 - R2)
            # where each half leaves the pulley, relative to where it left at rest: v (R - i s w) / ρ²
            t1 = v1 * complex(R, -s1 * l1) * k1
            t2 = v2 * complex(R, -s2 * l2) * k2
            d1 = atan2(t1.imag, t1.real)
            d2 = atan2(t2.imag, t2.real)
            g1 = (l1 - f1) + sr1 * d1
            g2 = (l2 - f2) + sr2 * d2
            # unit vectors along the free parts, towards the boom: the rows of the Jacobian
            e1 = v1 * complex(l1, sr1) / p1
            e2 = v2 * complex(l2, sr2) / p2
            det = e1.real * e2.imag - e1.imag * e2.real
            if det == 0.0:
                raise ClosureError("singular configuration: the two cable halves are parallel")
            sx = (e1.imag * g2 - e2.imag * g1) / det
            sy = (e2.real * g1 - e1.real * g2) / det
            c += complex(sx, sy)
            step2 = sx * sx + sy * sy
            adet = det if det > 0.0 else -det
            if step2 <= adet * (l1 if l1 < l2 else l2) * tol or step2 * adet * adet <= floor * floor:
                self.iterations += iteration
                if self._wrap1 + s1 * d1 <= 0.0 or self._wrap2 + s2 * d2 <= 0.0:
                    raise ClosureError("the cable has unwound from the pulley")
                # the unit vectors and free lengths at the solution, for the derivatives
                v1 = c + b1
                v2 = c + b2
                p1 = v1.real * v1.real + v1.imag * v1.imag
                p2 = v2.real * v2.real + v2.imag * v2.imag
                l1 = sqrt(p1 - R2)
                l2 = sqrt(p2 - R2)
                e1 = v1 * complex(l1, sr1) / p1
                e2 = v2 * complex(l2, sr2) / p2
                det = e1.real * e2.imag - e1.imag * e2.real
                if det == 0.0:
                    raise ClosureError("singular configuration: the two cable halves are parallel")
                return c, v1, e1, l1, p1, v2, e2, l2, p2, det
            if not (abs(c.real) + abs(c.imag) < 1e6 * self.scale):  # diverged (or NaN)
                self.iterations += iteration
                return None
        self.iterations += NEWTON_MAX_ITER
        return None

    def _expu(self, u: float) -> complex:
        if u != self._eu_at:
            self._eu = complex(math.cos(u), -math.sin(u))
            self._eu_at = u
        return self._eu

    def _close(self, th_r: float, u: float, r: complex):
        b1 = self._a1 * r - self.q
        b2 = self._a2 * r - self.q
        eu = self._expu(u)
        last = self._c
        dth, du = th_r - self._th, u - self._u
        guess = last + self._c_th * dth + self._c_u * du
        # second order along the last solve's velocities: the integrator's next stage lies nearly on
        # that line, so c(τ) = c + c' τ + c'' τ²/2 with τ the displacement's projection on it
        vth, vu = self._vel
        vv = vth * vth + vu * vu
        if vv > 0.0:
            tau = (dth * vth + du * vu) / vv
            guess += (0.5 * tau * tau) * self._c_vv
        reason = "Newton did not converge"
        for start in (guess, last, self.rest_c):
            try:
                out = self._newton(start, b1, b2, eu)
            except ClosureError as exc:
                reason, out = str(exc), None
            if out is not None:
                self._c, self._th, self._u = out[0], th_r, u
                return out
        raise ClosureError(f"the cable suspension does not close at θr={th_r!r} rad, u={u!r} rad ({reason})")

    def closure(self, th_r: float, u: float) -> complex:
        return self._close(th_r, u, complex(math.cos(th_r), math.sin(th_r)))[0]

    def peek_closure(self, th_r: float, u: float) -> complex:
        """`closure` leaving the warm start as it was (a look that changes no later solve's bits)."""
        saved = self.warm_start()
        try:
            return self.closure(th_r, u)
        finally:
            self.set_warm_start(saved)

    def warm_start(self) -> tuple:
        """Everything the next solve starts from (for `set_warm_start`)."""
        return (self._c, self._th, self._u, self._c_th, self._c_u, self._c_vv, self._vel)

    def set_warm_start(self, saved: tuple) -> None:
        self._c, self._th, self._u, self._c_th, self._c_u, self._c_vv, self._vel = saved

    def free_cables(self, th_r: float, u: float, c: complex) -> tuple[complex, complex]:
        """Unit vectors (frame coordinates) along each free cable half, from its attachment on the boom
        (centre of gravity at c, relative roll θr) towards where it leaves the pulley: the direction a
        taut half pulls the boom."""
        r = complex(math.cos(th_r), math.sin(th_r))
        out = []
        for a, sense, *_ in self.halves:
            attachment = c + r * a
            v = attachment - self.q
            leave = cmath.phase(v) - sense * math.acos(self.R / abs(v))  # the pulley's turn u moves the clamp only
            tangent = self.q + self.R * complex(math.cos(leave), math.sin(leave))
            d = tangent - attachment
            out.append(d / abs(d))
        return out[0], out[1]

    def kin(self, th_r: float, u: float, thd: float, ud: float):
        r = complex(math.cos(th_r), math.sin(th_r))
        c, v1, e1, wl1, p1, v2, e2, wl2, p2, det = self._close(th_r, u, r)
        ra1 = self._a1 * r
        ra2 = self._a2 * r
        # the three solves share the matrix [Re(ē1 ·); Re(ē2 ·)]: its inverse's entries
        inv = 1.0 / det
        e1r, e1i, e2r, e2i = e1.real * inv, e1.imag * inv, e2.real * inv, e2.imag * inv
        # Re(ē c_θ) = Im(ē r a)
        x1 = e1.real * ra1.imag - e1.imag * ra1.real
        x2 = e2.real * ra2.imag - e2.imag * ra2.real
        c_th = complex(e2i * x1 - e1i * x2, e1r * x2 - e2r * x1)
        # Re(ē c_u) = R s
        x1, x2 = self._sr1, self._sr2
        c_u = complex(e2i * x1 - e1i * x2, e1r * x2 - e2r * x1)
        self._c_th, self._c_u, self._vel = c_th, c_u, (thd, ud)
        cd = c_th * thd + c_u * ud
        vd1 = cd + 1j * ra1 * thd
        vd2 = cd + 1j * ra2 * thd
        t2 = thd * thd
        # Re(ē c_vv) = Re(ē r a) θ'² - (the length's second derivative along v')
        vv = v1.real * vd1.real + v1.imag * vd1.imag
        ev = e1.real * vd1.real + e1.imag * vd1.imag
        x1 = (e1.real * ra1.real + e1.imag * ra1.imag) * t2 - (
            (vv * vv / wl1 + wl1 * (vd1.real * vd1.real + vd1.imag * vd1.imag)) - 2.0 * ev * vv) / p1
        vv = v2.real * vd2.real + v2.imag * vd2.imag
        ev = e2.real * vd2.real + e2.imag * vd2.imag
        x2 = (e2.real * ra2.real + e2.imag * ra2.imag) * t2 - (
            (vv * vv / wl2 + wl2 * (vd2.real * vd2.real + vd2.imag * vd2.imag)) - 2.0 * ev * vv) / p2
        acc = complex(e2i * x1 - e1i * x2, e1r * x2 - e2r * x1)
        self._c_vv = acc
        return c, c_th, c_u, acc


class FastModel:
    """The boom's equation of motion on top of a kernel. State (θ, θ'), θ the absolute boom roll."""

    def __init__(self, kernel, mass: float, inertia: float, joint_damping: float = 0.0,
                 dampers=(), gravity: float = GRAVITY, centring_stiffness: float = 0.0):
        self.kernel = kernel
        self.m = float(mass)
        self.inertia = float(inertia)
        self.c_joint = float(joint_damping)
        # a torsional centring spring between frame and boom: Q_θ = -k (θr - θr_free), relaxed at
        # `centring_free_angle` (the Suspension sets it to the rest angle without the spring: it holds
        # no load at rest); it does not depend on u, so it loads the actuator only through the boom's
        # motion. 0: none, and then no arithmetic is added (the same bits as without it)
        self.k_centring = float(centring_stiffness)
        self.centring_free_angle = 0.0
        # dampers: (frame point f, boom point d (boom coordinates), coefficient)
        self.dampers = [(complex(f), complex(d), float(k)) for f, d, k in dampers]
        self.g = float(gravity)
        self._phi_at = None  # memo of the last frame roll's cos and sin (stages share their inputs)
        self._cs_phi = (1.0, 0.0)

    def reset(self) -> None:
        """Forget the kernel's warm start."""
        self.kernel.reset()

    def _damping(self, c, r, c_th, c_u, thd, ud):
        """Generalized damping forces (Q_θ, Q_u) of the joint damping and the dampers."""
        q_th = -self.c_joint * thd
        q_u = 0.0
        for f, d, k in self.dampers:
            rd = r * d
            D = c + rd - f
            length = abs(D)
            nx, nz = D.real / length, D.imag / length
            dl_th = c_th + 1j * rd
            l_th = nx * dl_th.real + nz * dl_th.imag
            l_u = nx * c_u.real + nz * c_u.imag
            force = -k * (l_th * thd + l_u * ud)
            q_th += force * l_th
            q_u += force * l_u
        return q_th, q_u

    def evaluate(self, state, inputs):
        """(θ'', F): the boom's roll acceleration and the actuator's generalized force."""
        theta, theta_dot = state
        u, ud, udd, phi, phid, phidd, ay, az = inputs
        th_r = theta - phi
        thd = theta_dot - phid
        c, c_th, c_u, acc = self.kernel.kin(th_r, u, thd, ud)
        if phi != self._phi_at:
            self._cs_phi = (math.cos(phi), math.sin(phi))
            self._phi_at = phi
        cphi, sphi = self._cs_phi
        # frame-coordinate acceleration of the reference point, minus gravity
        gz = az + self.g
        w = (complex(cphi * ay + sphi * gz, cphi * gz - sphi * ay) + complex(-phid * phid, phidd) * c
             + 2j * phid * (c_th * thd + c_u * ud) + acc + c_u * udd - c_th * phidd)
        m = self.m
        if self.dampers:
            q_th, q_u = self._damping(c, complex(math.cos(th_r), math.sin(th_r)), c_th, c_u, thd, ud)
        else:
            q_th, q_u = -self.c_joint * thd, 0.0
        if self.k_centring:
            q_th -= self.k_centring * (th_r - self.centring_free_angle)
        cr, ci = c_th.real, c_th.imag
        thdd = (q_th - m * (cr * w.real + ci * w.imag)) / (self.inertia + m * (cr * cr + ci * ci))
        force = m * (c_u.real * (w.real + cr * thdd) + c_u.imag * (w.imag + ci * thdd)) - q_u
        return thdd, force

    def derivatives(self, t, state, inputs):
        """(θ', θ'') for an ODE integrator; `inputs` an `Inputs` (or a tuple in its order)."""
        return state[1], self.evaluate(state, inputs)[0]

    def link_force(self, state, inputs, external: complex = 0j, external_moment: float = 0.0):
        """(F, θr, c): the force (frame coordinates, y + i z, N) the suspension's links apply to the
        boom's centre of gravity at this state (the dampers' and `external`, e.g. the ground's on a
        tip, left out: it is m (a - g) minus those), the relative roll and the centre of gravity. The
        same arithmetic as `evaluate`; `external_moment` is the external force's generalized force
        on θ, so that θ'' is the one the simulator integrates."""
        theta, theta_dot = state
        u, ud, udd, phi, phid, phidd, ay, az = inputs
        th_r = theta - phi
        thd = theta_dot - phid
        c, c_th, c_u, acc = self.kernel.kin(th_r, u, thd, ud)
        cphi, sphi = math.cos(phi), math.sin(phi)
        gz = az + self.g
        w = (complex(cphi * ay + sphi * gz, cphi * gz - sphi * ay) + complex(-phid * phid, phidd) * c
             + 2j * phid * (c_th * thd + c_u * ud) + acc + c_u * udd - c_th * phidd)
        m = self.m
        r = complex(math.cos(th_r), math.sin(th_r))
        q_th = -self.c_joint * thd
        if self.k_centring:
            q_th -= self.k_centring * (th_r - self.centring_free_angle)  # a pure moment: it changes θ'', not the force balance's terms
        damper_force = 0j
        for f, d, k in self.dampers:
            rd = r * d
            D = c + rd - f
            length = abs(D)
            n = D / length
            dl_th = c_th + 1j * rd
            l_th = n.real * dl_th.real + n.imag * dl_th.imag
            l_u = n.real * c_u.real + n.imag * c_u.imag
            force = -k * (l_th * thd + l_u * ud)
            q_th += force * l_th
            damper_force += force * n
        cr, ci = c_th.real, c_th.imag
        thdd = (q_th + external_moment - m * (cr * w.real + ci * w.imag)) / (self.inertia + m * (cr * cr + ci * ci))
        return m * (w + c_th * thdd) - damper_force - external, th_r, c

    def energy(self, state, u: float, u_dot: float = 0.0, roll: float = 0.0, roll_rate: float = 0.0,
               origin: complex = 0j, frame_velocity: complex = 0j) -> float:
        """Kinetic plus potential energy of the boom in the world (J; potential zero at z = 0)."""
        theta, theta_dot = state
        th_r = theta - roll
        thd = theta_dot - roll_rate
        c, c_th, c_u, _ = self.kernel.kin(th_r, u, thd, u_dot)
        rot = complex(math.cos(roll), math.sin(roll))
        vel = frame_velocity + rot * (1j * roll_rate * c + c_th * thd + c_u * u_dot)
        z = (origin + rot * c).imag
        energy = 0.5 * self.m * abs(vel) ** 2 + 0.5 * self.inertia * theta_dot ** 2 + self.m * self.g * z
        if self.k_centring:
            stretch = th_r - self.centring_free_angle
            energy += 0.5 * self.k_centring * stretch * stretch  # the centring spring's potential
        return energy
