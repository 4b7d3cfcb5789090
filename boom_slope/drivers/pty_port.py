"""A pseudo-terminal standing in for a USB serial adapter, for the device emulators.

The driver opens the slave side like any serial port; the emulator holds the master side. A
stable `link` (a symlink, as udev makes /dev/serial/by-id/...) points at the current slave, so
that unplugging (closing the pty: the driver's reads fail) and replugging (a new pty, the link
moved to it) look to the driver like a real adapter going away and coming back.

The line speed the driver sets on its side is visible here (`host_baudrate`): a driver at the wrong
baud rate receives garbage, as it would from real hardware.
"""
from __future__ import annotations

import contextlib
import errno
import os
import termios
import threading
import time
import tty
from pathlib import Path
from typing import Self

import numpy as np

_SPEEDS = {getattr(termios, name): int(name[1:]) for name in dir(termios)
           if name.startswith("B") and name[1:].isdigit()}
_SPEED_CONSTANTS = {baud: const for const, baud in _SPEEDS.items()}


class PtyPort:
    """One pseudo-terminal 'serial adapter' at `baudrate`; thread-safe plug/unplug/read/write."""

    def __init__(self, link: str | Path | None = None, baudrate: int = 9600, seed: int = 0):
        if baudrate not in _SPEED_CONSTANTS:
            raise ValueError(f"baud rate {baudrate} is not a standard termios speed")
        self.link = Path(link) if link is not None else None
        self.baudrate = baudrate
        self.rng = np.random.default_rng(seed)
        self.bytes_dropped = 0  # written while nobody read them (buffer full)
        self.plugs = 0
        self._master: int | None = None
        self._slave: int | None = None
        self._slave_name: str | None = None
        self._lock = threading.RLock()

    @property
    def path(self) -> str:
        """What a driver opens: the stable link if there is one, else the current slave device."""
        if self.link is not None:
            return str(self.link)
        if self._slave_name is None:
            raise RuntimeError("the pty is not plugged in")
        return self._slave_name

    @property
    def slave_name(self) -> str | None:
        return self._slave_name

    @property
    def plugged(self) -> bool:
        return self._master is not None

    def plug(self) -> str:
        with self._lock:
            if self._master is not None:
                return self.path
            master, slave = os.openpty()
            tty.setraw(slave)  # no echo, no CR/LF translation before the driver configures it
            attrs = termios.tcgetattr(slave)
            attrs[4] = attrs[5] = _SPEED_CONSTANTS[self.baudrate]
            termios.tcsetattr(slave, termios.TCSANOW, attrs)
            os.set_blocking(master, False)
            self._master, self._slave, self._slave_name = master, slave, os.ttyname(slave)
            if self.link is not None:
                tmp = self.link.with_name(self.link.name + ".new")
                with contextlib.suppress(FileNotFoundError):
                    tmp.unlink()
                os.symlink(self._slave_name, tmp)
                os.replace(tmp, self.link)  # atomic: the link never points nowhere while plugged
            self.plugs += 1
            return self.path

    def unplug(self) -> None:
        with self._lock:
            if self.link is not None:
                with contextlib.suppress(FileNotFoundError):
                    self.link.unlink()
            for fd in (self._master, self._slave):
                if fd is not None:
                    with contextlib.suppress(OSError):
                        os.close(fd)
            self._master = self._slave = self._slave_name = None

    def host_baudrate(self) -> int | None:
        """The speed the host side has set (None when unplugged or not a standard speed)."""
        with self._lock:
            if self._slave is None:
                return None
            try:
                return _SPEEDS.get(termios.tcgetattr(self._slave)[5])
            except termios.error:
                return None

    def baud_matches(self) -> bool:
        host = self.host_baudrate()
        return host is None or host == self.baudrate

    def garble(self, data: bytes) -> bytes:
        """What a receiver at the wrong speed makes of `data`: as many random bytes as fit."""
        host = self.host_baudrate() or self.baudrate
        n = max(1, round(len(data) * host / self.baudrate))
        return bytes(self.rng.integers(0, 256, size=n, dtype=np.uint8))

    def read(self) -> bytes:
        with self._lock:
            if self._master is None:
                return b""
            try:
                data = os.read(self._master, 4096)
            except BlockingIOError:
                return b""
            except OSError as exc:
                if exc.errno == errno.EIO:  # nobody has the slave open right now
                    return b""
                raise
        if not self.baud_matches():
            return self.garble(data)
        return data

    def write(self, data: bytes) -> None:
        if not data:
            return
        if not self.baud_matches():
            data = self.garble(data)
        with self._lock:
            if self._master is None:
                return
            try:
                written = os.write(self._master, data)
            except BlockingIOError:
                written = 0
            except OSError as exc:
                if exc.errno != errno.EIO:
                    raise
                written = 0
            self.bytes_dropped += len(data) - written


class PtyEmulator:
    """A device behind a `PtyPort`, run by a thread: `start`, `stop`, `unplug`, `replug`, `path`.
    Subclasses set `self.port` and implement `_run` (loop until `self._stop` is set; time since the
    start is `time.monotonic() - self._t0`)."""

    thread_name = "pty-emulator"
    port: PtyPort

    def _init_thread(self) -> None:
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._t0 = time.monotonic()

    @property
    def path(self) -> str:
        return self.port.path

    def start(self) -> Self:
        self.port.plug()
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._run, name=self.thread_name, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        self.port.unplug()

    def unplug(self) -> None:
        self.port.unplug()

    def replug(self) -> str:
        return self.port.plug()

    def _run(self) -> None:
        raise NotImplementedError
