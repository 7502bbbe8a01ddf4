"""kill -9, then a restart reloads the map (the robot starts where the saved map started);
a truncated state file found at that restart is set aside with a message, not fatal.
`grip hil --target` runs one short episode through the service."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from runtime.shell.client import ShellClient
from tests.service_helpers import ROOT, Service, wait_for, write_config

pytestmark = [pytest.mark.hil, pytest.mark.firmware, pytest.mark.timeout(400)]


def _status(sock: str) -> dict:
    with ShellClient(sock, timeout=20) as c:
        return c.request("status")["data"]


def _reachable(sock: str) -> bool:
    try:
        _status(sock)
        return True
    except OSError:
        return False


def test_kill9_then_restart_reloads_the_map(tmp_path):
    cfg = write_config(str(tmp_path), "persist_period_s = 1.0\n")
    state = tmp_path / "state"
    sock = str(tmp_path / "shell.sock")
    svc = Service(cfg, str(tmp_path / "run1.log"))
    try:
        wait_for(lambda: _reachable(sock), 180, "the first service's shell", svc)
        wait_for(lambda: _status(sock)["saves"] >= 2, 60, "two periodic snapshots", svc)
    finally:
        svc.kill9()                                   # no shutdown, no final save
    assert (state / "grid.npz").exists() and (state / "service.json").exists()
    with np.load(str(state / "grid.npz")) as z:
        saved = z["logodds"].copy()
    assert (saved > 0).sum() > 50                     # walls were mapped
    # the scene graph file is cut short, as a crash mid-copy would leave it
    graph = state / "scene_graph.json"
    text = graph.read_text()
    graph.write_text(text[: len(text) // 2])
    # the last save was made elsewhere (mid-mission), and the robot was carried back to its
    # start: the resumed pose is where the first scan matches the map, not the saved one
    meta = json.loads((state / "service.json").read_text())
    meta["pose"] = [1.2, -0.4, 0.5]
    (state / "service.json").write_text(json.dumps(meta))

    svc = Service(cfg, str(tmp_path / "run2.log"))
    try:
        wait_for(lambda: _reachable(sock), 180, "the restarted service's shell", svc)
        st = _status(sock)
        assert st["resumed"].startswith("resumed at start (scan matches): map"), st
        pose = st["pose"]
        assert pose["source"] == "matched", st
        assert math.hypot(pose["x"], pose["y"]) < 0.1 and abs(pose["theta_deg"]) < 3.0, st
        log = svc.log()
        assert "scene_graph.json is unusable" in log and "set aside as" in log
        aside = [n for n in os.listdir(str(state)) if n.startswith("scene_graph.json.bad-")]
        assert len(aside) == 1
        with ShellClient(sock, timeout=20) as c:
            trace = c.request("trace 50")["data"]["events"]
        assert any(e["event"] == "state_set_aside" for e in trace)
        assert any(e["event"] == "resumed" for e in trace)
    finally:
        code = svc.terminate()
    assert code == 0, svc.log()[-2000:]


def test_restart_elsewhere_starts_clean_and_the_shell_can_resume(tmp_path):
    cfg = write_config(str(tmp_path), "persist_period_s = 0.0\n")
    sock = str(tmp_path / "shell.sock")
    svc = Service(cfg, str(tmp_path / "run1.log"))
    try:
        wait_for(lambda: _reachable(sock), 180, "the service's shell", svc)
        with ShellClient(sock, timeout=20) as c:
            wait_for(lambda: c.request("save")["ok"], 30, "a save")
    finally:
        assert svc.terminate() == 0
    # a bar no real scan match clears stands in for a robot started somewhere else (the
    # simulated apartment always starts the robot at the same pose)
    cfg2 = write_config(str(tmp_path), "persist_period_s = 0.0\n")
    with open(cfg2, "a") as fh:
        fh.write("resume_min_score = 0.99\n")
    svc = Service(cfg2, str(tmp_path / "run2.log"))
    try:
        wait_for(lambda: _reachable(sock), 180, "the restarted service's shell", svc)
        st = _status(sock)
        assert st["resumed"] == ""
        assert "saved state not resumed" in svc.log()
        assert (tmp_path / "state" / "previous" / "grid.npz").exists()
        with ShellClient(sock, timeout=20) as c:
            r = c.request("resume")
        assert r["ok"] and "resumed by the shell" in r["text"], r
        assert _status(sock)["resumed"].startswith("resumed by the shell: map")
    finally:
        assert svc.terminate() == 0


def test_grip_hil_target_runs_one_short_episode(tmp_path):
    env = dict(os.environ, PYTHONPATH=ROOT)
    p = subprocess.run([sys.executable, "-m", "runtime", "hil", "--seed", "1", "--target",
                        "tv", "--time-scale", "1", "--max-steps", "6", "--json"], cwd=ROOT, env=env,
                       capture_output=True, text=True,
                       timeout=360)
    assert p.returncode == 0, p.stderr[-3000:]
    both = json.loads(p.stdout.strip().splitlines()[-1])
    out = both["hil"]
    assert out["target"] == "tv" and out["seed"] == 1
    assert out["end_reason"] in ("declared", "step_budget", "time_budget", "gave_up")
    assert 1 <= out["primitives"] <= 6
    assert "HIL " in p.stdout and "episode tv:" in p.stderr
    # `grip sim episode`'s result for the same seed, target and start sits beside it
    sim = both["sim"]
    assert sim["end_reason"] in ("declared", "step_budget", "time_budget", "gave_up")
    assert 1 <= sim["primitives"] <= 6
    assert "SIM " in p.stdout


def test_sigterm_to_the_process_mid_primitive_exits_0_motors_first(tmp_path):
    import threading
    cfg = write_config(str(tmp_path), "persist_period_s = 0.0\n")
    sock = str(tmp_path / "shell.sock")
    svc = Service(cfg, str(tmp_path / "run.log"))
    answer = {}
    try:
        wait_for(lambda: _reachable(sock) and _status(sock)["healthy"], 180,
                 "the service", svc)

        def drive() -> None:
            try:
                with ShellClient(sock, timeout=60) as c:
                    answer.update(c.request("teleop left 180"))
            except (OSError, ValueError) as exc:   # the service may close first
                answer["error"] = str(exc)
        t = threading.Thread(target=drive)
        t.start()
        wait_for(lambda: _status(sock)["primitive"] is not None, 30, "the turn", svc)
    finally:
        code = svc.terminate()
    t.join(30)
    assert code == 0
    log = svc.log()
    i_sig = log.index("stop requested: SIGTERM")
    i_motors = log.index("motors stopped", i_sig)
    i_saved = log.index("state saved", i_motors)
    assert i_sig < i_motors < i_saved < log.index("stopped in", i_saved)
    assert answer.get("data", {}).get("outcome") == "aborted" or "error" in answer, answer
