"""`boom-slope identify` end to end: real rosbag2 files (MCAP, sqlite3) and CSVs of a known plant
driven by a multisine, sampled at different rates with jitter; the model it writes, its JSON, its
figure, and clear exit-2 failures that write nothing."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_bagio import boom_roll, joint_state, suspension_state, write_bag

from boom_slope.cli import main
from boom_slope.identification import Multisine, read_model_file
from boom_slope.identification.excitation import log_harmonics
from boom_slope.identification.synthetic import second_order, steady_state_output
from boom_slope.msgdefs import typestore

DEN = second_order(0.3, 0.05)
NUM = 0.36 * second_order(0.5, 0.1)
PERIOD = 40.0
PERIODS = 6  # 5 whole periods on the common grid (the roll starts late), 4 after the skipped one


def excitation(seed=0):
    rng = np.random.default_rng(seed)
    h = log_harmonics(2, int(2.0 * PERIOD), 30)
    return Multisine(PERIOD, h, np.full(h.size, 0.02), rng.uniform(0, 2 * np.pi, h.size))


def experiment(seed=0):
    """Actuator at 50 Hz (potentiometer noise), roll at ~20 Hz with jitter (sensor noise)."""
    rng = np.random.default_rng(seed)
    ms = excitation(seed)
    t_a = np.arange(0, PERIODS * PERIOD, 0.02)
    gamma = ms.position(t_a) + 2e-4 * rng.standard_normal(t_a.size)
    t_r = np.cumsum(rng.uniform(0.045, 0.055, int(PERIODS * PERIOD / 0.05) + 5))
    t_r = t_r[t_r < PERIODS * PERIOD]
    theta = steady_state_output(NUM, DEN, ms, t_r) + 1e-3 * rng.standard_normal(t_r.size)
    return ms, t_a, gamma, t_r, theta


def fn_zeta_within_4_sigma(model):
    """The plant's resonance lies within 4σ of the identified one, by the file's own 1σ."""
    assert abs(model.natural_frequency_hz - 0.3) < 4 * model_std(model, "natural_frequency_std_hz")
    assert abs(model.damping_ratio - 0.05) < 4 * model_std(model, "damping_ratio_std")


def model_std(model, key):
    import yaml

    return yaml.safe_load(Path(model.path).read_text())["model"][key]


@pytest.fixture(scope="module")
def data():
    return experiment()


@pytest.fixture(params=["mcap", "sqlite3"])
def roll_bag(request, tmp_path, data):
    store = typestore()
    _, t_a, gamma, t_r, theta = data
    rolls = []
    for k, (t, v) in enumerate(zip(t_r, theta)):
        bad = k % 50 == 7  # flagged invalid, with a value that would ruin the fit if used
        rolls.append((t, boom_roll(store, t, 5.0 if bad else v, valid=not bad)))
    return write_bag(tmp_path / "bag", {
        "/boom/actuator/state": ("sensor_msgs/msg/JointState", [(t, joint_state(store, t, g)) for t, g in zip(t_a, gamma)]),
        "/boom/roll/estimate": ("boom_slope_msgs/msg/BoomRoll", rolls),
    }, storage=request.param)


def test_identify_a_bag(roll_bag, data, tmp_path, capsys):
    out = tmp_path / "model.yaml"
    rc = main(["identify", str(roll_bag), "--period", str(PERIOD), "-o", str(out)])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    model = read_model_file(out)
    fn_zeta_within_4_sigma(model)
    assert model.source["input"] == "/boom/actuator/state:position[0]"
    assert model.source["output"] == "/boom/roll/estimate:roll_to_ground"
    assert model.source["invalid_dropped"] == sum(1 for k in range(data[3].size) if k % 50 == 7)
    assert model.fit["estimator"] == "periodic" and model.fit["noise_model"] == "eiv"
    plot = tmp_path / "model_frf.png"
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "resonance" in captured.out and "wrote" in captured.out


def test_identify_json_gives_parameters_with_their_std(roll_bag, tmp_path, capsys):
    ms = excitation()
    ms.write(tmp_path / "ms.yaml")
    rc = main(["identify", str(roll_bag), "--excitation", str(tmp_path / "ms.yaml"), "--json", "--no-plot",
               "-o", str(tmp_path / "m.yaml")])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    doc = json.loads(captured.out)
    assert list(doc["parameters"]) == ["a2", "a1", "a0", "b1", "b0"]
    true = {"a2": NUM[0], "a1": NUM[1], "a0": NUM[2], "b1": DEN[1], "b0": DEN[2]}
    for name, p in doc["parameters"].items():
        assert p["std"] > 0
        assert abs(p["value"] - true[name]) < 5 * p["std"], name
    assert doc["plot"] is None and not list(tmp_path.glob("*.png"))
    assert doc["lines"] == ms.harmonics.size  # the excitation file's lines, exactly


def test_identify_the_simulators_ground_truth(tmp_path, data, capsys):
    store = typestore()
    ms = data[0]
    # ground truth at one rate: actuator and roll in one message
    t = np.arange(0, PERIODS * PERIOD, 0.02)
    truth = steady_state_output(NUM, DEN, ms, t)
    bag = write_bag(tmp_path / "sim", {"/boom/sim/state": ("boom_slope_msgs/msg/SuspensionState",
                                                          [(tk, suspension_state(store, tk, ms.position(tk), r))
                                                           for tk, r in zip(t, truth)])})
    out = tmp_path / "sim.yaml"
    rc = main(["identify", str(bag), "--sim-truth", "--period", str(PERIOD), "-o", str(out), "--no-plot"])
    assert rc == 0, capsys.readouterr().err
    model = read_model_file(out)
    np.testing.assert_allclose(model.den, DEN, rtol=1e-6)
    np.testing.assert_allclose(model.num, NUM, rtol=1e-6)
    assert model.source["output"] == "/boom/sim/state:boom_roll"


def write_csv(path, t, columns: dict):
    names = ["time", *columns]
    rows = np.column_stack([t, *columns.values()])
    path.write_text(",".join(names) + "\n" + "\n".join(",".join(repr(float(v)) for v in row) for row in rows) + "\n")
    return path


@pytest.fixture
def csv_file(tmp_path, data):
    ms, t_a, gamma, _, _ = data
    theta = steady_state_output(NUM, DEN, ms, t_a) + 1e-3 * np.random.default_rng(1).standard_normal(t_a.size)
    return write_csv(tmp_path / "run.csv", t_a, {"spare": np.zeros(t_a.size), "gamma": gamma, "theta": theta})


def test_identify_a_csv_by_column_names(csv_file, tmp_path, capsys):
    out = tmp_path / "csv.yaml"
    rc = main(["identify", str(csv_file), "--input", "gamma", "--output", "theta", "--period", str(PERIOD),
               "-o", str(out), "--fmax", "1.5", "--preset", "lab_cable", "--input-resolution", "0"])
    assert rc == 0, capsys.readouterr().err
    model = read_model_file(out)
    fn_zeta_within_4_sigma(model)
    assert model.fit["frequency_range_hz"][1] <= 1.5
    assert model.source["input"] == "csv column 'gamma'"


def test_identify_random_excitation_with_welch(tmp_path, capsys):
    from scipy import signal

    fs = 10.0
    b, a = signal.bilinear(NUM, DEN, fs)
    rng = np.random.default_rng(3)
    u = 0.02 * rng.standard_normal(30000)
    y = signal.lfilter(b, a, u) + 1e-4 * rng.standard_normal(u.size)
    path = write_csv(tmp_path / "noise.csv", np.arange(u.size) / fs, {"u": u, "y": y})
    out = tmp_path / "w.yaml"
    rc = main(["identify", str(path), "--segment", "400", "--fmin", "0.05", "--fmax", "2", "-o", str(out)])
    assert rc == 0, capsys.readouterr().err
    model = read_model_file(out)
    assert model.fit["estimator"] == "H1"
    # the bilinear map puts the discrete resonance at (fs/π) atan(π·0.3/fs) = 0.2991 Hz
    assert model.natural_frequency_hz == pytest.approx(10 / np.pi * np.arctan(np.pi * 0.3 / 10), rel=2e-3)


def test_the_installed_command_runs(csv_file, tmp_path):
    exe = Path(sys.executable).parent / "boom-slope"
    out = tmp_path / "exe.yaml"
    proc = subprocess.run([str(exe), "identify", str(csv_file), "--input", "gamma", "--output", "theta",
                           "--period", str(PERIOD), "-o", str(out), "--no-plot"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert read_model_file(out).natural_frequency_hz == pytest.approx(0.3, rel=0.01)


def _fails(argv, capsys, tmp_path, match):
    out = tmp_path / "never.yaml"
    rc = main([*argv, "-o", str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    assert match in err, err
    assert len(err.strip().splitlines()) == 1  # one clear line, no traceback
    assert not out.exists() and not list(tmp_path.glob("never*"))


def test_a_bag_without_the_roll_topic_fails_naming_it(tmp_path, data, capsys):
    store = typestore()
    _, t_a, gamma, _, _ = data
    bag = write_bag(tmp_path / "half", {"/boom/actuator/state": (
        "sensor_msgs/msg/JointState", [(t, joint_state(store, t, g)) for t, g in zip(t_a[:500], gamma[:500])])})
    _fails(["identify", str(bag), "--period", str(PERIOD)], capsys, tmp_path,
           "has no topic '/boom/roll/estimate'; it has: /boom/actuator/state")


@pytest.mark.parametrize("mutate, extra, match", [
    (None, ["--input", "gamm"], "has no column 'gamm' for the input"),
    (lambda c: c.replace(c.splitlines()[40], c.splitlines()[40].split(",")[0] + ",0,nan,0", 1),
     ["--input", "gamma", "--output", "theta"], "signal 'gamma': 1 non-finite value"),
    (lambda c: c.replace(c.splitlines()[40], c.splitlines()[40].split(",")[0] + ",0,x,0", 1),
     ["--input", "gamma", "--output", "theta"], "row 41, column 'gamma': 'x' is not a number"),
    (None, ["--input", "spare", "--output", "theta"], "input 'spare' is constant"),
    (None, ["--input", "gamma", "--output", "theta", "--preset", "no_such_machine"],
     "unknown preset 'no_such_machine'" if (Path(__file__).parent.parent / "config").is_dir()
     else "cannot find boom_slope's config directory"),  # before the presets land
    (None, ["--input", "gamma", "--output", "theta", "--estimator", "periodic"], "needs --period or --excitation"),
    (None, ["--input", "gamma", "--output", "theta", "--period", "-3"], "--period must be positive"),
    (None, ["--input", "gamma", "--output", "theta", "--period", "40", "--fmin", "0.06", "--fmax", "0.08",
            "--orders", "2", "2", "--delay", "0"], "needs at least 5 frequency lines"),
    (None, ["--input", "gamma", "--output", "theta", "--period", "40", "--fmin", "0.06", "--fmax", "0.08"],
     "no model order fits these data; the smallest, (0, 1): the (0, 1) model has 3 free parameters and needs at "
     "least 3 frequency lines"),
])
def test_bad_csv_input_fails_with_one_clear_line(csv_file, tmp_path, capsys, mutate, extra, match):
    if mutate is not None:
        csv_file.write_text(mutate(csv_file.read_text()))
    args = ["identify", str(csv_file), *extra]
    if "--period" not in extra and "--estimator" not in extra:
        args += ["--period", str(PERIOD)]
    _fails(args, capsys, tmp_path, match)


def test_missing_input_fails(tmp_path, capsys):
    _fails(["identify", str(tmp_path / "nothing.csv")], capsys, tmp_path, "does not exist")


PRESET = """/**:
  ros__parameters:
    actuator:
      type: dc_motor_pulley
      angle_min: -0.35
      angle_max: 0.35
      motor_no_load_speed: 314.0
      gear_ratio: 100.0
"""


def test_design_an_excitation_then_identify_with_it(tmp_path, capsys):
    preset = tmp_path / "machine.yaml"
    preset.write_text(PRESET)
    ms_file = tmp_path / "ms.yaml"
    rc = main(["identify", "--design-excitation", str(ms_file), "--preset", str(preset), "--period", "40",
               "--fmin", "0.05", "--fmax", "2", "--lines", "30", "--json"])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    info = json.loads(captured.out)
    ms = Multisine.read(ms_file)
    assert info["lines"] == ms.harmonics.size == 30
    assert info["peak_deviation"] <= 0.25 * 0.35 and info["peak_speed"] <= 0.5 * 3.14
    # play it through the plant, record, identify with the same file
    t = np.arange(0, 5 * 40.0, 0.02)
    y = steady_state_output(NUM, DEN, ms, t) + 1e-3 * np.random.default_rng(0).standard_normal(t.size)
    csv = write_csv(tmp_path / "played.csv", t, {"gamma": ms.position(t), "theta": y})
    out = tmp_path / "m.yaml"
    assert main(["identify", str(csv), "--excitation", str(ms_file), "-o", str(out), "--no-plot"]) == 0
    fn_zeta_within_4_sigma(read_model_file(out))


def test_design_excitation_needs_its_arguments(tmp_path, capsys):
    rc = main(["identify", "--design-excitation", str(tmp_path / "ms.yaml"), "--period", "40"])
    assert rc == 2
    assert "needs --preset, --fmin, --fmax" in capsys.readouterr().err
    assert not (tmp_path / "ms.yaml").exists()


def test_boom_roll_without_an_imu_fails_with_the_field_to_use(roll_bag, tmp_path, capsys):
    _fails(["identify", str(roll_bag), "--period", str(PERIOD), "--output-field", "boom_roll"], capsys, tmp_path,
           "NaN throughout: it is set only when a boom IMU is fused; use --output-field roll_to_ground")


def controller_status(store, t: float, mode: int, setpoint: float = 0.0):
    from test_bagio import _header

    fields = {name: 0.0 for name in ("setpoint", "roll_to_ground", "error", "command_position", "command_velocity",
                                     "actuator_position", "sensitivity", "loop_period", "estimate_age")}
    fields["setpoint"] = setpoint
    return store.types["boom_slope_msgs/msg/ControllerStatus"](
        header=_header(store, t), mode=mode, requested_mode=mode, reason="", design="test",
        saturated_position=False, saturated_velocity=False, tip_guard=0, tip_guard_reason="", min_tip_height=0.2,
        tip_height_left=math.nan, tip_height_right=math.nan, tip_predicted_left=math.nan,
        tip_predicted_right=math.nan, **fields)


def test_a_closed_loop_bag_is_refused_with_the_reason(tmp_path, data, capsys):
    """Issue 18: the slope controller in AUTO closes the loop; u -> y is then not the plant."""
    store = typestore()
    _, t_a, gamma, t_r, theta = data
    streams = {
        "/boom/actuator/state": ("sensor_msgs/msg/JointState", [(t, joint_state(store, t, g)) for t, g in zip(t_a, gamma)]),
        "/boom/roll/estimate": ("boom_slope_msgs/msg/BoomRoll", [(t, boom_roll(store, t, v)) for t, v in zip(t_r, theta)]),
        "/boom/controller/status": ("boom_slope_msgs/msg/ControllerStatus",
                                    [(t, controller_status(store, t, 1)) for t in t_r[::10]]),
    }
    bag = write_bag(tmp_path / "closed", streams)
    _fails(["identify", str(bag), "--period", str(PERIOD), "--no-pairing-correction"], capsys, tmp_path,
           "the loop is closed")
    # the same bag with the controller OFF is open-loop data
    streams["/boom/controller/status"] = ("boom_slope_msgs/msg/ControllerStatus",
                                          [(t, controller_status(store, t, 0)) for t in t_r[::10]])
    bag = write_bag(tmp_path / "open", streams)
    out = tmp_path / "open.yaml"
    rc = main(["identify", str(bag), "--period", str(PERIOD), "--no-pairing-correction", "--orders", "2", "2",
               "--delay", "0", "-o", str(out), "--no-plot"])
    assert rc == 0, capsys.readouterr().err
