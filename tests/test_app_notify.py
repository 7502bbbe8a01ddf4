"""sd_notify over a real datagram socket: path and abstract addresses, the watchdog interval."""
from __future__ import annotations

import os
import socket
import uuid

import pytest

from runtime.sdnotify import Notifier, watchdog_interval


def _listener(address: str) -> socket.socket:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind("\0" + address[1:] if address.startswith("@") else address)
    s.settimeout(2.0)
    return s


def test_messages_arrive_as_one_datagram_each_on_a_path_socket(tmp_path):
    path = str(tmp_path / "notify.sock")
    sock = _listener(path)
    n = Notifier(path)
    assert n.ready("ready: idle") and n.watchdog() and n.status("a\nb   c")
    assert sock.recv(4096) == b"READY=1\nSTATUS=ready: idle"
    assert sock.recv(4096) == b"WATCHDOG=1"
    assert sock.recv(4096) == b"STATUS=a b c"        # a STATUS value stays one line
    assert n.extend_timeout(1.5)
    assert sock.recv(4096) == b"EXTEND_TIMEOUT_USEC=1500000"
    assert n.stopping("SIGTERM")
    assert sock.recv(4096) == b"STOPPING=1\nSTATUS=SIGTERM"
    assert n.sent == 5 and n.failures == 0
    n.close()
    sock.close()


def test_abstract_namespace_address():
    name = "@grip-test-%s" % uuid.uuid4().hex
    sock = _listener(name)
    n = Notifier(name)
    assert n.watchdog()
    assert sock.recv(4096) == b"WATCHDOG=1"
    sock.close()


def test_without_notify_socket_nothing_is_sent(monkeypatch):
    monkeypatch.delenv("NOTIFY_SOCKET", raising=False)
    n = Notifier()
    assert not n.enabled and not n.ready() and n.sent == 0


def test_an_unreachable_socket_is_counted_not_raised(tmp_path, caplog):
    n = Notifier(str(tmp_path / "nobody-listens.sock"))
    assert not n.watchdog() and not n.watchdog()
    assert n.failures == 2
    assert sum("sd_notify" in r.getMessage() for r in caplog.records) == 1  # logged once


def test_a_malformed_address_turns_notifications_off(caplog):
    n = Notifier("relative/path")
    assert not n.enabled and "NOTIFY_SOCKET" in caplog.text


@pytest.mark.parametrize("usec,pid,fallback,want", [
    ("5000000", None, 0.0, 2.5),          # half of WatchdogSec
    ("5000000", "1", 0.7, 0.7),           # meant for another process
    ("nonsense", None, 0.3, 0.3),
    (None, None, 0.4, 0.4),
    ("0", None, 0.0, 0.0),
])
def test_watchdog_interval(monkeypatch, usec, pid, fallback, want):
    for k, v in (("WATCHDOG_USEC", usec), ("WATCHDOG_PID", pid)):
        if v is None:
            monkeypatch.delenv(k, raising=False)
        else:
            monkeypatch.setenv(k, v)
    assert watchdog_interval(fallback) == pytest.approx(want)


def test_watchdog_pid_of_this_process_is_honoured(monkeypatch):
    monkeypatch.setenv("WATCHDOG_USEC", "1000000")
    monkeypatch.setenv("WATCHDOG_PID", str(os.getpid()))
    assert watchdog_interval(0.0) == pytest.approx(0.5)
