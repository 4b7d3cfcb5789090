"""Start real boom_slope executables as processes and probe the graph from the test process."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

BIN = Path(sys.executable).parent


class NodeProcess:
    """One executable of the venv, started with its own stdout/stderr logs."""

    def __init__(self, executable: str, args: list[str], log_dir: Path, env: dict | None = None):
        self.executable = executable
        self.log_dir = Path(log_dir)
        self._out = open(self.log_dir / f"{executable}-{id(self)}.out", "w+")
        self._err = open(self.log_dir / f"{executable}-{id(self)}.err", "w+")
        full_env = dict(os.environ)
        full_env.update(env or {})
        # its own process group: what it starts (the graph's nodes under `boom-slope sim`) is stopped
        # with it, so that no node of one test lives on into the next on the same ROS domain
        self.popen = subprocess.Popen([str(BIN / executable), *args], stdout=self._out, stderr=self._err,
                                      env=full_env, start_new_session=True)
        self.returncode: int | None = None

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def stop(self, sig: int = signal.SIGINT, timeout: float = 5.0) -> int:
        """Send `sig` and wait; returns the exit code (killed with SIGKILL after the timeout: -9)."""
        if self.popen.poll() is None:
            self.popen.send_signal(sig)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait()
        self.returncode = self.popen.returncode
        kill_group(self.popen)
        return self.returncode

    def stdout(self) -> str:
        self._out.flush()
        return Path(self._out.name).read_text()

    def stderr(self) -> str:
        self._err.flush()
        return Path(self._err.name).read_text()


def kill_group(popen: subprocess.Popen) -> None:
    """SIGKILL what is left of the process group of a process started with start_new_session=True (the
    nodes a `boom-slope sim` started, when it was killed or left them): no node of one test lives on
    into the next on the same ROS domain."""
    try:
        os.killpg(popen.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def run_group(cmd: list[str], timeout: float, **kwargs: Any) -> subprocess.CompletedProcess:
    """subprocess.run(capture_output=True, text=True) in a process group of its own, the whole group
    killed at the end (on a timeout too, which then raises as run does)."""
    with subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                          **kwargs) as popen:
        try:
            out, err = popen.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            kill_group(popen)
            popen.communicate()
            raise
        finally:
            kill_group(popen)
    return subprocess.CompletedProcess(cmd, popen.returncode, out, err)


class ProbeNode:
    """An rclpy node with its own context and a background executor, for tests to talk to nodes."""

    def __init__(self, name: str = "test_probe"):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:
                if self._stop.is_set():
                    return
                raise

    def close(self) -> None:
        # the spin thread must be out of its wait set before the node goes: destroying a node that
        # another thread is waiting on crashes rclpy (a segfault in destroy_node, seen on Python 3.12
        # when a loaded machine kept the thread past a 2 s join)
        self._stop.set()
        self._thread.join(60.0)
        if self._thread.is_alive():
            raise RuntimeError("the probe's spin thread did not stop within 60 s; not destroying its node under it")
        self.executor.remove_node(self.node)
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.shutdown(context=self.context)

    def node_names(self) -> set[str]:
        """Fully-qualified names of the nodes discovered so far."""
        return {(ns.rstrip("/") + "/" + name) for name, ns in self.node.get_node_names_and_namespaces()}

    def wait_for_node(self, fqn: str, timeout: float = 10.0) -> None:
        wait_until(lambda: fqn in self.node_names(), timeout, f"node {fqn} in the graph")

    def call(self, srv_type, name: str, request, timeout: float = 10.0):
        """Call service `name` and return its response (fails the test when there is none)."""
        client = self.node.create_client(srv_type, name)
        assert client.wait_for_service(timeout_sec=timeout), f"service {name} not available"
        future = client.call_async(request)
        wait_until(future.done, timeout, f"a reply from {name}")
        return future.result()

    def subscribe(self, msg_type, topic: str, qos: Any = 10) -> list:
        """Collect every message on `topic` into the returned list."""
        received: list = []
        self.node.create_subscription(msg_type, topic, received.append, qos)
        return received


def wait_until(predicate: Callable[[], bool], timeout: float, what: str, period: float = 0.05) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(period)
    raise AssertionError(f"timed out after {timeout:.1f} s waiting for {what}")
