"""Suspensions described by their geometry and mass properties; `load_suspension` and `Suspension`.

A machine is described as drawn standing level at rest (frame level, boom level, actuator at its
rest position): every point is given as [y, z] in frame coordinates (metres; y left, z up; the
frame's reference point at the origin). Lengths of links, cables and cylinder follow from the
drawing, so a user measures points on the machine and nothing has to be made consistent by hand.
Boom points (the boom's own coordinates, origin at its centre of gravity) are the drawn points minus
the drawn centre of gravity.
"""
from __future__ import annotations

import cmath
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from boom_slope.params import ParameterError, ParamSpec, check_values

from . import kernels
from .kernels import CableKernel, CircleKernel, CrankAnchor, FastModel, Inputs
from .linear import LinearModel, linear_model_from_kinematics
from .mechanism import (
    FRAME,
    GRAVITY,
    Body,
    Cable,
    ClosureError,
    Damper,
    Distance,
    Mechanism,
    ReferenceModel,
    Revolute,
)

SUSPENSIONS = ("pendulum", "trapezium", "cable", "curved_profile")


class ModelError(ParameterError):
    """A machine description was refused; `name` is the offending parameter (section.key)."""


def _point_check(value) -> str | None:
    if len(value) != 2 or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value):
        return f"expected a point [y, z] of two numbers, got {value!r}"
    if not all(math.isfinite(x) for x in value):
        return f"must be finite, got {value!r}"
    return None


def _point(name: str, default, description: str) -> ParamSpec:
    return ParamSpec(name, list(default), description + " [y, z] in frame coordinates at rest", unit="m",
                     constraint=_point_check)


def _pos(name, default, description, unit, minimum=0.0) -> ParamSpec:
    return ParamSpec(name, float(default), description, unit=unit, minimum=minimum)


COMMON_SPECS = (
    ParamSpec("suspension", "pendulum", "kind of suspension", choices=SUSPENSIONS, read_only=True),
    _pos("boom_mass", 600.0, "mass of the boom", "kg", 1e-9),
    _pos("boom_inertia", 33000.0, "moment of inertia of the boom about its centre of gravity, roll axis",
         "kg m^2", 1e-9),
    _point("boom_cg", [0.0, -0.7], "the boom's centre of gravity"),
    _pos("boom_half_width", 12.0, "lateral distance from the centre of gravity to each boom tip", "m", 1e-9),
    _pos("frame_height", 1.5, "height of the frame's reference point above level ground at rest", "m", -100.0),
    _pos("joint_damping", 0.0, "viscous damping of the suspension joints, on the boom's roll relative to "
         "the frame", "N m s/rad"),
    _pos("centring_stiffness", 0.0, "torsional stiffness of a centring element (springs) between the frame and the "
         "boom's centre section, on the boom's roll relative to the frame; relaxed at the rest angle the "
         "suspension takes without it (0: none)", "N m/rad"),
    _pos("centring_damping", 0.0, "viscous damping of the centring element (its dampers), on the boom's roll "
         "relative to the frame; acts as joint_damping does (0: none)", "N m s/rad"),
    _pos("damper_coefficient", 0.0, "each of a left/right pair of linear dampers (0: none)", "N s/m"),
    _point("damper_frame_point", [0.5, 0.0], "upper end of the left damper (the right one is mirrored)"),
    _point("damper_boom_point", [1.0, -0.7], "lower end of the left damper, on the boom"),
)

TYPE_SPECS: dict[str, tuple[ParamSpec, ...]] = {
    "pendulum": (
        _point("pivot", [0.0, 0.0], "the rod's pivot on the frame"),
        _point("boom_joint", [0.0, -0.7], "the joint between rod and boom"),
        ParamSpec("cylinder_anchor", "rod", "where the cylinder's upper end is attached",
                  choices=("rod", "frame"), read_only=True),
        _point("cylinder_upper", [0.0, -0.2], "the cylinder's upper end (on the rod or on the frame)"),
        _point("cylinder_lower", [0.5, -0.7], "the cylinder's lower end, on the boom"),
    ),
    "trapezium": (
        _point("left_arm_top", [0.25, 0.0], "upper pivot of the left arm, on the frame"),
        _point("left_arm_bottom", [0.5, -0.6], "lower pivot of the left arm, on the boom"),
        _point("right_arm_top", [-0.25, 0.0], "upper pivot of the right arm, on the actuated crank"),
        _point("right_arm_bottom", [-0.5, -0.6], "lower pivot of the right arm, on the boom"),
        _point("crank_pivot", [-0.25, 0.3], "the crank's pivot on the frame"),
        _point("cylinder_frame", [-0.65, 0.3], "the cylinder's end on the frame"),
        _point("cylinder_crank", [-0.25, 0.0], "the cylinder's end on the crank"),
    ),
    "cable": (
        _point("pulley_centre", [0.0, 0.0], "centre of the pulley, fixed to the frame"),
        _pos("pulley_radius", 0.1, "radius of the pulley at the cable's centre line", "m", 1e-9),
        _point("left_attachment", [0.3, -0.6], "where the cable's left end holds the boom"),
        _point("right_attachment", [-0.3, -0.6], "where the cable's right end holds the boom"),
        ParamSpec("cable_crossed", True, "the cable crosses once between pulley and boom (Inuma)"),
        _pos("cable_wrap", 2.0, "angle each cable half is wrapped on the pulley at rest", "rad", 1e-9),
    ),
    "curved_profile": (
        _point("profile_pivot", [0.0, 0.0], "the profile's pivot on the frame"),
        _point("profile_centre", [0.0, 1.0], "centre of the profile's circular arc"),
        _point("roller", [0.0, -0.2], "centre of the boom's roller on the profile"),
        _point("rod_frame", [0.0, 0.0], "the connecting rod's joint on the frame"),
        _point("rod_boom", [0.8, -0.3], "the connecting rod's joint on the boom"),
        _point("cylinder_frame", [0.5, 0.3], "the cylinder's end on the frame"),
        _point("cylinder_profile", [0.4, 0.0], "the cylinder's end on the profile"),
    ),
}

CYLINDER_SPECS = (
    ParamSpec("type", "hydraulic_cylinder", "actuator kind", choices=("hydraulic_cylinder", "dc_motor_pulley"),
              read_only=True),
    _pos("stroke_min", 0.5, "shortest cylinder length (pin to pin)", "m", 1e-9),
    _pos("stroke_max", 0.9, "longest cylinder length (pin to pin)", "m", 1e-9),
    _pos("max_speed", 0.05, "largest piston speed", "m/s", 1e-9),
    _pos("max_force", 20000.0, "largest force", "N", 1e-9),
    _pos("position_resolution", 0.0005, "resolution of the cylinder's position sensor", "m", 0.0),
)

PULLEY_SPECS = (
    ParamSpec("type", "dc_motor_pulley", "actuator kind", choices=("hydraulic_cylinder", "dc_motor_pulley"),
              read_only=True),
    _pos("angle_min", -0.35, "pulley angle limit, negative side", "rad", -math.pi),
    _pos("angle_max", 0.35, "pulley angle limit, positive side", "rad", -math.pi),
    _pos("supply_voltage", 12.0, "motor supply voltage", "V", 1e-9),
    _pos("rated_power", 70.0, "motor's rated mechanical power", "W", 1e-9),
    _pos("motor_no_load_speed", 314.0, "motor speed at the supply voltage without load", "rad/s", 1e-9),
    _pos("motor_stall_torque", 0.9, "motor torque at stall and supply voltage", "N m", 1e-9),
    _pos("gear_ratio", 100.0, "motor turns per pulley turn", "", 1e-9),
    _pos("gear_efficiency", 0.7, "efficiency of the gearbox", "", 1e-9),
    _pos("potentiometer_range", 5.236, "electrical angle of the potentiometer on the pulley", "rad", 1e-9),
    ParamSpec("potentiometer_bits", 10, "resolution of the potentiometer's converter", unit="bit", minimum=1),
)

SENSOR_SPECS = (
    _pos("left_y", 1.5, "lateral position of the left ultrasonic sensor on the boom (boom coordinates)", "m",
         -1000.0),
    _pos("right_y", -1.5, "lateral position of the right ultrasonic sensor on the boom (boom coordinates)", "m",
         -1000.0),
    _pos("mount_z", -0.1, "height of the sensors' faces above the boom's centre of gravity", "m", -100.0),
    _pos("field_of_view", 0.35, "full cone angle of the ultrasonic beam", "rad", 1e-9),
    _pos("min_range", 0.3, "shortest measurable range", "m", 0.0),
    _pos("max_range", 5.0, "longest measurable range", "m", 1e-9),
    _pos("update_rate", 10.0, "measurement rate of each sensor", "Hz", 1e-9),
    # the roll estimator's (boom_slope.estimation.roll): sensors between the outermost two
    ParamSpec("inner", "", "height sensors between the left and the right one, as 'id:y' pairs (the roll "
              "estimator's sensors.inner); the simulated suspension pings the left and the right one"),
)


def _validate(section: str, specs, values: Mapping[str, Any], required=()) -> dict[str, Any]:
    """Values checked against specs, defaults filled in; names in errors are 'section.key'."""
    known = {s.name for s in specs}
    for key in values:
        if key not in known:
            raise ModelError(f"{section}.{key}", f"unknown parameter; known: {', '.join(sorted(known))}")
    for key in required:
        if key not in values:
            raise ModelError(f"{section}.{key}", "missing")
    try:
        checked = check_values(specs, dict(values))
    except ParameterError as exc:
        raise ModelError(f"{section}.{exc.name}", exc.reason) from None
    out = {s.name: (list(s.default) if isinstance(s.default, list) else s.default) for s in specs}
    out.update(checked)
    return out


def _c(p) -> complex:
    return complex(float(p[0]), float(p[1]))


def _t(z: complex) -> tuple[float, float]:
    return (z.real, z.imag)


@dataclass(frozen=True)
class BoomPose:
    """Where the boom is: absolute roll θ (rad), its centre of gravity in frame and world coordinates,
    and the world positions (y, z) of its tips and sensors."""
    theta: float
    cg_frame: tuple[float, float]
    cg_world: tuple[float, float]
    tip_left: tuple[float, float]
    tip_right: tuple[float, float]
    sensor_left: tuple[float, float]
    sensor_right: tuple[float, float]


def rest_newton(acceleration: Callable[[float], float], guess: float) -> float | None:
    """The boom angle near `guess` where `acceleration(θ)` (θ'' at rest) is zero: Newton with a
    central difference; None when it wanders off by more than a radian or does not converge."""
    theta = guess
    h = 1e-7
    for _ in range(50):
        f = acceleration(theta)
        df = (acceleration(theta + h) - acceleration(theta - h)) / (2 * h)
        if df == 0.0 or not math.isfinite(df):
            return None
        step = -f / df
        theta += step
        if abs(theta - guess) > 1.0:
            return None
        if abs(step) < 1e-14:
            return theta
    return theta if abs(acceleration(theta)) < 1e-10 else None


class Suspension:
    """One machine: geometry, mass properties, actuator and sensors; the nonlinear model (fast path
    and generic reference) and its linearisation.

    State: (θ, θ') with θ the boom's absolute roll [rad]. Inputs: `kernels.Inputs` (u, u', u'',
    frame roll φ, φ', φ'', world acceleration of the frame's reference point a_y, a_z)."""

    def __init__(self, machine: Mapping[str, Any], actuator: Mapping[str, Any] | None = None,
                 sensors: Mapping[str, Any] | None = None, name: str = "machine"):
        self.name = name
        machine = dict(machine)
        kind = machine.get("suspension")
        if kind not in SUSPENSIONS:
            raise ModelError("machine.suspension", f"{kind!r} is not one of {', '.join(SUSPENSIONS)}")
        self.kind = kind
        self.params = _validate("machine", COMMON_SPECS + TYPE_SPECS[kind], machine,
                                required=("boom_mass", "boom_inertia", "boom_cg"))
        self.actuator_name = "pulley_angle" if kind == "cable" else "cylinder_length"
        self.actuator_unit = "rad" if kind == "cable" else "m"
        self.force_unit = "N·m" if kind == "cable" else "N"
        act_specs = PULLEY_SPECS if kind == "cable" else CYLINDER_SPECS
        actuator = dict(actuator or {"type": act_specs[0].default})
        want = act_specs[0].default
        if actuator.get("type", want) != want:
            raise ModelError("actuator.type", f"a {kind} suspension is driven by a {want}, got {actuator['type']!r}")
        self.actuator = _validate("actuator", act_specs, actuator)
        self.sensors = _validate("sensors", SENSOR_SPECS, dict(sensors or {}))
        self.gravity = GRAVITY
        self._build()

    # ---- construction ------------------------------------------------------------------------
    def _fail(self, key: str, reason: str):
        raise ModelError(key, reason)

    def _build(self) -> None:
        P = self.params
        m, inertia = P["boom_mass"], P["boom_inertia"]
        cg = _c(P["boom_cg"])
        self.cg_rest = cg
        boom_body = Body("boom", m, inertia, (cg.real, cg.imag, 0.0))
        dampers_fast, dampers_ref = [], []
        if P["damper_coefficient"] > 0.0:
            f, d = _c(P["damper_frame_point"]), _c(P["damper_boom_point"])
            for sign in (1.0, -1.0):
                fs, ds = complex(sign * f.real, f.imag), complex(sign * d.real, d.imag)
                if abs(ds - fs) < 1e-9:
                    self._fail("machine.damper_boom_point", "the damper has zero length")
                dampers_fast.append((fs, ds - cg, P["damper_coefficient"]))
                dampers_ref.append(Damper(FRAME, _t(fs), 0, _t(ds - cg), P["damper_coefficient"]))
        builder = getattr(self, f"_build_{self.kind}")
        kernel, bodies, constraints, rest_u = builder(cg, boom_body)
        self.rest_u = rest_u
        self.kernel = kernel
        # the centring element's damper acts on the same relative roll as the joints' damping
        relative_damping = P["joint_damping"] + P["centring_damping"] if P["centring_damping"] else P["joint_damping"]
        self.fast = FastModel(kernel, m, inertia, relative_damping, dampers_fast, self.gravity,
                              centring_stiffness=P["centring_stiffness"])
        self.mechanism = Mechanism(bodies, constraints, boom=0, dampers=dampers_ref,
                                   joint_damping=relative_damping, gravity=self.gravity,
                                   centring_stiffness=P["centring_stiffness"])
        self.reference = ReferenceModel(self.mechanism)
        if P["centring_stiffness"]:
            self._relax_centring_spring()
        self._check_rest()
        self.reset()  # the checks above moved the warm starts: a new Suspension starts as a reset one

    def _relax_centring_spring(self) -> None:
        """The centring spring is relaxed at the boom's rest angle without it (frame level, actuator at
        rest; the drawn level boom when gravity alone has none): it is set up to hold no load at rest,
        so the rest angle is the suspension's own and the linear model needs no preload term (a loaded
        spring would make θ'' depend on the frame's vertical acceleration)."""
        k = self.fast.k_centring
        self.fast.k_centring = 0.0
        try:
            free = rest_newton(lambda theta: self.fast.evaluate((theta, 0.0), Inputs(self.rest_u))[0], 0.0)
        except ClosureError:
            free = None
        finally:
            self.fast.k_centring = k
        self.fast.centring_free_angle = self.mechanism.centring_free_angle = 0.0 if free is None else free

    def _length(self, key_a: str, key_b: str, a: complex, b: complex) -> float:
        length = abs(b - a)
        if length < 1e-6:
            self._fail(f"machine.{key_b}", f"coincides with machine.{key_a}: zero length")
        return length

    def _build_pendulum(self, cg, boom_body):
        P = self.params
        Op, G = _c(P["pivot"]), _c(P["boom_joint"])
        up, low = _c(P["cylinder_upper"]), _c(P["cylinder_lower"])
        r1 = self._length("pivot", "boom_joint", Op, G)
        u0 = self._length("cylinder_upper", "cylinder_lower", up, low)
        rod = Body("rod", 0.0, 0.0, (Op.real, Op.imag, 0.0))
        cons = [Revolute(FRAME, _t(Op), 1, (0.0, 0.0)), Revolute(1, _t(G - Op), 0, _t(G - cg))]
        if P["cylinder_anchor"] == "rod":
            if abs(up - G) < 1e-6:
                self._fail("machine.cylinder_upper", "coincides with the boom joint: the cylinder cannot act")
            ratio = (up - Op) / (G - Op)  # the rod carries C - Op = ratio·(G - Op)
            n2 = 1.0 - ratio
            fast_cons = [(1.0, G - cg, Op, r1), (n2, (low - cg) - ratio * (G - cg), n2 * Op, None)]
            cons.append(Distance(1, _t(up - Op), 0, _t(low - cg), None))
        else:
            fast_cons = [(1.0, G - cg, Op, r1), (1.0, low - cg, up, None)]
            cons.append(Distance(FRAME, _t(up), 0, _t(low - cg), None))
        kernel = self._circle_kernel(fast_cons, cg, u0, "machine.cylinder_lower")
        return kernel, [boom_body, rod], cons, u0

    def _build_trapezium(self, cg, boom_body):
        P = self.params
        lt, lb = _c(P["left_arm_top"]), _c(P["left_arm_bottom"])
        rt, rb = _c(P["right_arm_top"]), _c(P["right_arm_bottom"])
        E, F, K = _c(P["crank_pivot"]), _c(P["cylinder_frame"]), _c(P["cylinder_crank"])
        l1 = self._length("left_arm_top", "left_arm_bottom", lt, lb)
        l2 = self._length("right_arm_top", "right_arm_bottom", rt, rb)
        self._length("crank_pivot", "cylinder_crank", E, K)
        self._length("crank_pivot", "cylinder_frame", E, F)
        self._length("crank_pivot", "right_arm_top", E, rt)
        u0 = self._length("cylinder_frame", "cylinder_crank", F, K)
        crank = self._crank(E, F, K, rt, "machine.cylinder_crank")
        kernel = self._circle_kernel([(1.0, lb - cg, lt, l1), (1.0, rb - cg, crank, l2)], cg, u0,
                                     "machine.right_arm_bottom")
        body = Body("crank", 0.0, 0.0, (E.real, E.imag, 0.0))
        cons = [Distance(FRAME, _t(lt), 0, _t(lb - cg), l1), Distance(1, _t(rt - E), 0, _t(rb - cg), l2),
                Revolute(FRAME, _t(E), 1, (0.0, 0.0)), Distance(FRAME, _t(F), 1, _t(K - E), None)]
        return kernel, [boom_body, body], cons, u0

    def _build_curved_profile(self, cg, boom_body):
        P = self.params
        B, centre, roller = _c(P["profile_pivot"]), _c(P["profile_centre"]), _c(P["roller"])
        rf, rb = _c(P["rod_frame"]), _c(P["rod_boom"])
        F, H = _c(P["cylinder_frame"]), _c(P["cylinder_profile"])
        radius = self._length("profile_centre", "roller", centre, roller)
        l_rod = self._length("rod_frame", "rod_boom", rf, rb)
        self._length("profile_pivot", "cylinder_profile", B, H)
        self._length("profile_pivot", "cylinder_frame", B, F)
        u0 = self._length("cylinder_frame", "cylinder_profile", F, H)
        if abs(centre - B) < 1e-6:
            self._fail("machine.profile_centre", "coincides with the profile's pivot: turning the profile "
                       "would not move the boom")
        profile = self._crank(B, F, H, centre, "machine.cylinder_profile")
        kernel = self._circle_kernel([(1.0, roller - cg, profile, radius), (1.0, rb - cg, rf, l_rod)], cg, u0,
                                     "machine.rod_boom")
        body = Body("profile", 0.0, 0.0, (B.real, B.imag, 0.0))
        cons = [Revolute(FRAME, _t(B), 1, (0.0, 0.0)), Distance(FRAME, _t(F), 1, _t(H - B), None),
                Distance(1, _t(centre - B), 0, _t(roller - cg), radius),
                Distance(FRAME, _t(rf), 0, _t(rb - cg), l_rod)]
        return kernel, [boom_body, body], cons, u0

    def _build_cable(self, cg, boom_body):
        P = self.params
        Q, R = _c(P["pulley_centre"]), P["pulley_radius"]
        wrap = P["cable_wrap"]
        halves_fast, cons = [], []
        for key, sign_side in (("left_attachment", 1.0), ("right_attachment", -1.0)):
            a = _c(P[key])
            v = a - Q
            if abs(v) <= R * (1.0 + 1e-6):
                self._fail(f"machine.{key}", "lies on or inside the pulley")
            # crossed: the left half leaves the pulley on the right side, i.e. wraps in the + sense
            sense = int(sign_side) if P["cable_crossed"] else -int(sign_side)
            leave = cmath.phase(v) - sense * math.acos(R / abs(v))
            clamp = leave - sense * wrap
            length = math.sqrt(abs(v) ** 2 - R * R) + R * wrap
            halves_fast.append((a - cg, sense, clamp, length, wrap))
            cons.append(Cable(_t(Q), R, sense, clamp, 0, _t(a - cg), length, wrap))
        if abs(_c(P["left_attachment"]) - _c(P["right_attachment"])) < 1e-6:
            self._fail("machine.right_attachment", "coincides with the left attachment")
        kernel = CableKernel(Q, R, halves_fast, cg)
        return kernel, [boom_body], cons, 0.0

    def _crank(self, pivot, cyl_frame, cyl_body, point, key):
        crank = CrankAnchor(pivot, cyl_frame, cyl_body, point)
        if not crank.closes(crank.rest_u):
            self._fail(key, "the cylinder is aligned with the crank (dead centre): it cannot turn it")
        return crank

    def _circle_kernel(self, cons, cg, u0, key):
        try:
            return CircleKernel(cons, cg, u0)
        except ClosureError as exc:
            self._fail(key, f"the drawn geometry does not close: {exc}")
            raise  # unreachable

    def _check_rest(self) -> None:
        key = {"pendulum": "machine.boom_joint", "trapezium": "machine.right_arm_bottom",
               "cable": "machine.left_attachment", "curved_profile": "machine.rod_boom"}[self.kind]
        scale = abs(self.cg_rest) + 1.0
        try:
            c, c_th, c_u, _ = self.kernel.kin(0.0, self.rest_u, 0.0, 0.0)
        except ClosureError as exc:
            self._fail(key, f"singular or open chain at rest: {exc}")
        if not (abs(c_th) < 1e6 * scale and abs(c_u) < 1e6 * scale):
            self._fail(key, "singular rest configuration: the boom's roll does not fix the chain")
        if abs(c - self.cg_rest) > 1e-7 * scale:
            self._fail(key, "the drawn geometry does not close at rest")
        theta0 = self.equilibrium(self.rest_u, 0.0)
        if theta0 is None:
            self._fail("machine.boom_cg", "no equilibrium near the drawn rest position")
        self.rest_theta = theta0
        stiffness = self._static_stiffness(theta0, self.rest_u)
        if not stiffness > 0.0:
            self._fail("machine.boom_cg", "the rest position is not stable (the centre of gravity is above the "
                       "suspension's virtual pivot)")
        lo, hi = self.actuator_range
        ends = ("angle_min", "angle_max") if self.kind == "cable" else ("stroke_min", "stroke_max")
        if not lo < self.rest_u < hi:
            self._fail(f"actuator.{ends[0] if self.rest_u <= lo else ends[1]}",
                       f"the rest actuator coordinate {self.rest_u:.6g} {self.actuator_unit} is outside "
                       f"[{lo:.6g}, {hi:.6g}]")
        # the chain must close, stay regular and stable over the whole actuator range
        theta = theta0
        for end, key_end in ((lo, 0), (hi, 1)):
            theta = theta0
            for i in range(1, 21):
                u = self.rest_u + (end - self.rest_u) * i / 20
                name = (("angle_min", "angle_max") if self.kind == "cable" else ("stroke_min", "stroke_max"))[key_end]
                try:
                    theta = self.equilibrium(u, theta)
                except ClosureError as exc:
                    self._fail(f"actuator.{name}", f"the chain cannot close at u = {u:.6g} {self.actuator_unit}: {exc}")
                if theta is None or not self._static_stiffness(theta, u) > 0.0:
                    self._fail(f"actuator.{name}", f"no stable equilibrium at u = {u:.6g} {self.actuator_unit}")
        if self.kind == "cable":
            self._check_cables()

    def _check_cables(self) -> None:
        """Both cable halves in tension at rest, over the stroke, and with the frame rolled by
        ±cables.CHECK_SLOPE: a cable cannot push (`boom_slope.models.cables`)."""
        from .cables import CHECK_SLOPE, slack_half, static_tensions

        weight = self.params["boom_mass"] * self.gravity
        keys = ("machine.left_attachment", "machine.right_attachment")
        cg = self.params["boom_cg"]
        clamps = (self.params["left_attachment"][0], self.params["right_attachment"][0])

        def check(theta: float, u: float, roll: float, where: str) -> None:
            tensions = static_tensions(self, theta, u, roll)
            i = slack_half(tensions, weight)
            if i is not None:
                side = ("left", "right")[i]
                self._fail(keys[i], f"the {side} cable half would have to push {where} (tension {tensions[i]:.3g} N, "
                           f"the other half {tensions[1 - i]:.3g} N, boom roll {math.degrees(theta):.1f}°): cables "
                           f"cannot push, the boom would hang on one half; machine.boom_cg is at y = {cg[0]:.3g} m, "
                           f"the clamps at y = {clamps[0]:.3g} and {clamps[1]:.3g} m")

        check(self.rest_theta, self.rest_u, 0.0, "at rest")
        lo, hi = self.actuator_range
        for roll in (0.0, -CHECK_SLOPE, CHECK_SLOPE):
            where_roll = "" if roll == 0.0 else f", the frame rolled {math.degrees(roll):+.0f}°"
            for end in (lo, hi):
                theta = self.rest_theta + roll
                for i in range(0, 5):  # the tensions are smooth in u: five points to each end stop
                    u = self.rest_u + (end - self.rest_u) * i / 4
                    try:
                        theta = self.equilibrium(u, theta, roll)
                    except ClosureError:
                        break  # the stroke's own checks (above, and the slope maps) say why
                    if theta is None:
                        break
                    check(theta, u, roll, f"at u = {u:.4g} {self.actuator_unit}{where_roll}")

    def cable_tensions(self, state, inputs, external: complex = 0j, external_moment: float = 0.0):
        """(left, right) tension of a cable suspension's halves in motion (N; negative: the half would
        have to push, i.e. it is slack); None for the other suspensions (`models.cables`)."""
        if self.kind != "cable":
            return None
        from .cables import tensions_in_motion

        return tensions_in_motion(self, state, inputs, external, external_moment)

    def _static_stiffness(self, theta: float, u: float, roll: float = 0.0) -> float:
        h = 1e-6
        a = self.fast.evaluate((theta + h, 0.0), Inputs(u, roll=roll))[0]
        b = self.fast.evaluate((theta - h, 0.0), Inputs(u, roll=roll))[0]
        return -(a - b) / (2.0 * h)

    def equilibrium(self, u: float, guess: float = 0.0, roll: float = 0.0) -> float | None:
        """The boom's roll at rest with the actuator at u and the frame standing still, rolled by
        `roll` (0: level; a frame on a cross-slope β rolls by β) (Newton on θ'' = 0)."""
        inputs = Inputs(u, roll=roll)
        return rest_newton(lambda theta: self.fast.evaluate((theta, 0.0), inputs)[0], guess)

    # ---- public model --------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the warm starts (the cable kernel's Newton, the generic mechanism's guess): every
        call after a reset gives the same bits as on a new Suspension. The simulator resets its
        plant at the start of every run, so a seed reproduces a run bit for bit."""
        self.kernel.reset()
        self.reference.reset()

    @property
    def actuator_capability(self):
        """Stroke, no-load speed, stall force and peak power (`boom_slope.models.actuator`)."""
        from .actuator import actuator_capability

        return actuator_capability(self.actuator)

    @property
    def actuator_range(self) -> tuple[float, float]:
        a = self.actuator
        return (a["angle_min"], a["angle_max"]) if self.kind == "cable" else (a["stroke_min"], a["stroke_max"])

    @property
    def rest_state(self) -> tuple[float, float]:
        return (self.rest_theta, 0.0)

    @property
    def rest_inputs(self) -> Inputs:
        return Inputs(self.rest_u)

    def derivatives(self, t: float, state, inputs):
        """(θ', θ'') of the nonlinear model (fast path). `inputs`: `Inputs` or a tuple in its order."""
        return self.fast.derivatives(t, state, inputs)

    def evaluate(self, state, inputs) -> tuple[float, float]:
        """(θ'', F): roll acceleration and the generalized force the actuator delivers (N or N·m)."""
        return self.fast.evaluate(state, inputs)

    def actuator_force(self, state, inputs) -> float:
        return self.fast.evaluate(state, inputs)[1]

    def energy(self, state, inputs, origin=(0.0, 0.0), frame_velocity=(0.0, 0.0)) -> float:
        """Kinetic plus potential energy of the boom (J), the frame's reference point at `origin`
        (world, potential zero at z = 0) moving at `frame_velocity`."""
        return self.fast.energy(state, inputs[0], inputs[1], inputs[3], inputs[4], _c(origin), _c(frame_velocity))

    @property
    def boom_points(self) -> dict[str, tuple[float, float]]:
        """Points on the boom in boom coordinates (origin at the centre of gravity, along the boom)."""
        w, s = self.params["boom_half_width"], self.sensors
        return {"tip_left": (w, 0.0), "tip_right": (-w, 0.0),
                "sensor_left": (s["left_y"], s["mount_z"]), "sensor_right": (s["right_y"], s["mount_z"])}

    def boom_pose(self, theta: float, u: float, roll: float = 0.0, origin=(0.0, 0.0)) -> BoomPose:
        """The boom's pose for roll θ, actuator u, frame roll φ, frame reference point at `origin`
        (world). Use origin = (0, frame_height) for a frame standing on level ground at z = 0."""
        c = self.kernel.closure(theta - roll, u)
        rot = complex(math.cos(roll), math.sin(roll))
        o = _c(origin)
        cg_w = o + rot * c
        boom = complex(math.cos(theta), math.sin(theta))
        pts = {k: _t(cg_w + boom * _c(p)) for k, p in self.boom_points.items()}
        return BoomPose(theta, _t(c), _t(cg_w), **pts)

    def linearize(self) -> LinearModel:
        """The linear model about the rest configuration, from the generic mechanism's kinematics."""
        if not hasattr(self, "_linear"):
            kin = self.reference.boom_kinematics(self.rest_theta, self.rest_u)
            self._linear = linear_model_from_kinematics(
                kin, mass=self.params["boom_mass"], inertia=self.params["boom_inertia"], gravity=self.gravity,
                joint_damping=self.fast.c_joint, centring_stiffness=self.fast.k_centring,
                dampers=[(_t(f), _t(d), k) for f, d, k in self.fast.dampers],
                actuator=self.actuator_name, actuator_unit=self.actuator_unit, force_unit=self.force_unit,
                rest_u=self.rest_u, rest_theta=self.rest_theta)
            for value in self._linear.to_dict().values():
                _assert_finite(value, self.name)
        return self._linear

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "suspension": self.kind, "machine": dict(self.params),
                "actuator": dict(self.actuator), "sensors": dict(self.sensors),
                "rest": {"u": self.rest_u, "theta": self.rest_theta}, "linear": self.linearize().to_dict()}


def _assert_finite(value, name):
    if isinstance(value, float) and not math.isfinite(value):
        raise ModelError("machine", f"{name}: the linear model is not finite")
    if isinstance(value, (list, tuple)):
        for v in value:
            _assert_finite(v, name)
    if isinstance(value, dict):
        for v in value.values():
            _assert_finite(v, name)


def suspension_from_dict(data: Mapping[str, Any], name: str = "machine") -> Suspension:
    """From the shared sections {'machine': {...}, 'actuator': {...}, 'sensors': {...}}."""
    if "machine" not in data or not isinstance(data["machine"], Mapping):
        raise ModelError("machine", "missing: the machine description section")
    return Suspension(data["machine"], data.get("actuator"), data.get("sensors"), name=name)


def load_suspension(preset_or_path: str | Path | Mapping[str, Any]) -> Suspension:
    """A preset name (`lab_cable`), the path of a parameter file in the presets' format, or a dict
    with the shared sections ('machine', 'actuator', 'sensors')."""
    if isinstance(preset_or_path, Mapping):
        return suspension_from_dict(preset_or_path)
    from boom_slope.config import ConfigError, load_param_file, preset_path

    path = preset_path(preset_or_path)
    shared = load_param_file(path).get("/**")
    if shared is None:
        raise ConfigError(f"parameter file '{path}' has no '/**: ros__parameters:' entry")
    name = Path(path).stem
    return suspension_from_dict(shared, name=name)


__all__ = ["SUSPENSIONS", "BoomPose", "Inputs", "ModelError", "Suspension", "kernels", "load_suspension",
           "suspension_from_dict"]
