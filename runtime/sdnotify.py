"""systemd's notify protocol (sd_notify(3)) without a dependency.

A service of Type=notify gets $NOTIFY_SOCKET: a Unix datagram socket path, or an abstract
socket when it starts with '@' (the '@' stands for the leading NUL byte). Each message is
one datagram of newline-separated KEY=VALUE lines: READY=1, STOPPING=1, STATUS=..., 
WATCHDOG=1, MAINPID=... With WatchdogSec set, systemd also passes $WATCHDOG_USEC (and
$WATCHDOG_PID, which must be ours): the service pings WATCHDOG=1 at least that often or
is killed and restarted. Without $NOTIFY_SOCKET every call is a no-op, so `grip run`
behaves the same from a terminal.
"""
from __future__ import annotations

import logging
import os
import socket
from typing import Optional

log = logging.getLogger(__name__)


class Notifier:
    def __init__(self, address: Optional[str] = None) -> None:
        addr = os.environ.get("NOTIFY_SOCKET", "") if address is None else address
        self.address = addr
        self._sock: Optional[socket.socket] = None
        self.sent = 0
        self.failures = 0
        self._warned = False
        if addr and not (addr.startswith("/") or addr.startswith("@")):
            log.error("NOTIFY_SOCKET %r is neither a path nor an abstract name ('@...'); "
                      "systemd notifications are off", addr)
            self.address = ""

    @property
    def enabled(self) -> bool:
        return bool(self.address)

    def _target(self) -> str:
        return "\0" + self.address[1:] if self.address.startswith("@") else self.address

    def notify(self, *lines: str) -> bool:
        """Send KEY=VALUE lines as one datagram; False (logged once) if it did not go."""
        if not self.address:
            return False
        msg = "\n".join(lines).encode("utf-8", "replace")
        try:
            if self._sock is None:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
                self._sock.setblocking(False)  # never stall the event loop on it
            self._sock.sendto(msg, self._target())
        except OSError as exc:
            self.failures += 1
            if not self._warned:
                log.warning("sd_notify to %s failed: %s (further failures counted, not "
                            "logged)", self.address, exc)
                self._warned = True
            return False
        self.sent += 1
        return True

    def ready(self, status: str = "") -> bool:
        return self.notify("READY=1", *(("STATUS=" + _one_line(status),) if status else ()))

    def status(self, text: str) -> bool:
        return self.notify("STATUS=" + _one_line(text))

    def watchdog(self) -> bool:
        return self.notify("WATCHDOG=1")

    def extend_timeout(self, seconds: float) -> bool:
        """Ask systemd (>= 236) for `seconds` more of TimeoutStartSec / TimeoutStopSec."""
        return self.notify("EXTEND_TIMEOUT_USEC=%d" % int(seconds * 1e6))

    def stopping(self, status: str = "") -> bool:
        return self.notify("STOPPING=1", *(("STATUS=" + _one_line(status),) if status else ()))

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None


def _one_line(text: str) -> str:
    return " ".join(str(text).split())[:400]


def watchdog_interval(fallback_s: float = 0.0) -> float:
    """Seconds between WATCHDOG=1 pings: half of systemd's $WATCHDOG_USEC when it is set
    for this process, else `fallback_s` (0 = no pings)."""
    usec = os.environ.get("WATCHDOG_USEC", "")
    pid = os.environ.get("WATCHDOG_PID", "")
    if usec:
        if pid and pid != str(os.getpid()):
            return fallback_s     # meant for another process (we were exec'd by a wrapper)
        try:
            value = int(usec)
        except ValueError:
            log.error("WATCHDOG_USEC %r is not an integer; using %g s", usec, fallback_s)
            return fallback_s
        if value > 0:
            return value / 2e6
    return fallback_s
