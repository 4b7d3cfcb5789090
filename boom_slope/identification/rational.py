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

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from boom_slope.identification.errors import IdentificationError
from boom_slope.identification.frf import FrequencyResponse

METHODS = ("levy", "sk", "ml")
# |G| has a peak (or a notch) only for ζ < 1/√2
LIGHT_DAMPING = 1 / math.sqrt(2)
# a pole and a zero closer than this share of their natural frequency cancel in the band
CANCELLATION = 0.02


def parameter_names(num_order: int, den_order: int) -> tuple[str, ...]:
    """Free parameters in the model file's order: a_na … a_0, then b_(nb−1) … b_0."""
    return (tuple(f"a{i}" for i in range(num_order, -1, -1))
            + tuple(f"b{j}" for j in range(den_order - 1, -1, -1)))


class _Problem:
    """The data of one fit in scaled frequency, and the residual and Jacobian of the ML cost.

    Rows are the FRF's lines, or with `frf.experiments` every record's DFT lines (then a transient
    polynomial I_m(Ω) of `transient_order` per record m joins the error N E U − D Y + I_m, E = e^(−Ω τ')
    the delay). Scaled parameters, ascending: a_0 … a_na, b_0 … b_(nb−1), then τ' = ω_s τ when the
    delay is free, then the records' transient coefficients."""

    def __init__(self, frf: FrequencyResponse, na: int, nb: int, noise_model: str, *,
                 delay: float | None = 0.0, transient_order: int | None = None):
        self.na, self.nb = na, nb
        if noise_model == "lpm":
            exps = frf.experiments
            f = np.concatenate([e.frequency_hz for e in exps])
            self.U = np.concatenate([e.input_spectrum for e in exps])
            self.Y = np.concatenate([e.output_spectrum for e in exps])
            self.vu = np.concatenate([e.input_variance for e in exps])
            self.vy = np.concatenate([e.output_variance for e in exps])
            self.cyu = np.concatenate([e.cross_variance for e in exps])
            record = np.concatenate([np.full(e.lines, i) for i, e in enumerate(exps)])
            self.records = sum(1 for e in exps if e.transient)
            self.nt = max(na, nb) if transient_order is None else int(transient_order)
            # records without a transient come last in the column layout; keep the order of exps
            transient_index = np.cumsum([e.transient for e in exps]) - 1
        else:
            f = frf.frequency_hz
            record = np.zeros(f.size, dtype=int)
            transient_index = None
            self.records = 0
            self.nt = -1
            if noise_model == "eiv":
                self.U, self.Y = frf.input_spectrum, frf.output_spectrum
                self.vu, self.vy = frf.input_variance, frf.output_variance
                self.cyu = frf.cross_variance if frf.cross_variance is not None else np.zeros_like(self.U)
            else:
                self.U = np.ones(f.size, dtype=complex)
                self.Y = frf.response
                self.vu = np.zeros(f.size)
                self.vy = frf.variance
                self.cyu = np.zeros(f.size, dtype=complex)
        self.rows = int(f.size)
        self._ones = np.ones(self.rows, dtype=complex)
        w = 2 * np.pi * f
        positive = w[w > 0]
        self.w_scale = float(np.exp(np.mean(np.log(positive)))) if positive.size else 1.0
        self.omega = 1j * w / self.w_scale
        degree = max(na, nb, self.nt)
        self.powers = self.omega[:, None] ** np.arange(degree + 1)[None, :]
        # the equation-error weights of the linear starts: 1/σ of N E U − D Y with D = 1
        self.sigma = np.sqrt(np.maximum(self.vy, 1e-300)) if noise_model == "lpm" else frf.std
        self.free_delay = delay is None
        self.delay_scaled = 0.0 if delay is None else float(delay) * self.w_scale
        self.n_core = na + 1 + nb
        self.n_delay = 1 if self.free_delay else 0
        self.n_transient = self.records * (self.nt + 1)
        self.n = self.n_core + self.n_delay + self.n_transient
        # transient design: column m (nt + 1) + i is Ω^i on record m's rows
        if self.n_transient:
            tmat = np.zeros((self.rows, self.n_transient), dtype=complex)
            for m, exp in enumerate(frf.experiments):
                if not exp.transient:
                    continue
                rows = record == m
                c = int(transient_index[m]) * (self.nt + 1)
                tmat[rows, c:c + self.nt + 1] = self.powers[rows, : self.nt + 1]
            self.tmat = tmat
        else:
            self.tmat = np.zeros((self.rows, 0), dtype=complex)
        # physical (ascending) = scaled / factor
        self.factor = np.concatenate([self.w_scale ** (np.arange(na + 1) - nb),
                                      self.w_scale ** (np.arange(nb) - nb),
                                      [self.w_scale] * self.n_delay, np.ones(self.n_transient)])

    def split(self, theta):
        return theta[: self.na + 1], theta[self.na + 1: self.n_core]

    def delay_of(self, theta) -> float:
        """The scaled delay τ'."""
        return float(theta[self.n_core]) if self.free_delay else self.delay_scaled

    def transient_of(self, theta):
        return theta[self.n_core + self.n_delay:]

    def polys(self, theta):
        a, b = self.split(theta)
        num = self.powers[:, : self.na + 1] @ a
        den = self.powers[:, : self.nb] @ b + self.powers[:, self.nb]
        return num, den

    def _delay_factor(self, tau):
        return np.exp(-self.omega * tau) if tau != 0.0 else self._ones

    def _parts(self, theta):
        num, den = self.polys(theta)
        tau = self.delay_of(theta)
        e_d = self._delay_factor(tau)
        ne = num * e_d
        err = ne * self.U - den * self.Y
        if self.n_transient:
            err = err + self.tmat @ self.transient_of(theta)
        return num, den, ne, e_d, err

    def residual(self, theta) -> np.ndarray:
        num, den, ne, _, err = self._parts(theta)
        return err / np.sqrt(self._weight(num, den, ne))

    def _weight(self, num, den, ne):
        w = (self.vy * np.abs(den) ** 2 + self.vu * np.abs(num) ** 2
             - 2 * np.real(self.cyu * den * np.conj(ne)))
        return np.maximum(w, 1e-300)

    def residual_jacobian(self, theta):
        num, den, ne, e_d, err = self._parts(theta)
        wgt = self._weight(num, den, ne)
        sq = np.sqrt(wgt)
        e = err / sq
        pa = self.powers[:, : self.na + 1]
        pb = self.powers[:, : self.nb]
        cols_err = [pa * (e_d * self.U)[:, None], -pb * self.Y[:, None]]
        cols_w = [
            2 * self.vu[:, None] * np.real(np.conj(num)[:, None] * pa)
            - 2 * np.real(self.cyu[:, None] * den[:, None] * np.conj(pa * e_d[:, None])),
            2 * self.vy[:, None] * np.real(np.conj(den)[:, None] * pb)
            - 2 * np.real(self.cyu[:, None] * pb * np.conj(ne)[:, None]),
        ]
        if self.free_delay:
            d_ne = -self.omega * ne
            cols_err.append((d_ne * self.U)[:, None])
            cols_w.append((-2 * np.real(self.cyu * den * np.conj(d_ne)))[:, None])
        if self.n_transient:
            cols_err.append(self.tmat)
            cols_w.append(np.zeros((self.rows, self.n_transient)))
        d_err = np.concatenate(cols_err, axis=1)
        d_w = np.concatenate(cols_w, axis=1)
        jac = d_err / sq[:, None] - e[:, None] * d_w / (2 * wgt[:, None])
        return e, jac

    def _with_delay(self, core_and_transient: np.ndarray, tau: float) -> np.ndarray:
        """θ from the linear solve's (a, b, transient) and the scaled delay."""
        core = core_and_transient[: self.n_core]
        rest = core_and_transient[self.n_core:]
        return np.concatenate([core, [tau] * self.n_delay, rest])

    def _lstsq(self, a_mat, rhs):
        real_a = np.concatenate([a_mat.real, a_mat.imag])
        real_b = np.concatenate([rhs.real, rhs.imag])
        norms = np.linalg.norm(real_a, axis=0)
        norms[norms == 0] = 1.0
        sol, *_ = np.linalg.lstsq(real_a / norms, real_b, rcond=None)
        return sol / norms

    def linear_solve(self, weights, tau: float | None = None) -> np.ndarray:
        """Scaled θ minimising Σ w_k² |N E U − D Y + I|² (Levy's equation error, weighted) at the
        scaled delay `tau` (default: the fixed one, or 0 when free)."""
        tau = self.delay_scaled if tau is None else tau
        e_d = self._delay_factor(tau)
        pa = self.powers[:, : self.na + 1]
        pb = self.powers[:, : self.nb]
        a_mat = np.concatenate([pa * (e_d * self.U)[:, None], -pb * self.Y[:, None], self.tmat],
                               axis=1) * weights[:, None]
        rhs = self.powers[:, self.nb] * self.Y * weights
        return self._with_delay(self._lstsq(a_mat, rhs), tau)

    def numerator_for(self, b, weights, tau: float) -> np.ndarray:
        """Scaled θ with denominator `b` fixed, the numerator (and transients) minimising
        Σ w_k² |N E U − D Y + I|²."""
        e_d = self._delay_factor(tau)
        den = self.powers[:, : self.nb] @ b + self.powers[:, self.nb]
        pa = self.powers[:, : self.na + 1]
        a_mat = np.concatenate([pa * (e_d * self.U)[:, None], self.tmat], axis=1) * weights[:, None]
        sol = self._lstsq(a_mat, den * self.Y * weights)
        core = np.concatenate([sol[: self.na + 1], b])
        return self._with_delay(np.concatenate([core, sol[self.na + 1:]]), tau)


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
            if problem.free_delay and trial[problem.n_core] < 0:  # causal: the step projected onto τ ≥ 0
                trial = trial.copy()
                trial[problem.n_core] = 0.0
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
        asc = (list(names[: problem.na + 1][::-1]) + list(names[problem.na + 1:][::-1])
               + ["delay"] * problem.n_delay + [f"transient{i}" for i in range(problem.n_transient)])
        bad = [asc[i] for i in np.flatnonzero(norms == 0)]
        raise IdentificationError(f"the data carry no information on {', '.join(bad)}")
    _, s, vt = np.linalg.svd(jr / norms, full_matrices=False)
    if s[-1] <= 1e-12 * s[0]:
        raise IdentificationError(
            f"the parameters are not identifiable from these {problem.rows} lines (Jacobian condition "
            f"{s[0] / max(s[-1], 1e-300):.1e}): the model order is too high for the data, or the band too narrow; "
            "leave the orders to the scan (no --orders) to find the order the data support")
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
    delay_s: float = 0.0  # the model's pure delay e^(−sτ), estimated or given
    delay_std_s: float | None = None  # its 1σ when estimated
    free_parameters: int = 0  # all of them: coefficients, delay, the records' transient terms
    covariance_scale: float = 1.0  # the factor the covariance was widened by when the model is rejected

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

    @functools.cached_property
    def poles(self) -> np.ndarray:
        return np.roots(self.den) if self.den.size > 1 else np.zeros(0, complex)

    @functools.cached_property
    def zeros(self) -> np.ndarray:
        num = np.trim_zeros(self.num, "f")
        return np.roots(num) if num.size > 1 else np.zeros(0, complex)

    def _judged(self, values: ModalValues | None, own, other, what: str) -> tuple[ModalValues | None, str | None]:
        """`values` if they describe a lightly damped complex pair that the data support, else None
        and why: ζ must be below 1/√2 (only then has |G| a peak or a notch), its frequency within the
        fitted band, and no root of `other` (poles for zeros, zeros for poles) within CANCELLATION of it."""
        if values is None:
            return None, None
        wn = 2 * math.pi * values.frequency_hz
        zeta = values.damping_ratio
        if not (abs(zeta) < LIGHT_DAMPING):
            return None, (f"no {what}: the dominant {('pole' if what == 'resonance' else 'zero')} pair has "
                          f"ζ = {zeta:.3g}, not a lightly damped pair (|ζ| < {LIGHT_DAMPING:.3g})")
        lo, hi = self.frequency_range_hz
        if not (lo <= values.frequency_hz <= hi):
            return None, (f"no {what}: the pair at {values.frequency_hz:.4g} Hz (ζ = {zeta:.3g}) lies outside the "
                          f"fitted band {lo:.4g}..{hi:.4g} Hz, the data do not show it")
        p = -zeta * wn + 1j * wn * math.sqrt(max(1 - zeta * zeta, 0.0))
        near = [z for z in np.atleast_1d(other) if abs(z - p) < CANCELLATION * wn]
        if near:
            return None, (f"no {what}: the pair at {values.frequency_hz:.4g} Hz (ζ = {zeta:.3g}) is cancelled by a "
                          f"{'zero' if what == 'resonance' else 'pole'} within {100 * CANCELLATION:.0f} % of it")
        return values, None

    @functools.cached_property
    def dominant_pole_pair(self) -> ModalValues | None:
        """The least-damped pole pair (or the quadratic denominator), whatever its damping."""
        na, nb = self.orders
        # covariance index of b_0 … b_(nb−1) (ascending) among the parameters (descending)
        index = [na + 1 + (nb - 1 - j) for j in range(nb)]
        return modal_values(self.den, self.covariance, index)

    @functools.cached_property
    def dominant_zero_pair(self) -> ModalValues | None:
        num = np.trim_zeros(self.num, "f")
        lead = self.num.size - num.size  # leading coefficients that are exactly zero
        cov = self.covariance[lead:self.num.size, lead:self.num.size]
        return leading_normalised_modal_values(num, cov)

    @property
    def resonance(self) -> ModalValues | None:
        """The resonance: the dominant pole pair's natural frequency and damping with their 1σ, only
        when it is a lightly damped complex pair within the band and not cancelled by a zero."""
        return self._judged(self.dominant_pole_pair, self.poles, self.zeros, "resonance")[0]

    @property
    def antiresonance(self) -> ModalValues | None:
        """The anti-resonance (the dominant zero pair of the boom suspensions) with its 1σ, on the
        same conditions as `resonance`."""
        return self._judged(self.dominant_zero_pair, self.zeros, self.poles, "anti-resonance")[0]

    @property
    def modal_notes(self) -> tuple[str, ...]:
        """Why a resonance or anti-resonance is not reported, if a pair was set aside."""
        notes = [self._judged(self.dominant_pole_pair, self.poles, self.zeros, "resonance")[1],
                 self._judged(self.dominant_zero_pair, self.zeros, self.poles, "anti-resonance")[1]]
        return tuple(n for n in notes if n)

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
        """a_0 / b_0, or None when the data do not exclude a pole at s = 0 (b_0 within 2σ of 0: an
        integrator, whose DC gain is infinite)."""
        b0 = self.den[-1]
        sd = float(self.std[-1]) if self.den.size > 1 else 0.0
        if b0 == 0 or (self.den.size > 1 and abs(b0) <= 2 * sd):
            return None
        return float(self.num[-1] / b0)

    @property
    def dc_gain_sigma(self) -> float | None:
        """1σ of `dc_gain` from the covariance of a_0 and b_0 (first order)."""
        k = self.dc_gain
        if k is None:
            return None
        if self.den.size == 1:
            return float(self.std[self.num.size - 1])
        na = self.num.size - 1
        i0, j0 = na, self.covariance.shape[0] - 1  # a_0 and b_0 in the parameters' order
        b0 = self.den[-1]
        grad = np.array([1.0 / b0, -k / b0])
        cov = self.covariance[np.ix_([i0, j0], [i0, j0])]
        return float(math.sqrt(max(grad @ cov @ grad, 0.0)))

    @property
    def cost_ratio(self) -> float:
        return self.cost / self.expected_cost if self.expected_cost > 0 else math.inf

    def response(self, frequency_hz) -> np.ndarray:
        s = 2j * np.pi * np.asarray(frequency_hz, dtype=float)
        return np.polyval(self.num, s) / np.polyval(self.den, s) * np.exp(-s * self.delay_s)

    def response_uncertainty(self, frequency_hz):
        """1σ of the model's response from the parameter covariance (first order): returns
        (std of |G|, std of the phase in rad, std of G as a complex number)."""
        s = 2j * np.pi * np.asarray(frequency_hz, dtype=float)
        num = np.polyval(self.num, s)
        den = np.polyval(self.den, s)
        g = num / den * np.exp(-s * self.delay_s)
        na, nb = self.orders
        d_num = s[:, None] ** np.arange(na, -1, -1)[None, :] / den[:, None] * np.exp(-s * self.delay_s)[:, None]
        d_den = -g[:, None] * s[:, None] ** np.arange(nb - 1, -1, -1)[None, :] / den[:, None]
        jac = np.concatenate([d_num, d_den], axis=1)  # ∂G/∂θ, θ in the parameters' order
        cov = self.covariance
        mag = np.abs(g)
        j_mag = np.real(np.conj(g)[:, None] * jac) / mag[:, None]
        j_phase = np.imag(jac / g[:, None])
        var_mag = np.einsum("ij,jk,ik->i", j_mag, cov, j_mag)
        var_phase = np.einsum("ij,jk,ik->i", j_phase, cov, j_phase)
        if self.delay_std_s:  # the delay's share (its correlation with the coefficients left out)
            var_phase = var_phase + (np.abs(s) * self.delay_std_s) ** 2
            var_mag = var_mag
            var_c_delay = (mag * np.abs(s) * self.delay_std_s) ** 2
        else:
            var_c_delay = 0.0
        var_c = np.real(np.einsum("ij,jk,ik->i", jac, cov, np.conj(jac))) + var_c_delay
        return (np.sqrt(np.clip(var_mag, 0, None)), np.sqrt(np.clip(var_phase, 0, None)),
                np.sqrt(np.clip(var_c, 0, None)))

    def to_control(self):
        """The rational part N/D (a python-control TransferFunction); the delay, if any, is
        `delay_s` (a Padé approximation is the caller's choice)."""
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
    if noise_model not in ("auto", "frf", "eiv", "lpm"):
        raise IdentificationError(f"noise_model must be auto, frf, eiv or lpm, got {noise_model!r}")
    if noise_model == "auto":
        if frf.experiments:
            return "lpm"
        return "eiv" if frf.has_input_output else "frf"
    if noise_model == "eiv" and not frf.has_input_output:
        raise IdentificationError("the errors-in-variables cost needs the FRF's input and output spectra "
                                  "and variances (a periodic experiment)")
    if noise_model == "lpm" and not frf.experiments:
        raise IdentificationError("the lpm cost needs the records' DFT lines (an FRF from local_polynomial_frf)")
    return noise_model


# the delay grid of the starts: steps of this phase at the top line, up to `max_delay`
DELAY_GRID_PHASE = 0.25  # rad
DEFAULT_MAX_DELAY = 0.1  # s: beyond any sensor latency or pairing lag of the boom set-ups (tens of ms)
MAX_DELAY_STARTS = 400
PRELIMINARY_ITERATIONS = 15  # LM steps from each start before the best is taken on


def _sk(problem: _Problem, weights, tau: float, sk_iterations: int) -> tuple[np.ndarray, int]:
    theta = problem.linear_solve(weights, tau)
    iterations = 1
    prev = theta
    for _ in range(int(sk_iterations)):
        _, den = problem.polys(prev)
        nxt = problem.linear_solve(weights / np.maximum(np.abs(den), 1e-300), tau)
        iterations += 1
        if not np.all(np.isfinite(nxt)):
            break
        change = np.linalg.norm(nxt - prev) / max(float(np.linalg.norm(prev)), 1e-300)
        prev = nxt
        if change < 1e-10:
            break
    return prev, iterations


def _cost(problem: _Problem, theta) -> float:
    e = problem.residual(theta)
    c = float(np.sum(np.abs(e) ** 2))
    return c if math.isfinite(c) else math.inf


def fit_rational(frf: FrequencyResponse, orders: tuple[int, int] = (2, 2), *, method: str = "ml",
                 stable: bool = True, frequency_range: tuple[float, float] | None = None,
                 noise_model: str = "auto", sk_iterations: int = 20, max_iterations: int = 100,
                 delay: float | None = 0.0, max_delay: float = DEFAULT_MAX_DELAY, starts=(),
                 transient_order: int | None = None) -> RationalFit:
    """Fit N(s)/D(s) e^(−sτ) of `orders` = (numerator order, denominator order) to `frf` (module
    docstring). `method`: 'levy', 'sk' or 'ml' (each starts from the previous); `stable`: keep the
    poles in the left half-plane. `delay`: τ in seconds, or None to estimate it in the ML fit (the
    starts then scan 0..`max_delay`). `starts`: further (num, den[, delay]) starting models for the ML fit
    (e.g. a lower-order fit with a pole and a zero added); the lowest cost wins. For an FRF with
    records (`local_polynomial_frf`) each record's transient is modelled by a polynomial of
    `transient_order` (default max(na, nb)). Raises IdentificationError instead of returning
    anything non-finite."""
    if method not in METHODS:
        raise IdentificationError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if not (isinstance(orders, (tuple, list)) and len(orders) == 2
            and all(isinstance(o, (int, np.integer)) and not isinstance(o, bool) for o in orders)):
        raise IdentificationError(f"orders must be (numerator order, denominator order) integers, got {orders!r}")
    na, nb = int(orders[0]), int(orders[1])
    if na < 0 or nb < 0:
        raise IdentificationError(f"model orders must be non-negative, got ({na}, {nb})")
    if delay is not None and not (math.isfinite(delay) and delay >= 0):
        raise IdentificationError(f"the delay must be finite and ≥ 0 s, got {delay!r}")
    if delay is None and method != "ml":
        raise IdentificationError("the delay is estimated by the ML fit only; give the delay for levy or sk")
    frf = frf.select(frequency_range)
    noise = _resolve_noise_model(frf, noise_model)
    problem = _Problem(frf, na, nb, noise, delay=delay, transient_order=transient_order)
    n_params = problem.n
    if problem.rows < n_params:
        raise IdentificationError(
            f"the ({na}, {nb}) model has {n_params} free parameters and needs at least {n_params} frequency "
            f"lines (two real equations each, twice the parameters); got {problem.rows}. Excite more lines or "
            "lower the order")
    if not np.any(np.abs(frf.response) > 0):
        raise IdentificationError("the FRF is zero on every line: the output does not respond to the input")
    warnings: list[str] = []
    weights = 1.0 / problem.sigma
    reflected = False

    def make_stable(th):
        nonlocal reflected
        if not stable or nb == 0:
            return th
        b, flipped = _reflect(problem.split(th)[1])
        if not flipped:
            return th
        reflected = True
        tau = problem.delay_of(th)
        return problem.numerator_for(b, weights / np.abs(
            problem.powers[:, :nb] @ b + problem.powers[:, nb]), tau)

    iterations = 0
    if problem.free_delay:
        top = float(np.max(frf.frequency_hz)) * 2 * np.pi / problem.w_scale  # scaled ω of the top line
        step = DELAY_GRID_PHASE / max(top, 1e-300)
        count = min(MAX_DELAY_STARTS, int(max_delay * problem.w_scale / step) + 1)
        taus = np.linspace(0.0, max_delay * problem.w_scale, max(count, 2))
    else:
        taus = np.array([problem.delay_scaled])
    candidates = []
    for tau in taus:
        if method == "levy":
            th, it = problem.linear_solve(weights, tau), 1
        else:
            th, it = _sk(problem, weights, tau, sk_iterations)
        iterations += it
        if not np.all(np.isfinite(th)):
            th = problem.linear_solve(weights, tau)
        th = make_stable(th)
        candidates.append((_cost(problem, th) if taus.size > 1 else 0.0, th))  # one start: nothing to rank
    candidates.sort(key=lambda c: c[0])
    if method != "ml":
        theta = candidates[0][1]
        e, jac = problem.residual_jacobian(theta)
        cost = float(np.sum(np.abs(e) ** 2))
        converged = True
    else:
        # a few of the best delay starts (a delay's cost has a local minimum per phase turn), and the given starts
        runs = [th for _, th in candidates[:3]]
        for start in starts:
            num0, den0 = start[0], start[1]
            num0 = np.atleast_1d(np.asarray(num0, dtype=float))
            den0 = np.atleast_1d(np.asarray(den0, dtype=float))
            if num0.size - 1 != na or den0.size - 1 != nb or den0[0] == 0:
                continue
            den0 = den0 / den0[0]
            num0 = num0 / den0[0]
            core = np.concatenate([num0[::-1], den0[1:][::-1]]) * problem.factor[: problem.n_core]
            # the start's own delay (a nested fit's), else the best of the delay grid's
            tau0 = float(start[2]) * problem.w_scale if len(start) > 2 and problem.free_delay else \
                problem.delay_of(runs[0])
            th = problem.numerator_for(core[na + 1:], weights / np.abs(
                problem.powers[:, :nb] @ core[na + 1:] + problem.powers[:, nb]), tau0) if problem.n_transient else \
                problem._with_delay(core, tau0)
            if stable and nb and not _is_stable(problem.split(th)[1]):
                th = make_stable(th)
            if np.all(np.isfinite(th)):
                runs.append(th)
        # every start a few steps, then the best one to convergence
        best = None
        preliminary = int(max_iterations) if len(runs) == 1 else min(PRELIMINARY_ITERATIONS, int(max_iterations))
        for th in runs:
            out = _levenberg_marquardt(problem, th, stable=stable, max_iterations=preliminary)
            iterations += out[4]
            if best is None or out[3] < best[3]:
                best = out
        if not best[5] and preliminary < int(max_iterations):
            out = _levenberg_marquardt(problem, best[0], stable=stable, max_iterations=int(max_iterations))
            iterations += out[4]
            best = out
        theta, e, jac, cost, _, converged = best
        if not converged:
            warnings.append(f"Levenberg–Marquardt stopped after {max_iterations} iterations before "
                            "converging; the estimate may not be the ML optimum")
    if reflected:
        warnings.append("a linear start had unstable poles; they were mirrored into the left half-plane")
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
    cov_all = cov_scaled / np.outer(problem.factor, problem.factor)
    order = np.concatenate([np.arange(na, -1, -1), na + 1 + np.arange(nb - 1, -1, -1)])
    values = phys[order]
    cov = cov_all[np.ix_(order, order)]
    cov = 0.5 * (cov + cov.T)
    num = values[: na + 1].copy()
    den = np.concatenate([[1.0], values[na + 1:]])
    delay_s = float(phys[problem.n_core]) if problem.free_delay else float(delay or 0.0)
    delay_std = (float(math.sqrt(max(cov_all[problem.n_core, problem.n_core], 0.0)))
                 if problem.free_delay else None)
    expected, cost_std = _expected_cost(problem.rows, n_params, dof)
    if not (np.all(np.isfinite(cov)) and np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise IdentificationError(f"the {method} fit produced a non-finite model or covariance")
    fit = RationalFit(method, num, den, parameter_names(na, nb), values, cov, cost, expected, cost_std,
                      frf.frequency_hz.copy(), e, iterations, converged, noise, stable, delay_s=delay_s,
                      delay_std_s=delay_std, free_parameters=n_params)
    return _with_checks(fit, frf, warnings, problem.rows)


# the misfit test's false-alarm rate: the cost beyond its 99.9 % quantile for a correct model
MISFIT_QUANTILE = 0.999


@functools.lru_cache(maxsize=256)
def cost_quantile(lines: int, n_params: int, dof: int | None, q: float = MISFIT_QUANTILE) -> float:
    """The `q` quantile of the ML cost of a correct model: ½χ² with 2F − n_θ degrees of freedom
    when the variances are known, else (sample variances over M periods, any M ≥ 2) the sum of F
    line terms each F(2, 2(M−1))-distributed, scaled by (2F − n_θ)/(2F): computed by simulation
    with a fixed seed (heavy tails: no normal approximation, finite for every M)."""
    from scipy import stats

    real_dof = max(2 * lines - n_params, 1)
    if dof is None:
        return 0.5 * float(stats.chi2.ppf(q, real_dof))
    rng = np.random.default_rng(12345)
    draws = stats.f.rvs(2, 2 * (dof - 1), size=(4000, lines), random_state=rng).sum(axis=1)
    return float(np.quantile(draws, q)) * real_dof / (2 * lines)


def _with_checks(fit: RationalFit, frf: FrequencyResponse, warnings: list[str], rows: int) -> RationalFit:
    from dataclasses import replace

    scale = 1.0
    if fit.method == "ml":
        limit = cost_quantile(rows, fit.free_parameters, frf.variance_dof)
        if fit.cost > limit:
            if math.isfinite(fit.expected_cost):
                ratio = fit.cost / fit.expected_cost
                said = (f"the ML cost {fit.cost:.4g} is {ratio:.2f}× its expected value {fit.expected_cost:.4g}"
                        + (f" (±{fit.cost_std:.2g})" if fit.cost_std is not None else ""))
            else:
                ratio = fit.cost / max(cost_quantile(rows, fit.free_parameters, frf.variance_dof, 0.5), 1e-300)
                said = (f"the ML cost {fit.cost:.4g} is {ratio:.2f}× its median for a correct model with "
                        f"{frf.variance_dof} periods")
            scale = max(ratio, 1.0)
            warnings.append(
                f"{said}, beyond its {100 * MISFIT_QUANTILE:.1f} % quantile {limit:.4g}: the model does not explain "
                f"the data to the noise level (an order too low, a delay, distortion or transients); every stated σ "
                f"is widened by √{scale:.3g} = {math.sqrt(scale):.3g} (the residual's level), which covers noise-like "
                "misfit but not a wrong model's bias")
    if scale != 1.0:
        fit = replace(fit, covariance=fit.covariance * scale, covariance_scale=scale,
                      delay_std_s=None if fit.delay_std_s is None else fit.delay_std_s * math.sqrt(scale))
    poles = fit.poles
    w_lo, w_hi = (2 * math.pi * f for f in fit.frequency_range_hz)
    if np.any(poles.real >= 0):
        warnings.append("the model has poles in the closed right half-plane (unstable)")
    elif fit.stable_enforced and poles.size and np.min(-poles.real / np.maximum(np.abs(poles), 1e-300)) < 1e-6:
        warnings.append("a pole sits on the stability boundary (the stability constraint is active): the data "
                        "favour an undamped or unstable model, or the order is higher than the data support")
    for kind, roots in (("pole", poles), ("zero", fit.zeros)):
        odd = [r for r in roots if abs(r) < 1e-3 * w_lo or abs(r) > 1e3 * w_hi]
        if odd:
            warnings.append(f"{len(odd)} {kind}(s) far outside the band ({', '.join(f'{abs(r) / (2 * math.pi):.3g} Hz' for r in odd)}): "
                            "stuck at a boundary of what the data can see; the order is likely too high")
    cancel = degenerate_pairs(fit)
    if cancel:
        warnings.append("pole–zero cancellation(s) at " + ", ".join(f"{abs(p) / (2 * math.pi):.4g} Hz" for p, _ in cancel)
                        + ": the order is higher than the data support")
    res = fit.resonance
    # judged on what the design uses (the resonance), not on coefficients that may truly be near 0
    if res is not None and res.damping_std is not None and (
            res.damping_std > 0.5 * abs(res.damping_ratio) or res.frequency_std_hz > 0.1 * res.frequency_hz):
        warnings.append(
            f"the data determine the resonance poorly: {res.frequency_hz:.4g} ± {res.frequency_std_hz:.2g} Hz, "
            f"ζ = {res.damping_ratio:.3g} ± {res.damping_std:.2g} (1σ); raise the excitation near it, average "
            "more periods, or lower the order")
    warnings.extend(fit.modal_notes)
    if fit.dc_gain is None and fit.den.size > 1:
        warnings.append("no DC gain: b0 is within 2σ of 0 (the data do not exclude an integrator)")
    return replace(fit, warnings=tuple(warnings))


def degenerate_pairs(fit: RationalFit) -> list[tuple[complex, complex]]:
    """Pole–zero pairs closer than CANCELLATION of the pole's magnitude (or than the band's bottom
    line's, for poles and zeros near 0): each cancels in the response and is an order too many."""
    out = []
    w_lo = 2 * math.pi * fit.frequency_range_hz[0]
    zeros = list(fit.zeros)
    for p in fit.poles:
        if p.imag < 0:
            continue
        for z in zeros:
            if abs(z - p) < CANCELLATION * max(abs(p), w_lo):
                out.append((complex(p), complex(z)))
                break
    return out


def fisher_covariance(num, den, frf: FrequencyResponse, *, noise_model: str = "auto", delay: float = 0.0,
                      delay_free: bool = False, transient_order: int | None = None) -> np.ndarray:
    """The Cramér–Rao bound: inverse Fisher information ½(JᵀJ)⁻¹ of the free parameters (model-file
    order) of the model num/den e^(−s delay) (den monic), for the lines and known noise variances of
    `frf`, with the Jacobian the ML fit uses. With `delay_free` the delay is a parameter too (its
    variance is the last row and column); records' transient terms (an FRF with records) are
    nuisance parameters, in the bound but not in the result."""
    num = np.atleast_1d(np.asarray(num, dtype=float))
    den = np.atleast_1d(np.asarray(den, dtype=float))
    if den[0] != 1.0:
        raise IdentificationError(f"the denominator must be monic (leading coefficient 1), got {den[0]!r}")
    na, nb = num.size - 1, den.size - 1
    problem = _Problem(frf, na, nb, _resolve_noise_model(frf, noise_model), delay=None if delay_free else delay,
                       transient_order=transient_order)
    phys_asc = np.concatenate([num[::-1], den[1:][::-1], [delay] * problem.n_delay, np.zeros(problem.n_transient)])
    theta = phys_asc * problem.factor
    if problem.n_transient:  # the transients that noise-free records hold, so that the residual is (near) 0
        _, _, _, _, err = problem._parts(theta)
        theta[problem.n_core + problem.n_delay:] = problem._lstsq(problem.tmat, -err)
    _, jac = problem.residual_jacobian(theta)
    cov = _covariance_scaled(problem, jac) / np.outer(problem.factor, problem.factor)
    order = np.concatenate([np.arange(na, -1, -1), na + 1 + np.arange(nb - 1, -1, -1),
                            problem.n_core + np.arange(problem.n_delay)])
    return cov[np.ix_(order, order)]
