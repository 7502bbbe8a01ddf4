"""The debug shell against a running sim service (`grip run` over the HIL rig): every
command, bad commands, 20 clients at once, the client bound, a client that leaves
mid-command, and the socket's mode."""
from __future__ import annotations

import base64
import json
import os
import socket
import stat
import subprocess
import sys
import threading
import time

import pytest

from runtime.shell.client import ShellClient
from tests.service_helpers import ROOT, Service, wait_for, write_config

pytestmark = [pytest.mark.hil, pytest.mark.firmware, pytest.mark.timeout(400)]


@pytest.fixture(scope="module")
def service(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("shell")
    with socket.socket() as probe:        # a free port for the optional TCP listener
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    cfg = write_config(str(tmp), "persist_period_s = 0.0\n", "tcp_port = %d\n" % port)
    svc = Service(cfg, str(tmp / "service.log"))
    sock = str(tmp / "shell.sock")

    def up() -> bool:
        try:
            with ShellClient(sock, timeout=20) as c:
                return c.request("status")["data"]["healthy"]
        except OSError:
            return False
    try:
        wait_for(up, 180, "the service's shell", svc)
        yield svc, sock, port
    finally:
        code = svc.terminate()
        assert code == 0, svc.log()[-2000:]


def ask(sock: str, line: str) -> dict:
    with ShellClient(sock, timeout=60) as c:
        return c.request(line)


def cli(sock: str, *words: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=ROOT)
    return subprocess.run([sys.executable, "-m", "runtime", "shell", "--socket", sock] +
                          list(words), cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=120)


def wait_idle(sock: str, timeout: float = 60) -> dict:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        st = ask(sock, "status")["data"]
        if st["state"] == "idle" and not st["primitive"]:
            return st
        time.sleep(0.2)
    raise AssertionError("the service did not become idle: %s" % st)


def test_socket_mode_is_0660(service):
    _, sock, _ = service
    st = os.stat(sock)
    assert stat.S_ISSOCK(st.st_mode) and stat.S_IMODE(st.st_mode) == 0o660


def test_status_one_shot_json_and_help(service):
    _, sock, _ = service
    p = cli(sock, "status", "--json")
    assert p.returncode == 0, p.stderr
    data = json.loads(p.stdout)["data"]
    assert data["state"] == "idle" and data["healthy"] and data["problems"] == []
    assert set(data["pose"]) == {"x", "y", "theta_deg", "source"}
    p = cli(sock, "help")
    assert p.returncode == 0
    for name in ("status", "sensors", "map", "graph", "kg", "find", "goto", "stop", "teleop",
                 "trace", "log-level", "resume", "save"):
        assert name in p.stdout
    assert "teleop forward|back" in ask(sock, "help teleop")["text"]


def test_sensors_report_rates_values_and_devices(service):
    _, sock, _ = service
    r = ask(sock, "sensors")
    assert r["ok"]
    streams, devices = r["data"]["streams"], r["data"]["devices"]
    assert streams["lidar"]["rate_hz"] > 1 and streams["lidar"]["last"]["returns"] > 50
    assert streams["camera"]["count"] > 0 and streams["imu"]["rate_hz"] > 10
    assert devices["rp2040"]["state"] == "connected" and devices["lidar"]["state"] == "scanning"


def test_map_ascii_and_png(service, tmp_path):
    _, sock, _ = service
    r = ask(sock, "map --width 60")
    assert r["ok"] and "#" in r["text"] and "." in r["text"]
    assert r["data"]["resolution"] == pytest.approx(0.05)
    png = tmp_path / "map.png"
    p = cli(sock, "map", "--png", str(png))
    assert p.returncode == 0, p.stdout + p.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    r = ask(sock, "map --png")
    assert base64.b64decode(r["data"]["png_base64"])[:4] == b"\x89PNG"


def test_graph_kg_trace_log_level_save(service):
    _, sock, _ = service
    r = ask(sock, "graph")
    assert r["ok"] and "scene graph" in r["text"] and "nodes" in r["data"]
    r = ask(sock, "kg explain bed")
    assert r["ok"] and "Relay chains to bed" in r["text"]
    r = ask(sock, "kg explain bed --from couch")
    assert r["ok"] and "from couch" in r["text"]
    r = ask(sock, "trace 5")
    assert r["ok"] and 1 <= len(r["data"]["events"]) <= 5
    assert ask(sock, "log-level DEBUG runtime.nav")["data"] == {"logger": "runtime.nav",
                                                               "level": "DEBUG"}
    assert ask(sock, "log-level")["data"]["level"] == "INFO"
    assert ask(sock, "save")["ok"]
    r = ask(sock, "resume")   # nothing was set aside at this start
    assert not r["ok"] and "no saved state" in r["error"]


def test_teleop_goto_stop(service):
    _, sock, _ = service
    st0 = wait_idle(sock)
    r = ask(sock, "teleop left")
    assert r["ok"] and r["data"]["outcome"] == "done", r
    r = ask(sock, "teleop right 90")
    assert r["ok"] and r["data"]["outcome"] == "done", r
    r = ask(sock, "teleop forward 0.1")
    assert r["ok"] and r["data"]["outcome"] == "done", r
    assert r["data"]["odom"][0] == pytest.approx(0.1, abs=0.03)
    r = ask(sock, "teleop back")
    assert r["ok"] and r["data"]["outcome"] == "done", r
    assert ask(sock, "status")["data"]["primitives"] == st0["primitives"] + 4
    # goto a point on the map, then stop it; teleop is refused while it runs
    # a goal on open floor about a metre away (which side depends on the apartment)
    for x, y in ((0.0, 1.0), (0.0, -1.0), (-1.0, 0.0), (1.0, 0.0), (0.7, 0.7), (-0.7, -0.7)):
        r = ask(sock, "goto %g %g" % (x, y))
        assert r["ok"], r
        wait_for(lambda: ask(sock, "status")["data"]["primitive"] is not None or
                 ask(sock, "status")["data"]["state"] == "idle", 30, "goto to start or fail")
        if ask(sock, "status")["data"]["state"] == "moving":
            break
    else:
        raise AssertionError("no goto goal was reachable: %s" % ask(sock, "trace 20"))
    assert "*" in "\n".join(ask(sock, "map")["text"].splitlines()[1:-1])   # its path
    r = ask(sock, "teleop forward")
    assert not r["ok"] and "refused" in r["error"]
    r = ask(sock, "goto 0 0")
    assert not r["ok"] and "busy" in r["error"]
    r = ask(sock, "stop")
    assert r["ok"] and "stopped" in r["text"]
    wait_idle(sock)
    r = ask(sock, "stop")     # idempotent
    assert r["ok"]


def test_find_starts_an_episode_and_stop_cancels_it(service):
    _, sock, _ = service
    wait_idle(sock)
    r = ask(sock, "find tv")
    assert r["ok"] and "'tv'" in r["text"], r
    st = ask(sock, "status")["data"]
    assert st["state"] == "navigating" and st["goal"] == "tv"
    assert ask(sock, "stop")["ok"]
    st = wait_idle(sock)
    assert st["goal"] is None
    events = ask(sock, "trace 200")["data"]["events"]
    assert any(e["event"] == "goal" and e["goal"] == "tv" for e in events)
    r = ask(sock, "find flux capacitor")   # not a label the vocabulary can resolve
    assert not r["ok"] and "usage" in r


@pytest.mark.parametrize("line,needle", [
    ("frobnicate", "unknown command"),
    ("teleop sideways", "teleop needs"),
    ("teleop forward -1", "must be > 0"),
    ("teleop forward nan", "finite"),
    ("goto 1", "needs 2 numbers"),
    ("goto a b", "not a number"),
    ("trace many", "whole number"),
    ("kg", "explain GOAL"),
    ("kg explain unicorn", "not a label"),
    ("log-level LOUD", "expected one of"),
    ("map --colour", "unknown map option"),
    ("status now", "takes no arguments"),
    ("find 'unterminated", "cannot parse"),
])
def test_bad_commands_get_usage(service, line, needle):
    _, sock, _ = service
    r = ask(sock, line)
    assert not r["ok"] and needle in r["error"], r
    assert r.get("usage")


def test_bad_bytes_and_overlong_lines(service):
    _, sock, _ = service
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.settimeout(20)
    s.connect(sock)
    s.sendall(b"\xff\xfe status\n")
    resp = json.loads(s.makefile("rb").readline())
    assert not resp["ok"] and "UTF-8" in resp["error"]
    s.close()
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.settimeout(20)
    s.connect(sock)
    try:
        s.sendall(b"status " + b"x" * 10000 + b"\n")
    except OSError:
        pass                     # the service may close before reading it all
    data = s.makefile("rb").readline()
    assert b"longer than" in data
    s.close()
    p = cli(sock, "status")
    assert p.returncode == 0     # still serving


def test_twenty_clients_at_once(service):
    _, sock, _ = service
    results = []
    lock = threading.Lock()

    def client(i: int) -> None:
        with ShellClient(sock, timeout=60) as c:
            got = [c.request(cmd) for cmd in ("status", "sensors", "map", "trace 3")]
        with lock:
            results.append(got)

    threads = [threading.Thread(target=client, args=(i,)) for i in range(20)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert len(results) == 20
    assert all(r["ok"] for got in results for r in got)


def test_client_bound_refuses_the_one_too_many(service):
    _, sock, _ = service
    held = []
    try:
        for _ in range(32):          # shell.max_clients
            c = ShellClient(sock, timeout=20).connect()
            c.request("help")         # served: it holds a slot
            held.append(c)
        extra = ShellClient(sock, timeout=20).connect()
        raw = extra._sock.makefile("rb").readline()
        assert b"too many shell clients" in raw
        extra.close()
    finally:
        for c in held:
            c.close()
    wait_for(lambda: ask(sock, "status")["ok"], 20, "the shell after the burst")


def test_a_client_that_leaves_mid_command_is_harmless(service):
    svc, sock, _ = service
    before = wait_idle(sock)["primitives"]
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.connect(sock)
    s.sendall(b"teleop left\n")
    s.close()                        # gone before the primitive ends
    wait_for(lambda: ask(sock, "status")["data"]["primitives"] == before + 1, 60,
             "the primitive to finish")
    st = wait_idle(sock)
    assert st["healthy"] and svc.alive()
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.connect(sock)
    s.sendall(b"sta")                # half a line, then gone
    s.close()
    assert ask(sock, "status")["ok"] and svc.alive()


def test_tcp_only_when_configured_and_only_on_loopback(service):
    _, sock, port = service
    p = cli("127.0.0.1:%d" % port, "status", "--json")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["data"]["state"] in ("idle", "moving", "navigating")
    # bound to 127.0.0.1 only: the wildcard address of another interface is not served
    with socket.socket() as s:
        s.settimeout(5)
        hosts = {a[4][0] for a in socket.getaddrinfo(socket.gethostname(), None,
                                                     socket.AF_INET)} - {"127.0.0.1"}
        for h in hosts:
            if h.startswith("127."):
                continue
            assert s.connect_ex((h, port)) != 0


def test_interactive_mode_reads_lines_until_eof(service):
    _, sock, _ = service
    env = dict(os.environ, PYTHONPATH=ROOT, HOME=os.environ.get("HOME", "/tmp"))
    p = subprocess.run([sys.executable, "-m", "runtime", "shell", "--socket", sock],
                       input="status\nbogus\nhelp trace\n", cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert "state    " in p.stdout and "unknown command 'bogus'" in p.stdout
    assert "trace [N]" in p.stdout


def test_the_shell_side_imports_no_drivers():
    code = ("import sys; import runtime.shell.server, runtime.shell.commands, "
            "runtime.shell.render, runtime.shell.client; "
            "print([m for m in sys.modules if m == 'drivers' or m.startswith('drivers.')])")
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                       text=True, env=dict(os.environ, PYTHONPATH=ROOT), timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "[]"
