"""The linear model of a suspension about its rest configuration (frame level, boom in equilibrium).

Built from the exact second-order kinematics of the boom's centre of gravity p(θr, u) (frame
coordinates) that the generic mechanism computes. With p_θ = ∂p/∂θr etc. at rest, where the
equilibrium makes p_θ,z = 0, the linearised equation of motion is

    (I + m|p_θ|²) θ'' + C θ' + (m g p_θθ,z + k_c) θ
        = -(m p_θ·p_u s² + C_u s + m g p_θu,z) u
          + (m(|p_θ|² - p_θ·J p) s² + C s + m g (p_θθ,z - p_θ,y) + k_c) φ  -  m p_θ,y a_y

(Laplace variable s, deviations from rest, J the rotation by +90°, C and C_u the damping of the
joints, the centring element and the dampers, k_c the centring spring's torsional stiffness on the
boom's roll relative to the frame, θ - φ), and the generalized force the actuator delivers (the analogue of the paper's
eq. (9)) is

    F - F0 = (m p_u·p_θ s² + C_u s + m g p_θu,z) θ + (m|p_u|² s² + C_uu s + m g p_uu,z) u
             + (m(p_u·J p - p_u·p_θ) s² - C_u s + m g (p_u,y - p_θu,z)) φ + m p_u,y a_y + m p_u,z a_z.

The coefficient of θ in F equals minus the coefficient of u in the boom's equation: the symmetric
inertia and stiffness of a Lagrangian system.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np


def _poly_str(coeffs) -> str:
    terms = []
    n = len(coeffs) - 1
    for k, a in enumerate(coeffs):
        p = n - k
        if a == 0.0:
            continue
        var = "" if p == 0 else ("s" if p == 1 else f"s^{p}")
        terms.append(f"{a:.6g}{(' ' + var) if var else ''}")
    return " + ".join(terms).replace("+ -", "- ") or "0"


def _second_order(coeffs) -> tuple[float | None, float | None]:
    """(ω, ζ) of a s² + b s + c when its roots are a complex (or imaginary) pair, else (None, None)."""
    a, b, c = (float(x) for x in coeffs)
    if a == 0.0 or c / a <= 0.0 or b * b >= 4.0 * a * c:
        return None, None
    w = math.sqrt(c / a)
    return w, b / (2.0 * math.sqrt(a * c)) * (1.0 if a > 0 else -1.0)


@dataclass
class LinearModel:
    """θ/u, θ/φ, θ/a_y and the actuator's generalized force about the rest configuration.

    Transfer functions are python-control `TransferFunction`s (input: actuator coordinate u in rad
    or m, frame roll φ in rad, lateral acceleration a_y of the frame's reference point in m/s²;
    output: absolute boom roll θ in rad, deviations from rest). `force_u` and `force_phi` (N or N·m)
    are improper (the actuator drives the boom's inertia), so they have no state-space form."""

    actuator: str                    # 'pulley_angle' or 'cylinder_length'
    actuator_unit: str               # 'rad' or 'm'
    force_unit: str                  # 'N·m' or 'N'
    rest_u: float
    rest_theta: float
    static_force: float              # F0, the actuator's load at rest
    mass: float                      # I + m|p_θ|² [kg m²]
    damping: float                   # C [N m s/rad]
    stiffness: float                 # m g p_θθ,z [N m/rad]
    num_u: tuple[float, float, float]
    num_phi: tuple[float, float, float]
    num_ay: float
    force_theta: tuple[float, float, float]   # F's polynomial in s acting on θ
    force_u_direct: tuple[float, float, float]
    force_phi_direct: tuple[float, float, float]
    force_accel: tuple[float, float]         # F per a_y, per a_z
    _cache: dict = field(default_factory=dict, repr=False)

    # ---- polynomials and transfer functions --------------------------------------------------
    @property
    def den(self) -> tuple[float, float, float]:
        return (self.mass, self.damping, self.stiffness)

    def _tf(self, num, den=None):
        import control

        den = self.den if den is None else den
        return control.tf(list(np.atleast_1d(np.asarray(num, dtype=float))), list(np.asarray(den, dtype=float)))

    @property
    def theta_u(self):
        return self._tf(self.num_u)

    @property
    def theta_phi(self):
        return self._tf(self.num_phi)

    @property
    def theta_accel_y(self):
        return self._tf([self.num_ay])

    def _force_num(self, num_theta, direct) -> np.ndarray:
        return np.polyadd(np.polymul(self.force_theta, num_theta), np.polymul(direct, self.den))

    @property
    def force_u(self):
        """(F - F0)/u: generalized actuator force per unit actuator coordinate (improper)."""
        return self._tf(self._force_num(self.num_u, self.force_u_direct))

    @property
    def force_phi(self):
        """(F - F0)/φ with the actuator held (improper)."""
        return self._tf(self._force_num(self.num_phi, self.force_phi_direct))

    def state_space(self):
        """θ from inputs (u, φ, a_y), observable canonical form: x1 = θ - D·input, two states."""
        import control

        m, c, k = self.den
        a1, a0 = c / m, k / m
        cols_b, cols_d = [], []
        for num in (self.num_u, self.num_phi, (0.0, 0.0, self.num_ay)):
            n2, n1, n0 = (x / m for x in num)
            cols_d.append(n2)
            cols_b.append((n1 - n2 * a1, n0 - n2 * a0))
        A = [[-a1, 1.0], [-a0, 0.0]]
        B = [[b[0] for b in cols_b], [b[1] for b in cols_b]]
        return control.ss(A, B, [[1.0, 0.0]], [cols_d])

    @property
    def ss_u(self):
        return self.state_space()[0, 0]

    @property
    def ss_phi(self):
        return self.state_space()[0, 1]

    # ---- characteristic numbers --------------------------------------------------------------
    @property
    def poles(self) -> np.ndarray:
        return np.roots(self.den)

    @property
    def zeros(self) -> np.ndarray:
        """Zeros of θ/u."""
        num = np.trim_zeros(np.asarray(self.num_u, dtype=float), "f")
        return np.roots(num) if len(num) > 1 else np.array([])

    @property
    def natural_frequency(self) -> float:
        return math.sqrt(self.stiffness / self.mass)

    @property
    def damping_ratio(self) -> float:
        return self.damping / (2.0 * math.sqrt(self.stiffness * self.mass))

    @property
    def anti_resonance(self) -> float | None:
        """ω of the complex zero pair of θ/u [rad/s]; None when the zeros are not a complex pair."""
        return _second_order(self.num_u)[0]

    @property
    def anti_resonance_damping(self) -> float | None:
        return _second_order(self.num_u)[1]

    @property
    def dc_gain(self) -> float:
        """θ/u at s = 0 [rad per rad or per m]."""
        return self.num_u[2] / self.stiffness

    @property
    def dc_gain_phi(self) -> float:
        return self.num_phi[2] / self.stiffness

    @property
    def high_frequency_gain(self) -> float:
        return self.num_u[0] / self.mass

    @property
    def structure(self) -> str:
        """'second order over second order with complex zeros', or what it is instead."""
        if self.anti_resonance is None:
            return "zeros of θ/u are not a complex pair"
        if np.any(np.abs(np.imag(self.poles)) == 0.0):
            return "poles of θ/u are not a complex pair"
        return "second order over second order, complex zeros (anti-resonance) and complex poles (resonance)"

    @property
    def has_paper_structure(self) -> bool:
        return self.anti_resonance is not None and bool(np.all(np.imag(self.poles) != 0.0))

    # ---- reporting ---------------------------------------------------------------------------
    def describe_tf(self, num, den=None) -> str:
        den = self.den if den is None else den
        return f"({_poly_str(num)}) / ({_poly_str(den)})"

    def to_dict(self) -> dict[str, Any]:
        def cplx(values):
            return [[float(np.real(v)), float(np.imag(v))] for v in values]

        def hz(w):
            return None if w is None else w / (2.0 * math.pi)

        fu = self._force_num(self.num_u, self.force_u_direct)
        fp = self._force_num(self.num_phi, self.force_phi_direct)
        return {
            "actuator": self.actuator,
            "actuator_unit": self.actuator_unit,
            "force_unit": self.force_unit,
            "rest": {"u": self.rest_u, "theta": self.rest_theta, "actuator_force": self.static_force},
            "theta_u": {"num": [float(x) for x in self.num_u], "den": [float(x) for x in self.den]},
            "theta_phi": {"num": [float(x) for x in self.num_phi], "den": [float(x) for x in self.den]},
            "theta_accel_y": {"num": [float(self.num_ay)], "den": [float(x) for x in self.den]},
            "force_u": {"num": [float(x) for x in fu], "den": [float(x) for x in self.den]},
            "force_phi": {"num": [float(x) for x in fp], "den": [float(x) for x in self.den]},
            "poles": cplx(self.poles),
            "zeros": cplx(self.zeros),
            "natural_frequency_rad_s": self.natural_frequency,
            "natural_frequency_hz": hz(self.natural_frequency),
            "damping_ratio": self.damping_ratio,
            "anti_resonance_rad_s": self.anti_resonance,
            "anti_resonance_hz": hz(self.anti_resonance),
            "anti_resonance_damping_ratio": self.anti_resonance_damping,
            "dc_gain": self.dc_gain,
            "dc_gain_phi": self.dc_gain_phi,
            "high_frequency_gain": self.high_frequency_gain,
            "structure": self.structure,
        }


def _clean(x: float, scale: float) -> float:
    return 0.0 if abs(x) < 1e-12 * scale else x


def linear_model_from_kinematics(kin: dict[str, np.ndarray], *, mass: float, inertia: float, gravity: float,
                                 joint_damping: float, dampers, actuator: str, actuator_unit: str,
                                 force_unit: str, rest_u: float, rest_theta: float,
                                 centring_stiffness: float = 0.0) -> LinearModel:
    """Assemble the linear model from the boom's kinematics at rest (see the module docstring).
    `dampers`: (frame point, boom point in boom coordinates, coefficient), points as (y, z)."""
    m, g = mass, gravity
    p = np.asarray(kin["p"], dtype=float)
    pt, pu = np.asarray(kin["p_theta"]), np.asarray(kin["p_u"])
    ptt, ptu, puu = kin["p_theta_theta"], kin["p_theta_u"], kin["p_u_u"]
    Jp = np.array([-p[1], p[0]])
    c_th, c_thu, c_uu = float(joint_damping), 0.0, 0.0
    rot = np.array([[math.cos(rest_theta), -math.sin(rest_theta)], [math.sin(rest_theta), math.cos(rest_theta)]])
    for f, d, k in dampers:
        rd = rot @ np.asarray(d, dtype=float)
        D = p + rd - np.asarray(f, dtype=float)
        n = D / np.linalg.norm(D)
        l_th = float(n @ (pt + np.array([-rd[1], rd[0]])))
        l_u = float(n @ pu)
        c_th += k * l_th * l_th
        c_thu += k * l_th * l_u
        c_uu += k * l_u * l_u
    M0 = inertia + m * float(pt @ pt)
    scale = (M0, max(c_th, 1e-300), m * g * (abs(float(ptt[1])) + float(np.hypot(*pt))))
    K = m * g * float(ptt[1])
    num_u = (-m * float(pt @ pu), -c_thu, -m * g * float(ptu[1]))
    # cancellations (a pivot at the reference point) leave rounding noise: make it an exact zero
    raw_phi = (m * (float(pt @ pt) - float(pt @ Jp)), c_th, m * g * (float(ptt[1]) - float(pt[0])))
    num_phi = (_clean(raw_phi[0], scale[0]), _clean(raw_phi[1], scale[1]), _clean(raw_phi[2], scale[2]))
    if centring_stiffness:
        # a torsion spring k on θr = θ - φ: k θ on the left, k φ on the right (no u: it is not in F)
        K += centring_stiffness
        num_phi = (num_phi[0], num_phi[1], num_phi[2] + centring_stiffness)
    return LinearModel(
        actuator=actuator, actuator_unit=actuator_unit, force_unit=force_unit,
        rest_u=rest_u, rest_theta=rest_theta, static_force=m * g * float(pu[1]),
        mass=M0, damping=c_th, stiffness=K, num_u=num_u, num_phi=num_phi, num_ay=-m * float(pt[0]),
        force_theta=(m * float(pu @ pt), c_thu, m * g * float(ptu[1])),
        force_u_direct=(m * float(pu @ pu), c_uu, m * g * float(puu[1])),
        force_phi_direct=(m * (float(pu @ Jp) - float(pu @ pt)), -c_thu, m * g * (float(pu[0]) - float(ptu[1]))),
        force_accel=(m * float(pu[0]), m * float(pu[1])),
    )
