"""A Jrk G2-style motor controller driving a small geared motor with a potentiometer, on a
pseudo-terminal: try the actuator driver without hardware.

    python -m boom_slope.drivers.jrk_emulator --link /tmp/jrk --baud 9600
    actuator_driver --ros-args -p device:=/tmp/jrk

The emulator answers the driver's bytes with `JrkDevice` (the same core the simulator uses) and
moves the feedback with `ServoMotorModel`. The tests use `JrkEmulator` directly: unplug, replug,
`responding = False` (a controller that stops answering), `answer_faults` (a function that may
drop, add or flip bytes of each answer on its way to the host), error conditions through `device`.

Like a Jrk set up as the README says, the emulated device has its serial timeout on (0.2 s, its
error enabled: no command for that long stops the motor), so that a killed driver stops it, and
requires the CRC-7 byte on every command (`--no-crc` plays a Jrk without "Enable CRC").
"""
from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from pathlib import Path

from boom_slope.drivers.jrk import DEFAULT_DEVICE_NUMBER
from boom_slope.drivers.jrk_device import JrkDevice, JrkSettings
from boom_slope.drivers.pty_port import PtyEmulator, PtyPort
from boom_slope.drivers.servo_motor import ServoMotorModel

CONFIGURED_SERIAL_TIMEOUT = 0.2  # s: what the README asks to set in the Jrk


class JrkEmulator(PtyEmulator):
    """`device` (JrkDevice) + `motor` (ServoMotorModel) behind a pty, stepped every `period` s by a
    thread. Hold `lock` to read or change `device` and `motor` from another thread."""

    thread_name = "jrk-emulator"

    def __init__(self, link: str | Path | None = None, baudrate: int = 9600,
                 device: JrkDevice | None = None, motor: ServoMotorModel | None = None,
                 period: float = 0.001, seed: int = 0):
        self.device = device or JrkDevice(crc=True, settings=JrkSettings(serial_timeout=CONFIGURED_SERIAL_TIMEOUT))
        self.motor = motor or ServoMotorModel(counts=float(self.device.feedback))
        self.port = PtyPort(link, baudrate, seed=seed)
        self.period = period
        self.responding = True
        self.answer_faults = None  # callable(bytes) -> bytes, applied to every answer
        self.lock = threading.Lock()
        self.bytes_received = 0
        self._init_thread()

    def _run(self) -> None:
        last = time.monotonic() - self._t0
        while not self._stop.is_set():
            t = time.monotonic() - self._t0
            data = self.port.read()
            with self.lock:
                if data:
                    self.bytes_received += len(data)
                    answer = self.device.receive(data, t)
                    if answer and self.answer_faults is not None:
                        answer = self.answer_faults(answer)
                    if answer and self.responding:
                        self.port.write(answer)
                duty = self.device.update(t)
                self.device.set_feedback(self.motor.step(t - last, duty))
            last = t
            self._stop.wait(self.period)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m boom_slope.drivers.jrk_emulator",
                                     description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--link", help="stable path (symlink) to create for the pty, e.g. /tmp/jrk")
    parser.add_argument("--baud", type=int, default=9600, help="the emulated Jrk's baud rate")
    parser.add_argument("--device-number", type=int, default=DEFAULT_DEVICE_NUMBER,
                        help="Pololu-protocol device number")
    parser.add_argument("--no-crc", action="store_true",
                        help="do not require the CRC-7 byte on commands (the driver then needs -p crc:=false)")
    parser.add_argument("--feedback", type=int, default=2048, help="potentiometer counts at start")
    parser.add_argument("--max-speed", type=float, default=1500.0, help="motor speed at full duty [counts/s]")
    parser.add_argument("--serial-timeout", type=float, default=CONFIGURED_SERIAL_TIMEOUT,
                        help="stop the motor when no command for this long [s] (0: off, as a Jrk fresh from "
                             "the factory; the driver then refuses it unless require_serial_timeout:=false)")
    args = parser.parse_args(argv)
    device = JrkDevice(args.device_number, crc=not args.no_crc, feedback=args.feedback,
                       settings=JrkSettings(serial_timeout=args.serial_timeout))
    emulator = JrkEmulator(args.link, args.baud, device,
                           ServoMotorModel(max_speed=args.max_speed, counts=float(args.feedback)))
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    emulator.start()
    print(f"Jrk G2 emulator on {emulator.port.slave_name}" + (f" (link {args.link})" if args.link else "")
          + f", {args.baud} 8N1, device number {args.device_number}; Ctrl-C to stop", flush=True)
    while not stop.wait(0.5):
        pass
    emulator.stop()
    with emulator.lock:
        print(f"target {device.target}, feedback {device.feedback}, {device.stats}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
