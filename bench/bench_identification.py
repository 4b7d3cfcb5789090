"""Monte Carlo benchmark of the rational fit (issue 5): Levy, Sanathanan–Koerner and maximum
likelihood on a known plant, beside the Cramér–Rao bound from the same Jacobian.

Plant: resonance 0.3 Hz with ζ = 0.05, complex zeros at 0.5 Hz with ζ = 0.1, DC gain 1; 200
logarithmic lines from 0.05 to 5 Hz; relative circular complex noise of 5 % and 20 % (G_k + ρ|G_k| n_k,
E|n_k|² = 1), known to the estimators. Goals: ML RMSE within 1.2× the bound and at least 3× below
Levy's at 20 % noise, under 20 ms per fit. The speed baseline, measured in the same run, is
scipy.optimize.least_squares (MINPACK LM, finite-difference Jacobian) on the same ML cost from the
same Levy start; it also confirms the optimum independently.

End to end in the simulator (issue 5, item 6; `--e2e-runs 0` skips it): the identification scenario
on lab_cable, in process, for `--e2e-runs` seeds (sensor noise, dropouts, potentiometer noise; the
same multisine), each bag identified by `boom-slope identify` as the test does (estimate-based,
with the pairing and latency corrections), by the ground truth (sim/state: the nonlinear plant's
best linear approximation for this excitation), and without the corrections (the baseline). It
prints, against the simulator's own linearisation: the mean and RMS of (fit − linear) / σ (the
fit's stated σ; an RMS near 1 says the σ is honest), the nonlinear share, the cost over its
expectation, and the truth's shift at a quarter, half and twice the amplitude (the stroke's share and the
boom's roll limit together): the nonlinear share vanishes with the amplitude. `--graph` also runs the scenario through
the whole node graph (`boom-slope sim --mode off`, real time: ten minutes) and compares.

    .venv/bin/python bench/bench_identification.py [--runs 500] [--seed 1] [--e2e-runs 6] [--graph]
"""
from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np
from scipy.optimize import least_squares

from boom_slope.identification import FrequencyResponse, fisher_covariance, fit_rational
from boom_slope.identification.rational import leading_normalised_modal_values, modal_values
from boom_slope.identification.synthetic import frequency_response, noisy_frf, second_order

FN, ZETA = 0.3, 0.05
DEN = second_order(FN, ZETA)
NUM = (0.3 / 0.5) ** 2 * second_order(0.5, 0.1)
LINES = np.geomspace(0.05, 5.0, 200)
NOISE = (0.05, 0.20)
METHODS = ("levy", "sk", "ml")


def scipy_ml(frf: FrequencyResponse, start) -> np.ndarray:
    """The ML cost Σ|G − N/D|²/σ² minimised by MINPACK from `start` (a2 a1 a0 b1 b0)."""
    s = 2j * np.pi * frf.frequency_hz

    def residual(th):
        e = (frf.response - np.polyval(th[:3], s) / np.polyval(np.r_[1.0, th[3:]], s)) / frf.std
        return np.concatenate([e.real, e.imag])

    sol = least_squares(residual, start, method="lm", xtol=1e-12, ftol=1e-12)
    return sol.x, float(2 * sol.cost)  # scipy's cost is half the sum of squares


def fn_zeta(den) -> tuple[float, float]:
    m = modal_values(den)
    return (math.nan, math.nan) if m is None else (m.frequency_hz, m.damping_ratio)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=500)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--e2e-runs", type=int, default=6, help="seeds of the in-simulator experiment (0: skip)")
    parser.add_argument("--graph", action="store_true", help="also run the experiment through the node graph")
    parser.add_argument("--sweep-runs", type=int, default=300, help="Monte Carlo runs of the swept-sine and "
                        "unknown-delay cases (0: skip)")
    parser.add_argument("--scan-runs", type=int, default=40, help="runs of the order scan in each of those cases")
    args = parser.parse_args()
    if args.runs < 300:
        print("the goals are judged on at least 300 runs", file=sys.stderr)
        return 2
    g0 = frequency_response(NUM, DEN, LINES)
    missed = []
    print(f"runs: {args.runs}")
    print(f"lines: {LINES.size}")
    for rho in NOISE:
        tag = f"{round(rho * 100)}pct"
        rng = np.random.default_rng([args.seed, round(rho * 1000)])
        crb_cov = fisher_covariance(NUM, DEN, FrequencyResponse.from_response(LINES, g0, std=rho * np.abs(g0)))
        crb = modal_values(DEN, crb_cov, [4, 3])
        est = {m: [] for m in METHODS}
        seconds = dict.fromkeys(METHODS, 0.0)
        failures = dict.fromkeys(METHODS, 0)
        scipy_seconds, scipy_diff, scipy_worse, scipy_better = 0.0, 0.0, 0, 0
        for _ in range(args.runs):
            g, std, _ = noisy_frf(NUM, DEN, LINES, rho, rng)
            frf = FrequencyResponse.from_response(LINES, g, std=std)
            fits = {}
            for m in METHODS:
                t0 = time.perf_counter()
                try:
                    fits[m] = fit_rational(frf, (2, 2), method=m)
                except Exception:
                    failures[m] += 1
                    est[m].append((math.nan, math.nan))
                    continue
                seconds[m] += time.perf_counter() - t0
                est[m].append(fn_zeta(fits[m].den))
            if "ml" in fits:
                t0 = time.perf_counter()  # the baseline's own Levy start is part of its time
                levy = fit_rational(frf, (2, 2), method="levy")
                theta, cost = scipy_ml(frf, np.r_[levy.num, levy.den[1:]])
                scipy_seconds += time.perf_counter() - t0
                ours = fits["ml"].cost
                if cost > ours * (1 + 1e-6):
                    scipy_worse += 1  # stuck in a poorer local minimum from Levy's start
                elif cost < ours * (1 - 1e-6):
                    scipy_better += 1  # would mean our LM stopped short of the optimum
                else:
                    fn_scipy, _ = fn_zeta(np.r_[1.0, theta[3:]])
                    scipy_diff = max(scipy_diff, abs(fn_scipy - fn_zeta(fits["ml"].den)[0]) / FN)
        print(f"crb_fn_std_hz.{tag}: {crb.frequency_std_hz:.4e}")
        print(f"crb_zeta_std.{tag}: {crb.damping_std:.4e}")
        rmse = {}
        for m in METHODS:
            v = np.array(est[m])
            ok = np.all(np.isfinite(v), axis=1)
            fn, z = v[ok, 0], v[ok, 1]
            rmse[m] = (math.sqrt(np.mean((fn - FN) ** 2)), math.sqrt(np.mean((z - ZETA) ** 2)))
            print(f"{m}.fn_bias_hz.{tag}: {np.mean(fn) - FN:+.4e}")
            print(f"{m}.fn_rmse_hz.{tag}: {rmse[m][0]:.4e}")
            print(f"{m}.zeta_bias.{tag}: {np.mean(z) - ZETA:+.4e}")
            print(f"{m}.zeta_rmse.{tag}: {rmse[m][1]:.4e}")
            print(f"{m}.failures.{tag}: {failures[m]}")
            print(f"{m}.ms_per_fit.{tag}: {1e3 * seconds[m] / max(args.runs - failures[m], 1):.2f}")
        ml_ms = 1e3 * seconds["ml"] / max(args.runs - failures["ml"], 1)
        scipy_ms = 1e3 * scipy_seconds / args.runs
        print(f"scipy_least_squares_ml.ms_per_fit.{tag}: {scipy_ms:.2f}")
        print(f"scipy_least_squares_ml.max_fn_difference_at_same_optimum.{tag}: {scipy_diff:.2e}")
        print(f"scipy_least_squares_ml.runs_in_a_poorer_minimum.{tag}: {scipy_worse}")
        print(f"scipy_least_squares_ml.runs_below_our_optimum.{tag}: {scipy_better}")
        ratios = {
            "ml_fn_rmse_over_crb": rmse["ml"][0] / crb.frequency_std_hz,
            "ml_zeta_rmse_over_crb": rmse["ml"][1] / crb.damping_std,
            "levy_fn_rmse_over_ml": rmse["levy"][0] / rmse["ml"][0],
            "levy_zeta_rmse_over_ml": rmse["levy"][1] / rmse["ml"][1],
            "sk_fn_rmse_over_ml": rmse["sk"][0] / rmse["ml"][0],
            "ml_ms_over_scipy_least_squares": ml_ms / scipy_ms,
        }
        for name, value in ratios.items():
            print(f"{name}.{tag}: {value:.3f}")
        if rho == 0.20:
            goals = [
                ("goal.ml_fn_rmse_within_1.2_crb", ratios["ml_fn_rmse_over_crb"] <= 1.2),
                ("goal.ml_zeta_rmse_within_1.2_crb", ratios["ml_zeta_rmse_over_crb"] <= 1.2),
                ("goal.ml_fn_rmse_3x_below_levy", ratios["levy_fn_rmse_over_ml"] >= 3),
                ("goal.ml_zeta_rmse_3x_below_levy", ratios["levy_zeta_rmse_over_ml"] >= 3),
                ("goal.ml_under_20_ms_per_fit", ml_ms < 20),
            ]
            for name, met in goals:
                print(f"{name}: {'met' if met else 'missed'}")
                if not met:
                    missed.append(name)
    if args.sweep_runs > 0:
        missed += sweep_cases(args.sweep_runs, args.scan_runs, args.seed)
    if args.e2e_runs > 0:
        missed += end_to_end(args.e2e_runs, args.graph)
    return 1 if missed else 0


# -- swept sine and unknown delay (issue 18) ----------------------------------------------------
#
# A lightly damped arm like the issue's: resonance 2 Hz with ζ = 0.05, anti-resonance 3 Hz with
# ζ = 0.03, DC gain 1; one logarithmic sweep 0.5 → 10 Hz over a 4 s record at 500 Hz (0.25 Hz
# lines: the resonance's half-power band is 0.2 Hz, under one line), output noise 2 % of the
# response's RMS, white. Estimator: the LPM (noise variance) and the ML fit on the DFT lines with a
# transient term. The Cramér–Rao bound is that of the same fit with the true noise variance.

SW_FS, SW_T, SW_F0, SW_F1 = 500.0, 4.0, 0.5, 10.0
SW_FN, SW_ZETA, SW_ZN, SW_ZZETA = 2.0, 0.05, 3.0, 0.03
SW_DEN = second_order(SW_FN, SW_ZETA)
SW_NUM = (SW_FN / SW_ZN) ** 2 * second_order(SW_ZN, SW_ZZETA)
SW_BAND = (0.6, 9.0)
SW_NOISE = 0.02
SW_DELAY = 0.0044  # s, the unmodelled delay (2.2 samples)


def _sweep_record(delay: float):
    from scipy import signal

    t = np.arange(round(SW_T * SW_FS)) / SW_FS

    def sweep(tt):
        return 0.01 * signal.chirp(np.maximum(tt, 0.0), SW_F0, SW_T, SW_F1, method="logarithmic", phi=-90) * (tt >= 0)

    # the plant driven by the continuous sweep, delayed; sampled at the record's instants
    _, y0, _ = signal.lsim(signal.lti(SW_NUM, SW_DEN), sweep(t - delay), t)
    return t, sweep(t), np.asarray(y0)


def _sweep_crb(u, y0, sigma, delay_free: bool, delay: float):
    from boom_slope.identification.lpm import Experiment, local_polynomial

    est = local_polynomial(u, y0, SW_FS, frequency_range=SW_BAND)
    e = est.experiment
    true = Experiment(e.frequency_hz, e.input_spectrum, e.output_spectrum,
                      np.full(e.lines, 4 * sigma ** 2 / u.size), np.zeros(e.lines), np.zeros(e.lines, complex), None)
    frf = FrequencyResponse(e.frequency_hz, est.response, np.full(e.lines, 1.0), method="LPM", experiments=(true,))
    cov = fisher_covariance(SW_NUM, SW_DEN, frf, delay=delay, delay_free=delay_free)
    crb = modal_values(SW_DEN, cov, [4, 3])
    anti = leading_normalised_modal_values(SW_NUM, cov[:3, :3])
    return crb, anti, (math.sqrt(cov[-1, -1]) if delay_free else None)


def sweep_cases(runs: int, scan_runs: int, seed: int) -> list[str]:
    from boom_slope.identification.lpm import local_polynomial_frf
    from boom_slope.identification.order import scan_orders

    missed = []
    print(f"sweep.runs: {runs}")
    print(f"sweep.scan_runs: {scan_runs}")
    for case, delay in (("sweep", 0.0), ("delay", SW_DELAY)):
        t, u, y0 = _sweep_record(delay)
        sigma = SW_NOISE * float(np.std(y0))
        crb, crb_anti, crb_delay = _sweep_crb(u, y0, sigma, delay > 0, delay)
        rng = np.random.default_rng([seed, 18, round(delay * 1e4)])
        est, stated, anti, delays, costs, seconds = [], [], [], [], [], 0.0
        for _ in range(runs):
            y = y0 + sigma * rng.standard_normal(t.size)
            t0 = time.perf_counter()
            frf = local_polynomial_frf([(u, y)], SW_FS, frequency_range=SW_BAND)
            fit = fit_rational(frf, (2, 2), delay=None if delay > 0 else 0.0)
            seconds += time.perf_counter() - t0
            pole = modal_values(fit.den, fit.covariance, [4, 3])
            zero = leading_normalised_modal_values(fit.num, fit.covariance[:3, :3])
            est.append((pole.frequency_hz, pole.damping_ratio))
            stated.append((pole.frequency_std_hz, pole.damping_std))
            anti.append(zero.damping_ratio)
            delays.append(fit.delay_s)
            costs.append(fit.cost_ratio)
        est, stated, anti, delays = np.array(est), np.array(stated), np.array(anti), np.array(delays)
        fn_rmse = math.sqrt(np.mean((est[:, 0] - SW_FN) ** 2))
        z_rmse = math.sqrt(np.mean((est[:, 1] - SW_ZETA) ** 2))
        anti_rel = math.sqrt(np.mean(((anti - SW_ZZETA) / SW_ZZETA) ** 2))
        print(f"{case}.crb_fn_std_hz: {crb.frequency_std_hz:.4e}")
        print(f"{case}.crb_zeta_std: {crb.damping_std:.4e}")
        print(f"{case}.crb_zero_zeta_std: {crb_anti.damping_std:.4e}")
        print(f"{case}.fn_rmse_hz: {fn_rmse:.4e}")
        print(f"{case}.zeta_rmse: {z_rmse:.4e}")
        print(f"{case}.fn_rmse_over_crb: {fn_rmse / crb.frequency_std_hz:.3f}")
        print(f"{case}.zeta_rmse_over_crb: {z_rmse / crb.damping_std:.3f}")
        print(f"{case}.stated_fn_std_over_rmse: {np.sqrt(np.mean(stated[:, 0] ** 2)) / fn_rmse:.3f}")
        print(f"{case}.stated_zeta_std_over_rmse: {np.sqrt(np.mean(stated[:, 1] ** 2)) / z_rmse:.3f}")
        print(f"{case}.zero_zeta_rms_relative_error: {anti_rel:.4f}")
        print(f"{case}.cost_over_expected_mean: {np.mean(costs):.3f}")
        print(f"{case}.ms_per_estimate_and_fit: {1e3 * seconds / runs:.1f}")
        goals = [(f"goal.{case}.fn_rmse_within_1.5_crb", fn_rmse <= 1.5 * crb.frequency_std_hz),
                 (f"goal.{case}.zeta_rmse_within_1.5_crb", z_rmse <= 1.5 * crb.damping_std),
                 (f"goal.{case}.zero_zeta_within_10pct", anti_rel <= 0.10)]
        if delay > 0:
            err = np.abs(delays - delay)
            print(f"{case}.delay_rmse_s: {math.sqrt(np.mean(err ** 2)):.3e}")
            print(f"{case}.delay_crb_std_s: {crb_delay:.3e}")
            print(f"{case}.delay_max_error_samples: {np.max(err) * SW_FS:.3f}")
            goals.append((f"goal.{case}.delay_within_one_sample", bool(np.all(err <= 1.0 / SW_FS))))
        # the order and the delay found by the scan (default criterion: the cost test)
        right, picks = 0, {}
        for _ in range(scan_runs):
            y = y0 + sigma * rng.standard_normal(t.size)
            frf = local_polynomial_frf([(u, y)], SW_FS, frequency_range=SW_BAND)
            scan = scan_orders(frf, max_order=4)
            got = (scan.fit.orders, scan.fit.delay_std_s is not None)
            picks[got] = picks.get(got, 0) + 1
            # right: the plant's orders, and its delay (none, or SW_DELAY) within one sample
            right += scan.fit.orders == (2, 2) and abs(scan.fit.delay_s - delay) <= 1.0 / SW_FS
        share = right / max(scan_runs, 1)
        print(f"{case}.order_right_share: {share:.3f}")
        print(f"{case}.order_picks: " + "; ".join(f"{o}{' + delay' if d else ''} x{n}" for (o, d), n in picks.items()))
        goals.append((f"goal.{case}.order_right_in_95pct", share >= 0.95))
        for name, met in goals:
            print(f"{name}: {'met' if met else 'missed'}")
            if not met:
                missed.append(name)
    return missed


# -- end to end in the simulator ----------------------------------------------------------------

QUANTITIES = (("fn", "natural_frequency_hz", "natural_frequency_std_hz"),
              ("zeta", "damping_ratio", "damping_ratio_std"),
              ("anti", "antiresonance_hz", "antiresonance_std_hz"))


def _identify(*argv) -> dict:
    import contextlib
    import io
    import json

    from boom_slope.cli import main as cli

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = cli(["identify", *argv, "--json", "--no-plot"])
    if rc != 0:
        raise RuntimeError(err.getvalue())
    return json.loads(out.getvalue())


def _stamp_delay(machine, scenario) -> float:
    """The simulated sensor's ping -> stamp delay (its latency less the frame's transmission)."""
    from boom_slope.drivers.ultrasonic import UltrasonicConfig
    from boom_slope.sim import compose

    sensor = compose.make_sensors(machine, scenario)["left"]
    driver = UltrasonicConfig.from_params(compose.range_driver_values(machine, sensor, "left"))
    return sensor.latency - len(sensor.frame(1.0)) * driver.byte_time


def end_to_end(runs: int, graph: bool) -> list[str]:
    import tempfile
    from pathlib import Path

    from boom_slope.models import load_suspension
    from boom_slope.sim import compose
    from boom_slope.sim.record import write_bag
    from boom_slope.sim.scenario import load_scenario, scenario_from_mapping

    lin = load_suspension("lab_cable").linearize()
    linear = {"fn": lin.natural_frequency / (2 * math.pi), "zeta": lin.damping_ratio,
              "anti": lin.anti_resonance / (2 * math.pi)}
    scenario = load_scenario("identification")
    machine = compose.load_machine("lab_cable")
    delay = _stamp_delay(machine, scenario)
    ms_dir = Path(tempfile.mkdtemp(prefix="bench_ident_"))
    ms_file = ms_dir / "ms.yaml"
    scenario.excitation.multisine(machine).write(ms_file)
    print(f"e2e.runs: {runs}")
    print(f"e2e.linear_fn_hz: {linear['fn']:.6f}")
    print(f"e2e.linear_zeta: {linear['zeta']:.6f}")
    print(f"e2e.linear_anti_hz: {linear['anti']:.6f}")
    print(f"e2e.output_delay_s: {delay:.5f}")
    fits = {"measured": [], "truth": [], "raw": []}
    cpu = 0.0
    roll_max = []
    for k in range(runs):
        t0 = time.process_time()
        result = compose.run_variant(scenario, machine, "excitation", seed=scenario.seed + k)
        cpu += time.process_time() - t0
        roll_max.append(float(np.max(np.abs(result.series["boom_roll"]))))
        bag = ms_dir / f"bag{k}"
        write_bag(result, bag, sensor=machine.sensor)
        common = (str(bag), "--excitation", str(ms_file), "-o", str(ms_dir / f"m{k}.yaml"))
        fits["measured"].append(_identify(*common, "--preset", "lab_cable", "--output-delay", repr(delay)))
        fits["truth"].append(_identify(*common, "--sim-truth"))
        fits["raw"].append(_identify(*common, "--preset", "lab_cable", "--no-pairing-correction"))
    print(f"e2e.sim_cpu_s_per_run: {cpu / runs:.1f}")
    print(f"e2e.realtime_factor: {scenario.duration * runs / cpu:.1f}")
    print(f"e2e.boom_roll_max_deg: {math.degrees(max(roll_max)):.3f}")
    print(f"e2e.max_roll_deg: {math.degrees(scenario.excitation.max_roll):.3f}")
    missed = []
    within = True
    for key, value, std in QUANTITIES:
        for name in ("measured", "raw"):
            z = np.array([(f[value] - linear[key]) / f[std] for f in fits[name]])
            print(f"e2e.{name}.{key}_z_mean: {np.mean(z):+.3f}")
            print(f"e2e.{name}.{key}_z_rms: {math.sqrt(np.mean(z ** 2)):.3f}")
        m = fits["measured"]
        spread = np.std([f[value] for f in m], ddof=1) if runs > 1 else math.nan
        stated = float(np.mean([f[std] for f in m]))
        nonlinear = np.array([f[value] - linear[key] for f in fits["truth"]])
        print(f"e2e.measured.{key}_std_stated: {stated:.4e}")
        print(f"e2e.measured.{key}_std_across_seeds: {spread:.4e}")
        print(f"e2e.measured.{key}_spread_over_stated: {spread / stated:.3f}")
        print(f"e2e.truth.{key}_shift: {np.mean(nonlinear):+.4e}")
        print(f"e2e.truth.{key}_shift_relative: {np.mean(nonlinear) / linear[key]:+.3e}")
        for f, t in zip(m, fits["truth"]):
            within &= abs(f[value] - linear[key]) <= 3 * f[std] + abs(t[value] - linear[key])
    for name in ("measured", "raw"):
        ratio = [f["cost"] / f["expected_cost"] for f in fits[name]]
        zc = [(f["cost"] - f["expected_cost"]) / f["cost_std"] for f in fits[name]]
        print(f"e2e.{name}.cost_over_expected_mean: {np.mean(ratio):.3f}")
        print(f"e2e.{name}.cost_z_max: {np.max(zc):+.2f}")
        anti_z = [f["antiresonance_damping"] / f["antiresonance_damping_std"] for f in fits[name]]
        print(f"e2e.{name}.anti_damping_z_mean: {np.mean(anti_z):+.2f}")
    raw_bias = abs(np.mean([f["antiresonance_damping"] for f in fits["raw"]]))
    ours_bias = abs(np.mean([f["antiresonance_damping"] for f in fits["measured"]]))
    print(f"e2e.anti_damping_bias_over_uncorrected: {ours_bias / raw_bias:.3f}")
    goals = [("goal.e2e_linearisation_within_3_sigma_plus_nonlinear_share", within),
             ("goal.e2e_corrections_cut_the_anti_damping_bias_5x", ours_bias <= 0.2 * raw_bias)]
    # the nonlinear share against the amplitude: the truth's fit (two averaged periods) with the
    # stroke's share and the boom's roll limit halved, and doubled, from the scenario's
    base = scenario.excitation
    for factor in (0.25, 0.5, 2.0):
        raw = dict(scenario.raw)
        raw["excitation"] = {**raw["excitation"], "amplitude_fraction": factor * base.amplitude_fraction,
                             "max_roll": factor * base.max_roll, "periods": 2}
        sc = scenario_from_mapping(raw, f"identification_x{factor:g}")
        ms_k = ms_dir / f"ms_x{factor:g}.yaml"
        sc.excitation.multisine(machine).write(ms_k)
        result = compose.run_variant(sc, machine, "excitation")
        bag = ms_dir / f"bag_x{factor:g}"
        write_bag(result, bag, sensor=machine.sensor)
        t = _identify(str(bag), "--excitation", str(ms_k), "--sim-truth", "-o", str(ms_dir / f"t_x{factor:g}.yaml"))
        tag = f"e2e.truth_at_{factor:g}x_amplitude"
        print(f"{tag}.actuator_peak: {np.max(np.abs(result.series['actuator_position'])):.4f}")
        print(f"{tag}.boom_roll_max_deg: {math.degrees(np.max(np.abs(result.series['boom_roll']))):.3f}")
        print(f"{tag}.fn_shift_relative: {(t['natural_frequency_hz'] / linear['fn'] - 1):+.3e}")
        print(f"{tag}.zeta_shift_relative: {(t['damping_ratio'] / linear['zeta'] - 1):+.3e}")
    if graph:
        goals += _graph_comparison(ms_dir, ms_file, delay, linear, fits["measured"][0])
    for name, met in goals:
        print(f"{name}: {'met' if met else 'missed'}")
        if not met:
            missed.append(name)
    return missed


def _graph_comparison(work, ms_file, delay, linear, inproc) -> list[tuple[str, bool]]:
    """The same experiment through every node as its own process (real time), identified alike."""
    import subprocess

    bag = work / "graph" / "bag"
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "boom_slope.cli", "sim", "--scenario", "identification", "--preset",
                           "lab_cable", "--mode", "off", "--record", str(bag), "--no-analyze"],
                          capture_output=True, text=True, cwd=work)
    print(f"e2e.graph.wall_s: {time.monotonic() - t0:.0f}")
    if proc.returncode != 0:
        print(f"e2e.graph.error: {proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else proc.returncode}")
        return [("goal.e2e_graph_agrees_with_in_process", False)]
    g = _identify(str(bag), "--excitation", str(ms_file), "--preset", "lab_cable", "--output-delay", repr(delay),
                  "-o", str(work / "graph.yaml"))
    agree = True
    for key, value, std in QUANTITIES:
        both = math.hypot(g[std], inproc[std])
        print(f"e2e.graph.{key}: {g[value]:.6g}")
        print(f"e2e.graph.{key}_minus_in_process_over_sigma: {(g[value] - inproc[value]) / both:+.2f}")
        agree &= abs(g[value] - inproc[value]) <= 3 * both
    print(f"e2e.graph.cost_over_expected: {g['cost'] / g['expected_cost']:.3f}")
    return [("goal.e2e_graph_agrees_with_in_process", agree)]


if __name__ == "__main__":
    sys.exit(main())
