"""Rational fit (Levy, SK, ML): exact recovery on exact data, the analytic Jacobian against finite
differences, the stated covariance and expected cost against Monte Carlo, stability enforcement,
and clear refusals of what cannot give a model."""
from __future__ import annotations

import math

import numpy as np
import pytest

from boom_slope.identification import FrequencyResponse, IdentificationError, fisher_covariance, fit_rational
from boom_slope.identification.rational import modal_values, parameter_names
from boom_slope.identification.synthetic import frequency_response, noisy_frf, second_order

# The benchmark's plant: resonance 0.3 Hz, ζ 0.05; complex zeros 0.5 Hz, ζ 0.1; DC gain 1.
DEN = second_order(0.3, 0.05)
NUM = (0.3 / 0.5) ** 2 * second_order(0.5, 0.1)
LINES = np.geomspace(0.05, 5, 200)


def exact_frf(num, den, f, rel=1e-6):
    g = frequency_response(num, den, f)
    return FrequencyResponse.from_response(f, g, std=rel * np.abs(g))


def theta(num, den):
    return np.concatenate([num, den[1:]])


@pytest.mark.parametrize("method", ["levy", "sk", "ml"])
@pytest.mark.parametrize("num, den", [
    (NUM, DEN),
    (np.array([2.0]), np.array([1.0, 3.0])),  # first-order low-pass
    (np.array([0.5, 1.0]), second_order(1.0, 0.3)),  # (1, 2)
    (np.array([1.0, 0.4, 9.0, 1.2]), np.polymul(second_order(0.4, 0.05), second_order(2.0, 0.2))),  # (3, 4)
])
def test_exact_data_give_the_exact_model(method, num, den):
    frf = exact_frf(num, den, LINES, rel=1e-9)
    fit = fit_rational(frf, (num.size - 1, den.size - 1), method=method)
    np.testing.assert_allclose(fit.num, num, rtol=1e-6, atol=1e-9 * np.abs(num).max())
    np.testing.assert_allclose(fit.den, den, rtol=1e-6, atol=1e-9 * np.abs(den).max())
    assert fit.parameters == parameter_names(num.size - 1, den.size - 1)
    assert np.all(np.isfinite(fit.covariance))


def test_modal_values_of_the_fit_are_those_of_the_plant():
    fit = fit_rational(exact_frf(NUM, DEN, LINES), (2, 2))
    assert fit.natural_frequency_hz == pytest.approx(0.3, rel=1e-9)
    assert fit.damping_ratio == pytest.approx(0.05, rel=1e-7)
    assert fit.antiresonance.frequency_hz == pytest.approx(0.5, rel=1e-9)
    assert fit.antiresonance.damping_ratio == pytest.approx(0.1, rel=1e-7)
    assert fit.dc_gain == pytest.approx(1.0, rel=1e-9)
    np.testing.assert_allclose(np.sort_complex(fit.poles), np.sort_complex(np.roots(DEN)), rtol=1e-8)


def _frf_residual(th, f, g, sigma, na):
    """The ML residual (G − N/D)/σ written out independently, for finite differences."""
    num, den = th[: na + 1], np.concatenate([[1.0], th[na + 1:]])
    return (g - frequency_response(num, den, f)) / sigma


def _numeric_crb(residual, th):
    h = 1e-7 * np.maximum(np.abs(th), 1e-3)
    cols = []
    for i in range(th.size):
        step = np.zeros_like(th)
        step[i] = h[i]
        cols.append((residual(th + step) - residual(th - step)) / (2 * h[i]))
    jac = np.array(cols).T
    jr = np.concatenate([jac.real, jac.imag])
    return 0.5 * np.linalg.inv(jr.T @ jr)


def test_cramer_rao_bound_equals_an_independent_finite_difference_computation():
    rng = np.random.default_rng(3)
    _, std, g = noisy_frf(NUM, DEN, LINES, 0.05, rng)
    frf = FrequencyResponse.from_response(LINES, g, std=std)
    crb = fisher_covariance(NUM, DEN, frf)
    numeric = _numeric_crb(lambda th: _frf_residual(th, LINES, g, std, 2), theta(NUM, DEN))
    np.testing.assert_allclose(crb, numeric, rtol=1e-5)


def test_errors_in_variables_bound_equals_an_independent_computation():
    """With input noise, the EIV residual (N U − D Y)/√(σ²_Y|D|² + σ²_U|N|² − 2Re(σ²_YU D N̄))."""
    rng = np.random.default_rng(4)
    f = LINES[::4]
    g = frequency_response(NUM, DEN, f)
    u = 0.02 * np.exp(2j * np.pi * rng.uniform(size=f.size))
    y = g * u
    vu = (0.03 * np.abs(u)) ** 2
    vy = (0.05 * np.abs(y)) ** 2
    cyu = 0.3 * np.sqrt(vu * vy) * np.exp(0.7j)
    var_g = (vy + np.abs(g) ** 2 * vu - 2 * np.real(np.conj(g) * cyu)) / np.abs(u) ** 2
    frf = FrequencyResponse(f, g, var_g, input_spectrum=u, output_spectrum=y, input_variance=vu,
                            output_variance=vy, cross_variance=cyu)

    def residual(th):
        num, den = th[:3], np.concatenate([[1.0], th[3:]])
        s = 2j * np.pi * f
        n, d = np.polyval(num, s), np.polyval(den, s)
        w = vy * abs(d) ** 2 + vu * abs(n) ** 2 - 2 * np.real(cyu * d * np.conj(n))
        return (n * u - d * y) / np.sqrt(w)

    crb = fisher_covariance(NUM, DEN, frf, noise_model="eiv")
    np.testing.assert_allclose(crb, _numeric_crb(residual, theta(NUM, DEN)), rtol=1e-5)
    # and the EIV fit of these (noise-free) spectra is exact
    fit = fit_rational(frf, (2, 2), noise_model="eiv")
    assert fit.noise_model == "eiv"
    np.testing.assert_allclose(theta(fit.num, fit.den), theta(NUM, DEN), rtol=1e-7)


def test_ml_covariance_cost_and_efficiency_agree_with_monte_carlo():
    """Known noise variances: the spread of the estimates equals the stated covariance (the CRB), and
    the cost averages F − n_θ/2 with the stated spread."""
    rng = np.random.default_rng(11)
    runs = 250
    est, costs, z2 = [], [], []
    frf0 = exact_frf(NUM, DEN, LINES)
    for _ in range(runs):
        g, std, _ = noisy_frf(NUM, DEN, LINES, 0.1, rng)
        fit = fit_rational(FrequencyResponse.from_response(LINES, g, std=std), (2, 2))
        est.append((fit.natural_frequency_hz, fit.damping_ratio))
        costs.append(fit.cost)
        d = fit.values - theta(NUM, DEN)
        z2.append(d @ np.linalg.solve(fit.covariance, d) / d.size)
    crb = fisher_covariance(NUM, DEN, FrequencyResponse.from_response(LINES, frf0.response,
                                                                     std=0.1 * np.abs(frf0.response)))
    modal = modal_values(DEN, crb, [4, 3])
    est = np.array(est)
    # variance ratios: a sample of 250 estimates their std to about ±4.5 % (1σ)
    assert np.std(est[:, 0]) / modal.frequency_std_hz == pytest.approx(1.0, abs=0.15)
    assert np.std(est[:, 1]) / modal.damping_std == pytest.approx(1.0, abs=0.15)
    expected = LINES.size - 5 / 2
    assert fit.expected_cost == pytest.approx(expected)
    assert fit.cost_std == pytest.approx(math.sqrt(expected))
    assert np.mean(costs) == pytest.approx(expected, abs=4 * math.sqrt(expected / runs))
    assert np.std(costs) == pytest.approx(math.sqrt(expected), rel=0.2)
    # the Mahalanobis distance per parameter averages 1 when the covariance is right
    assert np.mean(z2) == pytest.approx(1.0, abs=0.2)


def test_ml_beats_levy_and_reaches_the_bound_at_high_noise():
    rng = np.random.default_rng(5)
    fn = {"levy": [], "ml": []}
    for _ in range(80):
        g, std, _ = noisy_frf(NUM, DEN, LINES, 0.2, rng)
        frf = FrequencyResponse.from_response(LINES, g, std=std)
        for method in fn:
            fn[method].append(fit_rational(frf, (2, 2), method=method).dominant_pole_pair.frequency_hz)
    rmse = {m: math.sqrt(np.mean((np.array(v) - 0.3) ** 2)) for m, v in fn.items()}
    g0 = frequency_response(NUM, DEN, LINES)
    crb = modal_values(DEN, fisher_covariance(NUM, DEN, FrequencyResponse.from_response(
        LINES, g0, std=0.2 * np.abs(g0))), [4, 3]).frequency_std_hz
    assert rmse["ml"] < 1.35 * crb  # 80 runs: the RMSE itself is known to about ±8 %
    assert rmse["levy"] > 3 * rmse["ml"]


def test_response_uncertainty_matches_sampled_parameters():
    rng = np.random.default_rng(8)
    g, std, _ = noisy_frf(NUM, DEN, LINES, 0.1, rng)
    fit = fit_rational(FrequencyResponse.from_response(LINES, g, std=std), (2, 2))
    f = np.array([0.1, 0.3, 0.5, 2.0])
    mag_std, phase_std, _ = fit.response_uncertainty(f)
    draws = rng.multivariate_normal(fit.values, fit.covariance, size=4000)
    resp = np.array([frequency_response(d[:3], np.concatenate([[1.0], d[3:]]), f) for d in draws])
    np.testing.assert_allclose(np.std(np.abs(resp), axis=0), mag_std, rtol=0.1)
    centre = fit.response(f)
    np.testing.assert_allclose(np.std(np.angle(resp / centre), axis=0), phase_std, rtol=0.1)


def test_modal_std_of_a_higher_order_pair_matches_finite_differences():
    den = np.polymul(second_order(0.4, 0.04), second_order(2.0, 0.3))
    cov = np.diag([1e-4, 2e-4, 3e-4, 4e-4])
    # index: ascending coefficients c0..c3 of the monic quartic map to positions 0..3 of cov
    modal = modal_values(den, cov, [0, 1, 2, 3])
    assert modal.frequency_hz == pytest.approx(0.4, rel=1e-9)
    assert modal.damping_ratio == pytest.approx(0.04, rel=1e-7)

    def pair(c_asc):
        roots = np.roots(np.concatenate([[1.0], c_asc[::-1]]))
        p = min((r for r in roots if r.imag > 0), key=lambda r: -r.real / abs(r))
        return abs(p) / (2 * np.pi), -p.real / abs(p)

    c = den[1:][::-1].copy()
    grads = []
    for i in range(4):
        h = 1e-6 * max(abs(c[i]), 1)
        up, dn = c.copy(), c.copy()
        up[i] += h
        dn[i] -= h
        grads.append((np.array(pair(up)) - np.array(pair(dn))) / (2 * h))
    grads = np.array(grads)
    assert modal.frequency_std_hz == pytest.approx(math.sqrt(grads[:, 0] @ cov @ grads[:, 0]), rel=1e-4)
    assert modal.damping_std == pytest.approx(math.sqrt(grads[:, 1] @ cov @ grads[:, 1]), rel=1e-4)


def test_stable_enforcement_keeps_poles_in_the_left_half_plane():
    unstable = np.array([1.0, -0.2, 4.0])  # poles at +0.1 ± 2j
    frf = exact_frf(np.array([4.0]), unstable, np.geomspace(0.05, 3, 80), rel=1e-3)
    free = fit_rational(frf, (0, 2), stable=False)
    np.testing.assert_allclose(free.den, unstable, rtol=1e-4)
    assert any("unstable" in w for w in free.warnings)
    held = fit_rational(frf, (0, 2), stable=True)
    assert np.all(held.poles.real < 0)
    assert held.stable_enforced
    assert any("mirrored" in w or "stability boundary" in w for w in held.warnings)


def test_a_wrong_model_order_shows_in_the_cost_test():
    num = np.array([1.0, 0.4, 9.0, 1.2])
    den = np.polymul(second_order(0.4, 0.05), second_order(2.0, 0.2))
    rng = np.random.default_rng(2)
    g, std, _ = noisy_frf(num, den, LINES, 0.05, rng)
    frf = FrequencyResponse.from_response(LINES, g, std=std)
    right = fit_rational(frf, (3, 4))
    wrong = fit_rational(frf, (2, 2))
    assert abs(right.cost - right.expected_cost) < 4 * right.cost_std
    assert wrong.cost > right.expected_cost + 10 * right.cost_std
    assert any("expected value" in w for w in wrong.warnings)


def test_too_few_lines_for_the_order_is_refused_with_the_numbers():
    frf = exact_frf(NUM, DEN, LINES[:4])
    with pytest.raises(IdentificationError, match=r"5 free parameters.*at least 5.*got 4"):
        fit_rational(frf, (2, 2))


@pytest.mark.parametrize("kwargs, match", [
    ({"orders": (-1, 2)}, "non-negative"),
    ({"orders": "22"}, "orders must be"),
    ({"method": "bogus"}, "method must be"),
    ({"frequency_range": (10.0, 20.0)}, "no FRF line within"),
    ({"noise_model": "eiv"}, "needs the FRF's input and output"),
])
def test_bad_arguments_are_refused(kwargs, match):
    with pytest.raises(IdentificationError, match=match):
        fit_rational(exact_frf(NUM, DEN, LINES), **kwargs)


def test_zero_response_is_refused():
    frf = FrequencyResponse.from_response(LINES, np.zeros(LINES.size), std=np.ones(LINES.size))
    with pytest.raises(IdentificationError, match="zero on every line"):
        fit_rational(frf)


@pytest.mark.parametrize("field, value, match", [
    ("response", np.nan, "non-finite response"),
    ("variance", np.inf, "non-finite variance"),
    ("variance", 0.0, "variance must be positive"),
])
def test_frf_refuses_non_finite_or_zero_variance_lines(field, value, match):
    g = frequency_response(NUM, DEN, LINES).copy()
    var = np.full(LINES.size, 1e-4)
    if field == "response":
        g[7] = value
    else:
        var[7] = value
    with pytest.raises(IdentificationError, match=match):
        FrequencyResponse(LINES, g, var)


def test_frf_refuses_unequal_lengths():
    with pytest.raises(IdentificationError, match="one length"):
        FrequencyResponse(LINES, np.ones(LINES.size - 1), np.ones(LINES.size))
