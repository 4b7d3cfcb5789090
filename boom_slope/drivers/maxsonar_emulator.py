"""A MaxSonar-style ultrasonic sensor on a pseudo-terminal: try the ultrasonic driver without hardware.

    python -m boom_slope.drivers.maxsonar_emulator --link /tmp/sonar_left --range 0.8 \\
        --amplitude 0.1 --period 4
    ultrasonic_driver --ros-args -p device:=/tmp/sonar_left

It sends `R####\\r` frames at `--rate` for a target at `--range` (+ a sine of `--amplitude` and
`--period`, + Gaussian `--noise`), with the device's quantisation and codes; `--garbage` corrupts
that fraction of frames. The tests use `MaxSonarEmulator` directly, with unplug and replug.
"""
from __future__ import annotations

import argparse
import math
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

from boom_slope.drivers.maxbotix import MaxSonarDevice, MaxSonarSpec
from boom_slope.drivers.pty_port import PtyEmulator, PtyPort


class MaxSonarEmulator(PtyEmulator):
    """Sends frames for `range_fn(t)` (metres, None = no target; t from the emulator's start) at
    `rate` Hz from a thread. `silent = True` models a powered sensor that sends nothing."""

    thread_name = "maxsonar-emulator"

    def __init__(self, range_fn: Callable[[float], float | None], link: str | Path | None = None,
                 rate: float = 7.5, spec: MaxSonarSpec | None = None, noise: float = 0.0,
                 garbage: float = 0.0, seed: int = 0, device: MaxSonarDevice | None = None):
        if not rate > 0:
            raise ValueError(f"rate must be > 0 Hz, got {rate!r}")
        self.device = device or MaxSonarDevice(spec)
        self.port = PtyPort(link, self.device.spec.baudrate, seed=seed)
        self.range_fn = range_fn
        self.rate = rate
        self.noise = noise
        self.garbage = garbage
        self.silent = False
        self.frames_sent = 0
        self.frames_corrupted = 0
        self._rng = self.port.rng
        self._init_thread()

    def frame_at(self, t: float) -> bytes:
        value = self.range_fn(t)
        if value is not None and self.noise > 0 and math.isfinite(value):
            value += float(self._rng.normal(0.0, self.noise))
        frame = self.device.frame(value)
        if self.garbage > 0 and self._rng.random() < self.garbage:
            self.frames_corrupted += 1
            frame = self._corrupt(frame)
        return frame

    def _corrupt(self, frame: bytes) -> bytes:
        """One of the faults a field line shows: a flipped byte, a lost byte, or inserted noise."""
        data = bytearray(frame)
        kind = int(self._rng.integers(0, 3))
        i = int(self._rng.integers(0, len(data)))
        if kind == 0:
            data[i] ^= 1 << int(self._rng.integers(0, 8))
        elif kind == 1:
            del data[i]
        else:
            data[i:i] = bytes(self._rng.integers(0, 256, size=int(self._rng.integers(1, 4)), dtype="u1"))
        return bytes(data)

    def _run(self) -> None:
        period = 1.0 / self.rate
        next_t = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            if now < next_t:
                self._stop.wait(next_t - now)
                continue
            next_t += period
            if next_t < now:  # fell behind (a loaded machine): skip, as a free-running sensor would
                next_t = now + period
            if self.silent or not self.port.plugged:
                continue
            self.port.write(self.frame_at(now - self._t0))
            self.frames_sent += 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m boom_slope.drivers.maxsonar_emulator",
                                     description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--link", help="stable path (symlink) to create for the pty, e.g. /tmp/sonar_left")
    parser.add_argument("--range", type=float, default=0.8, help="mean range to the ground [m]")
    parser.add_argument("--amplitude", type=float, default=0.0, help="sine amplitude added to the range [m]")
    parser.add_argument("--period", type=float, default=4.0, help="sine period [s]")
    parser.add_argument("--noise", type=float, default=0.0, help="Gaussian noise, standard deviation [m]")
    parser.add_argument("--rate", type=float, default=7.5, help="frames per second")
    parser.add_argument("--garbage", type=float, default=0.0, help="fraction of frames to corrupt (0..1)")
    parser.add_argument("--no-target-mm", type=int, default=5000, help="no-echo code (9999 on 10 m models)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    def range_fn(t: float) -> float:
        return args.range + args.amplitude * math.sin(2 * math.pi * t / args.period)

    emulator = MaxSonarEmulator(range_fn, link=args.link, rate=args.rate, noise=args.noise,
                                garbage=args.garbage, seed=args.seed,
                                spec=MaxSonarSpec(no_target_mm=args.no_target_mm))
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    emulator.start()
    print(f"MaxSonar emulator on {emulator.port.slave_name}"
          + (f" (link {args.link})" if args.link else "") + ", 9600 8N1; Ctrl-C to stop", flush=True)
    while not stop.wait(0.5):
        pass
    emulator.stop()
    print(f"sent {emulator.frames_sent} frames ({emulator.frames_corrupted} corrupted)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
