"""Identification end to end in the simulator (issue 5, item 6): the workflow a user follows, through
the `boom-slope` command itself, on the lab_cable preset:

    boom-slope identify --design-excitation ms.yaml --preset lab_cable --scenario identification
    boom-slope simulate identification --preset lab_cable --record bag
    boom-slope identify bag --excitation ms.yaml --preset lab_cable --output-delay λ -o model.yaml

The bag holds what the machine's nodes publish: the actuator driver's potentiometer feedback
(actuator/state) and the roll estimator's estimate from the two ultrasonic sensors, with their noise,
dropouts and false echoes (roll/estimate); λ is the simulated sensor's delay from its ping to the
stamp its driver gives the range (its latency less the frame's transmission time), what a user takes
from the sensor's datasheet. The fitted resonance, damping ratio and anti-resonance must agree with
the simulator's own linearised model (`load_suspension('lab_cable').linearize()`) within

    K = 3 of the fit's own standard deviations (its covariance), plus the share of the nonlinear
    plant and of the actuator's motion,

that share measured, not assumed: the same bag's ground truth (sim/state: the exact actuator
position and boom roll, which no sensor, estimator or potentiometer touched) fitted the same way is
the best linear approximation of the nonlinear plant for this excitation, and its difference from
the linearisation is what the amplitude explains (a test below holds it small; the bench shows it
vanishing with the amplitude). The ML cost must lie within K of its standard deviations from its
expected value. Then the same bag identified without the corrections (the estimator's pairing of
left and right samples of different ages, the sensors' latency) must fail that: the agreement above
is the corrections' doing. The pieces get unit checks of their own against closed forms at the end.

CPU: one 602 s in-process run (about 12 s) and four fits; the fuller figure set is in
bench/bench_identification.py.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from boom_slope.cli import main
from boom_slope.identification import FrequencyResponse, Multisine, fit_rational, read_model_file
from boom_slope.identification.errors import IdentificationError
from boom_slope.identification.excitation import (
    Constraint,
    design_multisine,
    log_harmonics,
    prior_shape,
)
from boom_slope.identification.frf import excitation_lines
from boom_slope.identification.pipeline import estimate_frf
from boom_slope.identification.rational import leading_normalised_modal_values
from boom_slope.identification.signals import SampleComposition
from boom_slope.identification.synthetic import frequency_response, second_order, steady_state_output
from boom_slope.models import load_suspension
from boom_slope.params import ParameterError
from boom_slope.sim import compose
from boom_slope.sim.scenario import load_scenario, scenario_from_mapping

pytestmark = pytest.mark.slow  # whole graphs or long runs: deselected on CI's second Python

K = 3.0
PRESET = "lab_cable"


def sensor_stamp_delay() -> float:
    """The simulated sensor's ping -> stamp delay: its latency to the frame's end, less the frame's
    transmission at its driver's baud rate (the driver stamps the frame's first byte)."""
    from boom_slope.drivers.ultrasonic import UltrasonicConfig

    machine = compose.load_machine(PRESET)
    sensor = compose.make_sensors(machine, load_scenario("identification"))["left"]
    driver = UltrasonicConfig.from_params(compose.range_driver_values(machine, sensor, "left"))
    return sensor.latency - len(sensor.frame(1.0)) * driver.byte_time


@pytest.fixture(scope="module")
def experiment(tmp_path_factory):
    """Design, run, identify (estimate-based, ground truth, uncorrected): the command's own JSON."""
    capsys = _Capture()
    run = tmp_path_factory.mktemp("ident")
    ms_file, bag = run / "ms.yaml", run / "bag"
    design = capsys.run("identify", "--design-excitation", str(ms_file), "--preset", PRESET, "--scenario",
                        "identification", "--json")
    sim = capsys.run("simulate", "identification", "--preset", PRESET, "--record", str(bag), "--json")
    delay = sensor_stamp_delay()
    common = ("identify", str(bag), "--excitation", str(ms_file), "--json")
    measured = capsys.run(*common, "--preset", PRESET, "--output-delay", repr(delay), "-o", str(run / "model.yaml"))
    truth = capsys.run(*common, "--sim-truth", "-o", str(run / "truth.yaml"), "--no-plot")
    # uncorrected, in the model of old ((2, 2), no delay), and with the delay left to the fit
    raw = capsys.run(*common, "--preset", PRESET, "--no-pairing-correction", "--orders", "2", "2", "--delay", "0",
                     "-o", str(run / "raw.yaml"), "--no-plot")
    raw_delay = capsys.run(*common, "--preset", PRESET, "--no-pairing-correction", "--orders", "2", "2",
                           "-o", str(run / "raw_delay.yaml"), "--no-plot", "--no-frf-csv")
    return {"dir": run, "design": design, "sim": sim[0], "measured": measured, "truth": truth, "raw": raw,
            "raw_delay": raw_delay, "delay": delay, "excitation": Multisine.read(ms_file)}


class _Capture:
    """`main` with stdout captured, for a module-scoped fixture (capsys is function-scoped)."""

    def run(self, *argv):
        import contextlib
        import io

        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = main(list(argv))
        assert rc == 0, err.getvalue()[-3000:]
        return json.loads(out.getvalue())


@pytest.fixture(scope="module")
def linear():
    lin = load_suspension(PRESET).linearize()
    return {"fn": lin.natural_frequency / (2 * math.pi), "zeta": lin.damping_ratio,
            "anti": lin.anti_resonance / (2 * math.pi)}


QUANTITIES = (("fn", "natural_frequency_hz", "natural_frequency_std_hz"),
              ("zeta", "damping_ratio", "damping_ratio_std"),
              ("anti", "antiresonance_hz", "antiresonance_std_hz"))


def test_the_excitation_is_the_scenarios_and_keeps_the_boom_small(experiment):
    design, sim = experiment["design"], experiment["sim"]
    ms = experiment["excitation"]
    machine = compose.load_machine(PRESET)
    lo, hi = machine.plant.actuator_range
    # within a quarter of the distance to the nearer end stop and half the motor's no-load speed
    assert design["peak_deviation"] <= 0.25 * min(hi - machine.plant.rest_u, machine.plant.rest_u - lo)
    assert design["peak_speed"] <= 0.5 * machine.actuator.max_speed
    # the boom's roll: the preset's linear model predicts it within max_roll (with the design margin)
    max_roll = load_scenario("identification").excitation.max_roll
    assert design["predicted_peak_roll"] <= 0.95 * max_roll * 1.006
    # ... and the run stays near that: the actuator's own distortion (its servo's dead zone, the worm
    # stopping at each reversal) puts a little power on unexcited lines near the resonance
    assert sim["metrics"]["roll_to_ground_max"] <= 1.2 * max_roll
    assert ms.harmonics.size == design["lines"] == 100


def test_the_measured_model_recovers_the_simulators_linearisation(experiment, linear):
    m, t = experiment["measured"], experiment["truth"]
    for key, value, std in QUANTITIES:
        nonlinear = abs(t[value] - linear[key])
        allowed = K * m[std] + nonlinear
        assert abs(m[value] - linear[key]) <= allowed, (
            f"{value}: measured {m[value]:.6g} ± {m[std]:.2g}, linearised {linear[key]:.6g}, the nonlinear "
            f"share {nonlinear:.2g}: |Δ| {abs(m[value] - linear[key]):.3g} > {allowed:.3g}")


def test_the_cost_is_near_its_expected_value(experiment):
    m = experiment["measured"]
    assert abs(m["cost"] - m["expected_cost"]) <= K * m["cost_std"], (m["cost"], m["expected_cost"], m["cost_std"])


def test_the_nonlinear_share_is_small(experiment, linear):
    """At a quarter of the stroke (±0.21 rad of pulley) and 3° of boom roll the cable suspension is
    close to linear: its best linear approximation for this excitation (the ground truth's fit) lies
    within 0.1 % of the linearised resonance and anti-resonance (0.03 % and 0.01 % here, shrinking
    to 0.002 % at a quarter of the amplitude: bench) and within 1 % of its damping ratio."""
    t = experiment["truth"]
    assert abs(t["natural_frequency_hz"] / linear["fn"] - 1) < 1e-3
    assert abs(t["damping_ratio"] / linear["zeta"] - 1) < 1e-2
    assert abs(t["antiresonance_hz"] / linear["anti"] - 1) < 1e-3


def test_without_the_corrections_the_fit_fails_its_checks(experiment):
    """Taken at their stamps, the estimates lag the boom by half a ping period and the latency
    (about 40 ms): the zeros leave the imaginary axis and the cost test fails."""
    raw = experiment["raw"]
    assert raw["cost"] > raw["expected_cost"] + K * raw["cost_std"]
    assert abs(raw["antiresonance_damping"]) > K * raw["antiresonance_damping_std"]


def test_without_the_corrections_the_fit_finds_most_of_the_lag_as_a_delay(experiment):
    """Issue 18: the delay estimated in the ML fit takes up the uncorrected estimates' lag (half a
    ping period and the latency, tens of ms); the pairing's attenuation is not a delay and remains."""
    raw, fixed = experiment["raw_delay"], experiment["raw"]
    assert 0.01 < raw["delay_s"] < 0.1 and raw["delay_std_s"] > 0
    assert raw["cost"] < fixed["cost"]


def test_the_model_file_is_a_plant_for_the_controller_design(experiment, linear):
    from boom_slope.tuning.plant import plant_from_model_file

    path = experiment["dir"] / "model.yaml"
    model = read_model_file(path)
    assert model.preset == PRESET and model.fit["estimator"] == "periodic"
    assert "left and right samples at their ages" in model.source["pairing"]
    plant = plant_from_model_file(path)  # with the actuator of the preset the file names
    np.testing.assert_allclose(plant.theta_u.num, model.num, rtol=1e-12)
    np.testing.assert_allclose(plant.theta_u.den, model.den, rtol=1e-12)
    lo, hi = load_suspension(PRESET).actuator_range
    assert plant.actuator.position_min == pytest.approx(lo) and plant.actuator.position_max == pytest.approx(hi)
    assert (experiment["dir"] / "model_frf.png").stat().st_size > 10_000


# -- the pieces ----------------------------------------------------------------------------------

NUM = 0.36 * second_order(0.5, 0.1)
DEN = second_order(0.3, 0.05)


def test_a_pairing_of_samples_at_their_ages_is_undone():
    """Two sensors pinging at 10 Hz, 37 ms apart, with jitter and dropouts; after every sample the
    estimate is the weighted mean of both sides' latest samples, stamped with the newer (the roll
    estimator's pairs). With the composition the FRF is the plant's within its stated noise (the
    ages' jitter spreads a little of every line over the others, which the periods' scatter sees);
    without it a delay of about the mean age, far outside that noise, shows."""
    period = 40.0
    h = log_harmonics(2, 60, 25)
    rng = np.random.default_rng(3)
    ms = Multisine(period, h, np.full(h.size, 0.02), rng.uniform(0, 2 * np.pi, h.size))
    end = 5 * period
    pings = {side: np.arange(offset, end, 0.1) + rng.normal(0, 0.003, int(np.ceil((end - offset) / 0.1)))
             for side, offset in (("left", 0.0), ("right", 0.037))}
    events = sorted((t, side) for side, ts in pings.items() for t in ts if rng.random() > 0.02)  # dropouts
    latest, stamps, ages = {}, [], []
    for t, side in events:
        latest[side] = t
        if len(latest) == 2:
            stamps.append(t)
            ages.append((t - latest["left"], t - latest["right"]))
    t_y, ages = np.array(stamps), np.array(ages)
    weights = np.array([0.6, 0.4])
    noise = 2e-4 * rng.standard_normal(t_y.size)
    y = sum(w * steady_state_output(NUM, DEN, ms, t_y - ages[:, i]) for i, w in enumerate(weights)) + noise
    t_u = np.arange(0.0, end, 0.02)
    u = ms.position(t_u)
    frf, *_ = estimate_frf(t_u, u, t_y, y, period=period, harmonics=h, skip_periods=0,
                           output_composition=SampleComposition(ages, weights))
    g = frequency_response(NUM, DEN, frf.frequency_hz)
    z = np.abs(frf.response - g) / frf.std
    assert np.mean(z ** 2) < 2.5 and z.max() < 4.5
    plain, *_ = estimate_frf(t_u, u, t_y, y, period=period, harmonics=h, skip_periods=0)
    assert np.mean((np.abs(plain.response - g) / plain.std) ** 2) > 50
    lag = -np.angle(plain.response / g) / (2 * np.pi * plain.frequency_hz)
    assert np.median(lag) == pytest.approx(np.mean(ages @ weights), rel=0.15)


def test_a_known_delay_is_a_one_lag_composition():
    period = 40.0
    h = log_harmonics(2, 60, 20)
    ms = Multisine(period, h, np.full(h.size, 0.02), np.linspace(0, 6, h.size))
    t = np.arange(0.0, 4 * period, 0.05)
    y = steady_state_output(NUM, DEN, ms, t - 0.03)
    frf, *_ = estimate_frf(t, ms.position(t), t, y, period=period, harmonics=h, skip_periods=0, output_delay=0.03)
    np.testing.assert_allclose(frf.response, frequency_response(NUM, DEN, frf.frequency_hz), rtol=1e-9)


def test_the_output_limit_binds_and_holds_with_the_prior_shape():
    response = lambda f: frequency_response(NUM, DEN, f)  # noqa: E731
    ms = design_multisine(0.02, 2.0, 50.0, lines=40, peak_position=0.3, peak_speed=2.0, peak_output=0.05,
                          output_response=response, shape="prior", seed=1, trials=1, iterations=10)
    g = response(ms.frequencies_hz)
    # the boom's roll through the prior, on an independent fine grid
    t = np.linspace(0, 50.0, 200_001)
    y = steady_state_output(NUM, DEN, ms, t)
    used = [np.max(np.abs(ms.position(t) - ms.offset)) / 0.3, np.max(np.abs(ms.velocity(t))) / 2.0,
            np.max(np.abs(y)) / 0.05]
    assert max(used) <= 0.95 * 1.001 and max(used) >= 0.95 * 0.999
    assert used[2] == max(used)  # the output binds here
    assert Constraint("output", np.abs(g), np.angle(g), 0.05).peak(ms.harmonics, ms.amplitudes, ms.phases, 2 ** 14) \
        == pytest.approx(np.max(np.abs(y)), rel=5e-3)
    shape = ms.amplitudes / ms.amplitudes.max()
    # held down by the prior's peak within ±15 % around each line, never raised
    expected = prior_shape(ms.frequencies_hz, response)
    np.testing.assert_allclose(shape, expected / expected.max(), rtol=1e-9)
    near = np.abs(ms.frequencies_hz - 0.3) < 0.03
    assert shape[near].max() < 0.2 and shape[~near].max() == pytest.approx(1.0)


def test_prior_shape_is_the_inverse_amplification_and_never_above_one():
    response = lambda f: frequency_response(NUM, DEN, f)  # noqa: E731
    f = np.array([0.02, 0.1, 0.3, 0.5, 1.0])
    shape = prior_shape(f, response, tolerance=0.15)
    ref = abs(response(f[:1])[0])
    for fi, value in zip(f, shape):  # the peak of |G| within ±15 % over the lowest line's |G|, inverted
        peak = max(abs(response(np.array([x]))[0]) for x in np.linspace(fi / 1.15, fi * 1.15, 2001))
        assert value == pytest.approx(min(1.0, ref / peak), rel=2e-3)
    assert np.all(shape <= 1.0) and shape[3] == shape[4] == 1.0  # past the resonance: full amplitude
    assert shape[2] < 0.2


def test_distortion_lines_are_told_from_the_excitation():
    rng = np.random.default_rng(0)
    excited = 10 ** (rng.uniform(-0.6, 0.0, 100))  # within 6 dB
    distortion = 10 ** (rng.uniform(-4.0, -2.8, 60))  # 28-40 dB down
    power = np.concatenate([excited, distortion])
    keep = excitation_lines(power)
    assert keep[:100].all() and not keep[100:].any()
    assert excitation_lines(excited).all()  # an excitation alone is kept whole
    shaped = np.concatenate([excited, 0.01 * excited[:5]])  # 20 dB down, but not far below their median
    assert excitation_lines(shaped).sum() >= 100


def test_anti_resonance_std_matches_finite_differences():
    num = np.array([-1.4, 0.02, -27.0])
    cov = np.array([[4e-4, 1e-5, 2e-4], [1e-5, 9e-4, 0.0], [2e-4, 0.0, 1e-2]])
    modal = leading_normalised_modal_values(num, cov)

    def pair(a):
        roots = np.roots(a)
        p = next(r for r in roots if r.imag > 0)
        return abs(p) / (2 * np.pi), -p.real / abs(p)

    assert modal.frequency_hz == pytest.approx(pair(num)[0], rel=1e-12)
    grads = []
    for i in range(3):
        step = 1e-6 * abs(num[i])
        up, dn = num.copy(), num.copy()
        up[i] += step
        dn[i] -= step
        grads.append((np.array(pair(up)) - np.array(pair(dn))) / (2 * step))
    grads = np.array(grads)
    assert modal.frequency_std_hz == pytest.approx(math.sqrt(grads[:, 0] @ cov @ grads[:, 0]), rel=1e-5)
    assert modal.damping_std == pytest.approx(math.sqrt(grads[:, 1] @ cov @ grads[:, 1]), rel=1e-5)


def test_the_fit_reports_the_anti_resonance_with_its_std():
    f = np.geomspace(0.05, 3.0, 80)
    g = frequency_response(NUM, DEN, f)
    rng = np.random.default_rng(1)
    std = 0.01 * np.abs(g)
    frf = FrequencyResponse.from_response(f, g + std * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size))
                                          / np.sqrt(2), std=std)
    fit = fit_rational(frf)
    anti = fit.antiresonance
    assert abs(anti.frequency_hz - 0.5) < 4 * anti.frequency_std_hz
    assert abs(anti.damping_ratio - 0.1) < 4 * anti.damping_std


def test_a_periodic_quantized_input_needs_its_resolution_in_the_noise():
    """The same quantization every period: the scatter over periods cannot see it; with the
    converter's step in the input's noise the cost test holds, without it the fit claims too much."""
    period = 50.0
    h = log_harmonics(1, 100, 40)
    rng = np.random.default_rng(5)
    ms = Multisine(period, h, np.full(h.size, 0.003), rng.uniform(0, 2 * np.pi, h.size))
    t = np.arange(0.0, 6 * period, 0.04)
    step = 0.005
    u = step * np.round(ms.position(t) / step)
    y = steady_state_output(NUM, DEN, ms, t)
    y = y + 1e-5 * rng.standard_normal(t.size)
    fits = {}
    for name, resolution in (("with", step), ("without", 0.0)):
        frf, *_ = estimate_frf(t, u, t, y, period=period, harmonics=h, input_resolution=resolution)
        fits[name] = fit_rational(frf)
    with_, without = fits["with"], fits["without"]
    assert without.cost > without.expected_cost + 5 * without.cost_std
    assert with_.cost < with_.expected_cost + 3 * with_.cost_std
    res = with_.resonance
    assert abs(res.frequency_hz - 0.3) < 4 * res.frequency_std_hz


def test_the_scenario_checks_its_excitation():
    raw = dict(load_scenario("identification").raw)
    with pytest.raises(ParameterError, match=r"excitation.frequency_max"):
        scenario_from_mapping({**raw, "excitation": {**raw["excitation"], "frequency_max": 0.01}}, "bad")
    with pytest.raises(ParameterError, match=r"excitation.lines"):
        scenario_from_mapping({**raw, "excitation": {**raw["excitation"], "lines": 0}}, "bad")
    with pytest.raises(ParameterError, match=r"unknown key"):
        scenario_from_mapping({**raw, "excitation": {**raw["excitation"], "amplitude": 1.0}}, "bad")
    no_section = {k: v for k, v in raw.items() if k != "excitation"}
    with pytest.raises(ParameterError, match=r"'excitation' variant needs an 'excitation:' section"):
        scenario_from_mapping(no_section, "bad")
    with pytest.raises(ParameterError, match=r"runs the 'excitation' variant alone"):
        scenario_from_mapping({**raw, "variants": ["excitation", "passive"]}, "bad")
    sc = scenario_from_mapping(raw, "identification")
    assert sc.duration == pytest.approx((1 + 5) * 100.0 + 2.0)


def test_the_graphs_simulator_plays_the_same_excitation():
    """The suspension_sim node's machine drives its Jrk with the targets the in-process loop's
    motor controller gets: the potentiometer's counts at the excitation's position."""
    from boom_slope.sim.machine import MachineSimulator

    sc = load_scenario("identification").with_(duration=3.0)
    sim = MachineSimulator(sc, preset=PRESET)
    ms = sim.excitation.multisine
    pot = sim.machine.potentiometer
    positions = []
    for _ in range(200):
        sim.step()
        positions.append(pot.position(sim.jrk.target))
    t = np.arange(200) * sim.h
    assert np.max(np.abs(np.array(positions) - ms.position(t))) <= pot.resolution / 4 * 1.01 + 1e-12
    assert sim.jrk.receive(bytes([0xC0 | 5, 0]), sim.t) == b""  # a driver's target ...
    sim.step()
    assert sim.jrk.target == sim.excitation.target(sim.physics.k - 1)  # ... gives way to the excitation's


def test_a_bad_excitation_request_is_a_clear_error(tmp_path, capsys):
    rc = main(["identify", "--design-excitation", str(tmp_path / "ms.yaml"), "--preset", PRESET, "--scenario",
               "identification", "--period", "50"])
    assert rc == 2 and "--scenario takes the excitation from the scenario" in capsys.readouterr().err
    rc = main(["identify", "--design-excitation", str(tmp_path / "ms.yaml"), "--preset", PRESET, "--scenario",
               "slanted_step"])
    assert rc == 2 and "has no 'excitation:' section" in capsys.readouterr().err
    assert not (tmp_path / "ms.yaml").exists()
    with pytest.raises(IdentificationError, match="composition"):
        SampleComposition(np.zeros((3, 2)), [0.5])


def test_the_excitation_figure_and_waveform_for_a_signal_source(experiment, tmp_path):
    ms_file, png, csv = tmp_path / "ms.yaml", tmp_path / "ms.png", tmp_path / "ms.csv"
    rc = main(["identify", "--design-excitation", str(ms_file), "--preset", PRESET, "--scenario", "identification",
               "--plot", str(png), "--waveform", str(csv), "--waveform-rate", "50"])
    assert rc == 0
    ms = Multisine.read(ms_file)
    np.testing.assert_array_equal(ms.phases, experiment["excitation"].phases)  # the scenario's, again
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert data.shape == (50 * 100, 2)
    np.testing.assert_allclose(data[:, 1], ms.position(data[:, 0]), atol=1e-8)
    assert png.stat().st_size > 20_000
