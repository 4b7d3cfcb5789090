"""Rational transfer-function fit to a measured FRF: G(s) = N(s) / D(s), D monic,

    N(s) = a_na s^na + … + a_0,    D(s) = s^nb + b_(nb−1) s^(nb−1) + … + b_0,

of any orders, (2, 2) by default (the paper's eq. 18). The recipe is that of FDIDENT's estimator
(Pintelon & Schoukens, *System Identification: a Frequency Domain Approach*):

1. **Levy**: the linear least-squares solution of the equation error N(Ω) − D(Ω) G, each line weighted
   by 1/σ_k. Fast and biased (it overweights lines where |D| is large, and noise on G enters D).
2. **Sanathanan–Koerner**: repeat the linear solve with each line also divided by |D_prev(Ω_k)|, which
   removes most of that weighting; it converges to a point near, but not at, the ML optimum.
3. **Maximum likelihood** by Levenberg–Marquardt from the SK result, on the cost

       V(θ) = Σ_k |N(Ω_k) U_k − D(Ω_k) Y_k|² / (σ²_Y,k |D|² + σ²_U,k |N|² − 2 Re(σ²_YU,k D conj(N)))

   i.e. the errors-in-variables cost when the FRF comes with its input and output spectra and their
   (co)variances (a periodic experiment: noise on the actuator position is accounted for), and with
   U = 1, Y = G, σ²_Y = σ²_G otherwise, where it reduces to Σ |G_k − N/D|² / σ²_G,k.

Frequencies are scaled (Ω = jω/ω_s, ω_s the geometric mean of the band) and the Jacobian's columns
normalised, so high orders stay well conditioned; the result is returned in physical units.
With `stable=True` unstable poles of the linear starts are reflected into the left half-plane and
no LM step may leave it.

At the optimum of a correct model, with circular complex Gaussian noise of known variances,
2V is χ² with 2F − n_θ degrees of freedom: E[V] = F − n_θ/2, std √(F − n_θ/2) (F lines, n_θ free
parameters). When the variances are sample variances over M periods each line's term is
F(2, 2(M−1))-distributed instead: the mean is multiplied by (M−1)/(M−2) and the variance by
(M−1)³/((M−2)²(M−3)); the parameter covariance ½(JᵀJ)⁻¹ is inflated by the sample-ML efficiency
loss (M−2)/(M−3) (Schoukens, Pintelon, Vandersteen & Guillaume, Automatica 33 (1997) 1073). The
tests check these numbers by Monte Carlo. A cost far above its expectation says the model order is
too low or the noise variances are underestimated (distortion, transients).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from boom_slope.identification.errors import IdentificationError
from boom_slope.identification.frf import FrequencyResponse

METHODS = ("levy", "sk", "ml")


def parameter_names(num_order: int, den_order: int) -> tuple[str, ...]:
    """Free parameters in the model file's order: a_na … a_0, then b_(nb−1) … b_0."""
    return (tuple(f"a{i}" for i in range(num_order, -1, -1))
            + tuple(f"b{j}" for j in range(den_order - 1, -1, -1)))


class _Problem:
    """The data of one fit in scaled frequency, and the residual and Jacobian of the ML cost."""

    def __init__(self, frf: FrequencyResponse, na: int, nb: int, noise_model: str):
        self.na, self.nb = na, nb
        self.n = na + 1 + nb
        w = 2 * np.pi * frf.frequency_hz
        positive = w[w > 0]
        self.w_scale = float(np.exp(np.mean(np.log(positive)))) if positive.size else 1.0
        omega = 1j * w / self.w_scale
        degree = max(na, nb)
        self.powers = omega[:, None] ** np.arange(degree + 1)[None, :]
        self.G = frf.response
        self.sigma = frf.std
        if noise_model == "eiv":
            self.U, self.Y = frf.input_spectrum, frf.output_spectrum
            self.vu, self.vy = frf.input_variance, frf.output_variance
            self.cyu = frf.cross_variance if frf.cross_variance is not None else np.zeros_like(self.U)
        else:
            self.U = np.ones_like(self.G)
            self.Y = self.G
            self.vu = np.zeros(self.G.size)
            self.vy = frf.variance
            self.cyu = np.zeros_like(self.G)
        # physical (ascending) = scaled / factor
        self.factor = np.concatenate([self.w_scale ** (np.arange(na + 1) - nb),
                                      self.w_scale ** (np.arange(nb) - nb)])

    def split(self, theta):
        return theta[: self.na + 1], theta[self.na + 1:]

    def polys(self, theta):
        a, b = self.split(theta)
        num = self.powers[:, : self.na + 1] @ a
        den = self.powers[:, : self.nb] @ b + self.powers[:, self.nb]
        return num, den

    def residual(self, theta) -> np.ndarray:
        num, den = self.polys(theta)
        return (num * self.U - den * self.Y) / np.sqrt(self._weight(num, den))

    def _weight(self, num, den):
        w = (self.vy * np.abs(den) ** 2 + self.vu * np.abs(num) ** 2
             - 2 * np.real(self.cyu * den * np.conj(num)))
        return np.maximum(w, 1e-300)

    def residual_jacobian(self, theta):
        num, den = self.polys(theta)
        wgt = self._weight(num, den)
        sq = np.sqrt(wgt)
        e = (num * self.U - den * self.Y) / sq
        pa = self.powers[:, : self.na + 1]
        pb = self.powers[:, : self.nb]
        d_err = np.concatenate([pa * self.U[:, None], -pb * self.Y[:, None]], axis=1)
        d_w = np.concatenate([
            2 * self.vu[:, None] * np.real(np.conj(num)[:, None] * pa)
            - 2 * np.real(self.cyu[:, None] * den[:, None] * np.conj(pa)),
            2 * self.vy[:, None] * np.real(np.conj(den)[:, None] * pb)
            - 2 * np.real(self.cyu[:, None] * pb * np.conj(num)[:, None]),
        ], axis=1)
        jac = d_err / sq[:, None] - e[:, None] * d_w / (2 * wgt[:, None])
        return e, jac

    def linear_solve(self, weights) -> np.ndarray:
        """Scaled θ minimising Σ w_k² |N − D G|² (Levy's equation error, weighted)."""
        pa = self.powers[:, : self.na + 1]
        pb = self.powers[:, : self.nb]
        a_mat = np.concatenate([pa, -pb * self.G[:, None]], axis=1) * weights[:, None]
        rhs = self.powers[:, self.nb] * self.G * weights
        real_a = np.concatenate([a_mat.real, a_mat.imag])
        real_b = np.concatenate([rhs.real, rhs.imag])
        norms = np.linalg.norm(real_a, axis=0)
        norms[norms == 0] = 1.0
        sol, *_ = np.linalg.lstsq(real_a / norms, real_b, rcond=None)
        return sol / norms

    def numerator_for(self, b, weights) -> np.ndarray:
        """Scaled numerator minimising Σ w_k² |N − D G|² for a given denominator."""
        den = self.powers[:, : self.nb] @ b + self.powers[:, self.nb]
        pa = self.powers[:, : self.na + 1] * weights[:, None]
        rhs = den * self.G * weights
        real_a = np.concatenate([pa.real, pa.imag])
        real_b = np.concatenate([rhs.real, rhs.imag])
        norms = np.linalg.norm(real_a, axis=0)
        norms[norms == 0] = 1.0
        sol, *_ = np.linalg.lstsq(real_a / norms, real_b, rcond=None)
        return sol / norms


def _den_roots(b_scaled: np.ndarray) -> np.ndarray:
    if b_scaled.size == 0:
        return np.zeros(0, dtype=complex)
    return np.roots(np.concatenate([[1.0], b_scaled[::-1]]))


def _is_stable(b_scaled: np.ndarray) -> bool:
    return bool(np.all(_den_roots(b_scaled).real < 0))


def _reflect(b_scaled: np.ndarray) -> tuple[np.ndarray, bool]:
    """Denominator with its right-half-plane poles mirrored into the left; whether any were."""
    roots = _den_roots(b_scaled)
    bad = roots.real >= 0
    if not bad.any():
        return b_scaled, False
    roots = np.where(bad, -np.abs(roots.real) - 1e-9 + 1j * roots.imag, roots)
    poly = np.real(np.poly(roots))
    return poly[1:][::-1].copy(), True


def _levenberg_marquardt(problem: _Problem, theta, *, stable: bool, max_iterations: int):
    e, jac = problem.residual_jacobian(theta)
    r = np.concatenate([e.real, e.imag])
    cost = float(r @ r)
    lam = None
    converged = False
    iterations = 0
    while iterations < max_iterations:
        iterations += 1
        jr = np.concatenate([jac.real, jac.imag])
        norms = np.linalg.norm(jr, axis=0)
        norms[norms == 0] = 1.0
        u_mat, s, vt = np.linalg.svd(jr / norms, full_matrices=False)
        utr = u_mat.T @ r
        if lam is None:
            lam = 1e-4 * float(s[0]) ** 2
        accepted = False
        for _ in range(40):
            step_scaled = -(vt.T @ (s * utr / (s ** 2 + lam)))
            trial = theta + step_scaled / norms
            if stable and problem.nb and not _is_stable(problem.split(trial)[1]):
                lam *= 10
                continue
            e_t, jac_t = problem.residual_jacobian(trial)
            r_t = np.concatenate([e_t.real, e_t.imag])
            cost_t = float(r_t @ r_t)
            if np.isfinite(cost_t) and cost_t <= cost:
                accepted = True
                break
            lam *= 10
        if not accepted:
            converged = True  # no step lowers the cost: at a (constrained) minimum to rounding
            break
        decrease = cost - cost_t
        small_step = np.linalg.norm(step_scaled) <= 1e-10 * (1 + np.linalg.norm(theta * norms))
        theta, e, jac, r, cost = trial, e_t, jac_t, r_t, cost_t
        lam = max(lam / 10, 1e-15 * float(s[0]) ** 2)
        if decrease <= 1e-12 * max(cost, 1e-300) or small_step:
            converged = True
            break
    return theta, e, jac, cost, iterations, converged


def _covariance_scaled(problem: _Problem, jac: np.ndarray) -> np.ndarray:
    """½ (JᵀJ)⁻¹ of the scaled parameters, or an error naming the rank deficiency."""
    jr = np.concatenate([jac.real, jac.imag])
    norms = np.linalg.norm(jr, axis=0)
    if (norms == 0).any():
        names = parameter_names(problem.na, problem.nb)
        asc = list(names[: problem.na + 1][::-1]) + list(names[problem.na + 1:][::-1])
        bad = [asc[i] for i in np.flatnonzero(norms == 0)]
        raise IdentificationError(f"the data carry no information on {', '.join(bad)}")
    _, s, vt = np.linalg.svd(jr / norms, full_matrices=False)
    if s[-1] <= 1e-12 * s[0]:
        raise IdentificationError(
            f"the parameters are not identifiable from these {problem.G.size} lines (Jacobian condition "
            f"{s[0] / max(s[-1], 1e-300):.1e}): the model order is too high for the data, or the band too narrow")
    inner = (vt.T / s ** 2) @ vt
    return 0.5 * inner / np.outer(norms, norms)


@dataclass(frozen=True)
class ModalValues:
    """Natural frequency (Hz) and damping ratio of a second-order factor, with 1σ (None if unknown)."""

    frequency_hz: float
    damping_ratio: float
    frequency_std_hz: float | None = None
    damping_std: float | None = None


def _pair_of(poly_desc: np.ndarray):
    """The dominant second-order factor of a polynomial: its coefficients (quadratic) or its
    least-damped complex root pair. Returns (wn, zeta, d_wn, d_zeta) with gradients over the
    ascending coefficients below the leading one (normalised), or None."""
    poly = np.asarray(poly_desc, dtype=float)
    lead = poly[0]
    if lead == 0 or poly.size < 3:
        return None
    c = poly / lead
    deg = c.size - 1
    if deg == 2:
        c1, c0 = c[1], c[2]
        if c0 <= 0:
            return None
        wn = math.sqrt(c0)
        zeta = c1 / (2 * wn)
        # gradients over (c0, c1) ascending
        return wn, zeta, np.array([1 / (2 * wn), 0.0]), np.array([-c1 / (4 * c0 * wn), 1 / (2 * wn)])
    roots = np.roots(c)
    pairs = [p for p in roots if p.imag > 1e-12 * max(1.0, abs(p))]
    if not pairs:
        return None
    p = min(pairs, key=lambda q: -q.real / abs(q))
    dpoly = np.polyval(np.polyder(c), p)
    if dpoly == 0:
        return None
    dp = -(p ** np.arange(deg)) / dpoly  # ∂p/∂c_j for c_0 … c_(deg−1)
    wn = abs(p)
    zeta = -p.real / wn
    d_wn = np.real(np.conj(p) * dp) / wn
    d_zeta = -np.real(dp) / wn + p.real * d_wn / wn ** 2
    return wn, zeta, d_wn, d_zeta


def leading_normalised_modal_values(poly_desc, covariance) -> ModalValues | None:
    """`modal_values` of a polynomial whose every coefficient is free (descending, e.g. a numerator
    a_n s^n + … + a_0), with `covariance` over all of them: the 1σ go through the normalisation
    c_j = a_j / a_n (∂c_j/∂a_j = 1/a_n, ∂c_j/∂a_n = −a_j/a_n²)."""
    poly = np.asarray(poly_desc, dtype=float)
    pair = _pair_of(poly)
    if pair is None:
        return None
    wn, zeta, d_wn, d_zeta = pair
    lead = poly[0]
    asc = poly[::-1]  # a_0 … a_n
    deg = asc.size - 1
    jac = np.zeros((deg, deg + 1))  # ∂c_j / ∂a_k, k ascending
    for j in range(deg):
        jac[j, j] = 1.0 / lead
        jac[j, deg] = -asc[j] / lead ** 2
    cov_asc = np.asarray(covariance)[::-1, ::-1]
    g_wn, g_zeta = jac.T @ d_wn, jac.T @ d_zeta
    f_std = math.sqrt(max(float(g_wn @ cov_asc @ g_wn), 0.0)) / (2 * math.pi)
    z_std = math.sqrt(max(float(g_zeta @ cov_asc @ g_zeta), 0.0))
    return ModalValues(wn / (2 * math.pi), float(zeta), f_std, z_std)


def modal_values(num_or_den, covariance=None, index=None) -> ModalValues | None:
    """Natural frequency and damping of the dominant factor of a polynomial (descending powers),
    with their 1σ from `covariance` over the coefficients at positions `index` (ascending, below the
    leading one) of a monic denominator."""
    pair = _pair_of(num_or_den)
    if pair is None:
        return None
    wn, zeta, d_wn, d_zeta = pair
    f_std = z_std = None
    if covariance is not None and index is not None:
        cov = np.asarray(covariance)[np.ix_(index, index)]
        f_std = math.sqrt(max(float(d_wn @ cov @ d_wn), 0.0)) / (2 * math.pi)
        z_std = math.sqrt(max(float(d_zeta @ cov @ d_zeta), 0.0))
    return ModalValues(wn / (2 * math.pi), float(zeta), f_std, z_std)


@dataclass(frozen=True)
class RationalFit:
    """A fitted G(s) = num(s) / den(s) (descending powers, den monic) and what it rests on."""

    method: str
    num: np.ndarray
    den: np.ndarray
    parameters: tuple[str, ...]
    values: np.ndarray
    covariance: np.ndarray
    cost: float
    expected_cost: float
    cost_std: float | None
    frequency_hz: np.ndarray
    residuals: np.ndarray
    iterations: int
    converged: bool
    noise_model: str
    stable_enforced: bool
    warnings: tuple[str, ...] = field(default=())

    @property
    def orders(self) -> tuple[int, int]:
        return self.num.size - 1, self.den.size - 1

    @property
    def lines(self) -> int:
        return int(self.frequency_hz.size)

    @property
    def frequency_range_hz(self) -> tuple[float, float]:
        return float(self.frequency_hz[0]), float(self.frequency_hz[-1])

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))

    @property
    def num_std(self) -> np.ndarray:
        return self.std[: self.num.size]

    @property
    def den_std(self) -> np.ndarray:
        return np.concatenate([[0.0], self.std[self.num.size:]])

    @property
    def poles(self) -> np.ndarray:
        return np.roots(self.den) if self.den.size > 1 else np.zeros(0, complex)

    @property
    def zeros(self) -> np.ndarray:
        num = np.trim_zeros(self.num, "f")
        return np.roots(num) if num.size > 1 else np.zeros(0, complex)

    @property
    def resonance(self) -> ModalValues | None:
        """The dominant pole pair: natural frequency and damping with their 1σ."""
        na, nb = self.orders
        # covariance index of b_0 … b_(nb−1) (ascending) among the parameters (descending)
        index = [na + 1 + (nb - 1 - j) for j in range(nb)]
        return modal_values(self.den, self.covariance, index)

    @property
    def antiresonance(self) -> ModalValues | None:
        """The dominant zero pair (the anti-resonance of the boom suspensions) with its 1σ."""
        num = np.trim_zeros(self.num, "f")
        lead = self.num.size - num.size  # leading coefficients that are exactly zero
        cov = self.covariance[lead:self.num.size, lead:self.num.size]
        return leading_normalised_modal_values(num, cov)

    @property
    def natural_frequency_hz(self) -> float | None:
        r = self.resonance
        return None if r is None else r.frequency_hz

    @property
    def damping_ratio(self) -> float | None:
        r = self.resonance
        return None if r is None else r.damping_ratio

    @property
    def dc_gain(self) -> float | None:
        return None if self.den[-1] == 0 else float(self.num[-1] / self.den[-1])

    @property
    def cost_ratio(self) -> float:
        return self.cost / self.expected_cost if self.expected_cost > 0 else math.inf

    def response(self, frequency_hz) -> np.ndarray:
        s = 2j * np.pi * np.asarray(frequency_hz, dtype=float)
        return np.polyval(self.num, s) / np.polyval(self.den, s)

    def response_uncertainty(self, frequency_hz):
        """1σ of the model's response from the parameter covariance (first order): returns
        (std of |G|, std of the phase in rad, std of G as a complex number)."""
        s = 2j * np.pi * np.asarray(frequency_hz, dtype=float)
        num = np.polyval(self.num, s)
        den = np.polyval(self.den, s)
        g = num / den
        na, nb = self.orders
        d_num = s[:, None] ** np.arange(na, -1, -1)[None, :] / den[:, None]
        d_den = -g[:, None] * s[:, None] ** np.arange(nb - 1, -1, -1)[None, :] / den[:, None]
        jac = np.concatenate([d_num, d_den], axis=1)  # ∂G/∂θ, θ in the parameters' order
        cov = self.covariance
        mag = np.abs(g)
        j_mag = np.real(np.conj(g)[:, None] * jac) / mag[:, None]
        j_phase = np.imag(jac / g[:, None])
        var_mag = np.einsum("ij,jk,ik->i", j_mag, cov, j_mag)
        var_phase = np.einsum("ij,jk,ik->i", j_phase, cov, j_phase)
        var_c = np.real(np.einsum("ij,jk,ik->i", jac, cov, np.conj(jac)))
        return (np.sqrt(np.clip(var_mag, 0, None)), np.sqrt(np.clip(var_phase, 0, None)),
                np.sqrt(np.clip(var_c, 0, None)))

    def to_control(self):
        import control

        return control.tf(self.num, self.den)


def _expected_cost(lines: int, n_params: int, dof: int | None) -> tuple[float, float | None]:
    base = lines - n_params / 2
    if dof is None:
        return base, math.sqrt(max(base, 0.0))
    m = dof
    if m <= 2:
        return math.inf, None
    mean = base * (m - 1) / (m - 2)
    if m <= 3:
        return mean, None
    return mean, math.sqrt(max(base, 0.0) * (m - 1) ** 3 / ((m - 2) ** 2 * (m - 3)))


def _resolve_noise_model(frf: FrequencyResponse, noise_model: str) -> str:
    if noise_model not in ("auto", "frf", "eiv"):
        raise IdentificationError(f"noise_model must be auto, frf or eiv, got {noise_model!r}")
    if noise_model == "auto":
        return "eiv" if frf.has_input_output else "frf"
    if noise_model == "eiv" and not frf.has_input_output:
        raise IdentificationError("the errors-in-variables cost needs the FRF's input and output spectra "
                                  "and variances (a periodic experiment)")
    return noise_model


def fit_rational(frf: FrequencyResponse, orders: tuple[int, int] = (2, 2), *, method: str = "ml",
                 stable: bool = True, frequency_range: tuple[float, float] | None = None,
                 noise_model: str = "auto", sk_iterations: int = 20, max_iterations: int = 100
                 ) -> RationalFit:
    """Fit N(s)/D(s) of `orders` = (numerator order, denominator order) to `frf` (module docstring).
    `method`: 'levy', 'sk' or 'ml' (each starts from the previous); `stable`: keep the poles in the
    left half-plane. Raises IdentificationError instead of returning anything non-finite."""
    if method not in METHODS:
        raise IdentificationError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if not (isinstance(orders, (tuple, list)) and len(orders) == 2
            and all(isinstance(o, (int, np.integer)) and not isinstance(o, bool) for o in orders)):
        raise IdentificationError(f"orders must be (numerator order, denominator order) integers, got {orders!r}")
    na, nb = int(orders[0]), int(orders[1])
    if na < 0 or nb < 0:
        raise IdentificationError(f"model orders must be non-negative, got ({na}, {nb})")
    frf = frf.select(frequency_range)
    n_params = na + 1 + nb
    if frf.lines < n_params:
        raise IdentificationError(
            f"the ({na}, {nb}) model has {n_params} free parameters and needs at least {n_params} frequency "
            f"lines (two real equations each, twice the parameters); got {frf.lines}. Excite more lines or "
            "lower the order")
    if not np.any(np.abs(frf.response) > 0):
        raise IdentificationError("the FRF is zero on every line: the output does not respond to the input")
    noise = _resolve_noise_model(frf, noise_model)
    problem = _Problem(frf, na, nb, noise)
    warnings: list[str] = []
    weights = 1.0 / problem.sigma
    theta = problem.linear_solve(weights)
    reflected = False

    def make_stable(th):
        nonlocal reflected
        if not stable or nb == 0:
            return th
        b, flipped = _reflect(problem.split(th)[1])
        if not flipped:
            return th
        reflected = True
        return np.concatenate([problem.numerator_for(b, weights / np.abs(
            problem.powers[:, :nb] @ b + problem.powers[:, nb])), b])

    iterations = 1
    if method in ("sk", "ml"):
        prev = theta
        for _ in range(int(sk_iterations)):
            _, den = problem.polys(prev)
            nxt = problem.linear_solve(weights / np.maximum(np.abs(den), 1e-300))
            iterations += 1
            if not np.all(np.isfinite(nxt)):
                break
            change = np.linalg.norm(nxt - prev) / max(np.linalg.norm(prev), 1e-300)
            prev = nxt
            if change < 1e-10:
                break
        theta = prev
    theta = make_stable(theta)
    converged = True
    if method == "ml":
        if not np.all(np.isfinite(theta)):
            theta = make_stable(problem.linear_solve(weights))
        theta, e, jac, cost, lm_iterations, converged = _levenberg_marquardt(
            problem, theta, stable=stable, max_iterations=int(max_iterations))
        iterations += lm_iterations
        if not converged:
            warnings.append(f"Levenberg–Marquardt stopped after {max_iterations} iterations before "
                            "converging; the estimate may not be the ML optimum")
    else:
        e, jac = problem.residual_jacobian(theta)
        cost = float(np.sum(np.abs(e) ** 2))
    if reflected:
        warnings.append("the linear start had unstable poles; they were mirrored into the left half-plane")
    if not (np.all(np.isfinite(theta)) and np.isfinite(cost)):
        raise IdentificationError(f"the {method} fit diverged (non-finite parameters); check the data and "
                                  "the model order")
    cov_scaled = _covariance_scaled(problem, jac)
    dof = frf.variance_dof
    if method == "ml" and dof is not None:
        if dof > 3:
            cov_scaled = cov_scaled * (dof - 2) / (dof - 3)
        else:
            warnings.append(f"with {dof} periods the sample-ML covariance is not finite; the covariance "
                            "given is the known-variance one and understates the uncertainty")
    # scaled → physical, then the model file's order (descending a, then descending b)
    phys = theta / problem.factor
    cov = cov_scaled / np.outer(problem.factor, problem.factor)
    order = np.concatenate([np.arange(na, -1, -1), na + 1 + np.arange(nb - 1, -1, -1)])
    values = phys[order]
    cov = cov[np.ix_(order, order)]
    cov = 0.5 * (cov + cov.T)
    num = values[: na + 1].copy()
    den = np.concatenate([[1.0], values[na + 1:]])
    expected, cost_std = _expected_cost(frf.lines, n_params, dof)
    if not (np.all(np.isfinite(cov)) and np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise IdentificationError(f"the {method} fit produced a non-finite model or covariance")
    fit = RationalFit(method, num, den, parameter_names(na, nb), values, cov, cost, expected, cost_std,
                      frf.frequency_hz.copy(), e, iterations, converged, noise, stable)
    return _with_checks(fit, frf, warnings)


def _with_checks(fit: RationalFit, frf: FrequencyResponse, warnings: list[str]) -> RationalFit:
    from dataclasses import replace

    if fit.method == "ml" and fit.cost_std is not None and math.isfinite(fit.expected_cost):
        z = (fit.cost - fit.expected_cost) / max(fit.cost_std, 1e-300)
        if z > 3:
            warnings.append(
                f"the ML cost {fit.cost:.4g} is {fit.cost_ratio:.2f}× its expected value {fit.expected_cost:.4g} "
                f"(±{fit.cost_std:.2g}): the model does not explain the data to the noise level; raise the order, "
                "narrow the band, or look for distortion and transients")
    poles = fit.poles
    if np.any(poles.real >= 0):
        warnings.append("the model has poles in the closed right half-plane (unstable)")
    elif fit.stable_enforced and poles.size and np.min(-poles.real / np.abs(poles)) < 1e-6:
        warnings.append("a pole sits on the stability boundary (the stability constraint is active): the data "
                        "favour an undamped or unstable model; check the excitation level and the noise")
    res = fit.resonance
    # judged on what the design uses (the resonance), not on coefficients that may truly be near 0
    if res is not None and res.damping_std is not None and (
            res.damping_std > 0.5 * abs(res.damping_ratio) or res.frequency_std_hz > 0.1 * res.frequency_hz):
        warnings.append(
            f"the data determine the resonance poorly: {res.frequency_hz:.4g} ± {res.frequency_std_hz:.2g} Hz, "
            f"ζ = {res.damping_ratio:.3g} ± {res.damping_std:.2g} (1σ); raise the excitation near it, average "
            "more periods, or lower the order")
    if res is not None:
        lo, hi = fit.frequency_range_hz
        if not (lo <= res.frequency_hz <= hi):
            warnings.append(f"the resonance {res.frequency_hz:.3g} Hz lies outside the measured band "
                            f"{lo:.3g}..{hi:.3g} Hz: it is extrapolated")
    return replace(fit, warnings=tuple(warnings))


def fisher_covariance(num, den, frf: FrequencyResponse, *, noise_model: str = "auto") -> np.ndarray:
    """The Cramér–Rao bound: inverse Fisher information ½(JᵀJ)⁻¹ of the free parameters (model-file
    order) of the model num/den (den monic), for the lines and known noise variances of `frf`, with
    the Jacobian the ML fit uses."""
    num = np.atleast_1d(np.asarray(num, dtype=float))
    den = np.atleast_1d(np.asarray(den, dtype=float))
    if den[0] != 1.0:
        raise IdentificationError(f"the denominator must be monic (leading coefficient 1), got {den[0]!r}")
    na, nb = num.size - 1, den.size - 1
    problem = _Problem(frf, na, nb, _resolve_noise_model(frf, noise_model))
    phys_asc = np.concatenate([num[::-1], den[1:][::-1]])
    _, jac = problem.residual_jacobian(phys_asc * problem.factor)
    cov = _covariance_scaled(problem, jac) / np.outer(problem.factor, problem.factor)
    order = np.concatenate([np.arange(na, -1, -1), na + 1 + np.arange(nb - 1, -1, -1)])
    return cov[np.ix_(order, order)]
