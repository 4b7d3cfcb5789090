"""Issue 18/19: reading tables (tabs, comments, .txt, units, default columns by name, headerless
files), and `boom-slope identify` on several records of a swept sine with its outputs."""
from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from scipy import signal

from boom_slope.cli import main
from boom_slope.identification import IdentificationError
from boom_slope.identification.measurement import read_measurement
from boom_slope.identification.modelfile import read_model_file
from boom_slope.identification.sources import is_bag, read_signals, read_table
from boom_slope.identification.synthetic import second_order

FS, T = 200.0, 6.0
DEN = second_order(2.0, 0.05)
NUM = (2.0 / 3.0) ** 2 * second_order(3.0, 0.03)


def sweep_files(tmp_path, count=2, delay=0.0, sep="\t"):
    t = np.arange(round(T * FS)) / FS

    def sweep(tt):
        return 0.01 * signal.chirp(np.maximum(tt, 0), 0.5, T, 10.0, method="logarithmic", phi=-90) * (tt >= 0)

    _, y0, _ = signal.lsim(signal.lti(NUM, DEN), sweep(t - delay), t)
    rng = np.random.default_rng(4)
    paths = []
    for k in range(count):
        y = y0 + 0.02 * np.std(y0) * rng.standard_normal(t.size)
        path = tmp_path / f"sweep{k}.txt"
        with path.open("w") as fh:
            fh.write(f"# arm sweep, repeat {k}\n")
            fh.write(sep.join(["sample", "time [s]", "gamma [rad]", "theta [rad]"]) + "\n")
            for i in range(t.size):
                fh.write(sep.join([str(i), f"{t[i]:.6f}", f"{sweep(t)[i]:.9g}", f"{y[i]:.9g}  # ok"]) + "\n")
        paths.append(path)
    return paths


def test_a_table_with_tabs_comments_units_and_a_counter(tmp_path):
    path = sweep_files(tmp_path, 1)[0]
    assert not is_bag(path)
    sig = read_table(path)
    assert (sig.input_name, sig.output_name, sig.input_unit, sig.output_unit) == ("gamma", "theta", "rad", "rad")
    assert sig.t_u[1] == pytest.approx(1 / FS) and sig.u.size == round(T * FS)  # not the sample counter
    assert sig.notes["input"] == "table column 'gamma'"


@pytest.mark.parametrize("sep", [",", ";", " "])
def test_other_separators_and_columns_by_name(tmp_path, sep):
    path = tmp_path / "x.csv"
    path.write_text(sep.join(["n", "roll", "time", "actuator_position"]) + "\n"
                    + "\n".join(sep.join([str(i), str(0.1 * i), str(0.01 * i), str(-i)]) for i in range(10)) + "\n")
    sig = read_table(path)
    assert sig.input_name == "actuator_position" and sig.output_name == "roll"
    np.testing.assert_allclose(sig.t_u, 0.01 * np.arange(10))
    np.testing.assert_allclose(sig.u, -np.arange(10))


def test_a_headerless_file_is_refused_unless_asked_and_then_read_whole(tmp_path):
    path = tmp_path / "raw.csv"
    rows = [[0.01 * i, np.sin(i), np.cos(i)] for i in range(12)]
    with path.open("w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    with pytest.raises(IdentificationError, match=r"has no header row.*--no-header"):
        read_table(path)
    sig = read_table(path, header=False)
    assert sig.u.size == 12  # the first row is data, not lost
    assert sig.u[0] == pytest.approx(np.sin(0)) and (sig.input_name, sig.output_name) == ("2", "3")


def test_table_errors_name_the_row_and_column(tmp_path):
    path = tmp_path / "bad.txt"
    path.write_text("t\tu\ty\n0\t1\t2\n0.1\tx\t3\n")
    with pytest.raises(IdentificationError, match=r"row 3, column 'u': 'x' is not a number"):
        read_table(path)
    path.write_text("t\tu\ty\n0\t1\n")
    with pytest.raises(IdentificationError, match="2 cells, the header has 3"):
        read_table(path)
    with pytest.raises(IdentificationError, match="does not exist"):
        read_signals(tmp_path / "none.txt")
    path.write_text("t,u,y\n0,1,2\n")
    with pytest.raises(IdentificationError, match="no column 'q' for the input"):
        read_table(path, input_column="q")


def test_identify_several_sweep_files_with_all_outputs(tmp_path, capsys):
    paths = sweep_files(tmp_path, 2, delay=0.01)
    out = tmp_path / "arm.yaml"
    rc = main(["identify", *map(str, paths), "--fmin", "0.6", "--fmax", "9", "--max-order", "3", "-o", str(out),
               "--json"])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    doc = json.loads(captured.out)
    assert doc["records"] == 2 and doc["estimator"] == "LPM" and doc["orders"] == [2, 2]
    assert doc["delay_s"] == pytest.approx(0.01, abs=1 / FS)
    assert doc["natural_frequency_hz"] == pytest.approx(2.0, abs=4 * doc["natural_frequency_std_hz"])
    assert doc["antiresonance_damping"] == pytest.approx(0.03, rel=0.1)
    assert doc["dc_gain"] == pytest.approx(1.0, abs=4 * doc["dc_gain_std"])
    assert len(doc["validation"]) == 2 and all(v["fit_percent"] > 90 for v in doc["validation"])
    assert any(c["set_aside"] for c in doc["order_scan"])
    model = read_model_file(out)
    assert model.delay_s == pytest.approx(doc["delay_s"]) and model.input_unit == "rad"
    assert model.fit["order_scan"]["candidates"] and model.fit["records"] == 2
    table = np.genfromtxt(doc["frf_csv"], delimiter=",", names=True, skip_header=3)  # 3 comment lines
    assert table.size == doc["lines"] and np.all(table["std"] > 0)
    assert np.all((table["coherence"] > 0) & (table["coherence"] <= 1))
    assert (tmp_path / "arm_frf.png").stat().st_size > 10000


def test_forced_orders_and_delay(tmp_path, capsys):
    paths = sweep_files(tmp_path, 1)
    out = tmp_path / "f.yaml"
    rc = main(["identify", str(paths[0]), "--fmin", "0.6", "--fmax", "9", "--orders", "2", "2", "--delay", "0",
               "-o", str(out), "--json", "--no-plot", "--no-frf-csv"])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    doc = json.loads(captured.out)
    assert doc["order_scan"] is None and doc["delay_s"] == 0.0 and doc["delay_std_s"] is None
    assert doc["frf_csv"] is None and not list(tmp_path.glob("*.csv"))
    rc = main(["identify", str(paths[0]), "--delay", "soon", "-o", str(out)])
    assert rc == 2 and "--delay must be seconds or auto" in capsys.readouterr().err


def test_an_input_the_records_do_not_unit_takes_the_presets_actuators_unit(tmp_path, capsys):
    """A bag or table that does not name the actuator's unit is in the preset's actuator's: a
    hydraulic cylinder's m (commissioning trailed_24m failed at its design on a model said to be in
    rad); the records' own unit wins, and with neither it is rad."""
    named = sweep_files(tmp_path, 1)[0]
    bare = tmp_path / "bare.txt"
    bare.write_text(named.read_text().replace("gamma [rad]", "gamma"))
    assert read_measurement(bare).input_unit == "rad"
    assert read_measurement(bare, default_unit="m").input_unit == "m"
    assert read_measurement(named, default_unit="m").input_unit == "rad"
    for source, preset, unit in ((bare, "trailed_24m", "m"), (bare, "lab_cable", "rad"), (named, "trailed_24m", "rad")):
        out = tmp_path / f"{source.stem}_{preset}.yaml"
        rc = main(["identify", str(source), "--preset", preset, "-o", str(out), "--json", "--no-plot", "--no-frf-csv"])
        assert rc == 0, capsys.readouterr().err
        capsys.readouterr()
        assert read_model_file(out).input_unit == unit, (source.name, preset)


def test_a_unit_the_model_file_cannot_take_is_refused(tmp_path, capsys):
    path = tmp_path / "volts.csv"
    t = np.arange(400) / 100.0
    path.write_text("t,cmd [V],roll [rad]\n" + "\n".join(f"{a},{np.sin(a)},{np.cos(a)}" for a in t) + "\n")
    rc = main(["identify", str(path), "-o", str(tmp_path / "v.yaml")])
    err = capsys.readouterr().err
    assert rc == 2 and "is in 'V'" in err and not (tmp_path / "v.yaml").exists()
