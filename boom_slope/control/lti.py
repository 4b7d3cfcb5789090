"""Small linear-systems toolkit (numpy/scipy only, so that the node can check a parameter change
without python-control).

A slow suspension sampled fast has its poles bunched close to z = 1 (the paper's pendulum at 50 Hz:
|z - 1| < 0.01), where polynomial coefficients lose the roots (a cluster of m roots moves by
eps^(1/m)). So loops are analysed in state space: closed-loop poles are eigenvalues, frequency
responses are solves, simulations are matrix recursions; transfer-function polynomials are kept for
low-order pieces (the paper's controller) and for reporting.

Discrete transfer functions are (b, a) in powers of z^-1 (scipy.signal.lfilter's convention).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import linalg, signal

from boom_slope.control.plant import Plant, Rational


def _arr(p) -> np.ndarray:
    return np.atleast_1d(np.asarray(p, dtype=float))


def trim_zinv(b: Sequence[float] | np.ndarray, a: Sequence[float] | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normalise a0 = 1 and drop trailing zero coefficients."""
    num, den = _arr(b), _arr(a)
    if den[0] == 0.0:
        raise ValueError("a discrete transfer function needs a[0] != 0")
    num, den = num / den[0], den / den[0]
    while len(num) > 1 and num[-1] == 0.0:
        num = num[:-1]
    while len(den) > 1 and den[-1] == 0.0:
        den = den[:-1]
    return num, den


def tustin_factor(period: float, prewarp: float | None = None) -> float:
    """c in s = c (1 - z^-1) / (1 + z^-1): 2/T, or matched at `prewarp` rad/s."""
    if prewarp is None or prewarp <= 0.0:
        return 2.0 / period
    if prewarp * period / 2.0 >= math.pi / 2.0:
        raise ValueError(f"prewarp frequency {prewarp} rad/s is above the Nyquist frequency")
    return prewarp / math.tan(prewarp * period / 2.0)


def tustin(tf: Rational, period: float, prewarp: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear (Tustin) discretisation by exact polynomial substitution, (b, a) in z^-1."""
    c = tustin_factor(period, prewarp)
    n = max(len(tf.num), len(tf.den)) - 1

    def substitute(coeffs: tuple[float, ...]) -> np.ndarray:
        # sum_k p_k s^k with s = c (1 - w)/(1 + w), w = z^-1, times (1 + w)^n
        ascending = np.asarray(coeffs, float)[::-1]
        out = np.zeros(n + 1)
        for k, pk in enumerate(ascending):
            term = np.array([pk * c ** k])
            for _ in range(k):
                term = np.convolve(term, [1.0, -1.0])
            for _ in range(n - k):
                term = np.convolve(term, [1.0, 1.0])
            out += term
        return out

    return trim_zinv(substitute(tf.num), substitute(tf.den))


def freqresp_zinv(b: Sequence[float], a: Sequence[float], omega: np.ndarray, period: float) -> np.ndarray:
    w = np.exp(-1j * np.asarray(omega, float) * period)  # z^-1 on the unit circle
    return np.polyval(_arr(b)[::-1], w) / np.polyval(_arr(a)[::-1], w)


def z_to_s(z: np.ndarray, period: float) -> np.ndarray:
    """Continuous-time equivalents s = ln(z)/T of discrete poles (z = 0, a pure delay, maps to -inf)."""
    z = np.asarray(z, dtype=complex)
    with np.errstate(divide="ignore"):
        return np.log(z) / period


def damping(s: np.ndarray) -> np.ndarray:
    s = np.asarray(s, dtype=complex)
    mag = np.abs(s)
    with np.errstate(invalid="ignore", divide="ignore"):
        zeta = np.where(mag > 0, -s.real / np.where(mag > 0, mag, 1.0), 1.0)
    zeta = np.asarray(zeta, float)
    zeta[~np.isfinite(s.real)] = 1.0
    return zeta


# ---------------------------------------------------------------------------------------------
# State space

@dataclass(frozen=True)
class DiscreteSS:
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    period: float

    @property
    def order(self) -> int:
        return self.A.shape[0]

    def poles(self) -> np.ndarray:
        return linalg.eigvals(self.A) if self.order else np.array([], dtype=complex)

    def freqresp(self, omega: np.ndarray, output: int = 0, input: int = 0) -> np.ndarray:
        omega = np.asarray(omega, float)
        z = np.exp(1j * omega * self.period)
        n = self.order
        d = self.D[output, input]
        if n == 0:
            return np.full(omega.shape, d, dtype=complex)
        rhs = np.broadcast_to(self.B[:, input].astype(complex), (len(z), n))[..., None]
        try:
            x = np.linalg.solve(z[:, None, None] * np.eye(n)[None] - self.A[None], rhs)[..., 0]
        except np.linalg.LinAlgError:
            # a pole on the unit circle exactly at one of these frequencies (an undamped suspension):
            # the response is unbounded there; take it a hair off the circle
            z = z * (1.0 + 1e-9)
            x = np.linalg.solve(z[:, None, None] * np.eye(n)[None] - self.A[None], rhs)[..., 0]
        return x @ self.C[output].astype(complex) + d

    def simulate(self, inputs: np.ndarray, block: int = 64) -> np.ndarray:
        """Outputs (steps x outputs) for a single input sequence, from rest. Lifted over blocks of
        `block` samples (x_{k+m} = A^m x_k + Γ w, y = O x_k + T w), so that a long horizon costs a few
        hundred small matrix products instead of a Python loop per sample."""
        u = np.asarray(inputs, float).reshape(-1)
        steps, n, p = u.shape[0], self.order, self.C.shape[0]
        m = max(1, min(block, steps))
        A, B, C, D = self.A, self.B[:, 0], self.C, self.D[:, 0]
        obs = np.empty((m, p, n))      # C A^i
        markov = np.empty((m, p))      # D, C B, C A B, ...
        Ai = np.eye(n)
        AiB = [B]
        for i in range(m):
            obs[i] = C @ Ai
            Ai = A @ Ai
            if i > 0:
                AiB.append(A @ AiB[-1])
        Am = Ai
        markov[0] = D
        for i in range(1, m):
            markov[i] = C @ AiB[i - 1]
        # T[i, :, j] = markov[i - j] for j <= i
        T = np.zeros((m, p, m))
        for i in range(m):
            T[i, :, :i + 1] = markov[i::-1].T
        Gamma = np.stack(AiB[::-1], axis=1) if n else np.zeros((0, m))  # [A^{m-1} B, ..., B]
        out = np.empty((steps, p))
        x = np.zeros(n)
        for k0 in range(0, steps, m):
            w = u[k0:k0 + m]
            if len(w) < m:
                w = np.pad(w, (0, m - len(w)))
            y = obs @ x + T @ w
            take = min(m, steps - k0)
            out[k0:k0 + take] = y[:take]
            x = Am @ x + Gamma @ w
        return out

    def is_stable(self, tol: float = 1e-9) -> bool:
        p = self.poles()
        return bool(np.all(np.abs(p) < 1.0 - tol)) if p.size else True


def ss_from_zinv(b: Sequence[float] | np.ndarray, a: Sequence[float] | np.ndarray, period: float) -> DiscreteSS:
    b, a = trim_zinv(b, a)
    n = max(len(b), len(a))
    b, a = np.pad(b, (0, n - len(b))), np.pad(a, (0, n - len(a)))
    A, B, C, D = signal.tf2ss(b, a)
    return DiscreteSS(np.atleast_2d(A), np.atleast_2d(B).reshape(-1, 1) if A.size else np.zeros((0, 1)),
                      np.atleast_2d(C) if A.size else np.zeros((1, 0)), np.atleast_2d(D), period)


def with_accumulator(increment: DiscreteSS) -> DiscreteSS:
    """D(z) = K(z) / (1 - z^-1): target_k = target_{k-1} + K e_k, as one state-space system."""
    Ak, Bk, Ck, Dk = increment.A, increment.B, increment.C, increment.D
    n = increment.order
    A = np.zeros((n + 1, n + 1))
    A[:n, :n] = Ak
    A[n, :n] = Ck[0]
    A[n, n] = 1.0
    B = np.vstack([Bk, Dk])
    C = np.hstack([Ck, [[1.0]]])
    return DiscreteSS(A, B, C, Dk.copy(), increment.period)


def transmission_zeros(ss: DiscreteSS) -> np.ndarray:
    """Finite zeros of a SISO system: generalised eigenvalues of the system pencil."""
    n = ss.order
    if n == 0:
        return np.array([], dtype=complex)
    M = np.block([[ss.A, ss.B], [ss.C, ss.D]])
    N = np.zeros_like(M)
    N[:n, :n] = np.eye(n)
    ev = linalg.eigvals(M, N)
    return ev[np.isfinite(ev) & (np.abs(ev) < 1e8)]


def sos_from_ss(ss: DiscreteSS) -> np.ndarray:
    """Second-order sections (rows b0 b1 b2 1 a1 a2) from the system's poles and zeros, so that a
    high-order filter with poles bunched near z = 1 keeps them (no expanded polynomial on the way)."""
    p = ss.poles()
    z = transmission_zeros(ss)
    # gain from the response at a frequency away from poles and zeros
    w = np.array([0.37 * math.pi / ss.period])
    h = ss.freqresp(w)[0]
    zz = np.exp(1j * w[0] * ss.period)
    shape = np.prod(zz - z) / np.prod(zz - p) if p.size else np.prod(zz - z)
    k = float(np.real(h / shape))
    return signal.zpk2sos(z, p, k, pairing="nearest")


def sos_freqresp(sos: np.ndarray, omega: np.ndarray, period: float) -> np.ndarray:
    out = np.ones(np.shape(omega), dtype=complex)
    for row in np.asarray(sos, float):
        out *= freqresp_zinv(row[:3], row[3:], omega, period)
    return out


def ss_from_sos(sos: np.ndarray, period: float) -> DiscreteSS:
    """Cascade of second-order sections as one state-space system."""
    total: DiscreteSS | None = None
    for row in np.asarray(sos, float):
        section = ss_from_zinv(row[:3], row[3:], period)
        total = section if total is None else series(total, section)
    if total is None:
        raise ValueError("no sections")
    return total


def series(first: DiscreteSS, second: DiscreteSS) -> DiscreteSS:
    """SISO cascade: first, then second."""
    n1, n2 = first.order, second.order
    A = np.zeros((n1 + n2, n1 + n2))
    A[:n1, :n1] = first.A
    A[n1:, :n1] = second.B @ first.C
    A[n1:, n1:] = second.A
    B = np.vstack([first.B, second.B @ first.D])
    C = np.hstack([second.D @ first.C, second.C])
    D = second.D @ first.D
    return DiscreteSS(A, B, C, D, first.period)


# ---------------------------------------------------------------------------------------------
# The sampled plant and the loop

OUT_THETA, OUT_POSITION, OUT_VELOCITY, OUT_FORCE = range(4)


def actuated_ss(plant: Plant) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool, int]:
    """Continuous state space from the commanded target to [θ, u, u', F]: the servo's states (u, u'),
    then θ/u driven by u, then the strictly proper part of the force model. Also returns how many
    leading states θ depends on."""
    from boom_slope.control.evaluate import split_improper

    act = plant.actuator
    ws, zs = act.servo_bandwidth, act.servo_damping
    ap, bp, cp, dp = signal.tf2ss(np.asarray(plant.theta_u.num, float), np.asarray(plant.theta_u.den, float))
    has_force = plant.force_u is not None
    if has_force:
        fpoly, frest = split_improper(plant.force_u)
    else:
        fpoly, frest = np.zeros(3), None
    if frest is not None:
        ar, br, cr, _ = signal.tf2ss(np.asarray(frest.num, float), np.asarray(frest.den, float))
    else:
        ar, br, cr = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0))
    npl, nr = ap.shape[0], ar.shape[0]
    n = 2 + npl + nr
    A = np.zeros((n, n))
    B = np.zeros((n, 1))
    A[0, 1] = 1.0
    A[1, 0], A[1, 1] = -ws * ws, -2.0 * zs * ws
    B[1, 0] = ws * ws
    A[2:2 + npl, 2:2 + npl] = ap
    A[2:2 + npl, 0] = bp[:, 0]
    if nr:
        A[2 + npl:, 2 + npl:] = ar
        A[2 + npl:, 0] = br[:, 0]
    C = np.zeros((4, n))
    D = np.zeros((4, 1))
    C[OUT_THETA, 0] = dp[0, 0]
    C[OUT_THETA, 2:2 + npl] = cp[0]
    C[OUT_POSITION, 0] = 1.0
    C[OUT_VELOCITY, 1] = 1.0
    # F = c2 u'' + c1 u' + c0 u + R(s) u, with u'' = ws² (cmd - u) - 2 zs ws u'
    c2, c1, c0 = fpoly
    C[OUT_FORCE, 0] = c0 - c2 * ws * ws
    C[OUT_FORCE, 1] = c1 - c2 * 2.0 * zs * ws
    if nr:
        C[OUT_FORCE, 2 + npl:] = cr[0]
    D[OUT_FORCE, 0] = c2 * ws * ws
    return A, B, C, D, has_force, 2 + npl


@dataclass(frozen=True)
class SampledPlant:
    """The plant at the loop rate: from the commanded target (held over a period, acting after the
    loop delay) to [θ, u, u', F] (ZOH-exact at the sampling instants).

    `ss` has every state; `loop` only those θ depends on (servo, suspension, delay): the force model's
    own states repeat the suspension's poles but never feed back, so poles, margins and noise are
    computed on `loop`, and only the simulation of the force uses `ss`."""

    period: float
    delay_samples: int
    ss: DiscreteSS
    loop: DiscreteSS
    has_force: bool


def _sample_with_delay(A, B, C, D, period: float, delay: int) -> DiscreteSS:
    ad, bd, cd, dd, _ = signal.cont2discrete((A, B, C, D), period, method="zoh")
    ng, n = ad.shape[0], delay
    N = ng + n
    Ap = np.zeros((N, N))
    Bp = np.zeros((N, 1))
    Cp = np.zeros((cd.shape[0], N))
    Ap[:ng, :ng] = ad
    Ap[:ng, N - 1] = bd[:, 0]      # the plant sees the target n periods old
    for i in range(1, n):
        Ap[ng + i, ng + i - 1] = 1.0
    Bp[ng, 0] = 1.0
    Cp[:, :ng] = cd
    Cp[:, N - 1] = dd[:, 0]
    return DiscreteSS(Ap, Bp, Cp, np.zeros((cd.shape[0], 1)), period)


_SAMPLED: dict = {}   # sample_plant's answers: the same plant is sampled for every candidate and check
_SAMPLED_KEEP = 64


def sample_plant(plant: Plant) -> SampledPlant:
    """The plant sampled at its loop rate (`SampledPlant`). Kept per plant for the process (a Plant is
    immutable; the answer is never changed by its users): a design samples the same plant for every
    candidate, the robustness check and the operator's sensitivity range."""
    try:
        return _SAMPLED[plant]
    except KeyError:
        pass
    except TypeError:  # an unhashable plant (a coefficient given as a list): sampled every time
        return _sample_plant(plant)
    if len(_SAMPLED) >= _SAMPLED_KEEP:
        _SAMPLED.pop(next(iter(_SAMPLED)))
    _SAMPLED[plant] = out = _sample_plant(plant)
    return out


def _sample_plant(plant: Plant) -> SampledPlant:
    A, B, C, D, has_force, n_loop = actuated_ss(plant)
    T, n = plant.period, plant.delay_samples
    full = _sample_with_delay(A, B, C, D, T, n)
    loop = _sample_with_delay(A[:n_loop, :n_loop], B[:n_loop], C[:3, :n_loop], D[:3], T, n)
    return SampledPlant(T, n, full, loop, has_force)


LOOP_ROLL, LOOP_TARGET, LOOP_POSITION, LOOP_VELOCITY, LOOP_FORCE = range(5)


def closed_loop(controller: DiscreteSS, sampled: SampledPlant, gain: float = 1.0,
                full: bool = False) -> DiscreteSS:
    """Input: the output disturbance w (roll to ground with the actuator held; the measurement noise
    enters the same way). Outputs: [roll to ground, target, u, u', F (from the target; 0 unless
    `full`)]. The controller takes the error e = -(roll to ground) and gives the target."""
    P = sampled.ss if full else sampled.loop
    Ac, Bc, Cc, Dc = controller.A, controller.B, gain * controller.C, gain * controller.D
    Ap, Bp, Cp = P.A, P.B, P.C
    ct = Cp[OUT_THETA:OUT_THETA + 1]
    n, m = Ap.shape[0], Ac.shape[0]
    A = np.zeros((n + m, n + m))
    A[:n, :n] = Ap - Bp @ Dc @ ct
    A[:n, n:] = Bp @ Cc
    A[n:, :n] = -Bc @ ct
    A[n:, n:] = Ac
    B = np.vstack([-Bp @ Dc, -Bc])
    C = np.zeros((5, n + m))
    D = np.zeros((5, 1))
    C[LOOP_ROLL, :n] = ct[0]
    D[LOOP_ROLL, 0] = 1.0
    C[LOOP_TARGET, :n] = -(Dc @ ct)[0]
    C[LOOP_TARGET, n:] = Cc[0]
    D[LOOP_TARGET, 0] = -Dc[0, 0]
    C[LOOP_POSITION, :n] = Cp[OUT_POSITION]
    C[LOOP_VELOCITY, :n] = Cp[OUT_VELOCITY]
    if full:
        C[LOOP_FORCE, :n] = Cp[OUT_FORCE]
    return DiscreteSS(A, B, C, D, sampled.period)


def loop_response(controller: DiscreteSS, sampled: SampledPlant, omega: np.ndarray,
                  gain: float = 1.0) -> np.ndarray:
    """L = gain D(z) G(z) z^-n with the sign that makes 1 + L the return difference."""
    return gain * controller.freqresp(omega) * sampled.loop.freqresp(omega, output=OUT_THETA)


@dataclass(frozen=True)
class Margins:
    gain_margin_db: float          # how much more gain the loop takes before instability (inf: any)
    gain_margin_low_db: float      # how much less gain it takes (conditionally stable loops), -inf: any
    phase_margin_deg: float        # phase distance of the loop from -1 at gain crossover
    crossover: float               # rad/s, gain crossover of the phase margin
    delay_margin: float            # s, extra delay the loop takes (smallest over crossovers)
    sensitivity_peak_db: float     # max |1/(1+L)|
    sensitivity_peak_frequency: float


def margins(controller: DiscreteSS, sampled: SampledPlant, gain: float = 1.0,
            omega_min: float = 1e-3, points: int = 1500) -> Margins:
    """Stability margins of the sampled loop, from its frequency response up to Nyquist, crossings
    refined by bisection."""
    T = sampled.period
    nyquist = math.pi / T
    omega = np.geomspace(omega_min, nyquist * (1 - 1e-9), points)
    L = loop_response(controller, sampled, omega, gain)

    def L_at(w: np.ndarray) -> np.ndarray:
        return loop_response(controller, sampled, np.asarray(w, float), gain)

    def refine(f, lo: np.ndarray, hi: np.ndarray, iters: int = 40) -> np.ndarray:
        """Sign changes of f in each [lo_i, hi_i]: regula falsi, Illinois variant, in log frequency,
        all brackets at once (one frequency response per iteration for all of them; f maps an array
        of frequencies to an array of values). Each bracket follows exactly the steps it would alone."""
        a = np.array([math.log(x) for x in lo])
        b = np.array([math.log(x) for x in hi])
        fa, fb = f(np.asarray(lo, float)), f(np.asarray(hi, float))
        out = np.full(len(a), math.nan)
        active = np.ones(len(a), bool)
        for _ in range(iters):
            stalled = active & (fb == fa)
            out[stalled] = [math.exp(x) for x in b[stalled]]
            active &= ~stalled
            idx = np.flatnonzero(active)
            if idx.size == 0:
                break
            c = (a[idx] * fb[idx] - b[idx] * fa[idx]) / (fb[idx] - fa[idx])
            fc = f(np.array([math.exp(x) for x in c]))
            hit = (fc == 0.0) | (np.abs(c - b[idx]) < 1e-13)
            out[idx[hit]] = [math.exp(x) for x in c[hit]]
            active[idx[hit]] = False
            go, c, fc = idx[~hit], c[~hit], fc[~hit]
            flip = (fc > 0) != (fb[go] > 0)
            a[go[flip]], fa[go[flip]] = b[go[flip]], fb[go[flip]]   # [c, b] brackets the root
            fa[go[~flip]] *= 0.5     # the same end kept again: halve it so the estimate moves
            b[go], fb[go] = c, fc
        out[active] = [math.exp(x) for x in b[active]]
        return out

    upper, lower = math.inf, 0.0
    im = L.imag
    cross = np.flatnonzero(np.sign(im[:-1]) != np.sign(im[1:]))
    if cross.size:
        ws = refine(lambda x: L_at(x).imag, omega[cross], omega[cross + 1])
        for value in L_at(ws):
            if value.real < 0:
                critical = -1.0 / value.real
                if critical > 1.0:
                    upper = min(upper, critical)
                else:
                    lower = max(lower, critical)
    pm, wc, dm = math.inf, math.nan, math.inf
    mag = np.abs(L) - 1.0
    cross = np.flatnonzero(np.sign(mag[:-1]) != np.sign(mag[1:]))
    if cross.size:
        ws = refine(lambda x: np.abs(L_at(x)) - 1.0, omega[cross], omega[cross + 1])
        for w, value in zip(ws, L_at(ws)):
            w = float(w)
            phase = math.degrees(np.angle(value))    # (-180, 180]
            distance = 180.0 - abs(phase)              # to -1, either way round
            if distance < pm:
                pm, wc = distance, w
            lag_to_spare = (phase + 180.0) % 360.0      # extra lag (delay) that reaches -1
            dm = min(dm, math.radians(lag_to_spare) / w)
    S = 1.0 / np.abs(1.0 + L)
    k = int(np.argmax(S))
    return Margins(
        gain_margin_db=20 * math.log10(upper) if math.isfinite(upper) else math.inf,
        gain_margin_low_db=20 * math.log10(lower) if lower > 0 else -math.inf,
        phase_margin_deg=pm, crossover=wc, delay_margin=dm,
        sensitivity_peak_db=20 * math.log10(S[k]), sensitivity_peak_frequency=float(omega[k]),
    )
