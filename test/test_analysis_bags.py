"""Reading a run out of real rosbag2 files: both storages and writers, the one time axis (simulated
time, a machine's epoch, a recorder or a topic on another clock, stamps never set), a bag whose
recorder was killed, bags lacking topics, and bad input that must fail with a clear message."""
from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

from boom_slope.analysis.bagio import BagError
from boom_slope.analysis.report import analyze
from boom_slope.analysis.rundata import ROLES, load_run
from boom_slope.analysis.synthetic import ALL_TOPICS, TYPES, SyntheticRun, write_run
from boom_slope.topics import ACTUATOR_COMMAND, ROLL_ESTIMATE, SIM_STATE, range_topic

SHORT = SyntheticRun(duration=12.0, slope_changes=((4.0, 5.0, math.radians(3.0)),), hold=(6.0, 6.5),
                     saturated=(7.0, 7.5), parameter_change=8.0, diagnostic_warn=(9.0, 10.0))


@pytest.mark.parametrize("storage, plain, version", [("mcap", False, 9), ("sqlite3", False, 9),
                                                     ("mcap", True, 9), ("sqlite3", True, 8)])
def test_every_role_is_read_from_either_storage_and_writer(tmp_path, storage, plain, version):
    path = write_run(tmp_path / "bag", SHORT, storage=storage, plain=plain, version=version)
    run = load_run(path)
    assert run.storage == storage and run.missing == {} and run.notes == []
    assert set(run.series_by_role) == set(ROLES) - {"diagnostics", "parameter_events"}
    sim = run.series("sim_state")
    np.testing.assert_allclose(sim.time, np.arange(600) / 50.0, atol=1e-9)  # simulated time, kept as is
    np.testing.assert_allclose(sim["field_slope"], SHORT.field_slope(sim.time), atol=1e-12)
    assert sim.labels["scenario"][0] == "synthetic" and run.origin == 0.0
    est = run.series("estimate")
    np.testing.assert_allclose(est.receive - est.stamp, SHORT.estimate_delay, atol=1e-6)
    assert run.series("actuator_state").labels["joint"][0] == "pulley"
    assert run.series("status").labels["reason"][int(6.2 * 20)] == SHORT.hold_reason
    kinds = {(p.kind, p.name) for p in run.parameters}
    assert ("changed", "sensitivity") in kinds and ("declared", "preset") in kinds
    assert {d.name for d in run.diagnostics} == {"/boom/roll_estimator: estimator", "/boom/suspension_sim: simulation"}


def test_a_machine_epoch_is_counted_from_the_first_sample(tmp_path):
    epoch = 1_765_000_000.0
    run = load_run(write_run(tmp_path / "bag", SHORT.with_(t0=epoch)))
    assert run.origin == pytest.approx(epoch, abs=1e-6)
    assert "since the first sample" in run.time_base
    np.testing.assert_allclose(run.series("sim_state").time[:3], [0.0, 0.02, 0.04], atol=1e-6)
    a = analyze(tmp_path / "bag")
    assert a.metrics["slope_changes"][0]["start"] == pytest.approx(4.0, abs=1e-6)
    assert a.metrics["parameter_changes"][0]["time"] == pytest.approx(8.0, abs=1e-6)


def test_a_recorder_on_another_clock_leaves_the_metrics_and_the_latency_but_not_its_lag(tmp_path):
    a = analyze(write_run(tmp_path / "bag", SHORT.with_(recorder_clock_offset=1_765_000_000.0)))
    same = analyze(write_run(tmp_path / "same", SHORT))
    assert "recorder_lag" not in a.metrics
    assert "different clocks" in a.not_computed["recorder_lag.command"]
    # the latencies are the messages' own stamps and ages: where the recorder's clock was is no matter
    assert a.metrics["latency"] == same.metrics["latency"] and "end_to_end" in a.metrics["latency"]
    assert a.metrics["modes"]["seconds"]["HOLD"] == pytest.approx(0.5)  # stamps carry the times


def test_a_topic_stamped_on_another_clock_is_placed_by_its_receive_times(tmp_path):
    spec = SHORT.with_(stamp_shift={ROLL_ESTIMATE: 1_765_000_000.0})
    run = load_run(write_run(tmp_path / "bag", spec))
    est = run.series("estimate")
    assert est.placed_by_receive
    assert any("/boom/roll/estimate is stamped on another clock" in n for n in run.notes)
    # receive time minus the reference's receive-minus-stamp offset: the stamp to within the delays
    truth = np.sort(np.concatenate([np.arange(240) / 20.0, 0.025 + np.arange(239) / 20.0]))
    np.testing.assert_allclose(est.time, truth + spec.estimate_delay - spec.state_delay, atol=1e-6)
    a = analyze(tmp_path / "bag")
    assert "recorder_lag.estimate" in a.not_computed and "range_left" in a.metrics["recorder_lag"]
    # the steps' estimates (status stamp − estimate_age) are not among the shifted stamps: said, not guessed
    assert "latency.oldest_sample_to_command" in a.not_computed and "end_to_end" in a.metrics["latency"]


def test_stamps_never_set_fall_back_to_receive_times(tmp_path):
    spec = SHORT.with_(stamp_shift={ACTUATOR_COMMAND: None})
    run = load_run(write_run(tmp_path / "bag", spec))
    assert run.series("command").placed_by_receive
    assert any("/boom/actuator/command: stamps never set" in n for n in run.notes)
    a = analyze(tmp_path / "bag")
    assert "recorder_lag.command" in a.not_computed
    assert "not the range samples' stamps" in a.not_computed["latency.commands_traced_to_a_range_sample"]
    assert "end_to_end" in a.metrics["latency"]  # from the controller's status, not the commands


def test_a_bag_whose_recorder_was_killed_reads_up_to_its_last_flush(tmp_path):
    path = write_run(tmp_path / "bag", SHORT.with_(duration=20.0), flush_period=1.0)
    mcap = next(path.glob("*.mcap"))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])  # cut mid-chunk: no summary, no footer
    size = mcap.stat().st_size
    a = analyze(path)
    m = a.metrics
    assert "was not closed" in m["bag"]["recovered"] and any("was not closed" in n for n in a.notes)
    assert 5.0 < m["bag"]["record"][1] < 15.0  # about half of the 20 s
    assert sum(m["modes"]["seconds"].values()) == pytest.approx(m["bag"]["topics"]["/boom/controller/status"]["last"]
                                                                + 1 / SHORT.controller_rate, abs=1e-6)
    assert mcap.stat().st_size == size and not list(path.glob("*.tmp"))  # the bag itself is left alone


def test_a_bag_lacking_topics_is_analysed_as_far_as_it_goes(tmp_path):
    spec = SHORT.with_(topics=(SIM_STATE, range_topic("left")))
    a = analyze(write_run(tmp_path / "bag", spec))
    m = a.metrics
    expected_missing = sorted(spec.topic(t) for t in ALL_TOPICS if t not in spec.topics)
    assert m["bag"]["missing_topics"] == expected_missing
    assert "roll_to_ground" in m and "tip_height" in m and m["sensors"]["left"]["count"] == 240
    for key, topic in (("modes", "/boom/controller/status"), ("latency.end_to_end", "/boom/controller/status"),
                       ("sensors.right", "/boom/ultrasonic/right/range")):
        assert topic in a.not_computed[key]
    assert any("topics missing from the bag" in n and "/boom/roll/estimate" in n for n in a.notes)


def test_a_topic_of_the_wrong_type_is_left_out_with_a_note(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer

    from boom_slope.msgdefs import typestore

    store = typestore()
    path = write_run(tmp_path / "bag", SHORT.with_(topics=(SIM_STATE,)), plain=True)
    other = tmp_path / "other"
    with Writer(other, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/boom/roll/estimate", "std_msgs/msg/Float64", typestore=store)
        w.write(conn, 10**9, store.serialize_cdr(store.types["std_msgs/msg/Float64"](data=1.0), "std_msgs/msg/Float64"))
        sim = w.add_connection("/boom/sim/state", TYPES[SIM_STATE], typestore=store)
        from rosbags.highlevel import AnyReader

        with AnyReader([path], default_typestore=store) as r:
            for _, t, raw in r.messages():
                w.write(sim, t, raw)
    run = load_run(other)
    assert "estimate" in run.missing and run.has("sim_state")
    assert any("/boom/roll/estimate has type std_msgs/msg/Float64, not boom_slope_msgs/msg/BoomRoll" in n
               for n in run.notes)


def test_a_finished_mcap_file_without_its_metadata_is_read(tmp_path):
    path = write_run(tmp_path / "bag", SHORT)
    (path / "metadata.yaml").unlink()
    run = load_run(path)
    assert any("no metadata.yaml" in n for n in run.notes) and run.has("sim_state")
    mcap = next(path.glob("*.mcap"))
    assert load_run(mcap).has("estimate")  # the storage file itself may be named


def test_another_namespace(tmp_path):
    path = write_run(tmp_path / "bag", SHORT.with_(namespace="/sprayer2"))
    with pytest.raises(BagError, match=r"none of the topics .*under /sprayer2: give that namespace"):
        load_run(path)
    assert load_run(path, namespace="/sprayer2").missing == {}


def test_paths_that_are_no_bag(tmp_path):
    with pytest.raises(BagError, match=r"bag '.*nope' does not exist"):
        load_run(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError, match=r"is not a rosbag2 bag \(no \.mcap or \.db3 file in it\)"):
        load_run(tmp_path / "empty")
    (tmp_path / "x.txt").write_text("hi")
    with pytest.raises(BagError, match="is not a rosbag2 bag"):
        load_run(tmp_path / "x.txt")


def test_a_bag_with_none_of_our_topics_names_what_it_has(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer

    from boom_slope.msgdefs import typestore

    store = typestore()
    with Writer(tmp_path / "bag", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/chatter", "std_msgs/msg/String", typestore=store)
        w.write(conn, 1, store.serialize_cdr(store.types["std_msgs/msg/String"](data="hi"), "std_msgs/msg/String"))
    with pytest.raises(BagError, match=r"none of the topics .*/boom/sim/state.*it has: /chatter \(std_msgs/msg/String, 1 msgs\)"):
        load_run(tmp_path / "bag")


def test_a_corrupt_sqlite_bag_is_refused_by_name(tmp_path):
    path = write_run(tmp_path / "bag", SHORT, storage="sqlite3")
    db = next(path.glob("*.db3"))
    db.write_bytes(db.read_bytes()[:3000])
    with pytest.raises(BagError, match="cannot read bag"):
        load_run(path)


def test_an_mcap_cut_before_any_chunk_has_nothing_to_read(tmp_path):
    path = write_run(tmp_path / "bag", SHORT)
    mcap = next(path.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[:8])  # the magic alone
    with pytest.raises(BagError):
        load_run(path)


def test_the_bag_is_never_written_to(tmp_path):
    path = write_run(tmp_path / "bag", SHORT)
    before = {p.name: p.read_bytes() for p in path.iterdir()}
    copy = tmp_path / "copy"
    shutil.copytree(path, copy)
    analyze(path)
    assert {p.name: p.read_bytes() for p in path.iterdir()} == before


def test_a_node_that_stops_reporting_is_named(tmp_path):
    """The roll estimator's diagnostics stop at 6 s of a 12 s record (the node died): said, with when."""
    a = analyze(write_run(tmp_path / "bag", SHORT.with_(estimator_silent_after=6.0, diagnostic_warn=(99.0, 99.0))))
    diag = a.metrics["diagnostics"]
    (silent,) = [e for e in diag["episodes"] if e["level"] == "SILENT"]
    assert silent["name"] == "/boom/roll_estimator: estimator" and silent["start"] == pytest.approx(5.5)
    assert "stopped" in silent["message"] and diag["worst"]["/boom/roll_estimator: estimator"] == "SILENT"
    assert diag["worst"]["/boom/suspension_sim: simulation"] == "OK"


def test_a_late_recorder_is_not_taken_for_another_clock(tmp_path):
    """A recorder that falls behind (issue 17: seconds of backlog on a busy machine) on one topic's
    queue: the median receive − stamp of that topic is seconds off the reference's, but its quickest
    receptions still show the one clock, so nothing is placed by receive time and the estimator's
    error is that of the stamps."""
    from boom_slope.analysis.bag_writer import BagWriter
    from boom_slope.analysis.synthetic import messages
    from boom_slope.msgdefs import typestore

    spec = SHORT
    clean = analyze(write_run(tmp_path / "clean", spec))
    store = typestore()
    with BagWriter(tmp_path / "late", store) as writer:
        for rel in spec.topics:
            writer.add_topic(spec.topic(rel), TYPES[rel])
        items = messages(spec)
        for recv, topic, msgtype, msg in items:
            # the estimates wait 0 to 3 s in the recorder's queue (median 1.5 s), the rest come through
            backlog = 3.0 * ((recv * 7.3) % 1.0) if topic == spec.topic(ROLL_ESTIMATE) else 0.0
            writer.write(topic, round((recv + backlog) * 1e9), store.serialize_cdr(msg, msgtype))
    late = analyze(tmp_path / "late")
    assert not any("another clock" in n for n in late.notes), late.notes
    for path in (("estimator", "error_rms"), ("roll_to_ground", "rms"), ("modes", "seconds", "HOLD")):
        a, b = clean.metrics, late.metrics
        for key in path:
            a, b = a[key], b[key]
        assert b == pytest.approx(a, rel=1e-9, abs=1e-12), path


def _write_editing_estimates(path, edit) -> None:
    """SHORT without the simulator's truth, written to a bag at `path`, each roll estimate passed
    through edit(msg, t) (t its stamp, s) before it is written."""
    from boom_slope.analysis.bag_writer import BagWriter
    from boom_slope.analysis.synthetic import messages
    from boom_slope.msgdefs import typestore

    spec = SHORT.with_(topics=tuple(t for t in ALL_TOPICS if t != SIM_STATE))
    store = typestore()
    with BagWriter(path, store) as writer:
        for rel in spec.topics:
            writer.add_topic(spec.topic(rel), TYPES[rel])
        for recv, topic, msgtype, msg in messages(spec):
            if topic == spec.topic(ROLL_ESTIMATE):
                edit(msg, msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
            writer.write(topic, round(recv * 1e9), store.serialize_cdr(msg, msgtype))


def test_an_invalid_estimate_span_is_a_gap_in_the_metrics(tmp_path):
    """Without the simulator's truth the roll comes from the valid estimates; a 3 s invalid span is a
    gap (issue 17: it was filled with the last valid value). Checked against the bag read directly:
    each valid sample weighs its own step of the estimate's time axis."""
    from rosbags.highlevel import AnyReader

    from boom_slope.msgdefs import typestore

    spec = SHORT.with_(topics=tuple(t for t in ALL_TOPICS if t != SIM_STATE))
    store = typestore()
    gap = (5.0, 8.0)

    def invalid_in_the_gap(msg, t):
        if gap[0] <= t < gap[1]:
            msg.valid = False
            msg.roll_to_ground = 0.2  # what an invalid estimate may hold: must not count

    _write_editing_estimates(tmp_path / "bag", invalid_in_the_gap)
    a = analyze(tmp_path / "bag")
    w0, w1 = a.metrics["window"]["start"], a.metrics["window"]["end"]
    rows = []
    with AnyReader([tmp_path / "bag"], default_typestore=store) as reader:
        for conn, _t, raw in reader.messages():
            if conn.topic == spec.topic(ROLL_ESTIMATE):
                m = reader.deserialize(raw, conn.msgtype)
                rows.append((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, m.roll_to_ground, m.valid))
    rows.sort()
    t = np.array([r[0] for r in rows])
    y = np.array([r[1] for r in rows])
    ok = np.array([r[2] for r in rows])
    step = np.append(np.diff(t), np.median(np.diff(t)))
    sel = ok & (t >= w0) & (t <= w1)
    expected = math.sqrt(np.sum(step[sel] * y[sel] ** 2) / np.sum(step[sel]))
    filled = np.append(np.diff(t[ok]), np.median(np.diff(t[ok])))  # the old way: the gap on one sample
    sel_ok = (t[ok] >= w0) & (t[ok] <= w1)
    old = math.sqrt(np.sum(filled[sel_ok] * y[ok][sel_ok] ** 2) / np.sum(filled[sel_ok]))
    assert a.metrics["roll_to_ground"]["rms"] == pytest.approx(expected, rel=1e-9)
    assert abs(old - expected) > 1e-3 * expected  # the check can tell the two apart
    assert "estimate" in a.metrics["roll_to_ground"]["source"]


def test_repeated_times_compare_without_a_warning(tmp_path):
    """Every message recorded twice (the same stamp, 1 ns apart on receipt) against the run once:
    `--compare` and its report run without a RuntimeWarning, the rates are the messages' own."""
    import warnings

    from rosbags.rosbag2 import StoragePlugin, Writer

    from boom_slope.analysis.report import analyze_bag
    from boom_slope.analysis.synthetic import messages
    from boom_slope.msgdefs import typestore

    spec = SHORT.with_(frame_roll_std=math.radians(0.3), imu_fused=True)
    store = typestore()
    with Writer(tmp_path / "twice", version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {}
        for recv, topic, msgtype, msg in messages(spec):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            for k in range(2):
                writer.write(conns[topic], round(recv * 1e9) + k, store.serialize_cdr(msg, msgtype))
    write_run(tmp_path / "once", spec)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = analyze_bag(tmp_path / "twice", compare=tmp_path / "once", report_dir=tmp_path / "report")
    twice, once = result["runs"]
    left = spec.topic(range_topic("left"))
    assert twice["bag"]["topics"][left]["rate_hz"] == pytest.approx(spec.range_rate)
    assert twice["bag"]["topics"][left]["repeated_times"] == once["bag"]["topics"][left]["count"]
    assert twice["sensors"]["left"]["rate_hz"] == pytest.approx(spec.range_rate)
    assert once["bag"]["topics"][left]["repeated_times"] == 0
    assert (tmp_path / "report" / "index.html").is_file()


def test_with_three_sensors_each_ones_time_out_of_the_ground_fit_is_reported(tmp_path):
    """The estimates of a three-sensor machine whose centre sensor left the fit for 2.0 s (its driver
    killed) and once more for one estimate: its share of the fit and its longest time out are the
    bag's, the tips' are 1 and 0; the summary has a row for it."""
    from boom_slope.analysis.report import rows_for

    out = (5.0, 7.0)
    used_flags = []

    def three_sensors(msg, t):
        centre = not (out[0] <= t < out[1]) and len(used_flags) != 20
        msg.sensor_ids = ["left", "centre", "right"]
        msg.sensor_y = np.array([1.8, 0.0, -1.8])
        msg.sensor_heights = np.array([0.8, 0.8, 0.8])
        msg.sensor_used = np.array([True, centre, True])
        if msg.valid:
            used_flags.append((t, centre))

    _write_editing_estimates(tmp_path / "bag", three_sensors)
    a = analyze(tmp_path / "bag")
    sensors = a.metrics["sensors"]
    times = np.array([t for t, _ in used_flags])
    used = np.array([u for _, u in used_flags])
    # independently: the first estimate using it again after the stretch, less the first without it
    first_out = times[~used & (times >= out[0])][0]
    back = times[used & (times >= out[1])][0]
    assert sensors["centre"]["in_fit_share"] == pytest.approx(np.mean(used))
    assert sensors["centre"]["longest_out_of_fit_s"] == pytest.approx(back - first_out)
    assert 2.0 <= sensors["centre"]["longest_out_of_fit_s"] < 2.2
    assert sensors["left"]["in_fit_share"] == 1.0 and sensors["right"]["longest_out_of_fit_s"] == 0.0
    keys = [row.key for row in rows_for([a])]
    assert "sensors.centre.longest_out_of_fit_s" in keys
    assert keys.index("sensors.left.longest_out_of_fit_s") < keys.index("sensors.centre.longest_out_of_fit_s") \
        < keys.index("sensors.right.longest_out_of_fit_s")
