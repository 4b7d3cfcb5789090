"""The whole graph, every node its own process, on the paper's slanted step (Fig. 11), recorded and
analysed by `boom-slope sim`: the boom ends parallel to the field, the bag holds every topic of the
graph, and the analysed metrics agree with the in-process closed loop (the same cores, the same
machine, the same seed) within the tolerances below. The two are not bit-identical: in the graph
the messages cross processes, the nodes' timers and the simulator's clock interleave as the OS
schedules them, so samples land a few milliseconds apart."""
from __future__ import annotations

import json
import math

import pytest
from rosbags.highlevel import AnyReader
from rosgraph_harness import BIN, run_group

from boom_slope.analysis.report import simulator_metrics
from boom_slope.msgdefs import typestore
from boom_slope.tuning.controllers import simulate

pytestmark = pytest.mark.slow  # whole graphs or long runs: deselected on CI's second Python

DURATION = 25.0  # s of simulated time: the step, the settling, and a quiet tail
EVERY_TOPIC = {
    "/boom/sim/state", "/boom/sim/ultrasonic/left/raw", "/boom/sim/ultrasonic/right/raw",
    "/boom/sim/actuator/raw_in", "/boom/sim/actuator/raw_out", "/boom/ultrasonic/left/range",
    "/boom/ultrasonic/right/range", "/boom/roll/estimate", "/boom/actuator/command", "/boom/actuator/state",
    "/boom/controller/status", "/clock", "/diagnostics", "/parameter_events",
}
# Graph vs in-process: what a few milliseconds of scheduling can move (measured on an idle machine:
# within 2 %, settling within 0.01 s; the margins allow for a loaded one).
TOLERANCE = {
    "final_roll_to_ground": math.radians(0.1),  # rad, absolute
    "roll_to_ground_rms": 0.10,  # relative
    "roll_to_ground_max": 0.10,  # relative
    "settling_time": 1.0,  # s, absolute
    "tip_height_error_rms": 0.10,  # relative
    "actuator_travel": 0.15,  # relative
}


@pytest.fixture(scope="module")
def graph_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("graph")
    out = run_group([str(BIN / "boom-slope"), "sim", "--scenario", "slanted_step", "--preset", "lab_cable",
                          "--duration", str(DURATION), "--record", str(run / "bag"), "--report", str(run / "report"),
                          "--json"], timeout=300, cwd=run)
    assert out.returncode == 0, out.stderr[-3000:]
    return run, json.loads(out.stdout)


def test_the_boom_ends_parallel_to_the_field(graph_run):
    _run, metrics = graph_run
    roll = metrics["roll_to_ground"]
    assert metrics["modes"]["share"]["AUTO"] > 0.98
    assert roll["settled_after"] is not None and roll["settled_after"] < DURATION - 3.0, roll
    assert abs(roll["final"]) < math.radians(0.5), roll


def test_the_bag_holds_every_topic_of_the_graph(graph_run):
    run, _metrics = graph_run
    with AnyReader([run / "bag"], default_typestore=typestore()) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    missing = EVERY_TOPIC - {t for t, n in counts.items() if n > 0}
    assert not missing, f"no messages on {sorted(missing)}; the bag has {counts}"
    assert (run / "report" / "index.html").is_file()


def test_metrics_agree_with_the_in_process_loop(graph_run):
    _run, metrics = graph_run
    graph = simulator_metrics(metrics)
    (inproc,) = simulate("slanted_step", "lab_cable", variants=["controller"], duration=DURATION)
    local = inproc.metrics()
    for name, tol in TOLERANCE.items():
        a, b = graph[name], local[name]
        assert a is not None and b is not None, (name, a, b)
        if name in ("final_roll_to_ground", "settling_time"):
            assert abs(a - b) <= tol, f"{name}: graph {a:.4g}, in-process {b:.4g}"
        else:
            assert abs(a - b) <= tol * abs(b), f"{name}: graph {a:.4g}, in-process {b:.4g}"


def test_a_preset_with_an_inner_sensor_runs_a_driver_for_it_and_the_estimate_uses_all_three(tmp_path):
    """`boom-slope sim` on lab_cable with a third height sensor at the centre (sensors.inner): the
    graph starts its driver, the estimator fits the three, and the analysis reports the third."""
    from boom_slope.config import preset_path

    text = preset_path("lab_cable").read_text()
    assert text.count("      left_y:") == 1
    preset = tmp_path / "lab_three.yaml"
    preset.write_text(text.replace("      left_y:", '      inner: "centre:0.0"\n      left_y:', 1))
    out = run_group([str(BIN / "boom-slope"), "sim", "--scenario", "slanted_step", "--preset", str(preset),
                     "--duration", "12", "--record", str(tmp_path / "bag"), "--json"], timeout=300, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    metrics = json.loads(out.stdout)
    assert metrics["sensors"]["centre"]["rate_hz"] == pytest.approx(10.0, rel=0.1), metrics["sensors"]
    used = []
    with AnyReader([tmp_path / "bag"], default_typestore=typestore()) as reader:
        conns = [c for c in reader.connections if c.topic == "/boom/roll/estimate"]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            if msg.valid:
                used.append((list(msg.sensor_ids), [bool(u) for u in msg.sensor_used]))
    assert used and all(ids == ["left", "centre", "right"] for ids, _ in used)
    assert sum(all(u) for _, u in used) > 0.9 * len(used)  # all three in the fit, dropouts aside
