"""`boom-slope record` on a busy machine: at twice the simulated graph's message rate, with a CPU hog
on every core, how far behind the recorder takes messages off the middleware (backlog: a message's
receive stamp in the bag minus its publish stamp), whether it loses any, and how much data a SIGKILL
costs once the bag is repaired with `boom-slope record --recover`.

This process publishes BoomRoll messages (their sequence number in `rejected_left`, their publish
time in the header) on one topic per stream of the graph, at twice its rate: the graph sends about
485 messages a second (100 Hz /clock; 50 Hz sim/state, commands, controller status, actuator state,
sim/actuator/raw_in and raw_out; 10 Hz per sensor frame, range and estimate, commands on estimates;
diagnostics), so about 970 here. Goals: backlog p99 <= 0.2 s, no message lost after the recorder's
subscription matched, at most 1 s of data lost to a SIGKILL (the newest message recovered against the
kill time), and the bag's metadata.yaml after --recover agreeing with the file. Also printed: the
backlog of the same recorder without the hog (the baseline of this run).

    .venv/bin/python bench/bench_recorder.py [--seconds 15] [--hogs N]
"""
from __future__ import annotations

import argparse
import multiprocessing
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("ROS_DOMAIN_ID", os.environ.get("BOOM_SLOPE_TEST_DOMAIN", str(150 + os.getpid() % 80)))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import rclpy

BIN = Path(sys.executable).parent
# stream -> messages a second in the graph (boom-slope sim at 100 Hz plant, 50 Hz loop, 10 Hz sensors)
GRAPH_RATES = {"clock": 100.0, "sim_state": 50.0, "command": 70.0, "status": 50.0, "actuator_state": 50.0,
               "raw_in": 50.0, "raw_out": 50.0, "sonar_raw": 20.0, "range": 20.0, "estimate": 20.0,
               "diagnostics": 5.0}
FACTOR = 2.0


def hog() -> None:
    while True:
        pass


class Publisher:
    def __init__(self):
        from boom_slope_msgs.msg import BoomRoll

        from boom_slope.nodes.runtime import RELIABLE_QOS

        self.node = rclpy.create_node("bench_recorder_load")
        self.cls = BoomRoll
        self.pubs = {name: self.node.create_publisher(BoomRoll, f"/bench/{name}", RELIABLE_QOS)
                     for name in GRAPH_RATES}
        self.seq = dict.fromkeys(GRAPH_RATES, 0)
        self.sent: dict[str, list[float]] = {name: [] for name in GRAPH_RATES}

    def matched(self) -> bool:
        return all(p.get_subscription_count() for p in self.pubs.values())

    def run(self, seconds: float, until_kill=None) -> float:
        """Publish every stream at FACTOR x its rate for `seconds` of wall time; returns the end time."""
        t0 = time.monotonic()
        due = {name: t0 for name in GRAPH_RATES}
        while True:
            now = time.monotonic()
            if now - t0 >= seconds or (until_kill is not None and until_kill(now - t0)):
                return time.time()
            for name, rate in GRAPH_RATES.items():
                while due[name] <= now:
                    msg = self.cls(rejected_left=self.seq[name], valid=True)
                    wall = time.time()
                    msg.header.stamp.sec, msg.header.stamp.nanosec = int(wall), int((wall % 1) * 1e9)
                    self.pubs[name].publish(msg)
                    self.sent[name].append(wall)
                    self.seq[name] += 1
                    due[name] += 1.0 / (FACTOR * rate)
            rclpy.spin_once(self.node, timeout_sec=0.0)
            time.sleep(0.002)


def start_recorder(bag: Path) -> subprocess.Popen:
    return subprocess.Popen([str(BIN / "boom-slope"), "record", "-o", str(bag), *[f"/bench/{n}" for n in GRAPH_RATES]],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def wait_matched(pub: Publisher, proc: subprocess.Popen, timeout: float = 60.0) -> None:
    end = time.monotonic() + timeout
    while not pub.matched():
        if proc.poll() is not None:
            raise SystemExit(f"recorder exited {proc.returncode}: {proc.stdout.read()}")
        if time.monotonic() > end:
            raise SystemExit("the recorder did not subscribe to every stream within 60 s")
        rclpy.spin_once(pub.node, timeout_sec=0.05)
    time.sleep(1.0)  # the match seen on the recorder's side too


def read(bag: Path) -> dict[str, list[tuple[int, float, float]]]:
    """stream -> [(seq, publish time, receive time)] from the bag."""
    from rosbags.highlevel import AnyReader

    from boom_slope.msgdefs import typestore

    out: dict[str, list] = {}
    with AnyReader([bag], default_typestore=typestore()) as reader:
        for conn, t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            out.setdefault(conn.topic.rsplit("/", 1)[-1], []).append(
                (msg.rejected_left, msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, t * 1e-9))
    return out


def backlog_run(pub: Publisher, bag: Path, seconds: float) -> tuple[np.ndarray, int, int]:
    proc = start_recorder(bag)
    wait_matched(pub, proc)
    first = dict(pub.seq)
    pub.run(seconds)
    last = dict(pub.seq)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=60)
    got = read(bag)
    lags, lost, expected = [], 0, 0
    for name in GRAPH_RATES:
        seqs = {s for s, _, _ in got.get(name, [])}
        want = set(range(first[name], last[name]))
        expected += len(want)
        lost += len(want - seqs)
        lags += [recv - sent for s, sent, recv in got.get(name, []) if s in want]
    return np.array(lags), lost, expected


def kill_run(pub: Publisher, bag: Path, seconds: float) -> tuple[float, str, bool]:
    proc = start_recorder(bag)
    wait_matched(pub, proc)
    pub.run(seconds)
    kill_time = time.time()
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    recovered = subprocess.run([str(BIN / "boom-slope"), "record", "--recover", str(bag)], capture_output=True,
                               text=True, check=True).stdout.strip()
    got = read(bag)
    newest = max(sent for rows in got.values() for _, sent, _ in rows)
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        agrees = reader.message_count == sum(len(rows) for rows in got.values())
    return kill_time - newest, recovered, agrees


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=15.0)
    parser.add_argument("--hogs", type=int, default=os.cpu_count() or 2)
    args = parser.parse_args()
    rclpy.init()
    pub = Publisher()
    scratch = Path(tempfile.mkdtemp(prefix="bench_recorder_"))
    print(f"recorder_message_rate: {FACTOR * sum(GRAPH_RATES.values()):.0f}")
    quiet, _, _ = backlog_run(pub, scratch / "quiet", args.seconds)
    print(f"recorder_backlog_p99_quiet_s: {np.percentile(quiet, 99):.4f}")
    hogs = [multiprocessing.Process(target=hog, daemon=True) for _ in range(args.hogs)]
    for h in hogs:
        h.start()
    try:
        lags, lost, expected = backlog_run(pub, scratch / "loaded", args.seconds)
        p99 = float(np.percentile(lags, 99))
        print(f"recorder_backlog_p50_loaded_s: {np.percentile(lags, 50):.4f}")
        print(f"recorder_backlog_p99_loaded_s: {p99:.4f}")
        print(f"recorder_backlog_p99_loaded_over_quiet: {p99 / max(np.percentile(quiet, 99), 1e-6):.2f}")
        print(f"recorder_messages_expected: {expected}")
        print(f"recorder_messages_lost: {lost}")
        lost_s, recovered, agrees = kill_run(pub, scratch / "killed", min(args.seconds, 8.0))
        print(f"recorder_sigkill_data_lost_s: {lost_s:.3f}")
        print(f"recorder_recover: {recovered}")
        print(f"recorder_recovered_metadata_agrees: {agrees}")
    finally:
        for h in hogs:
            h.terminate()
    ok = p99 <= 0.2 and lost == 0 and lost_s <= 1.0 and agrees
    print(f"recorder_goals_met: {ok}")
    pub.node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
