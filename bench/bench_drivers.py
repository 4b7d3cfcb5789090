"""Benchmarks of the drivers and the roll estimator; prints `name: value` lines.

Goals are ratios against what the same run measures or what the line allows:
* parser headroom: frames parsed per second over the frames a 9600-baud line can carry (160/s per
  sensor); goal >= 100, so two sensors cost well under 2 % of a core.
* parser cost per byte over a bare Python loop over the same bytes (the floor for pure Python).
* estimator: one range update plus one estimate, in microseconds, and the CPU share at two 10 Hz
  sensors; goal < 0.1 %.
* Jrk poll cycle (driver core + device core, bytes both ways) against the cycle budget at 25 Hz.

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

from boom_slope.drivers.actuator import MODE_POSITION, ActuatorConfig, ActuatorDriverCore
from boom_slope.drivers.jrk_device import JrkDevice
from boom_slope.drivers.jrk_host import JrkHost
from boom_slope.drivers.maxbotix import BAUDRATE, FRAME_LENGTH, MaxSonarDevice, MaxSonarParser, frame_duration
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
    device = JrkDevice()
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--plot", type=Path, default=None, help="also draw the estimator figure to this PNG")
    args, _ = parser.parse_known_args(argv)
    rng = np.random.default_rng(2003)
    bench_parser(rng)
    bench_estimator(rng)
    bench_jrk_cycle()
    if args.plot is not None:
        plot_estimator(args.plot, rng)
    return 0


if __name__ == "__main__":
    sys.exit(main())
