"""Shared by the service tests (tests/test_app_*.py, tests/test_shell_*.py): a sim-backend
config, a `grip run` subprocess, a datagram NOTIFY_SOCKET listener."""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from typing import Callable, List, Optional, Tuple

from runtime.config import Settings

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def sim_settings(tmp: str, **service) -> Settings:
    s = Settings()
    s.hardware.backend = "sim"
    s.sim.scene_seed = 1
    s.sim.noise = False
    s.hardware.imu.calibration_s = 0.5
    s.hardware.camera.width, s.hardware.camera.height = 160, 120
    s.hardware.camera.fps = 5.0
    s.service.state_dir = os.path.join(tmp, "state")
    s.shell.socket_path = os.path.join(tmp, "shell.sock")
    for k, v in service.items():
        setattr(s.service, k, v)
    return s


def write_config(tmp: str, extra: str = "", shell_extra: str = "") -> str:
    path = os.path.join(tmp, "grip.toml")
    with open(path, "w") as fh:
        fh.write("""
[hardware]
backend = "sim"
[hardware.imu]
calibration_s = 0.5
[hardware.camera]
width = 160
height = 120
fps = 5.0
[sim]
scene_seed = 1
noise = false
[shell]
socket_path = "%s"
%s
[service]
state_dir = "%s"
%s
""" % (os.path.join(tmp, "shell.sock"), shell_extra, os.path.join(tmp, "state"), extra))
    return path


class Service:
    """`python -m runtime run --config FILE` in a subprocess, its log in a file."""

    def __init__(self, config: str, log_path: str, env: Optional[dict] = None) -> None:
        e = dict(os.environ)
        e["PYTHONPATH"] = ROOT + os.pathsep + e.get("PYTHONPATH", "")
        for k in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID", "STATE_DIRECTORY"):
            e.pop(k, None)
        e.update(env or {})
        self.log_path = log_path
        self._log = open(log_path, "ab")
        self.proc = subprocess.Popen([sys.executable, "-m", "runtime", "run", "--config",
                                      config], stdout=self._log, stderr=subprocess.STDOUT,
                                     env=e, cwd=ROOT)

    def log(self) -> str:
        with open(self.log_path, "r", errors="replace") as fh:
            return fh.read()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def terminate(self, timeout: float = 60.0) -> int:
        if self.alive():
            self.proc.send_signal(signal.SIGTERM)
        try:
            return self.proc.wait(timeout)
        finally:
            self._log.close()

    def kill9(self) -> None:
        self.proc.kill()
        self.proc.wait(30)
        self._log.close()


def wait_for(pred: Callable[[], bool], timeout: float, what: str, service=None) -> None:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if pred():
            return
        if service is not None and not service.alive():
            raise AssertionError("service exited (%s) while waiting for %s:\n%s"
                                 % (service.proc.returncode, what, service.log()[-3000:]))
        time.sleep(0.1)
    raise AssertionError("timed out after %.0f s waiting for %s%s" % (
        timeout, what, (":\n" + service.log()[-3000:]) if service is not None else ""))


class NotifyListener:
    """A real NOTIFY_SOCKET: a bound datagram socket, read by a thread, messages stamped."""

    def __init__(self, path: str) -> None:
        self.path = path
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(path)
        self.sock.settimeout(0.1)
        self.messages: List[Tuple[float, str]] = []
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(65536)
            except socket.timeout:
                continue
            except OSError:
                return
            with self._lock:
                self.messages.append((time.monotonic(), data.decode()))

    def snapshot(self) -> List[Tuple[float, str]]:
        with self._lock:
            return list(self.messages)

    def lines(self) -> List[Tuple[float, str]]:
        return [(t, line) for t, m in self.snapshot() for line in m.split("\n")]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.sock.close()
