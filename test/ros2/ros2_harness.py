"""Helpers of the conformance suite: run `ros2 ...` to completion or in the background."""
from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

# `ros2 <verb> <sub-verb>` calls that answer through a node's services and may be asked twice (see
# Tool.__call__; a lifecycle transition may not: the second would be refused after a lost reply)
RETRIED_VERBS = {("ros2", "param", verb) for verb in ("get", "set", "load", "dump", "list", "describe")} | {
    ("ros2", "service", "call"), ("ros2", "lifecycle", "get"), ("ros2", "lifecycle", "list")}


class Tool:
    """Runs `ros2 ...` (and the install's other commands) to completion or in the background."""

    def __init__(self, env: dict[str, str], tmp: Path):
        self.env = env
        self.tmp = tmp
        self.background: list[Background] = []

    def __call__(self, *args: str, timeout: float = 120.0, check: bool = False) -> subprocess.CompletedProcess:
        # The ros2 verbs that call a node's services wait for the reply without a timeout, and on a loaded
        # machine Fast DDS can drop a reply the server wrote before it matched the client's reader
        # (ros2/rmw_fastrtps#842: "failed to send response (timeout)"): such a call hangs forever. They
        # are asked again, as a user would press Ctrl-C and retype; each of those calls is idempotent,
        # and a node that really hangs hangs every attempt.
        attempts = 3 if tuple(args[:3]) in RETRIED_VERBS else 1
        for attempt in range(1, attempts + 1):
            try:
                out = subprocess.run(list(args), capture_output=True, text=True, env=self.env, timeout=timeout,
                                     cwd=self.tmp)
                break
            except subprocess.TimeoutExpired:
                if attempt == attempts:
                    raise
                print(f"[ros2_harness] {' '.join(args)} timed out after {timeout:g} s (attempt {attempt} of "
                      f"{attempts}: a lost service reply, ros2/rmw_fastrtps#842); asked again", flush=True)
        if check and out.returncode != 0:
            raise AssertionError(f"{' '.join(args)} exited {out.returncode}:\n{out.stdout}\n{out.stderr}")
        return out

    def start(self, *args: str) -> Background:
        proc = Background(list(args), self.env, self.tmp)
        self.background.append(proc)
        return proc

    def stop_all(self) -> None:
        for proc in reversed(self.background):
            proc.stop()


class Background:
    """A command in its own process group (ros2 run / ros2 launch and their children), its output
    in a file; stopped as Ctrl-C would, with SIGINT to the group."""

    def __init__(self, args: list[str], env: dict[str, str], cwd: Path):
        self.args = args
        self.log = cwd / f"{Path(args[0]).name}-{'-'.join(a for a in args[1:4] if '/' not in a)}-{id(self)}.log"
        self._out = open(self.log, "w")
        self.popen = subprocess.Popen(args, stdout=self._out, stderr=subprocess.STDOUT, env=env, cwd=cwd,
                                      start_new_session=True)

    def output(self) -> str:
        if not self._out.closed:
            self._out.flush()
        return self.log.read_text(errors="replace")

    def alive(self) -> bool:
        return self.popen.poll() is None

    def wait(self, timeout: float) -> int | None:
        try:
            return self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, timeout: float = 20.0) -> int:
        if self.popen.poll() is None:
            try:
                os.killpg(self.popen.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
            if self.wait(timeout) is None:
                os.killpg(self.popen.pid, signal.SIGKILL)
                self.popen.wait()
        self._out.close()
        return self.popen.returncode


def poll(condition, timeout: float, what: str, interval: float = 0.5):
    """Wait until `condition()` is truthy (returned), or fail saying what was awaited."""
    deadline = time.monotonic() + timeout
    last = None
    while time.monotonic() < deadline:
        last = condition()
        if last:
            return last
        time.sleep(interval)
    raise AssertionError(f"timed out after {timeout:g} s waiting for {what} (last: {last!r})")


def wait_for_nodes(tool: Tool, names: list[str], timeout: float = 90.0, watch: Background | None = None):
    def listed():
        if watch is not None and not watch.alive():
            raise AssertionError(f"{' '.join(watch.args)} ended ({watch.popen.returncode}):\n{watch.output()[-3000:]}")
        # no daemon: no stale cache; 2 s of discovery (0.5 s misses nodes on a loaded machine)
        out = tool("ros2", "node", "list", "--no-daemon", "--spin-time", "2", timeout=60).stdout.split()
        return set(names) <= set(out) and out
    return poll(listed, timeout, f"nodes {names}", interval=1.0)
