"""The service over the HIL rig (real drivers, the firmware in MicroPython, the plant link):
READY=1 after warm-up, WATCHDOG=1 at its rate while healthy and none once a sensor is
stale, and SIGTERM mid-primitive stopping the wheels (as the plant link sees the
firmware drive them) before the service is done."""
from __future__ import annotations

import asyncio
import functools
import logging
import os
import signal
import time

import pytest

from drivers.sim.hil import HilRig, build_world
from runtime.app import READY, App, make_robot
from runtime.types import Primitive
from tests.service_helpers import NotifyListener, sim_settings

pytestmark = [pytest.mark.hil, pytest.mark.firmware, pytest.mark.timeout(240)]


async def _until(pred, timeout: float, what: str) -> None:
    t_end = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > t_end:
            raise AssertionError("timed out waiting for " + what)
        await asyncio.sleep(0.05)


async def test_ready_after_warmup_watchdog_while_healthy_none_when_stale(tmp_path,
                                                                         monkeypatch):
    listener = NotifyListener(str(tmp_path / "notify.sock"))
    monkeypatch.setenv("NOTIFY_SOCKET", listener.path)
    monkeypatch.setenv("WATCHDOG_USEC", "1000000")        # WatchdogSec=1: ping every 0.5 s
    monkeypatch.delenv("WATCHDOG_PID", raising=False)
    s = sim_settings(str(tmp_path), lidar_stale_s=1.0, persist_period_s=0.0)
    rig = HilRig(s)
    app = App(s, robot=make_robot(s, rig))
    run = asyncio.ensure_future(app.run())
    try:
        await _until(lambda: any(l == "READY=1" for _, l in listener.lines()) or run.done(),
                     180, "READY=1")
        assert not run.done(), run.result()
        lines = listener.lines()
        ready_at = next(t for t, l in lines if l == "READY=1")
        before = [l for t, l in lines if t < ready_at]
        # warm-up finished first: its status came before READY and its report is there
        assert any(l.startswith("STATUS=warming up") for l in before)
        assert any(l.startswith("STATUS=opening the robot") for l in before)
        assert "WATCHDOG=1" not in before
        assert "EXTEND_TIMEOUT_USEC=60000000" in before      # the warm-up asked for time
        assert app.warmup_report["kernels_s"] > 0
        assert app.status()["warmup"] == app.warmup_report

        await _until(lambda: sum(l == "WATCHDOG=1" for _, l in listener.lines()) >= 6,
                     30, "six watchdog pings")
        assert app.healthy
        pings = [t for t, l in listener.lines() if l == "WATCHDOG=1"]
        gaps = [b - a for a, b in zip(pings, pings[1:])]
        mean = sum(gaps) / len(gaps)
        # the configured interval (0.5 s), within the slack a shared machine needs
        assert 0.5 * 0.6 < mean < 0.5 * 1.8, gaps

        rig.lidar.unplug()                 # the LiDAR goes silent
        await _until(lambda: not app.healthy, 30, "the service to notice the stale LiDAR")
        t_unhealthy = time.monotonic()
        assert any("lidar stale" in p for p in app.problems), app.problems
        assert app.robot.blocked.startswith("unhealthy")
        await asyncio.sleep(2.0)            # four intervals without a ping
        late = [t for t, l in listener.lines() if l == "WATCHDOG=1" and t > t_unhealthy]
        assert late == []
        assert any(l.startswith("STATUS=unhealthy: lidar stale") for _, l in listener.lines())
        res = await app.teleop(Primitive.forward(0.1))   # motion is refused meanwhile
        assert res["outcome"] == "aborted" and "unhealthy" in res["detail"]

        rig.lidar.plug()                    # back: healthy again, pings resume
        await _until(lambda: app.healthy, 60, "health to come back")
        n = sum(l == "WATCHDOG=1" for _, l in listener.lines())
        await _until(lambda: sum(l == "WATCHDOG=1" for _, l in listener.lines()) > n, 10,
                     "pings to resume")
        assert not app.robot.blocked
    finally:
        app.request_stop("test end")
        code = await asyncio.wait_for(run, 60)
        rig.close()
        listener.close()
    assert code == 0
    assert any(l == "STOPPING=1" for _, l in listener.lines())


async def test_sigterm_mid_primitive_stops_the_wheels_before_the_service_ends(tmp_path,
                                                                              caplog):
    s = sim_settings(str(tmp_path), persist_period_s=0.0)
    world = build_world(s)
    ticks = []                         # (monotonic, intended left, right travel) per tick
    inner = world.move_wheels

    @functools.wraps(inner)
    def recording(d_left, d_right, dt=None):
        ticks.append((time.monotonic(), d_left, d_right))
        return inner(d_left, d_right, dt)

    world.move_wheels = recording
    rig = HilRig(s, world)
    app = App(s, robot=make_robot(s, rig))
    run = asyncio.ensure_future(app.run())
    caplog.set_level(logging.INFO)
    try:
        await _until(lambda: (app.state == READY and app.healthy) or run.done(), 180,
                     "the service to be ready")
        start = world.pose
        move = asyncio.ensure_future(app.teleop(Primitive.forward(0.6)))
        await _until(lambda: world.pose.distance_to(start) > 0.05, 30, "the robot to move")
        t_signal = time.monotonic()
        os.kill(os.getpid(), signal.SIGTERM)
        code = await asyncio.wait_for(run, 60)
        t_end = time.monotonic()
        res = await asyncio.wait_for(move, 10)
        stopped_at = world.pose
        await asyncio.sleep(0.5)
        assert world.pose == stopped_at          # nothing drives after the service ended
    finally:
        if not run.done():
            app.request_stop("test end")
            await asyncio.wait_for(run, 60)
        rig.close()
    assert code == 0
    assert res["outcome"] == "aborted", res
    assert stopped_at.distance_to(start) < 0.45     # cut short, well before 0.6 m
    moving = [t for t, l, r in ticks if l != 0.0 or r != 0.0]
    assert moving and moving[0] < t_signal
    # the firmware's last nonzero wheel command came before the service finished
    assert moving[-1] < t_end
    log = [r.getMessage() for r in caplog.records]
    i_stop = next(i for i, m in enumerate(log) if m.startswith("motors stopped"))
    i_saved = next(i for i, m in enumerate(log) if m.startswith("state saved"))
    i_sig = next(i for i, m in enumerate(log) if m == "stop requested: SIGTERM")
    assert i_sig < i_stop < i_saved        # motors first, then persistence
    assert os.path.exists(os.path.join(s.service.state_dir, "grid.npz"))


async def test_a_stuck_loop_and_a_lost_motor_link_withhold_the_watchdog(tmp_path, monkeypatch):
    listener = NotifyListener(str(tmp_path / "notify.sock"))
    monkeypatch.setenv("NOTIFY_SOCKET", listener.path)
    monkeypatch.setenv("WATCHDOG_USEC", "1000000")
    monkeypatch.delenv("WATCHDOG_PID", raising=False)
    s = sim_settings(str(tmp_path), loop_stall_s=0.5, persist_period_s=0.0)
    rig = HilRig(s)
    app = App(s, robot=make_robot(s, rig))
    run = asyncio.ensure_future(app.run())

    def pings():
        return [t for t, l in listener.lines() if l == "WATCHDOG=1"]
    try:
        await _until(lambda: len(pings()) >= 2 or run.done(), 180, "watchdog pings")
        assert not run.done()
        # the event loop is blocked for 1.5 s (a stuck callback): no ping in that time, and
        # the monitor, once it runs again, reports the stall instead of pinging
        loop = asyncio.get_running_loop()
        t_block = time.monotonic()
        loop.call_soon(time.sleep, 1.5)
        await asyncio.sleep(0.1)
        await _until(lambda: any(e["event"] == "unhealthy" for e in app.trace.events), 10,
                     "the stall to be reported")
        stall = [e for e in app.trace.events if e["event"] == "unhealthy"][-1]
        assert any("event loop stalled" in p for p in stall["problems"])
        assert not [t for t in pings() if t_block < t < t_block + 1.5]
        await _until(lambda: app.healthy, 10, "health after the stall")

        rig.firmware.close()                 # the motor board goes away
        await _until(lambda: not app.healthy, 30, "the lost motor link to be noticed")
        t_lost = time.monotonic()
        assert any(p.startswith("motor link") for p in app.problems), app.problems
        await asyncio.sleep(2.0)
        assert not [t for t in pings() if t > t_lost]
        assert app.robot.blocked.startswith("unhealthy")
    finally:
        app.request_stop("test end")
        code = await asyncio.wait_for(run, 60)
        rig.close()
        listener.close()
    assert code == 0     # a clean stop even with the board gone (its watchdog has the motors)
