"""End-to-end latency of the node graph, from a range sample's stamp to the actuator command it
caused, and the controller's loop jitter, beside the raw one-way rclpy latency between two
processes measured in the same run.

The real nodes run as their own processes on wall-clock time: two ultrasonic drivers (sim backend:
their bytes arrive on ByteFrame topics), the roll estimator and the slope controller (lab_cable's
default design, in AUTO). This process plays the devices: it sends each sensor's MaxSonar frames at
10 Hz, stamped when they leave, and the actuator's state at 25 Hz, and it receives the commands.
Hops on the way: bench -> driver -> estimator -> controller -> bench (4). The controller is a sampled
loop (its design assumes a fixed rate); with `command_on_estimate` (the default) it sends the next
tick's command as soon as an estimate arrives, so the latency is the transport alone, not the
transport plus a wait of up to a period. Goals: end-to-end p99 <= 2 x hops x raw p99, and the same
for the transport part (the estimate's 3 hops, scaled to 4).

    .venv/bin/python bench/bench_graph.py [--seconds 20]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("ROS_DOMAIN_ID", str(150 + os.getpid() % 80))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import rclpy
from rclpy.executors import SingleThreadedExecutor

BIN = Path(sys.executable).parent
HOPS = 4

RELAY = """
import rclpy, sys
from boom_slope_msgs.msg import ByteFrame
from boom_slope.nodes.runtime import RELIABLE_QOS
rclpy.init()
node = rclpy.create_node('latency_relay')
pub = node.create_publisher(ByteFrame, '/bench/pong', RELIABLE_QOS)
node.create_subscription(ByteFrame, '/bench/ping', pub.publish, RELIABLE_QOS)
try:
    rclpy.spin(node)
except BaseException:
    pass
"""


def wall_now(node) -> float:
    return node.get_clock().now().nanoseconds * 1e-9


def stamp_s(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def stats(values) -> str:
    v = np.asarray(values) * 1e3
    return f"p50 {np.percentile(v, 50):.2f} ms, p99 {np.percentile(v, 99):.2f} ms, n {v.size}"


class Spinner:
    def __init__(self, node):
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(node)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        while not self.stop.is_set():
            self.executor.spin_once(timeout_sec=0.01)

    def close(self):
        self.stop.set()
        self.thread.join(2)


def raw_latency(node, seconds: float) -> np.ndarray:
    from boom_slope_msgs.msg import ByteFrame

    from boom_slope.nodes.runtime import RELIABLE_QOS

    relay = subprocess.Popen([sys.executable, "-c", RELAY])
    pub = node.create_publisher(ByteFrame, "/bench/ping", RELIABLE_QOS)
    rtts: list[float] = []
    node.create_subscription(ByteFrame, "/bench/pong", lambda m: rtts.append(wall_now(node) - stamp_s(m.header.stamp)),
                             RELIABLE_QOS)
    try:
        deadline = time.monotonic() + 30
        while pub.get_subscription_count() == 0 or node.count_publishers("/bench/pong") == 0:
            if time.monotonic() > deadline:
                raise RuntimeError("the relay process did not connect")
            time.sleep(0.05)
        time.sleep(0.5)
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            msg = ByteFrame(data=list(b"R1000\r"))
            msg.header.stamp = node.get_clock().now().to_msg()
            pub.publish(msg)
            time.sleep(0.02)
        time.sleep(0.2)
    finally:
        relay.terminate()
        relay.wait(5)
    return np.asarray(rtts) / 2.0  # one way


def graph_latency(node, seconds: float, workdir: Path):
    from boom_slope_msgs.msg import ActuatorCommand, BoomRoll, ByteFrame, ControllerStatus
    from boom_slope_msgs.srv import SetMode
    from sensor_msgs.msg import JointState

    from boom_slope.commands.sim import default_controller_file
    from boom_slope.config import preset_path
    from boom_slope.nodes.runtime import RELIABLE_QOS, SENSOR_QOS
    from boom_slope.sim.scenario import load_scenario

    preset = preset_path("lab_cable")
    design = default_controller_file(preset, load_scenario("slanted_step"), workdir / "controller.yaml")
    common = ["--params-file", str(preset), "-r", "__ns:=/boom"]
    procs = []
    for exe, extra in (("ultrasonic_driver", ["-r", "__node:=ultrasonic_left", "-p", "side:=left", "-p", "backend:=sim"]),
                       ("ultrasonic_driver", ["-r", "__node:=ultrasonic_right", "-p", "side:=right", "-p", "backend:=sim"]),
                       ("roll_estimator", []),
                       ("slope_controller", ["--params-file", str(design)])):
        procs.append(subprocess.Popen([str(BIN / exe), "--ros-args", *common, *extra],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    raw = {s: node.create_publisher(ByteFrame, f"/boom/sim/ultrasonic/{s}/raw", SENSOR_QOS) for s in ("left", "right")}
    joint = node.create_publisher(JointState, "/boom/actuator/state", RELIABLE_QOS)
    first_command: dict[float, float] = {}
    statuses: list[tuple[float, float]] = []
    estimates: list[float] = []

    def on_command(msg):
        first_command.setdefault(stamp_s(msg.header.stamp), wall_now(node))

    node.create_subscription(ActuatorCommand, "/boom/actuator/command", on_command, RELIABLE_QOS)
    node.create_subscription(ControllerStatus, "/boom/controller/status",
                             lambda m: statuses.append((stamp_s(m.header.stamp), m.loop_period, m.mode)),
                             RELIABLE_QOS)
    node.create_subscription(BoomRoll, "/boom/roll/estimate",
                             lambda m: estimates.append(wall_now(node) - stamp_s(m.header.stamp)) if m.valid else None,
                             RELIABLE_QOS)
    try:
        deadline = time.monotonic() + 60
        while any(p.get_subscription_count() == 0 for p in raw.values()) or joint.get_subscription_count() == 0 \
                or node.count_publishers("/boom/actuator/command") == 0:
            if time.monotonic() > deadline:
                raise RuntimeError("the graph did not connect within 60 s")
            time.sleep(0.1)
        client = node.create_client(SetMode, "/boom/controller/set_mode")
        client.wait_for_service(timeout_sec=10)
        t0 = time.monotonic()
        next_ping = {"left": t0, "right": t0 + 0.05}  # unsynchronised sensors, as on the machine
        next_state = t0
        mode_set = False
        end = t0 + seconds + 2.0
        while time.monotonic() < end:
            now = time.monotonic()
            for side, due in next_ping.items():
                if now >= due:
                    height_mm = 1000 + int(20 * np.sin(now))
                    msg = ByteFrame(data=list(f"R{height_mm:04d}\r".encode()))
                    msg.header.stamp = node.get_clock().now().to_msg()
                    raw[side].publish(msg)
                    next_ping[side] = due + 0.1
            if now >= next_state:
                joint.publish(JointState(name=["boom_tilt_actuator"], position=[0.0], velocity=[0.0]))
                next_state += 0.04
            if not mode_set and now > t0 + 1.5:  # a fresh estimate exists: ask for AUTO
                client.call_async(SetMode.Request(mode=SetMode.Request.MODE_AUTO))
                mode_set = True
            time.sleep(0.001)
    finally:
        for p in procs:
            p.send_signal(2)
        for p in procs:
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                p.kill()
    # in AUTO only: before it (OFF, HOLD) a command holds the actuator and answers an estimate at the
    # next tick, which is not the loop's latency
    auto = [t for t, _p, mode in statuses if mode == ControllerStatus.MODE_AUTO]
    if not auto:
        raise RuntimeError("the controller never reached AUTO")
    settled = [s for s in sorted(first_command) if s > auto[0] + 0.1]
    e2e = np.array([first_command[s] - s for s in settled])
    periods = np.array([p for _t, p, _m in statuses[10:] if p > 0])
    return e2e, np.asarray(estimates[10:]), periods


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=20.0)
    args = parser.parse_args()
    rclpy.init()
    node = rclpy.create_node("bench_graph")
    spinner = Spinner(node)
    try:
        raw = raw_latency(node, min(10.0, args.seconds))
        with tempfile.TemporaryDirectory() as tmp:
            e2e, estimate, periods = graph_latency(node, args.seconds, Path(tmp))
    finally:
        spinner.close()
        node.destroy_node()
        rclpy.shutdown()
    rate_period = float(np.median(periods))
    transport = estimate  # three hops: bench -> driver -> estimator -> bench
    raw_p99 = float(np.percentile(raw, 99))
    e2e_p99 = float(np.percentile(e2e, 99))
    print(f"raw_one_way_latency: {stats(raw)}")
    print(f"estimate_latency_3_hops: {stats(estimate)}")
    print(f"end_to_end_latency_range_to_command: {stats(e2e)}")
    print(f"controller_period_median_ms: {rate_period * 1e3:.2f}")
    print(f"controller_jitter_std_ms: {np.std(periods) * 1e3:.3f}")
    print(f"controller_jitter_p99_ms: {np.percentile(np.abs(periods - rate_period), 99) * 1e3:.3f}")
    # transport part of the end-to-end path: the estimate's 3 hops measured, plus one more hop
    transport_p99 = float(np.percentile(transport, 99)) * HOPS / 3.0
    goal = 2.0 * HOPS * raw_p99
    print(f"transport_latency_p99_ms (4 hops, scaled from the 3 measured): {transport_p99 * 1e3:.2f}")
    print(f"goal_p99_ms (2 x {HOPS} hops x raw p99): {goal * 1e3:.2f}")
    print(f"transport_p99_over_goal: {transport_p99 / goal:.2f}")
    print(f"end_to_end_p99_over_goal: {e2e_p99 / goal:.2f}")
    ratio = e2e_p99 / goal
    # the goal is on the end-to-end p99: the controller answers an estimate at once (its
    # command_on_estimate, the default) instead of at its next tick, up to a period later
    print(f"goal_end_to_end_p99: {'met' if ratio <= 1.0 else 'missed'} ({ratio:.2f} of the goal; "
          f"a wait for the loop's next tick would add up to {rate_period / goal:.2f} of it)")
    print(f"goal_transport_p99: {'met' if transport_p99 <= goal else 'missed'} ({transport_p99 / goal:.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
