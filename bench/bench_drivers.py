"""Benchmarks of the drivers and the roll estimator; prints `name: value` lines.

Goals are ratios against what the same run measures or what the line allows:
* parser headroom: frames parsed per second over the frames a 9600-baud line can carry (160/s per
  sensor); goal >= 100, so two sensors cost well under 2 % of a core.
* parser cost per byte over a bare Python loop over the same bytes (the floor for pure Python).
* estimator: one range update plus one estimate, in microseconds, and the CPU share at two 10 Hz
  sensors; goal < 0.1 %.
* Jrk poll cycle (driver core + device core, bytes both ways) against the cycle budget at 25 Hz.
* detection times of the actuator driver (driver core + device core + motor on a simulated clock,
  9600 baud, 25 Hz): a corrupted answer (refused when it arrives, in answers), answers corrupted
  from then on until the ERROR that stops the motor, a mute device until the ERROR (goal <= 0.5 s),
  a blocked motor until the stall stop (stall_timeout 1 s), and, with a real `actuator_driver`
  process against the emulator on a pty, a SIGKILL until the device's own serial timeout (0.2 s)
  has stopped the motor (`--no-process` skips that one).

`--plot PATH` also draws the estimator on a synthetic drive (true heights -> the device's bytes ->
the parser -> the estimator), with outliers and dropouts, to PATH (PNG).
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from boom_slope.drivers.actuator import MODE_POSITION, ActuatorConfig, ActuatorDriverCore, byte_time
from boom_slope.drivers.jrk_device import JrkDevice, JrkSettings
from boom_slope.drivers.jrk_host import JrkHost
from boom_slope.drivers.maxbotix import BAUDRATE, FRAME_LENGTH, MaxSonarDevice, MaxSonarParser, frame_duration
from boom_slope.drivers.servo_motor import ServoMotorModel
from boom_slope.estimation.roll import RollEstimator, RollEstimatorConfig


def best_of(fn, repeats=5) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def bench_parser(rng) -> None:
    device = MaxSonarDevice()
    frames = [device.frame(r) for r in rng.uniform(0.2, 6.0, 20_000)]
    stream = bytearray(b"".join(frames))
    for i in rng.integers(0, len(stream), len(stream) // 100):  # 1 % of the bytes damaged
        stream[i] = int(rng.integers(0, 256))
    data = bytes(stream)
    chunks = [data[i:i + 64] for i in range(0, len(data), 64)]

    def parse():
        parser = MaxSonarParser()
        for chunk in chunks:
            parser.feed(chunk)
        return parser

    def byte_loop():
        n = 0
        for chunk in chunks:
            for _ in chunk:
                n += 1
        return n

    parse_s = best_of(parse)
    loop_s = best_of(byte_loop)
    parsed = parse().stats
    frames_per_s = (parsed.frames_good + parsed.frames_out_of_range) / parse_s
    line_rate = 1.0 / frame_duration(FRAME_LENGTH, BAUDRATE)
    print(f"parser.frames_per_s: {frames_per_s:.0f}")
    print(f"parser.bytes_per_s: {len(data) / parse_s:.0f}")
    print(f"parser.line_rate_frames_per_s: {line_rate:.0f}")
    print(f"parser.headroom_vs_line_rate: {frames_per_s / line_rate:.0f}")
    print("parser.headroom_goal: 100")
    print(f"parser.cost_vs_bare_byte_loop: {parse_s / loop_s:.1f}")
    print(f"parser.cpu_share_two_sensors_percent: {100 * 2 * line_rate / frames_per_s:.3f}")


def bench_estimator(rng) -> None:
    n = 20_000
    times = 0.05 * np.arange(n)
    heights = 0.8 + 0.1 * np.sin(times) + rng.normal(0, 0.005, n)
    sides = ["left", "right"] * (n // 2)

    def run():
        est = RollEstimator()
        for t, h, side in zip(times.tolist(), heights.tolist(), sides):
            est.update(side, h, t)
            est.estimate(t)

    def baseline():  # the arithmetic the estimate needs at the very least
        for t, h in zip(times.tolist(), heights.tolist()):
            math.atan2(h - 0.8, 3.6) + t

    cost = best_of(run, 3) / n
    base = best_of(baseline, 3) / n
    print(f"estimator.update_and_estimate_us: {cost * 1e6:.1f}")
    print(f"estimator.cost_vs_bare_atan2: {cost / base:.0f}")
    print(f"estimator.cpu_share_two_10Hz_sensors_percent: {100 * 20 * cost:.4f}")
    print("estimator.cpu_share_goal_percent: 0.1")


def bench_jrk_cycle() -> None:
    driver = ActuatorDriverCore(ActuatorConfig(), JrkHost())
    device = JrkDevice(settings=JrkSettings(serial_timeout=0.2))
    n = 5000

    def run():
        for k in range(n):
            t = 0.04 * k
            driver.core.command(MODE_POSITION, 0.1 * math.sin(t), 0.0, 1.0, t)
            answer = device.receive(driver.cycle(t), t)
            driver.receive(answer, t + 0.01)

    cost = best_of(run, 3) / n
    print(f"jrk.cycle_us: {cost * 1e6:.1f}")
    print(f"jrk.cycle_share_of_25Hz_budget_percent: {100 * cost * 25:.3f}")


def plot_estimator(path: Path, rng) -> None:
    """True ground and boom -> MaxSonar bytes (quantised, with faults) -> parser -> estimator."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cfg = RollEstimatorConfig()
    est = RollEstimator(cfg)
    device, parsers = MaxSonarDevice(), {"left": MaxSonarParser(), "right": MaxSonarParser()}
    rate, duration = 10.0, 30.0
    t = np.arange(0.0, duration, 1.0 / rate)
    boom_roll = 0.04 * np.sin(2 * np.pi * 0.45 * t)  # resonance-like swing
    slope = 0.06 * np.clip((t - 8.0) / 6.0, 0.0, 1.0)  # driving onto a side slope
    bump = np.where((t > 20.0) & (t < 22.0), 0.25, 0.0)  # a ridge under the right sensor
    truth = {
        "left": 0.8 + cfg.y_left * np.tan(boom_roll - slope),
        "right": 0.8 + cfg.y_right * np.tan(boom_roll - slope) - bump,
    }
    raw = {s: [] for s in parsers}
    accepted = {s: [] for s in parsers}
    est_t, est_roll, est_valid = [], [], []
    for k, tk in enumerate(t):
        for side in ("left", "right"):
            skew = 0.0 if side == "left" else 0.5 / rate  # unsynchronised sensors
            h = truth[side][k] + rng.normal(0, 0.004)
            if rng.random() < 0.15:
                continue  # dropout
            if rng.random() < 0.03:
                h += rng.choice([-1, 1]) * rng.uniform(0.2, 0.6)  # echo from the crop, multipath
            for reading in parsers[side].feed(device.frame(h)):
                value = reading.range_m()
                raw[side].append((tk + skew, value))
                if est.update(side, value, tk + skew):
                    accepted[side].append((tk + skew, value))
            e = est.estimate(tk + skew)
            est_t.append(tk + skew)
            est_roll.append(e.roll_to_ground)
            est_valid.append(e.valid)

    fig, axes = plt.subplots(3, 1, figsize=(10, 8.5), sharex=True, gridspec_kw={"height_ratios": [3, 3, 1]})
    for side, color in (("left", "tab:blue"), ("right", "tab:orange")):
        ax = axes[0]
        ax.plot(t, truth[side], color=color, lw=1.2, label=f"true height, {side}")
        at = {a for a, _ in accepted[side]}
        rejected = [(x, v) for x, v in raw[side] if x not in at and math.isfinite(v)]
        ax.plot([a for a, _ in accepted[side]], [v for _, v in accepted[side]], ".", color=color, ms=3)
        if rejected:
            ax.plot(*zip(*rejected), "x", color="red", ms=6)
    axes[0].plot([], [], ".", color="gray", label="accepted samples")
    axes[0].plot([], [], "x", color="red", label="rejected outliers")
    axes[0].set_ylabel("sensor height [m]")
    axes[0].legend(loc="upper left", ncol=2, fontsize=8)
    axes[0].set_title("Roll estimator on a synthetic drive: 15 % dropouts, 3 % outliers, a ridge at 20-22 s")
    true_roll = np.arctan2(truth["left"] - truth["right"], cfg.baseline)  # the ridge is ground too
    axes[1].plot(t, true_roll, color="black", lw=1.2, label="true roll to ground (from the true heights)")
    axes[1].plot(est_t, est_roll, color="tab:green", lw=1.0, label="estimate (valid samples)")
    axes[1].set_ylabel("roll to ground [rad]")
    axes[1].legend(loc="upper left", fontsize=8)
    axes[2].step(est_t, np.array(est_valid, dtype=float), where="post", color="tab:green")
    axes[2].set_yticks([0, 1], ["invalid", "valid"])
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    valid = np.array(est_valid)
    err = np.abs(np.array(est_roll)[valid] - np.interp(np.array(est_t)[valid], t, true_roll))
    print(f"plot.path: {path}")
    print(f"plot.valid_fraction: {valid.mean():.3f}")
    print(f"plot.roll_error_p95_rad: {np.percentile(err, 95):.4f}")
    print(f"plot.roll_error_max_rad: {err.max():.4f}")


def _simulated_driver(max_speed=1500.0):
    """Driver core, device and motor on one simulated clock; returns (step(duration, fault), parts)."""
    driver = ActuatorDriverCore(ActuatorConfig(), JrkHost(), byte_time=byte_time(9600))
    device = JrkDevice(feedback=2048, settings=JrkSettings(serial_timeout=0.2))
    motor = ServoMotorModel(counts=2048.0, max_speed=max_speed)
    driver.start(0.0)
    clock = {"t": 0.0, "next": 0.0}

    def run(duration, answers=lambda a: a, until=lambda: False):
        end = clock["t"] + duration
        while clock["t"] < end:
            t = clock["t"]
            if t >= clock["next"] - 1e-12:
                clock["next"] += 0.04
                driver.core.command(MODE_POSITION, 0.2, 0.0, 0.25, t)
                answer = answers(device.receive(driver.cycle(t), t))
                if answer:
                    driver.receive(answer, t + 0.015)
                if until():
                    return t
            clock["t"] = t + 0.001
            device.set_feedback(motor.step(0.001, device.update(clock["t"])))
        return math.nan

    return run, driver, device, motor


def bench_detection() -> None:
    def flip(answer):  # one bit of the scaled feedback
        return answer[:4] + bytes([answer[4] ^ 0x04]) + answer[5:] if len(answer) > 5 else answer

    run, driver, _, _ = _simulated_driver()
    run(1.0)
    refused = driver.host.stats.rejected
    published = driver.stats.states
    run(0.04, answers=flip)  # exactly one cycle's answers corrupted
    print(f"detect.corrupted_answers_refused: {driver.host.stats.rejected - refused}")
    print(f"detect.corrupted_answers_published: {driver.stats.states - published}")
    run(0.5)
    begin = _now(run, driver)
    fault_at = run(3.0, answers=flip, until=lambda: driver.fault is not None)
    print(f"detect.bad_answers_to_error_and_stop_s: {fault_at - begin:.3f}")

    run, driver, _, _ = _simulated_driver()
    run(1.0)
    begin = _now(run, driver)
    fault_at = run(3.0, answers=lambda a: b"", until=lambda: driver.fault is not None)
    print(f"detect.mute_device_to_error_and_stop_s: {fault_at - begin:.3f}")
    print("detect.mute_device_goal_s: 0.5")

    run, driver, _device, motor = _simulated_driver()
    run(0.3)
    motor.max_speed = 0.0  # blocked
    begin = _now(run, driver)
    stall_at = run(5.0, until=lambda: driver.core.stop_reason == "stall")
    print(f"detect.blocked_motor_to_stall_stop_s: {stall_at - begin:.3f}")
    print(f"detect.stall_timeout_s: {driver.config.stall_timeout:.3f}")


def _now(run, driver) -> float:
    """The simulated clock's time of the driver's last cycle."""
    return driver.core._last_step or 0.0


def bench_killed_driver() -> None:
    """SIGKILL a real actuator_driver process, time until the emulated device's serial timeout stops it."""
    import os
    import signal
    import subprocess
    import tempfile

    from boom_slope.drivers.jrk_emulator import CONFIGURED_SERIAL_TIMEOUT, JrkEmulator

    with tempfile.TemporaryDirectory() as tmp:
        emulator = JrkEmulator(Path(tmp) / "jrk", 9600, period=0.001)
        emulator.start()
        env = dict(os.environ)
        if "BOOM_SLOPE_TEST_DOMAIN" in env:
            env["ROS_DOMAIN_ID"] = env["BOOM_SLOPE_TEST_DOMAIN"]
        exe = Path(sys.executable).parent / "actuator_driver"
        proc = subprocess.Popen([str(exe), "--ros-args", "-p", f"device:={emulator.path}", "-p", "startup:=hold"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
        try:
            deadline = time.monotonic() + 60.0
            while time.monotonic() < deadline and not emulator.device.motor_enabled:
                time.sleep(0.01)
            if not emulator.device.motor_enabled:
                print("detect.killed_driver_to_motor_stop_s: nan")
                return
            time.sleep(0.5)
            proc.send_signal(signal.SIGKILL)
            killed = time.monotonic()
            while emulator.device.motor_enabled and time.monotonic() - killed < 10.0:
                time.sleep(0.001)
            print(f"detect.killed_driver_to_motor_stop_s: {time.monotonic() - killed:.3f}")
            print(f"detect.device_serial_timeout_s: {CONFIGURED_SERIAL_TIMEOUT:.3f}")
        finally:
            proc.kill()
            proc.wait()
            emulator.stop()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--plot", type=Path, default=None, help="also draw the estimator figure to this PNG")
    parser.add_argument("--no-process", action="store_true", help="skip the SIGKILL of a real driver process")
    args, _ = parser.parse_known_args(argv)
    rng = np.random.default_rng(2003)
    bench_parser(rng)
    bench_estimator(rng)
    bench_jrk_cycle()
    bench_detection()
    if not args.no_process:
        bench_killed_driver()
    if args.plot is not None:
        plot_estimator(args.plot, rng)
    return 0


if __name__ == "__main__":
    sys.exit(main())
