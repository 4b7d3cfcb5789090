"""`boom-slope analyze`'s metrics on real rosbag2 files (MCAP and sqlite3) holding every topic of the
graph, written from closed-form signals (`boom_slope.analysis.synthetic`): each metric against the
value the signals give on paper."""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy import integrate

from boom_slope.analysis.evaluate import Options, evaluate
from boom_slope.analysis.report import analyze
from boom_slope.analysis.rundata import load_run
from boom_slope.analysis.synthetic import ALL_TOPICS, SyntheticRun, write_run
from boom_slope.topics import SIM_STATE, range_topic

A = math.radians(8.0)  # roll-to-ground amplitude of the steady runs
W, Y, H_TIP, H_SENSOR = 2.0, 1.8, 0.95, 0.90  # lab_cable: tips and sensors at ±W, ±Y; rest heights
BAND = math.radians(0.5)


def share_within(limit: float, arm: float, amplitude: float = A) -> float:
    """Share of time with |arm · tan(amplitude · sin θ)| <= limit, θ uniform (the arcsine law)."""
    x = math.atan(limit / arm) / amplitude
    return 1.0 if x >= 1 else 2 / math.pi * math.asin(x)


def tip_rmsd(arm: float, amplitude: float = A) -> float:
    mean, _ = integrate.quad(lambda th: math.tan(amplitude * math.sin(th)) ** 2, 0, 2 * math.pi)
    return arm * math.sqrt(mean / (2 * math.pi))


def hockley(arm: float, target: float, amplitude: float = A) -> float:
    edges = (0.0, 0.1, 0.2, 0.3, 0.4, math.inf)
    weights = (1.0, 0.75, 0.5, 0.25, 0.0)
    f = [0.0 if e == 0 else (1.0 if math.isinf(e) else share_within(e * target, arm, amplitude)) for e in edges]
    return 100 * sum(w * (f[k + 1] - f[k]) for k, w in enumerate(weights))


@pytest.fixture(scope="module", params=["mcap", "sqlite3"])
def steady_bag(request, tmp_path_factory):
    """Level field, the boom rolling 8° at 0.5 Hz against the ground, sampled finely (200 Hz truth,
    100 Hz per sensor) so that time shares are resolved to 1/400 of a period."""
    spec = SyntheticRun(duration=42.0, slope_changes=(), roll_amplitude=A, roll_frequency=0.5, state_rate=200.0,
                        range_rate=100.0)
    return write_run(tmp_path_factory.mktemp("steady") / "bag", spec, storage=request.param), spec


@pytest.fixture(scope="module")
def machine_bag(tmp_path_factory):
    """The steady run as the machine would record it: no ground truth, no simulator."""
    spec = SyntheticRun(duration=42.0, slope_changes=(), roll_amplitude=A, roll_frequency=0.5, range_rate=100.0,
                        topics=tuple(t for t in ALL_TOPICS if t != SIM_STATE))
    return write_run(tmp_path_factory.mktemp("machine") / "bag", spec), spec


@pytest.fixture(scope="module", params=["mcap", "sqlite3"])
def default_bag(request, tmp_path_factory):
    spec = SyntheticRun()
    path = write_run(tmp_path_factory.mktemp("default") / "bag", spec, storage=request.param)
    return path, spec, analyze(path)


def test_roll_and_tip_heights_of_a_steady_roll(steady_bag):
    path, _ = steady_bag
    m = analyze(path).metrics
    assert m["source"] == "simulation" and m["preset"] == "lab_cable"  # named by the simulator in the bag
    roll = m["roll_to_ground"]
    assert roll["rms"] == pytest.approx(A / math.sqrt(2), rel=2e-3)
    assert roll["max"] == pytest.approx(A, rel=1e-9)
    assert m["roll_to_field"]["rms"] == pytest.approx(0.0, abs=1e-12)
    tip = m["tip_height"]
    assert tip["target"] == pytest.approx(H_TIP, abs=1e-9) and tip["at"] == "tip"
    assert tip["f10"] == pytest.approx(share_within(0.10, W), abs=0.006)
    assert tip["f25"] == pytest.approx(share_within(0.25, W), abs=0.006)
    assert 0.05 < tip["f10"] < tip["f25"] < 0.95  # both shares are informative here
    assert tip["rmsd"] == pytest.approx(tip_rmsd(W), rel=2e-3)
    assert tip["hockley"] == pytest.approx(hockley(W, H_TIP), abs=0.6)
    assert tip["mean_error"] == pytest.approx(0.0, abs=1e-3)
    assert m["window"]["start"] == pytest.approx(2.0)
    assert m["estimator"]["error_rms"] == pytest.approx(0.0, abs=1e-7)


def test_a_machine_bag_is_judged_on_its_own_measurements(machine_bag):
    path, _ = machine_bag
    a = analyze(path, preset="lab_cable")
    m = a.metrics
    assert m["source"] == "machine" and not m["bag"]["ground_truth"]
    assert m["roll_to_ground"]["rms"] == pytest.approx(A / math.sqrt(2), rel=2e-3)
    assert "roll estimate" in m["roll_to_ground"]["source"]
    # tips extrapolated from the two sensor heights with the preset's geometry: the truth again
    tip = m["tip_height"]
    assert "extrapolated" in tip["source"] and tip["target"] == pytest.approx(H_TIP, abs=1e-9)
    assert tip["f10"] == pytest.approx(share_within(0.10, W), abs=0.006)
    assert tip["f25"] == pytest.approx(share_within(0.25, W), abs=0.006)
    assert tip["rmsd"] == pytest.approx(tip_rmsd(W), rel=2e-3)
    for key in ("transmissibility", "roll_to_field", "actuator.power_mean", "estimator.error_rms", "settling"):
        assert key in a.not_computed, key
    assert "transmissibility" not in m and "roll_to_field" not in m
    assert m["actuator"]["source"].startswith("/boom/actuator/state")
    assert m["bag"]["missing_topics"] == []  # sim/state is not expected of a machine


RANGES = (range_topic("left"), range_topic("right"))


@pytest.fixture(scope="module")
def ranges_bag(tmp_path_factory):
    """The steady run with nothing but the two sensors' ranges (100 Hz each, the right 5 ms after)."""
    spec = SyntheticRun(duration=42.0, slope_changes=(), roll_amplitude=A, roll_frequency=0.5, range_rate=100.0,
                        topics=RANGES)
    return write_run(tmp_path_factory.mktemp("ranges") / "bag", spec), spec


def test_a_bag_of_ranges_only_gets_roll_and_tip_heights_from_the_preset(ranges_bag):
    path, _ = ranges_bag
    a = analyze(path, preset="lab_cable")
    m = a.metrics
    roll = m["roll_to_ground"]
    # pairing each side's latest distance: the sides 5 ms apart attenuate a 0.5 Hz roll by cos(π f τ)
    assert roll["rms"] == pytest.approx(A / math.sqrt(2), rel=2e-3)
    assert roll["max"] == pytest.approx(A, rel=2e-3)
    assert "paired as the estimator pairs them" in roll["source"] and "lab_cable" in roll["source"]
    tip = m["tip_height"]  # over the ground line through the two sensors, as the estimator extrapolates
    assert tip["at"] == "tip" and tip["target"] == pytest.approx(H_TIP, abs=1e-9)
    assert tip["f10"] == pytest.approx(share_within(0.10, W), abs=0.006)
    assert tip["f25"] == pytest.approx(share_within(0.25, W), abs=0.006)
    assert tip["rmsd"] == pytest.approx(tip_rmsd(W), rel=2e-3)
    assert tip["hockley"] == pytest.approx(hockley(W, H_TIP), abs=0.6)
    assert "roll_to_field" in a.not_computed and "estimator" in a.not_computed
    from boom_slope.analysis.report import write_report

    index = write_report(path.parent / "report", [a])
    assert {"timeseries.png", "tip_height.png"} <= {p.name for p in index.parent.glob("*.png")}


def test_a_bag_of_ranges_only_without_a_preset_says_what_it_needs(ranges_bag):
    a = analyze(ranges_bag[0])
    assert "roll_to_ground" not in a.metrics and "tip_height" not in a.metrics
    assert "--preset" in a.not_computed["roll_to_ground"]
    assert any("give --preset for the sensors' positions" in n for n in a.notes)


def test_a_sensor_silent_for_a_while_is_a_gap_in_the_ranges_roll(tmp_path):
    """The right sensor silent from 10 to 14 s (two periods of the roll): the span is left out, not
    filled with its last distance (which would hold the roll at its value at 10 s, sin(10π) = 0)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from boom_slope.analysis.synthetic import messages
    from boom_slope.msgdefs import typestore

    spec = SyntheticRun(duration=42.0, slope_changes=(), roll_amplitude=A, roll_frequency=0.5, range_rate=100.0,
                        topics=RANGES)
    store = typestore()
    right = spec.topic(range_topic("right"))
    with Writer(tmp_path / "bag", version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {}
        for recv, topic, msgtype, msg in messages(spec):
            t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            if topic == right and 10.0 <= t < 14.0:
                continue
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(conns[topic], round(recv * 1e9), store.serialize_cdr(msg, msgtype))
    a = analyze(tmp_path / "bag", preset="lab_cable")
    m = a.metrics
    assert m["roll_to_ground"]["rms"] == pytest.approx(A / math.sqrt(2), rel=3e-3)
    t, roll = a.ranges_roll  # what the figure draws: a gap once the right distance is max_pair_age old
    assert np.isnan(roll[(t > 10.0 + 0.15) & (t < 14.0)]).all() and np.isfinite(roll[(t > 15.0) & (t < 20.0)]).all()
    # the tip heights likewise: 36 of the 40 s judged
    assert m["tip_height"]["rmsd"] == pytest.approx(tip_rmsd(W), rel=3e-3)


def test_a_recorder_that_joined_late_is_said_and_the_window_is_what_was_recorded(tmp_path):
    """The simulator's truth recorded only from t = 6 s (a recorder that subscribed late): the roll is
    judged over what the bag holds (the steady roll's RMS all the same) and the note says what was
    left out; a bag recorded from the start has no such note."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from boom_slope.analysis.synthetic import messages
    from boom_slope.msgdefs import typestore

    spec = SyntheticRun(duration=42.0, slope_changes=(), roll_amplitude=A, roll_frequency=0.5, state_rate=200.0)
    store = typestore()
    state = spec.topic(SIM_STATE)
    with Writer(tmp_path / "bag", version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {}
        for recv, topic, msgtype, msg in messages(spec):
            if topic == state and recv < 6.0:
                continue
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(conns[topic], round(recv * 1e9), store.serialize_cdr(msg, msgtype))
    m = analyze(tmp_path / "bag").metrics
    assert m["roll_to_ground"]["rms"] == pytest.approx(A / math.sqrt(2), rel=3e-3)
    late = [n for n in m["notes"] if "joined late" in n]
    assert len(late) == 1 and f"{state} begins at t = 6" in late[0] and "(2 s)" in late[0], m["notes"]
    whole = analyze(write_run(tmp_path / "whole", spec)).metrics
    assert not [n for n in whole["notes"] if "joined late" in n], whole["notes"]


def test_without_preset_or_target_the_sensor_heights_are_judged_against_their_median(machine_bag):
    path, _ = machine_bag
    a = analyze(path)
    tip = a.metrics["tip_height"]
    assert a.metrics["preset"] is None
    assert tip["at"] == "sensor" and "median" in tip["target_source"]
    assert tip["target"] == pytest.approx(H_SENSOR, abs=1e-6)
    assert tip["f10"] == pytest.approx(share_within(0.10, Y), abs=0.006)
    assert any("median" in n for n in a.notes)
    given = analyze(path, target_height=0.8).metrics["tip_height"]
    assert given["target"] == 0.8 and given["target_source"] == "given"
    assert given["mean_error"] == pytest.approx(H_SENSOR - 0.8, abs=1e-3)


def test_settling_after_slope_changes():
    spec = SyntheticRun(duration=42.0, roll_amplitude=0.0)
    run = load_run_of(spec)
    m = evaluate(run, Options(preset="lab_cable")).metrics
    changes = m["slope_changes"]
    assert [(c["start"], c["end"]) for c in changes] == [pytest.approx((10.0, 12.0)), pytest.approx((25.0, 28.0))]
    for c, (_, _, step) in zip(changes, spec.slope_changes):
        expected = spec.settle_tau * math.log(abs(step) / BAND)  # |step| e^(-t/τ) = band
        assert c["step"] == pytest.approx(step, rel=1e-9)
        assert 0.0 <= c["settling_time"] - expected <= 1.0 / spec.state_rate + 1e-9  # the first sample inside
        assert c["overshoot"] == 0.0
        assert c["peak_error"] == pytest.approx(abs(step), rel=1e-9)
    s = m["settling"]
    assert s["count"] == s["settled"] == 2
    assert s["max"] == pytest.approx(max(c["settling_time"] for c in changes))
    last_end, last_step = 28.0, spec.slope_changes[-1][2]
    parallel_from = last_end + spec.settle_tau * math.log(abs(last_step) / BAND)
    assert 0.0 <= m["roll_to_ground"]["settled_after"] - parallel_from <= 1.0 / spec.state_rate + 1e-9
    # mean of the last 5 s of |step| e^(-(t - 28)/τ)
    t_last = 42.0 - 1.0 / spec.state_rate
    a, b = t_last - 5.0, t_last
    tau = spec.settle_tau
    tail = -last_step * tau * (math.exp(-(a - last_end) / tau) - math.exp(-(b - last_end) / tau)) / (b - a)
    assert m["roll_to_ground"]["final"] == pytest.approx(tail, rel=0.02)


def test_a_slope_change_that_never_settles_is_said(tmp_path):
    spec = SyntheticRun(duration=30.0, roll_amplitude=0.0, settle_tau=20.0,
                        slope_changes=((10.0, 12.0, math.radians(6.0)),))
    a = evaluate(load_run(write_run(tmp_path / "bag", spec)))
    assert a.metrics["settling"]["settled"] == 0 and a.metrics["slope_changes"][0]["settling_time"] is None
    assert a.metrics["roll_to_ground"]["settled_after"] is None
    assert "roll_to_ground.settled_after" in a.not_computed
    assert any("never settled" in n for n in a.notes)


def load_run_of(spec: SyntheticRun):
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as tmp:
        return load_run(write_run(Path(tmp) / "bag", spec))


def total_variation(centre, amplitude, frequency, t0, t1) -> float:
    """∫|u'| of centre + amplitude sin(2π f t) over [t0, t1]: sum over its monotone pieces."""
    u = lambda t: centre + amplitude * math.sin(2 * math.pi * frequency * t)  # noqa: E731
    half = 0.5 / frequency
    extremes = [0.25 / frequency + k * half for k in range(int(t0 / half) - 2, int(t1 / half) + 3)]
    points = [t0, *[e for e in extremes if t0 < e < t1], t1]
    return sum(abs(u(b) - u(a)) for a, b in itertools.pairwise(points))


def test_actuator_modes_sensors_latency_and_events(default_bag):
    _, spec, analysis = default_bag
    m = analysis.metrics
    t_end = spec.duration - 1.0 / spec.state_rate  # the last ground-truth sample closes the window
    window = t_end - 2.0
    act = m["actuator"]
    c, f = spec.actuator_amplitude, spec.actuator_frequency
    assert act["travel"] == pytest.approx(total_variation(spec.actuator_centre, c, f, 2.0, t_end), rel=1e-9)
    assert act["range"] == pytest.approx(2 * c, rel=1e-9)
    assert act["speed_max"] == pytest.approx(c * 2 * math.pi * f, rel=1e-9)
    assert act["power_peak"] == pytest.approx(spec.power_amplitude, rel=1e-9)
    assert act["power_mean"] == pytest.approx(2 * spec.power_amplitude / math.pi, rel=2e-3)
    from boom_slope.models import load_suspension

    stroke_max = load_suspension("lab_cable").actuator_range[1]  # the preset named in the bag
    assert act["end_stop_margin"] == pytest.approx(stroke_max - (spec.actuator_centre + c), rel=1e-9)
    s0, s1 = spec.saturated
    assert act["time_saturated"] == pytest.approx((s1 - s0) / window, rel=1e-3)
    assert act["time_saturated_position"] == 0.0
    # modes over the whole record (status at 20 Hz: 42 s)
    modes = m["modes"]
    h0, h1 = spec.hold
    assert modes["seconds"]["OFF"] == pytest.approx(spec.off_until)
    assert modes["seconds"]["HOLD"] == pytest.approx(h1 - h0)
    assert modes["seconds"]["AUTO"] == pytest.approx(spec.duration - spec.off_until - (h1 - h0))
    assert modes["seconds"]["MANUAL"] == 0.0 and modes["transitions"] == 3
    assert modes["not_as_requested"] == {spec.hold_reason: pytest.approx(h1 - h0)}
    assert [(s["mode"], s["start"], s["end"]) for s in modes["spans"]] == [
        ("OFF", 0.0, pytest.approx(spec.off_until)), ("HOLD", pytest.approx(h0), pytest.approx(h1))]
    # sensors: every 10th left sample +Inf; every 25th right one NaN / -Inf by turns
    n_left = int(spec.duration * spec.range_rate)
    n_right = int((spec.duration - 0.5 / spec.range_rate) * spec.range_rate)
    sensors = m["sensors"]
    assert sensors["left"]["count"] == n_left and sensors["right"]["count"] == n_right
    assert sensors["left"]["dropout_rate"] == pytest.approx((n_left // 10) / n_left)
    assert sensors["left"]["no_echo"] == sensors["left"]["dropout_rate"]
    dropped_right = n_right // 25
    assert sensors["right"]["dropout_rate"] == pytest.approx(dropped_right / n_right)
    assert sensors["right"]["invalid"] == pytest.approx(math.ceil(dropped_right / 2) / n_right)
    assert sensors["right"]["too_close"] == pytest.approx((dropped_right // 2) / n_right)
    assert sensors["left"]["rate_hz"] == pytest.approx(spec.range_rate)
    coasting = (n_left // 10 + dropped_right) / (n_left + n_right)
    assert m["estimator"]["status_share"]["COASTING"] == pytest.approx(coasting)
    # latency from the stamps and ages: each step (on a left sample's time) has the right sample's
    # estimate of half a range period before (it arrived estimate_delay after its stamp)
    lat = m["latency"]
    half = 0.5 / spec.range_rate
    auto_steps = round((spec.duration - spec.off_until - (h1 - h0)) * spec.controller_rate)
    for key in ("end_to_end", "first_command"):
        assert lat[key]["p50"] == pytest.approx(half, abs=1e-9) and lat[key]["max"] == pytest.approx(half, abs=1e-9)
        assert lat[key]["count"] == auto_steps
    # the older side's sample: half a period old, one and a half after the other side's dropout
    assert lat["range_to_estimate"]["p50"] == pytest.approx(half, abs=1e-9)
    assert lat["range_to_estimate"]["max"] == pytest.approx(3 * half, abs=1e-9)
    assert lat["range_to_estimate"]["count"] == n_left + n_right - 1  # the first has no right sample yet
    assert lat["commands_traced_to_a_range_sample"] == 1.0
    # the recorder's lag: the receive delays the synthetic recorder had
    assert m["recorder_lag"]["estimate"]["p50"] == pytest.approx(spec.estimate_delay, abs=1e-6)
    assert m["recorder_lag"]["range_left"]["max"] == pytest.approx(spec.range_delay, abs=1e-6)
    assert m["recorder_lag"]["command"]["p99"] == pytest.approx(spec.slow_latency, abs=1e-6)
    loop = m["controller"]["loop_period"]
    assert loop["p50"] == pytest.approx(1 / spec.controller_rate) and loop["p99"] == pytest.approx(2 / spec.controller_rate)
    assert m["controller"]["sensitivity"] == {"first": 5.0, "last": 8.0, "min": 5.0, "max": 8.0}
    # parameter changes with their times; the declarations kept as the run's configuration
    assert m["parameter_changes"] == [{"time": pytest.approx(spec.parameter_change), "node": "/boom/slope_controller",
                                       "name": "sensitivity", "value": 8.0, "kind": "changed"}]
    assert m["parameters_declared"]["/boom/slope_controller"] == {"sensitivity": 5.0, "design": "synthetic",
                                                                  "enabled": True}
    assert m["parameters_declared"]["/boom/suspension_sim"]["preset"] == "lab_cable"
    # the estimator's WARN from 20 s to 22 s, seen at 20.5 and 21.5, OK again at 22.5
    (episode,) = m["diagnostics"]["episodes"]
    assert episode["name"] == "/boom/roll_estimator: estimator" and episode["level"] == "WARN"
    assert (episode["start"], episode["end"]) == (pytest.approx(20.5), pytest.approx(22.5))
    assert episode["message"] == "right sensor stale"
    assert m["diagnostics"]["worst"]["/boom/suspension_sim: simulation"] == "OK"
    assert m["bag"]["missing_topics"] == [] and m["not_computed"].keys() <= {"transmissibility",
                                                                              "roll_to_ground.settled_after"}


def test_transmissibility_against_the_passive_model(tmp_path):
    """Frame roll: low-pass noise; boom roll: that noise through lab_cable's suspension with the
    frame rolling about the ground, θ/φ − h s² θ/a_y (built with python-control, simulated with
    scipy's lsim): the Welch estimate must find that model wherever the coherence is high."""
    import control

    from boom_slope.analysis.passive_suspension import (
        load_preset,
        natural_frequency_hz,
        theta_phi,
        transmissibility,
    )
    from boom_slope.models import load_suspension

    susp = load_suspension("lab_cable")
    lm, h = susp.linearize(), susp.params["frame_height"]
    s = control.tf("s")
    tf = lm.theta_phi - h * s**2 * lm.theta_accel_y
    spec = SyntheticRun(duration=400.0, slope_changes=(), roll_amplitude=0.0, frame_roll_std=math.radians(0.5),
                        transmissibility=tf, topics=(SIM_STATE,), seed=3)
    a = analyze(write_run(tmp_path / "bag", spec), preset="lab_cable", segment=100.0)
    tr = a.metrics["transmissibility"]
    frf, machine = a.frf, load_preset("lab_cable")
    assert a.machine.name == "lab_cable" and type(a.machine) is type(machine)  # the simulator's Machine
    model = transmissibility(machine, frf.frequency_hz)
    fn = natural_frequency_hz(machine)
    assert fn == pytest.approx(lm.natural_frequency / (2 * math.pi))
    above = frf.frequency_hz > 2 * fn
    assert np.all(np.abs(model[above]) > 3 * np.abs(theta_phi(machine, frf.frequency_hz[above])))  # not θ/φ alone
    away = (frf.coherence > 0.9) & ((frf.frequency_hz < 0.6 * fn) | (frf.frequency_hz > 2.0 * fn))
    assert away.sum() > 50
    np.testing.assert_allclose(np.abs(frf.response[away]), np.abs(model[away]), rtol=0.1)
    assert tr["above_resonance_vs_model_db"] == pytest.approx(0.0, abs=0.5)
    assert tr["model_natural_frequency_hz"] == pytest.approx(fn)
    assert tr["peak_frequency_hz"] == pytest.approx(fn, abs=2 * tr["resolution_hz"])
    assert tr["segment"] == pytest.approx(100.0, rel=1e-3)
    support = tr["support"]  # noise across the band, 6 segments (5.7 averages), coherent
    assert support["averages"] == pytest.approx(5.73, abs=0.01)
    assert support["excited_share"] == 1.0 and support["coherent_share"] > 0.9


@pytest.mark.parametrize("duration, segment, why", [
    (60.0, None, "a ramp or a step, not an excitation across the band"),
    (12.0, 5.0, "Welch averages"),
])
def test_a_single_frame_ramp_does_not_support_a_transmissibility(tmp_path, duration, segment, why):
    """One 1 s ramp of the frame (a slope change), the boom following the field: no curve, and why."""
    spec = SyntheticRun(duration=duration, slope_changes=((duration / 2, duration / 2 + 1.0, math.radians(5.0)),),
                        topics=(SIM_STATE,))
    a = analyze(write_run(tmp_path / "bag", spec), preset="lab_cable", segment=segment)
    reason = a.not_computed["transmissibility"]
    assert reason.startswith("not supported by the frame's excitation") and why in reason
    assert "transmissibility" not in a.metrics and a.frf is None


def test_transmissibility_needs_the_frame_to_roll(steady_bag):
    a = analyze(steady_bag[0])  # a level field and no frame-roll noise: the frame stands still
    assert "did not roll" in a.not_computed["transmissibility"]
    assert "transmissibility" not in a.metrics


def test_two_runs_compare_by_ratio(tmp_path):
    from boom_slope.analysis.report import comparison

    small = SyntheticRun(duration=22.0, slope_changes=(), roll_amplitude=math.radians(1.0), state_rate=200.0)
    large = small.with_(roll_amplitude=math.radians(2.0), power_amplitude=60.0)
    a = analyze(write_run(tmp_path / "a", small))
    b = analyze(write_run(tmp_path / "b", large))
    ratio = comparison(a, b)["ratio"]
    assert ratio["roll_to_ground.rms"] == pytest.approx(2.0, rel=1e-3)
    assert ratio["roll_to_ground.max"] == pytest.approx(2.0, rel=1e-9)
    assert ratio["actuator.power_peak"] == pytest.approx(3.0, rel=1e-9)
    assert ratio["latency.end_to_end.p50"] == pytest.approx(1.0, rel=1e-6)


def test_the_window_is_split_at_each_parameter_change(tmp_path):
    """Live tuning: the sensitivity changes at 22 s and the roll drops to a third; each segment holds whole
    periods of the 0.5 Hz roll, so its RMS is the amplitude over √2."""
    a1, a2 = math.radians(6.0), math.radians(2.0)
    spec = SyntheticRun(duration=42.0, slope_changes=(), roll_amplitude=a1, roll_amplitude_after_change=a2,
                        parameter_change=22.0, state_rate=200.0, saturated=(30.0, 31.0))
    m = analyze(write_run(tmp_path / "bag", spec)).metrics
    before, after = m["segments"]
    assert (before["start"], before["end"], after["start"]) == (2.0, pytest.approx(22.0), pytest.approx(22.0))
    assert before["changes"] == [] and after["changes"] == ["/boom/slope_controller: sensitivity = 8.0"]
    assert before["roll_to_ground_rms"] == pytest.approx(a1 / math.sqrt(2), rel=2e-3)
    assert after["roll_to_ground_rms"] == pytest.approx(a2 / math.sqrt(2), rel=2e-3)
    assert (before["sensitivity"], after["sensitivity"]) == (5.0, 8.0)
    assert before["time_saturated"] == 0.0
    assert after["time_saturated"] == pytest.approx(1.0 / (after["end"] - after["start"]), rel=0.01)
    assert after["tip_f10"] == 1.0 and before["tip_f10"] == pytest.approx(share_within(0.10, W, a1), abs=0.006)
    assert before["tip_f10"] < 0.5


def test_the_simulators_names_for_the_same_figures(default_bag):
    """`simulator_metrics` gives the analysed figures under `boom-slope simulate`'s names, counted
    the same way: travel, speed and delivered power over the whole record, the rest after warm-up."""
    from boom_slope.analysis.report import simulator_metrics

    _, spec, analysis = default_bag
    m, sim = analysis.metrics, simulator_metrics(analysis.metrics)
    t_last = spec.duration - 1.0 / spec.state_rate
    c, f = spec.actuator_amplitude, spec.actuator_frequency
    assert sim["actuator_travel"] == pytest.approx(total_variation(spec.actuator_centre, c, f, 0.0, t_last), rel=1e-9)
    assert sim["actuator_speed_max"] == pytest.approx(c * 2 * math.pi * f, rel=1e-9)
    assert sim["delivered_power_max"] == pytest.approx(spec.power_amplitude, rel=1e-9)
    assert sim["estimate_valid_share"] == 1.0
    assert sim["tip_within_0_10_m"] == m["tip_height"]["f10"] and sim["roll_to_ground_rms"] == m["roll_to_ground"]["rms"]
    assert set(sim) >= {"roll_to_ground_rms", "roll_to_ground_max", "roll_to_field_rms", "final_roll_to_ground",
                        "settling_time", "tip_height_error_rms", "tip_within_0_25_m"}


def test_a_measured_slope_changes_where_it_moves_faster_than_min_rate():
    """metrics.slope_changes on a boom IMU's slope: by the exact rule a noisy slope moves all the
    time, so `min_rate` (rad/s) decides on the smoothed slope: the two 2°/s ramps are found, the
    noise (0.02° per sample, a few hundredths of a degree per second once smoothed) is not."""
    from boom_slope.analysis import metrics as mx
    from boom_slope.analysis.sampled import moving_average
    from boom_slope.analysis.sections.slopes import IMU_SLOPE_RATE

    rng = np.random.default_rng(5)
    t = np.arange(0.0, 60.0, 0.05)
    slope = np.interp(t, [0, 10, 12, 35, 37, 60], np.radians([0, 0, 4, 4, 0, 0]))
    noisy = slope + math.radians(0.02) * rng.standard_normal(t.size)
    # the exact rule: one span over the whole record, whose net change is nil, so nothing is found
    assert mx.slope_changes(t, noisy) == []
    events = mx.slope_changes(t, moving_average(t, noisy, 2.0), min_rate=IMU_SLOPE_RATE)
    assert len(events) == 2
    for (t0, t1), (a, b) in zip(events, [(10.0, 12.0), (35.0, 37.0)]):
        assert a - 1.1 <= t0 <= a + 0.1 and b - 0.1 <= t1 <= b + 1.1  # the 2 s smoothing widens each by 1 s


def test_a_machine_with_a_boom_imu_finds_its_slope_changes(tmp_path):
    """No ground truth, but the estimate carries the IMU's field slope (noisy): the slope changes
    are found on it, smoothed over 2 s, and the settling is timed on the estimate's roll to ground."""
    spec = SyntheticRun(duration=42.0, roll_amplitude=0.0, imu_fused=True, imu_noise=math.radians(0.05),
                        topics=tuple(t for t in ALL_TOPICS if t != SIM_STATE))
    a = analyze(write_run(tmp_path / "bag", spec), preset="lab_cable")
    changes = a.metrics["slope_changes"]
    assert "boom IMU" in a.metrics["settling"]["source"] and len(changes) == 2
    for c, (start, end, step) in zip(changes, spec.slope_changes):
        assert start - 1.1 <= c["start"] <= start + 0.1 and end - 0.1 <= c["end"] <= end + 1.1
        assert c["step"] == pytest.approx(step, abs=math.radians(0.2))
        # |step| e^(-t/τ) reaches the band τ ln(|step|/band) after the ramp's true end
        expected = end + spec.settle_tau * math.log(abs(step) / BAND) - c["end"]
        assert c["settling_time"] == pytest.approx(expected, abs=0.06)
