"""Commissioning (issue 20): the pure core's checks and watch against hand-made inputs, then the whole
run against the in-process simulator of a machine that differs from its preset (resonance x0.7,
damping x1.2): the resonance recovered within 3 % of that machine's own linearisation, the new design
holding the robustness floors on the identified plant set and, independently, on the true machine's
plant set; and an abort (a limit crossed mid-excitation: back to rest, nothing loaded, the report says
why)."""
from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
import pytest

from boom_slope.commission.core import (
    Geometry,
    Limits,
    Move,
    check_moves,
    check_sensors,
    check_stroke,
    watch,
)

GEOMETRY = Geometry(rest_position=0.0, stroke=(-0.9, 0.9), max_speed=3.14, sensor_height=0.9, min_range=0.3,
                    max_range=5.0, dc_gain=-0.37, resonance_hz=0.22)


@dataclass
class Est:
    valid: bool = True
    roll_to_ground: float = 0.0
    height_left: float = 0.9
    height_right: float = 0.9
    tip_height_left: float = 0.95
    tip_height_right: float = 0.95


def test_sensors_plausible_silent_and_misplaced():
    ok = check_sensors([(0.1 * k, Est()) for k in range(100)], GEOMETRY, 10.0)
    assert ok.ok, ok.detail
    silent = check_sensors([(0.1 * k, Est(valid=k % 10 == 0)) for k in range(100)], GEOMETRY, 10.0)
    assert not silent.ok and "valid" in silent.detail
    low = check_sensors([(0.1 * k, Est(height_left=0.5)) for k in range(100)], GEOMETRY, 10.0)
    assert not low.ok and "left sensor reads 0.500 m" in low.detail
    tilted = check_sensors([(0.1 * k, Est(roll_to_ground=math.radians(5))) for k in range(100)], GEOMETRY, 10.0)
    assert not tilted.ok and "level" in tilted.detail


def test_every_height_sensor_must_be_alive_not_only_the_outer_two():
    """Tips and a centre sensor through the real estimator: with the centre one silent the estimate
    stays valid (the outer two define the line), so only the per-sensor check catches it."""
    from boom_slope.estimation.roll import RollEstimator, RollEstimatorConfig

    def rest(centre):
        est = RollEstimator(RollEstimatorConfig(y_left=10.0, y_right=-10.0, inner_sensors=(("centre", 0.0),)))
        samples = []
        for k in range(100):
            t = 0.1 * k
            est.update("left", 0.9, t)
            est.update("right", 0.9, t + 0.002)
            if centre is not None:
                est.update("centre", centre, t + 0.004)
            samples.append((t + 0.005, est.estimate(t + 0.005)))
        return check_sensors(samples, GEOMETRY, 10.0)

    ok = rest(0.9)
    assert ok.ok and "all 3 alive" in ok.detail and "centre 0.900 m" in ok.detail, ok.detail
    silent = rest(None)
    assert not silent.ok and "the centre sensor is in the ground line in only 0 of" in silent.detail, silent.detail
    low = rest(0.5)
    assert not low.ok and "centre sensor reads 0.500 m" in low.detail, low.detail


def test_stroke_refuses_moves_beyond_the_end_stops():
    assert check_stroke(GEOMETRY, 0.1, (-0.3, 0.3)).ok
    bad = check_stroke(GEOMETRY, 0.1, (-0.3, 0.95))
    assert not bad.ok and "excitation" in bad.detail


def test_moves_judged_on_reach_speed_and_the_roll_sign():
    def move(target, roll_change, reached=None, speed=0.02):
        return Move(target=target, start_position=0.0, reached=target if reached is None else reached,
                    peak_speed=speed, roll_before=0.0, roll_after=roll_change)

    good = [move(0.09, -0.37 * 0.09), move(-0.09, 0.37 * 0.09)]
    assert check_moves(good, GEOMETRY, 0.25).ok
    reversed_roll = [move(0.09, 0.37 * 0.09), move(-0.09, -0.37 * 0.09)]
    verdict = check_moves(reversed_roll, GEOMETRY, 0.25)
    assert not verdict.ok and "reversed" in verdict.detail
    stuck = [move(0.09, -0.37 * 0.09, reached=0.01), move(-0.09, 0.37 * 0.09)]
    assert not check_moves(stuck, GEOMETRY, 0.25).ok
    too_fast = [move(0.09, -0.37 * 0.09, speed=5.0), move(-0.09, 0.37 * 0.09)]
    assert "above the preset's speed" in check_moves(too_fast, GEOMETRY, 0.25).detail


def test_watch_stops_on_roll_tips_and_lost_sensors():
    limits = Limits(max_roll=math.radians(4.0), min_tip_height=0.2, max_estimate_age=1.0)
    assert watch(10.0, Est(roll_to_ground=math.radians(3.9)), 10.0, 0.0, limits) is None
    assert "beyond the limit" in watch(10.0, Est(roll_to_ground=math.radians(-4.1)), 10.0, 0.0, limits)
    # the limit is from the roll at rest
    assert watch(10.0, Est(roll_to_ground=math.radians(4.5)), 10.0, math.radians(1.0), limits) is None
    assert "right tip" in watch(10.0, Est(tip_height_right=0.19), 10.0, 0.0, limits)
    assert watch(10.5, Est(valid=False), 10.0, 0.0, limits) is None
    assert "sensors are lost" in watch(11.5, Est(valid=False), 10.0, 0.0, limits)


def _controller_of(path):
    """D(z) of a slope_controller parameter file (error -> actuator target), for robustness.check."""
    from boom_slope.control.lti import ss_from_sos, with_accumulator
    from boom_slope.control.params import complete_values, filter_from_values, read_param_file

    filt = filter_from_values(complete_values(read_param_file(path)))
    return with_accumulator(ss_from_sos(np.array(filt.sos), 1.0 / filt.loop_rate))


@pytest.mark.slow
def test_commissioning_finds_a_machine_that_differs_from_its_preset(tmp_path):
    from boom_slope.commission.run import commission, robustness_floors
    from boom_slope.commission.simlink import SimulatorLink, truth_machine
    from boom_slope.control.robustness import check
    from boom_slope.sim.compose import load_machine
    from boom_slope.tuning.plant import design_plant

    # x0.7: a machine the preset's own design does worse on than the one commissioning makes for it, so
    # that the run goes through to the switch-over. At x0.8 it no longer is, since the frame IMU's lever
    # arm is taken out of its roll (the feedforward's input cleaner): hill_drive's 30 s, RMS 2.07 deg
    # the preset's design against 2.33 the new one (2.59 against 2.40 before); at x0.7 2.37 against 2.21
    machine, fn, zeta, _ = truth_machine("lab_cable", 0.7, 1.2)
    nominal = load_machine("lab_cable").linear
    assert fn == pytest.approx(0.7 * nominal.natural_frequency / (2 * math.pi), rel=1e-3)
    assert zeta == pytest.approx(1.2 * nominal.damping_ratio, rel=1e-3)
    out = tmp_path / "run"
    outcome = commission("lab_cable", SimulatorLink(machine), out, yes=True, scenarios=("hill_drive",),
                         scenario_duration=30.0, say=lambda *_: None)
    assert outcome.ok, outcome.stopped
    ident = outcome.identification
    assert ident["natural_frequency_hz"] == pytest.approx(fn, rel=0.03)
    preset_hz = nominal.natural_frequency / (2 * math.pi)
    assert abs(ident["natural_frequency_hz"] - preset_hz) > 0.15 * preset_hz  # it found the machine, not the preset
    assert ident["damping_ratio"] == pytest.approx(zeta, rel=0.15)
    # the floors on the gated plant set around the identified plant (what the design saw) ...
    gm, pm = robustness_floors()
    gated = outcome.design["gated_worst"]
    assert gated["stable"] and gated["gain_margin_db"] >= gm and gated["phase_margin_deg"] >= pm
    # ... and, independently, around the true machine's own linear plant in the same loop
    truth = design_plant(machine).with_loop(delay=outcome.design["delay_s"])
    rob = check(_controller_of(outcome.parameter_file), truth, gm, pm)
    assert rob.refusal is None, rob.refusal
    # switched over: the parameter file the node reads, and the report of every step
    assert outcome.parameter_file == out / "controller.yaml" and outcome.parameter_file.is_file()
    html = (out / "index.html").read_text()
    for name in ("check sensors", "check actuator", "excitation", "identification", "design", "comparison",
                 "switch-over", "model_frf.png", "comparison.png", "run.png"):
        assert name in html, name
    summary = json.loads((out / "commission.json").read_text())
    assert summary["ok"] and [s["step"] for s in summary["steps"]][-1] == "switch-over"


@pytest.mark.slow
def test_commissioning_a_cylinder_machine_with_three_height_sensors(tmp_path):
    """trailed_24m: a hydraulic cylinder (its coordinate in m) and a centre height sensor. Every sensor
    is checked at rest, and the identified model is in the cylinder's m, so the design takes it (it
    was said to be in rad, and the design step refused it: the run stopped)."""
    from boom_slope.commission.run import commission
    from boom_slope.commission.simlink import SimulatorLink, truth_machine
    from boom_slope.identification.modelfile import read_model_file

    machine, fn, _zeta, _ = truth_machine("trailed_24m", 0.85, 1.0)
    out = tmp_path / "run"
    outcome = commission("trailed_24m", SimulatorLink(machine), out, yes=False, scenarios=("hill_drive",),
                         scenario_duration=30.0, say=lambda *_: None)
    steps = {s["step"]: s for s in json.loads((out / "commission.json").read_text())["steps"]}
    assert steps["check sensors"]["ok"] and "all 3 alive" in steps["check sensors"]["detail"], steps["check sensors"]
    assert steps["identification"]["ok"] and steps["design"]["ok"], (steps.get("design"), outcome.stopped)
    assert read_model_file(out / "model.yaml").input_unit == "m"
    assert outcome.identification["natural_frequency_hz"] == pytest.approx(fn, rel=0.03)


@pytest.mark.slow
def test_an_abort_mid_excitation_returns_to_rest_and_loads_nothing(tmp_path):
    from boom_slope.commission.run import commission
    from boom_slope.commission.simlink import SimulatorLink, truth_machine

    # a boom damped far less than its preset swings more than the excitation's design predicts
    machine, _, _, _ = truth_machine("lab_cable", 1.0, 0.3)
    link = SimulatorLink(machine)
    limits = Limits(max_roll=math.radians(2.5))
    out = tmp_path / "run"
    outcome = commission("lab_cable", link, out, yes=True, limits=limits, period=50.0, periods=2,
                         say=lambda *_: None)
    assert not outcome.ok
    seq = outcome.sequencer
    assert seq["phase"] == "aborted" and "roll to ground" in seq["abort_reason"]
    assert seq["excitation_start"] is not None and seq["abort_time"] > seq["excitation_start"]
    assert all(c["ok"] for c in seq["checks"])  # the checks passed: the watch stopped it
    # the actuator back at rest and held there to the end of the run
    s = link.result.series
    after = s["t"] > seq["abort_time"] + 30.0
    assert np.any(after) and np.max(np.abs(s["actuator_position"][after])) < 0.01
    assert np.all(s["command_hold"][s["t"] > seq["abort_time"] + 60.0] > 0.5)
    # nothing loaded, nothing written as a design, the report says why
    assert not outcome.loaded and outcome.parameter_file is None
    assert not (out / "controller.yaml").exists() and not (out / "model.yaml").exists()
    assert "roll to ground" in outcome.stopped
    html = (out / "index.html").read_text()
    assert "Stopped" in html and "roll to ground" in html and "Nothing was loaded" in html


def test_command_refuses_what_it_cannot_do(tmp_path, capsys):
    from boom_slope.cli import main

    # no graph on this test's own domain: said at once, nothing written
    assert main(["commission", "--preset", "lab_cable", "--connect-timeout", "2", "-o", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert "no running graph" in err and "--sim" in err
    assert main(["commission", "--preset", "lab_cable", "--truth-resonance", "0.8", "-o", str(tmp_path / "a")]) == 2
    assert "are for --sim" in capsys.readouterr().err
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "x").write_text("")
    assert main(["commission", "--preset", "lab_cable", "--sim", "-o", str(busy)]) == 2
    assert "not empty" in capsys.readouterr().err
    assert main(["commission", "--preset", "lab_cable", "--sim", "--max-roll-deg", "40", "-o", str(tmp_path / "b")]) == 2
    assert "--max-roll-deg" in capsys.readouterr().err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


class _Sine:
    """A one-line 'multisine' about 0 for the pure sequencer tests."""

    period_s = 10.0
    offset = 0.0
    duration = 20.0

    def value(self, tau):
        return 0.05 * math.sin(2 * math.pi * tau / self.period_s)

    def values(self, taus):
        return 0.05 * np.sin(2 * np.pi * np.asarray(taus) / self.period_s)

    def rate(self, tau):
        return 0.05 * 2 * math.pi / self.period_s * math.cos(2 * math.pi * tau / self.period_s)

    def peak(self, derivative=0):
        return 0.05 * (2 * math.pi / self.period_s) ** derivative


def _drive(seq, lose_sensors_at=math.inf, gain=-0.37):
    """A toy machine: the actuator follows the command at once, the roll is gain x its position."""
    from boom_slope.commission.core import COMMAND_HOLD

    position, t, h = 0.0, 0.0, 0.02
    commands = []
    while t < seq.duration() + 20.0:
        est = Est(valid=t < lose_sensors_at, roll_to_ground=gain * position)
        c = seq.step(t, est, position)
        commands.append((t, c))
        if c.mode != COMMAND_HOLD:
            position = c.position
        t += h
    return commands, position


def test_sequencer_runs_its_phases_and_judges_the_excitation():
    from boom_slope.commission.core import Plan, Sequencer

    seq = Sequencer(GEOMETRY, _Sine(), Limits(), Plan(move_amplitude=0.05, lead_in_speed=0.1, safe_speed=0.1))
    _, position = _drive(seq)
    assert seq.ok and seq.abort_reason is None
    assert [c.name for c in seq.checks] == ["sensors", "end stops", "actuator", "actuator speed"]
    assert all(c.ok for c in seq.checks), [c.detail for c in seq.checks]
    assert [e.split(":")[0] for _, e in seq.events] == ["move_plus", "move_minus", "move_back", "lead_in", "excite",
                                                        "done"]
    assert seq.excitation_end - seq.excitation_start == pytest.approx(_Sine.duration, abs=0.05)
    assert position == pytest.approx(0.0, abs=1e-9)


def test_sequencer_stops_on_a_reversed_actuator_and_on_lost_sensors():
    from boom_slope.commission.core import COMMAND_HOLD, Plan, Sequencer

    plan = Plan(move_amplitude=0.05, lead_in_speed=0.1, safe_speed=0.1)
    reversed_seq = Sequencer(GEOMETRY, _Sine(), Limits(), plan)
    _drive(reversed_seq, gain=+0.37)
    assert reversed_seq.phase == "aborted" and "reversed" in reversed_seq.abort_reason
    assert reversed_seq.excitation_start is None
    lost = Sequencer(GEOMETRY, _Sine(), Limits(), plan)
    start = lost.plan.rest_time + 3 * (lost.move_time + lost.move_hold) + 2.0
    commands, position = _drive(lost, lose_sensors_at=start + 5.0)
    assert lost.phase == "aborted" and "sensors are lost" in lost.abort_reason
    assert lost.abort_time == pytest.approx(start + 5.0 + Limits().max_estimate_age, abs=0.1)
    assert position == pytest.approx(0.0, abs=1e-9) and commands[-1][1].mode == COMMAND_HOLD


def test_driver_limits_hold_every_move_or_the_run_does_not_start():
    from boom_slope.commission.core import check_driver_limits

    driver = {"position_min": -0.9, "position_max": 0.9, "max_velocity": 3.14}
    ok = check_driver_limits(GEOMETRY, driver, 0.09, (-0.3, 0.3))
    assert ok.ok and "differs" not in ok.detail, ok.detail
    narrow = check_driver_limits(GEOMETRY, {**driver, "position_max": 0.25}, 0.09, (-0.3, 0.3))
    assert not narrow.ok and "the excitation span" in narrow.detail and "driver's stroke -0.9..0.25" in narrow.detail
    wider = check_driver_limits(GEOMETRY, {**driver, "position_min": -1.2}, 0.09, (-0.3, 0.3))
    assert wider.ok and "preset's stroke -0.9..0.9 differs" in wider.detail


def test_repeatability_measures_how_far_the_path_departs_from_periodic():
    from boom_slope.commission.core import repeatability

    t = np.arange(0.0, 50.01, 0.02)
    path = np.sin(2 * np.pi * t / 10.0) + 0.3 * np.sin(2 * np.pi * 3 * t / 10.0)
    assert repeatability(t, path, 0.0, 10.0, 1, 4) < 1e-3
    # the actuator held for 0.5 s in the second of four periods: of the three period-to-period
    # differences two carry that departure d, one is zero
    held = path.copy()
    late = (t >= 22.0) & (t < 22.5)
    held[late] = held[np.flatnonzero(late)[0]]
    d = (held - path)[late]
    samples = round(10.0 / 0.02)
    expected = math.sqrt(2 * np.sum(d ** 2) / (3 * samples)) / np.std(held[(t >= 10.0) & (t < 49.999)])
    assert repeatability(t, held, 0.0, 10.0, 1, 4) == pytest.approx(expected, rel=0.02) and expected > 0.01
    assert math.isnan(repeatability(t, path, 0.0, 10.0, 4, 4))  # fewer than two whole periods recorded


def test_the_report_lists_the_identifications_warnings_and_says_what_was_loaded(tmp_path):
    from pathlib import Path

    from boom_slope.commission.run import Outcome, write_report

    outcome = Outcome("lab_cable", tmp_path, identification={"warnings": ["only 2 periods: <few>"]},
                      loaded=True, parameter_file=Path(tmp_path / "controller.yaml"))
    html = write_report(outcome).read_text()
    assert "Identification's warnings" in html and "only 2 periods: &lt;few&gt;" in html
    assert "loaded live on the running slope_controller (its parameters read back)" in html
    written = write_report(Outcome("lab_cable", tmp_path, parameter_file=Path(tmp_path / "controller.yaml")))
    assert "loaded live" not in written.read_text() and "the design is written as" in written.read_text()


def test_an_abort_on_a_link_a_lead_behind_holds_only_once_the_actuator_is_measured_still_at_rest():
    """The graph's link steps the sequencer a lead ahead of what it measures (Plan.feedback_delay): an
    abort just as the measured position passes through rest, mid-excitation, finds the actuator a lead
    further along its path. The way back starts from where it was sent, and the run is finished (held)
    only once the actuator is measured at rest and still: the hold is at rest, not where the actuator
    happened to be (a HOLD holds where it is)."""
    from boom_slope.commission.core import COMMAND_HOLD, Plan, Sequencer

    lead, h = 1.0, 0.02
    ticks_ahead = round(lead / h)
    seq = Sequencer(GEOMETRY, _Sine(), Limits(),
                    Plan(move_amplitude=0.05, lead_in_speed=0.1, safe_speed=0.1, feedback_delay=lead))
    actual = [0.0] * ticks_ahead  # actual[j]: the actuator's position at tick j of the sequencer's clock
    abort_tick = finished_tick = None
    for k in range(round((seq.duration() + 60.0) / h)):
        measured = actual[k]  # what the link sees now: a lead behind the sequencer's time
        command = seq.step((k + ticks_ahead) * h, Est(roll_to_ground=-0.37 * measured), measured)
        # the actuator follows each command at its stamp (the relay), holding where it is on a HOLD
        actual.append(actual[-1] if command.mode == COMMAND_HOLD else command.position)
        if abort_tick is None and seq.phase == "excite" and k > 0 and actual[k - 1] * measured < 0.0:
            assert abs(actual[-1]) > 0.02  # the actuator is well away from rest when the run sees rest
            abort_tick = k
            seq._abort((k + ticks_ahead) * h, "a limit crossed (test)")
        if seq.finished:
            finished_tick = k
            break
    assert abort_tick is not None and seq.abort_reason == "a limit crossed (test)"
    assert finished_tick is not None, "never finished"
    # held only after the actuator came back and was measured there (the way back: over 0.02 at the
    # safe speed of 0.1 units/s is more than 0.2 s; the measurement a lead behind it)
    assert (finished_tick - abort_tick) * h > lead + 0.2
    assert abs(actual[-1]) <= 2e-3 * 1.8 and abs(actual[finished_tick]) <= 2e-3 * 1.8
    # and from the speed window the run measured it still over to the hold sent a lead ahead, at rest
    window = round(seq.plan.speed_window / h)
    assert max(abs(x) for x in actual[finished_tick - window:]) <= 2e-3 * 1.8


def test_a_ctrl_c_during_a_graph_run_is_counted_not_raised_inside_the_executor():
    """GraphLink.run's Ctrl-C: a real SIGINT to this process, inside CountedInterrupts, raises nothing
    (rclpy would be left waiting on nothing, see its docstring) and is counted; outside it, Python's
    own handler is back (a KeyboardInterrupt)."""
    import os
    import signal
    import time

    from boom_slope.nodes.commission_link import CountedInterrupts

    before = signal.getsignal(signal.SIGINT)
    with CountedInterrupts() as interrupts:
        for expected in (1, 2):
            os.kill(os.getpid(), signal.SIGINT)
            deadline = time.monotonic() + 5.0
            while interrupts.count < expected and time.monotonic() < deadline:
                time.sleep(0.01)  # the handler runs between bytecodes of the main thread
            assert interrupts.count == expected
    assert signal.getsignal(signal.SIGINT) is before
    with pytest.raises(KeyboardInterrupt):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(1.0)
