"""The resonance's rate damping (boom_slope.control.damping, damping_design) and the design plant of
a fused estimate (boom_slope.tuning.plant.control_plant), against closed forms and independent
computations (python-control's feedback and margins, scipy's filter, a Monte Carlo of the filter)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from boom_slope.control.damping import DampingDesign, RateDamping, damping_gain
from boom_slope.control.damping_design import damped_plant, inner_margins
from boom_slope.control.plant import ActuatorLimits, Plant, Rational

W_N, ZETA, K = 1.4, 0.05, -0.2  # a lab-like resonance; a negative static gain, as lab_cable's


def second_order(servo_bandwidth: float = 60.0, delay: float = 0.0) -> Plant:
    act = ActuatorLimits(position_min=-0.5, position_max=0.5, max_velocity=3.0, servo_bandwidth=servo_bandwidth,
                         servo_damping=0.9)
    return Plant("second_order", Rational((K * W_N ** 2,), (1.0, 2 * ZETA * W_N, W_N ** 2)), act,
                 theta_phi=Rational((2 * ZETA * W_N, W_N ** 2), (1.0, 2 * ZETA * W_N, W_N ** 2)),
                 loop_rate=50.0, delay=delay)


def test_the_gain_gives_the_target_damping_in_closed_form_and_python_control_agrees():
    """With a fast servo and a slow washout, the damped resonance has the target damping (the
    second-order closed form ζ + k ω_n g / 2), and python-control's own feedback interconnection of
    the same loop has the same poles as `damped_plant`."""
    import control as ct

    plant = second_order()
    target = 0.4
    g = damping_gain(K, W_N, ZETA, target)
    assert g == pytest.approx(2 * (target - ZETA) / (K * W_N))
    design = DampingDesign(g, 0.01 * W_N, 50.0, lowpass=100.0 * W_N)  # the closed form's W = 1 at the resonance
    damped = damped_plant(plant, design)
    assert damped.resonance()[1] == pytest.approx(target, abs=0.01)
    assert damped.theta_u.dc_gain() == pytest.approx(K)  # the washout leaves the static gain alone
    s = ct.tf("s")
    ws, zs = plant.actuator.servo_bandwidth, plant.actuator.servo_damping
    forward = ct.tf([K * W_N ** 2], [1, 2 * ZETA * W_N, W_N ** 2]) * ct.tf([ws ** 2], [1, 2 * zs * ws, ws ** 2])
    loop = ct.feedback(forward, g * s * s / (s + design.washout) * design.lowpass / (s + design.lowpass))
    ours = np.sort_complex(damped.theta_u.poles())  # theta_u' S: its own servo poles cancel
    theirs = np.sort_complex(ct.poles(loop))
    theirs = theirs[np.abs(theirs) > 1e-9]
    ours = ours[np.abs(ours) > 1e-9]
    np.testing.assert_allclose(np.sort_complex(ours), np.sort_complex(theirs), rtol=1e-6, atol=1e-6)


def test_the_frame_path_follows_the_frame_at_low_frequency_and_is_damped_at_the_resonance():
    """Skyhook: the washout passes the frame's slow roll (a slope change) and damps its transmission at
    the resonance."""
    plant = second_order()
    design = DampingDesign(damping_gain(K, W_N, ZETA, 0.4), 0.1 * W_N, 50.0)
    damped = damped_plant(plant, design)
    assert damped.theta_phi.dc_gain() == pytest.approx(1.0)
    before = abs(plant.theta_phi(1j * W_N))
    after = abs(damped.theta_phi(1j * W_N))
    assert after < 0.3 * before  # the transmissibility peak (≈ 1/(2ζ)) is cut with the damping


def test_the_damping_loops_margins_match_python_controls():
    """`inner_margins` against python-control's stability margins of the same loop g W s G S (no delay:
    python-control has none; the delay's own phase is then checked by the phase margin's drop)."""
    import control as ct

    plant = second_order(servo_bandwidth=8.0)
    g = damping_gain(K, W_N, ZETA, 0.4) * 6.0  # a gain high enough for a finite gain margin
    design = DampingDesign(g, 0.1 * W_N, 50.0, lowpass=4.0 * W_N)
    ours = inner_margins(plant, design)
    s = ct.tf("s")
    ws, zs = plant.actuator.servo_bandwidth, plant.actuator.servo_damping
    L = (g * s * s / (s + design.washout) * design.lowpass / (s + design.lowpass)
         * ct.tf([K * W_N ** 2], [1, 2 * ZETA * W_N, W_N ** 2])
         * ct.tf([ws ** 2], [1, 2 * zs * ws, ws ** 2]))
    gm, pm, _, _ = ct.margin(L)
    assert ours.gain_margin_db == pytest.approx(20 * math.log10(gm), abs=0.2)
    assert ours.phase_margin_deg == pytest.approx(pm, abs=0.5)
    delayed = inner_margins(second_order(servo_bandwidth=8.0, delay=0.05), design)
    # the delay takes ω_c τ of phase at the crossover
    _, _, _, wc = ct.margin(L)
    assert delayed.phase_margin_deg == pytest.approx(pm - math.degrees(wc * 0.05), abs=1.0)


def test_the_runtime_increments_sum_to_the_band_passed_rate_and_a_bias_leaves_no_drift():
    """RateDamping's increments against scipy's lfilter of the same backward-Euler low-pass and washout:
    their sum is -g times the band-passed rate; a constant rate (a gyro bias) gives no target change;
    the gyro's white noise reaches the target's speed cut by the low-pass."""
    from scipy.signal import lfilter

    g, ww, wl, rate = -1.3, 0.14, 5.6, 50.0
    d = RateDamping(DampingDesign(g, ww, rate, wl))
    t = np.arange(0, 60, 1 / rate)
    boom = 0.02 * np.sin(1.4 * t) + 2e-3  # a swing and a bias
    increments = np.array([d.increment(b) for b in boom])
    a = 1.0 / (1.0 + ww / rate)
    b = (wl / rate) / (1.0 + wl / rate)
    low = lfilter([b], [1.0, -(1.0 - b)], boom - boom[0])  # the low-pass starts settled on the first rate
    high_passed = lfilter([a, -a], [1.0, -a], low)
    np.testing.assert_allclose(np.cumsum(increments), -g * high_passed, atol=1e-12)
    noise = np.random.default_rng(1).normal(0.0, 8.7e-4, 20_000)  # the presets' gyro: 8.7e-5 x sqrt(100 Hz)
    raw = RateDamping(DampingDesign(g, ww, rate, 1e4))
    filtered = RateDamping(DampingDesign(g, ww, rate, wl))
    speed_raw = np.std([raw.increment(x) for x in noise]) * rate
    speed = np.std([filtered.increment(x) for x in noise]) * rate
    assert speed_raw == pytest.approx(abs(g) * 8.7e-4 * math.sqrt(2) * rate, rel=0.05)  # each sample a step
    assert speed < 0.1 * speed_raw
    d2 = RateDamping(DampingDesign(g, ww, rate))
    bias = [d2.increment(5e-3) for _ in range(3000)]
    assert abs(sum(bias)) < 1e-12  # a constant rate from the start: nothing
    d3 = RateDamping(DampingDesign(g, ww, rate))
    d3.increment(0.0)
    step = [d3.increment(5e-3) for _ in range(int(60 * rate))]
    assert abs(sum(step)) < 1e-3 * abs(g) * 5e-3  # a bias appearing later: washed out again


def test_without_a_boom_rate_the_damping_is_off_and_restarts_without_a_bump():
    d = RateDamping(DampingDesign(-1.0, 0.1, 50.0))
    assert d.increment(0.01) == 0.0 and d.live
    assert d.increment(0.02) != 0.0
    assert d.increment(math.nan) == 0.0 and not d.live
    assert d.increment(0.5) == 0.0  # bumpless: the first rate after the gap starts the washout at 0
    assert RateDamping(None).increment(1.0) == 0.0
    assert RateDamping(DampingDesign(0.0, 0.1, 50.0)).design is None
    with pytest.raises(ValueError, match="washout"):
        DampingDesign(1.0, 0.0, 50.0)


def test_the_controller_adds_the_damping_and_the_parameters_carry_it():
    from boom_slope.control.params import complete_values, damping_from_values, settings_from_values
    from boom_slope.control.runtime import MODE_AUTO, IncrementFilter, RollEstimate, SlopeController

    filt = IncrementFilter("i", 50.0, ((0.0, 0.0, 0.0, 1.0, 0.0, 0.0),))  # no feedback: the damping alone
    values = complete_values({"loop_rate": 50.0, "design.damping_gain": -1.0, "design.damping_washout": 0.1,
                              "design.damping_lowpass": 20.0,
                              "limits.position_min": -1.0, "limits.position_max": 1.0, "limits.max_velocity": 1.0})
    damping = damping_from_values(values)
    assert damping == DampingDesign(-1.0, 0.1, 50.0, 20.0)
    assert damping_from_values(complete_values({})) is None
    c = SlopeController(filt, settings_from_values(values), mode=MODE_AUTO, damping=damping)
    targets = [0.0]
    for k in range(12):  # the actuator where it was told (no lead clip)
        estimate = RollEstimate(stamp=k / 50.0, roll_to_ground=0.0, boom_roll_rate=0.005 * min(k, 10))
        targets.append(c.step(k / 50.0, estimate, targets[-1]).position)
    # the rate rose by 5 mrad/s a period (within the speed limit): the target is -g times the
    # washed-out rate, the washout's backward-Euler recursion written out here
    a, b = 1.0 / (1.0 + 0.1 / 50.0), (20.0 / 50.0) / (1.0 + 20.0 / 50.0)
    x = y = 0.0
    for k in range(1, 12):
        x_new = x + b * (0.005 * min(k, 10) - x)
        y, x = a * (y + x_new - x), x_new
    assert targets[-1] == pytest.approx(1.0 * y, rel=1e-9)
    assert c.damping == damping


def test_the_design_plant_of_a_fused_estimate_has_the_gyros_delay_and_the_filters_noise():
    """lab_cable fits a boom IMU: the design plant's delay is fusion_model's gyro path plus the command's
    transport; its noise is the scatter a Monte Carlo of the preset's RollFusion (its own settings,
    the sensors' pair noise, the IMU's gyro noise) shows just after each range pair; without the boom
    IMU the design plant keeps the ranges' delay and noise."""
    from boom_slope.estimation.fusion import RollFusion, fusion_model
    from boom_slope.sim.compose import estimator_values, imu_spec, load_machine
    from boom_slope.sim.imu import ImuSpec
    from boom_slope.sim.loop import LoopTiming
    from boom_slope.sim.ultrasonic import UltrasonicSensor
    from boom_slope.tuning.plant import design_plant, loop_delay, roll_noise

    machine = load_machine("lab_cable")
    spec = imu_spec(machine)
    assert spec.boom
    sensor = UltrasonicSensor.from_mapping(dict(machine.sensor), "sensor")
    timing = LoopTiming()
    v = estimator_values(machine)
    baseline = abs(v["sensors.left_y"] - v["sensors.right_y"])
    model = fusion_model(v["slope_rate_noise"], v["gyro_noise"], math.sqrt(2) * v["range_noise"] / baseline,
                         sensor.rate, sensor.latency + timing.range_delay, spec.rate, spec.latency)
    plant = design_plant(machine)
    assert plant.delay == pytest.approx(spec.latency + 0.5 / spec.rate + timing.command_delay)
    assert plant.delay == pytest.approx(model.loop_delay + timing.command_delay)

    rng = np.random.default_rng(3)
    pair_sigma = roll_noise(machine, sensor)
    f = RollFusion(v["slope_rate_noise"], v["gyro_noise"], bias_walk=1e-7, initial_bias_sigma=1e-6,
                   stuck_count=10 ** 9, drift_limit=1e9)
    assumed = math.sqrt(2) * v["range_noise"] / baseline
    f.start(0.0, 0.0, assumed)
    out = []
    per_pair = round(spec.rate / sensor.rate)
    for k in range(1, 40_001):
        t = k / spec.rate
        f.predict(rng.normal(0.0, spec.gyro_noise_density * math.sqrt(spec.rate)), t)
        if k % per_pair == 0:
            f.update(rng.normal(0.0, pair_sigma), t, assumed)
            out.append(f.roll)
    assert plant.noise_std == pytest.approx(float(np.std(out[200:])), rel=0.1)

    ranges = design_plant(machine, imus=ImuSpec())
    assert ranges.delay == pytest.approx(loop_delay(machine, {"left": sensor, "right": sensor}, timing))
    assert ranges.noise_std == pytest.approx(pair_sigma)
    assert plant.delay < 0.25 * ranges.delay


def test_an_undamped_resonance_is_damped_with_margins_to_spare():
    """paper_pendulum's ζ = 0: the phase's 180° turn at the resonance is a jump on the frequency grid
    (evaluated 0.01 ω_n right of the axis it is smooth); the damped loop reaches the closed form's
    damping, and its margins are positive and large, as the 1 %-damped loop's are."""
    act = ActuatorLimits(position_min=-0.1, position_max=0.1, max_velocity=0.05, servo_bandwidth=15.0,
                         servo_damping=0.63)
    undamped = Plant("undamped", Rational((K * W_N ** 2,), (1.0, 0.0, W_N ** 2)), act, loop_rate=50.0, delay=0.015)
    barely = Plant("barely", Rational((K * W_N ** 2,), (1.0, 0.02 * W_N, W_N ** 2)), act, loop_rate=50.0, delay=0.015)
    design = DampingDesign(damping_gain(K, W_N, 0.0, 0.4), 0.1 * W_N, 50.0, 4.0 * W_N)
    ours, ref = inner_margins(undamped, design), inner_margins(barely, design)
    assert ours.phase_margin_deg > 30.0 and ours.gain_margin_db > 6.0
    assert ours.phase_margin_deg == pytest.approx(ref.phase_margin_deg, abs=3.0)
    assert ours.gain_margin_db == pytest.approx(ref.gain_margin_db, abs=1.0)
    assert damped_plant(undamped, design).resonance()[1] == pytest.approx(0.4, abs=0.08)


# ---------------------------------------------------------------------------------------------
# The slope loop designed on the damped plant, and its feedback-only fallback without a boom rate

def _sampled_loop_radius(filt, plant) -> float:
    """The largest closed-loop pole radius of this increment filter's loop on this plant (python-control
    free: the project's own sampled loop, checked elsewhere against python-control)."""
    from boom_slope.control.lti import closed_loop, sample_plant, ss_from_sos, with_accumulator

    controller = with_accumulator(ss_from_sos(np.asarray(filt.sos, float), plant.period))
    poles = closed_loop(controller, sample_plant(plant)).poles()
    return float(np.max(np.abs(poles)))


@pytest.fixture(scope="module")
def damped_design():
    """lab_cable's reference plant (ζ 0.05) with the fused estimate's delay, designed with the rate
    damping (linear plant: the simulator is not needed to check the loops)."""
    from boom_slope.control.design import design_all
    from boom_slope.control.reference import lab_cable_plant
    from boom_slope.control.requirements import DesignOptions

    plant = lab_cable_plant().with_loop(delay=0.025)
    # the LQG alone (the search is the cost): designed again on the damped plant it settles faster
    return plant, design_all(plant, DesignOptions(rate_damping=True, damped_redesign=True), kinds=("lqg",), measure_passive=False)


@pytest.mark.slow  # the fixture's design_all takes minutes on a loaded machine
@pytest.mark.timeout(1800)
def test_the_design_on_the_damped_plant_carries_its_fallback_and_both_loops_are_stable(damped_design):
    """The default design is made on the plant with its damping closed inside (its plant says so),
    carries the feedback-only design as its fallback; the design's loop is stable on the damped plant
    and the fallback's on the plant alone, and the design's plant-set figures are the damped variants'
    (the physical plant varied, then damped), as check_damping finds them independently."""
    from boom_slope.control.damping_design import check_damping, damped_plant
    from boom_slope.control.params import complete_values, design_parameters, validate_values

    plant, ds = damped_design
    design = ds.design()
    assert design.damping is not None, ds.damping_note
    assert design.fallback is not None, ds.damping_note
    assert design.plant.damping_loop == (plant, design.damping)
    assert design.fallback.plant is plant and design.fallback.damping is None
    assert _sampled_loop_radius(design.increment_filter(), damped_plant(plant, design.damping)) < 1.0
    assert _sampled_loop_radius(design.fallback.increment_filter(), plant) < 1.0
    why, worst = check_damping(design.controller(), plant, design.damping, ds.options.robust_gain_margin_db,
                               ds.options.robust_phase_margin_deg, lambda q: ds.options.damping_floor(q))
    assert why is None
    rob = ds.results[design.kind].robustness
    assert rob.worst["gain_margin_db"] == pytest.approx(worst["gain_margin_db"], abs=0.3)
    # the parameter file: the physical plant, the damping, both filters; the node's check accepts it
    values = complete_values(design_parameters(design))
    assert values["plant.theta_u_den"] == [float(c) for c in plant.theta_u.den]
    assert values["design.fallback_sos"] == design.fallback.increment_filter().flat()
    assert validate_values(values) is None
    # without the damping parameters the fallback has nothing to stand in for: refused with the reason
    assert "design.fallback_sos" in validate_values({**values, "design.damping_gain": 0.0})


def _linear_machine(plant):
    """The plant's sampled loop as a machine stepped one period at a time: actuator target in, roll
    to ground out (a flat field: roll to ground is the boom's roll), the boom's rate beside it."""
    from boom_slope.control.lti import OUT_THETA, sample_plant

    sampled = sample_plant(plant).loop
    x = np.zeros(sampled.A.shape[0])

    def step(target):
        nonlocal x
        y = sampled.C @ x + sampled.D[:, 0] * target
        x = sampled.A @ x + sampled.B[:, 0] * target
        return float(y[OUT_THETA])

    return step


@pytest.mark.slow  # the fixture's design_all takes minutes on a loaded machine
@pytest.mark.timeout(1800)
def test_losing_the_boom_rate_switches_to_the_fallback_without_a_bump_and_back(damped_design):
    """A run on the linear plant from a 2° roll to ground: the boom rate is there, then lost (NaN) for
    a while, then back. The controller stays in AUTO throughout; the status names the fallback while
    the rate is lost; at each switch the target moves no more than it did in the steps before it (no
    jump), and the error still goes to zero on the fallback."""
    from boom_slope.control.params import settings_for
    from boom_slope.control.runtime import MODE_AUTO, RollEstimate, SlopeController

    plant, ds = damped_design
    design = ds.design()
    filt, fallback = design.increment_filter(), design.fallback.increment_filter()
    c = SlopeController(filt, settings_for(plant, setpoint_rate=1.0), mode=MODE_AUTO, fallback=fallback,
                        damping=design.damping)
    assert c.fallback == fallback
    machine = _linear_machine(plant)
    T = plant.period
    offset = math.radians(2.0)
    roll, last_roll, target = offset, offset, 0.0
    targets, designs, modes = [], [], []
    lost = range(int(20 / T), int(60 / T))
    for k in range(int(90 / T)):
        rate = math.nan if k in lost else (roll - last_roll) / T
        command = c.step(k * T, RollEstimate(stamp=k * T, roll_to_ground=roll, boom_roll_rate=rate), target)
        target = command.position
        targets.append(target)
        designs.append(c.status.design)
        modes.append(c.status.mode)
        last_roll, roll = roll, offset + machine(target - plant.rest_position)
    assert all(m == MODE_AUTO for m in modes)
    assert designs[lost.start - 1] == filt.name and designs[lost.start] == fallback.name
    assert designs[lost.stop - 1] == fallback.name and designs[lost.stop] == filt.name
    moves = np.abs(np.diff(targets))
    for k in (lost.start, lost.stop):
        before = float(np.max(moves[k - 25:k - 1]))
        assert moves[k - 1] <= 2.0 * before + 1e-9, (k, moves[k - 1], before)
    assert abs(roll) < 0.05 * offset  # settled again after the rate came back
    assert designs.count(fallback.name) == len(lost)
