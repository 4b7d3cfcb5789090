"""Issue 18: the Local Polynomial Method for arbitrary excitation, several records, closed loop
through a reference, the delay in the ML fit, the order scan, and honest uncertainty."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from boom_slope.identification import IdentificationError
from boom_slope.identification.frf import FrequencyResponse
from boom_slope.identification.lpm import local_polynomial, local_polynomial_frf, smooth_variance
from boom_slope.identification.order import scan_orders
from boom_slope.identification.pipeline import Record, identify_records
from boom_slope.identification.rational import cost_quantile, fit_rational, modal_values
from boom_slope.identification.synthetic import frequency_response, noisy_frf, second_order

FS, T = 500.0, 4.0
FN, ZETA, ZN, ZZETA = 2.0, 0.05, 3.0, 0.03
DEN = second_order(FN, ZETA)
NUM = (FN / ZN) ** 2 * second_order(ZN, ZZETA)
BAND = (0.6, 9.0)


def sweep(t):
    return 0.01 * signal.chirp(np.maximum(t, 0.0), 0.5, T, 10.0, method="logarithmic", phi=-90) * (t >= 0)


def record(delay=0.0, num=NUM, den=DEN):
    t = np.arange(round(T * FS)) / FS
    _, y0, _ = signal.lsim(signal.lti(num, den), sweep(t - delay), t)
    return t, sweep(t), np.asarray(y0)


@pytest.fixture(scope="module")
def clean():
    return record()


def test_noise_free_lpm_matches_the_plant_where_it_is_smooth(clean):
    t, u, y0 = clean
    est = local_polynomial(u, y0, FS, frequency_range=BAND)
    g = frequency_response(NUM, DEN, est.frequency_hz)
    smooth = (est.frequency_hz > 4.0) & (est.frequency_hz < 8.0)  # well above the anti-resonance
    # the local polynomial approximates G and the sweep's leakage over 11 lines of 0.25 Hz: a few per cent
    np.testing.assert_allclose(est.response[smooth], g[smooth], rtol=3e-2)
    # the resonance region is the local polynomial's misfit, flagged, not taken for noise
    assert est.model_error[(est.frequency_hz > 1.8) & (est.frequency_hz < 3.2)].any()
    # the parametric fit on the DFT lines with the leakage term is exact to far better than that
    sigma = 1e-7
    frf = local_polynomial_frf([(u, y0 + sigma * np.random.default_rng(0).standard_normal(t.size))], FS,
                               frequency_range=BAND)
    fit = fit_rational(frf, (2, 2))
    np.testing.assert_allclose(fit.den, DEN, rtol=1e-4)
    np.testing.assert_allclose(fit.num, NUM, rtol=1e-4)


def test_lpm_noise_variance_is_the_dft_noise_level(clean):
    t, u, y0 = clean
    rng = np.random.default_rng(3)
    sigma = 1e-4
    ratios = []
    for _ in range(20):
        est = local_polynomial(u, y0 + sigma * rng.standard_normal(t.size), FS, frequency_range=BAND)
        ratios.append(np.median(est.experiment.output_variance) / (4 * sigma ** 2 / t.size))
    # 20 records of about 30 lines with 5 dof each: the mean known to a few per cent; where the
    # polynomial's misfit stays below the outlier threshold it adds a little (conservative)
    assert 0.9 < np.mean(ratios) < 1.3


def test_smoothing_ignores_a_minority_of_huge_local_values():
    rng = np.random.default_rng(1)
    q = 5
    local = rng.chisquare(2 * q, 60) / (2 * q)
    local[10:25] *= 1e5  # model error on a quarter of the band
    level, flagged, _ = smooth_variance(local, q)
    assert flagged[10:25].all() and flagged.sum() <= 17
    assert np.all(np.abs(level - 1) < 0.35)


def test_a_single_short_sweep_gives_the_resonance_within_its_stated_sigma(clean):
    t, u, y0 = clean
    rng = np.random.default_rng(7)
    sigma = 0.02 * np.std(y0)
    z = []
    for _ in range(12):
        frf = local_polynomial_frf([(u, y0 + sigma * rng.standard_normal(t.size))], FS, frequency_range=BAND)
        fit = fit_rational(frf, (2, 2))
        res, anti = fit.resonance, fit.antiresonance
        z.append([(res.frequency_hz - FN) / res.frequency_std_hz, (res.damping_ratio - ZETA) / res.damping_std])
        assert anti.damping_ratio == pytest.approx(ZZETA, rel=0.1)  # Welch gave 0.28-0.30 here
    assert np.sqrt(np.mean(np.square(z))) < 1.6  # stated σ honest to the sampling of 12 runs


def test_repeats_in_several_records_are_combined_and_tighten_the_estimate(clean):
    t, u, y0 = clean
    rng = np.random.default_rng(11)
    sigma = 0.02 * np.std(y0)
    records = [Record(t, u, t, y0 + sigma * rng.standard_normal(t.size), name=f"r{i}") for i in range(4)]
    one = identify_records(records[:1], orders=(2, 2), delay=0.0, frequency_range=BAND)
    four = identify_records(records, orders=(2, 2), delay=0.0, frequency_range=BAND)
    assert len(four.frf.experiments) == 4 and four.fit.lines == one.fit.lines
    assert four.fit.resonance.frequency_std_hz < 0.7 * one.fit.resonance.frequency_std_hz
    assert abs(four.fit.resonance.frequency_hz - FN) < 4 * four.fit.resonance.frequency_std_hz
    assert len(four.validation) == 4 and all(v.fit_percent > 95 for v in four.validation)


def test_an_unknown_delay_is_estimated_within_a_sample():
    delay = 0.0044
    t, u, y0 = record(delay)
    y = y0 + 0.02 * np.std(y0) * np.random.default_rng(5).standard_normal(t.size)
    frf = local_polynomial_frf([(u, y)], FS, frequency_range=BAND)
    fit = fit_rational(frf, (2, 2), delay=None)
    assert abs(fit.delay_s - delay) < 1 / FS
    assert abs(fit.delay_s - delay) < 4 * fit.delay_std_s
    assert abs(fit.resonance.frequency_hz - FN) < 4 * fit.resonance.frequency_std_hz
    ignored = fit_rational(frf, (2, 2), delay=0.0)  # the unmodelled delay: rejected, σ widened
    assert ignored.covariance_scale > 10 and any("widened" in w for w in ignored.warnings)
    scan = scan_orders(frf, max_order=3)
    assert scan.fit.orders == (2, 2) and abs(scan.fit.delay_s - delay) < 1 / FS


def test_the_scan_finds_the_order_and_sets_degenerate_fits_aside(clean):
    t, u, y0 = clean
    y = y0 + 0.02 * np.std(y0) * np.random.default_rng(2).standard_normal(t.size)
    frf = local_polynomial_frf([(u, y)], FS, frequency_range=BAND)
    scan = scan_orders(frf, max_order=4)
    assert scan.fit.orders == (2, 2) and scan.fit.delay_s == 0.0
    labels = [c.label for c in scan.candidates]
    assert "(2, 2)" in labels and "(4, 4) + delay" in labels
    # higher orders that hold the (2, 2) exactly (as many zeros as poles) reach its optimum (no local
    # minimum far above it: the (3, 4) at 84.6×), or are set aside as degenerate
    nested = min(c.cost for c in scan.candidates if c.orders == (2, 2))
    for c in scan.candidates:
        if c.orders[0] == c.orders[1] > 2 and not c.note:
            assert c.cost <= nested * 1.001, c.label
    assert any(c.note for c in scan.candidates)
    assert scan.table()[0]["orders"] == list(scan.candidates[0].orders)


def test_a_closed_loop_is_estimated_through_its_reference():
    # plant G under proportional feedback u = r - k y, output noise v: Y/U is biased towards -1/k
    fs, n = 100.0, 8000
    k = 0.8
    g_num, g_den = NUM, DEN
    cl_den = np.polyadd(g_den, k * g_num)
    rng = np.random.default_rng(4)
    t = np.arange(n) / fs
    r = signal.lfilter(*signal.butter(2, 12 / (fs / 2)), rng.standard_normal(n)) * 0.01
    v = 3.0 * signal.lfilter(*signal.butter(1, 8 / (fs / 2)), rng.standard_normal(n)) * 0.01
    _, y_r, _ = signal.lsim(signal.lti(g_num, cl_den), r, t)  # y from r
    _, y_v, _ = signal.lsim(signal.lti(g_den, cl_den), v, t)  # y from the noise: v / (1 + kG)
    y = y_r + y_v
    u = r - k * y
    band = (0.5, 8.0)
    direct = local_polynomial_frf([(u, y)], fs, frequency_range=band)
    indirect = local_polynomial_frf([(u, y, r)], fs, frequency_range=band)
    g = frequency_response(g_num, g_den, indirect.frequency_hz)
    err_indirect = np.abs(indirect.response - g) / np.sqrt(indirect.variance)
    err_direct = np.abs(direct.response - g) / np.sqrt(direct.variance)
    assert np.median(err_indirect) < 1.5
    assert np.median(err_direct) > 3 * np.median(err_indirect)
    fit = fit_rational(indirect, (2, 2))
    assert abs(fit.dominant_pole_pair.frequency_hz - FN) < 4 * fit.dominant_pole_pair.frequency_std_hz


def test_resonance_is_reported_only_for_a_lightly_damped_pair_in_the_band():
    lines = np.geomspace(0.05, 5.0, 120)
    rng = np.random.default_rng(0)
    # two real poles (0.2 and 1 Hz): no resonance, though the quadratic has an ω_n
    den = np.polymul([1, 2 * np.pi * 0.2], [1, 2 * np.pi * 1.0])
    g, std, _ = noisy_frf([2 * np.pi * 0.2 * 2 * np.pi], den, lines, 0.01, rng)
    fit = fit_rational(FrequencyResponse.from_response(lines, g, std=std), (0, 2))
    assert fit.resonance is None and fit.dominant_pole_pair is not None
    assert any("not a lightly damped pair" in n for n in fit.modal_notes)
    # a lightly damped pair far above the band
    den2 = second_order(50.0, 0.05)
    g2, std2, _ = noisy_frf(den2[-1:], den2, lines, 0.01, rng)
    fit2 = fit_rational(FrequencyResponse.from_response(lines, g2, std=std2), (0, 2))
    assert fit2.resonance is None and any("outside the fitted band" in n for n in fit2.modal_notes)


def test_dc_gain_has_a_sigma_and_an_integrator_has_none():
    lines = np.geomspace(0.05, 5.0, 150)
    rng = np.random.default_rng(3)
    g, std, _ = noisy_frf(NUM, DEN, lines, 0.05, rng)
    fit = fit_rational(FrequencyResponse.from_response(lines, g, std=std), (2, 2))
    assert fit.dc_gain == pytest.approx(1.0, abs=4 * fit.dc_gain_sigma)
    # an independent check of the first-order σ: the spread over draws from the covariance
    draws = rng.multivariate_normal(fit.values, fit.covariance, 4000)
    assert np.std(draws[:, 2] / draws[:, 4]) == pytest.approx(fit.dc_gain_sigma, rel=0.1)
    den_i = np.polymul([1.0, 0.0], second_order(1.0, 0.3))  # an integrator
    num_i = [4 * np.pi ** 2]
    gi, si, _ = noisy_frf(num_i, den_i, lines, 0.02, rng)
    fi = fit_rational(FrequencyResponse.from_response(lines, gi, std=si), (0, 3))
    assert fi.dc_gain is None and any("integrator" in w for w in fi.warnings)


def test_misfit_is_told_with_few_periods_too():
    # two periods' sample variances (F(2, 2)-distributed terms): no finite expectation, yet a
    # grossly wrong model is told by the cost's quantile, and its σ widened
    assert math.isfinite(cost_quantile(40, 5, 2))
    lines = np.geomspace(0.05, 5.0, 40)
    rng = np.random.default_rng(9)
    g, std, _ = noisy_frf(NUM, DEN, lines, 0.01, rng)
    frf = FrequencyResponse(lines, g, std ** 2, variance_dof=2)
    wrong = fit_rational(frf, (0, 1))
    assert any("beyond its 99.9 % quantile" in w for w in wrong.warnings) and wrong.covariance_scale > 1
    right = fit_rational(frf, (2, 2))
    assert right.covariance_scale == 1.0


def test_bad_lpm_input_is_refused_clearly():
    with pytest.raises(IdentificationError, match="fewer than one window"):
        local_polynomial(np.ones(20), np.ones(20), 100.0)
    with pytest.raises(IdentificationError, match="no degree of freedom"):
        local_polynomial(np.arange(400.0), np.arange(400.0), 100.0, degree=3, half_width=3)
    with pytest.raises(IdentificationError, match="closed-loop records"):
        identify_records([Record(np.arange(10.0), np.arange(10.0), np.arange(10.0), np.arange(10.0),
                                 np.arange(10.0), np.arange(10.0))], period=2.0)
    t, u, y0 = record()
    with pytest.raises(IdentificationError, match=r"causal|≥ 0"):
        fit_rational(local_polynomial_frf([(u, y0 + 1e-6 * np.sin(t))], FS, frequency_range=BAND), (2, 2), delay=-1e-3)
    assert modal_values(DEN) is not None


def test_with_two_periods_the_powerless_cost_test_gives_way_to_mdl(monkeypatch):
    """Variances from 2 periods (each line's cost term F(2, 2): no finite mean) make the misfit test
    pass nearly anything, so 'the fewest parameters that pass' took a model short of a pole (the
    commissioning graph run's 5 % resonance error): the scan then chooses by MDL, and says so. With 4
    periods the cost test keeps its say."""
    from boom_slope.identification import order

    assert order.misfit_test_power(80, 2) > order.POWERLESS_RATIO > order.misfit_test_power(80, 3)
    assert order.misfit_test_power(80, None) < 2.0
    fn = 0.18
    den = np.polymul(second_order(fn, 0.05), [1.0, 2 * np.pi * 1.5])  # the resonance and a lag in the band
    num = -0.4 * 2 * np.pi * 1.5 * (fn / 0.6) ** 2 * second_order(0.6, 0.1)  # and a zero pair: (2, 3)
    f = np.arange(2, 82) * 0.02
    g = frequency_response(num, den, f)

    def measured(periods, seed):
        rng = np.random.default_rng(seed)
        noise = (rng.standard_normal((periods, f.size)) + 1j * rng.standard_normal((periods, f.size))) / np.sqrt(2)
        draws = g + 0.05 * np.abs(g) * noise
        mean = draws.mean(axis=0)
        var = np.sum(np.abs(draws - mean) ** 2, axis=0) / ((periods - 1) * periods)
        return FrequencyResponse(f, mean, var, method="periodic", averages=periods, variance_dof=periods)

    old_errors = []
    for seed in range(4):
        frf = measured(2, seed)
        scan = scan_orders(frf, max_order=3)
        assert abs(scan.fit.resonance.frequency_hz / fn - 1) < 0.005, (seed, scan.summary)
        assert "MDL" in scan.summary and any("passes nearly any model" in w for w in scan.warnings)
        with monkeypatch.context() as m:  # the rule as it was: the fewest parameters that pass
            m.setattr(order, "POWERLESS_RATIO", math.inf)
            old = scan_orders(frf, max_order=3)
        assert old.fit.free_parameters <= scan.fit.free_parameters
        old_errors.append(abs(old.fit.resonance.frequency_hz / fn - 1))
        four = scan_orders(measured(4, seed), max_order=3)
        assert four.fit.orders == (2, 3) and "cost test (fewest" in four.summary and not four.warnings
    assert max(old_errors) > 0.02  # the old rule's bias, which the test would otherwise not see
