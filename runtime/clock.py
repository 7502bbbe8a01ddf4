"""Injected clocks: the core never calls time.time() or asyncio.sleep() directly.

RealClock follows the monotonic wall clock. VirtualClock is simulated time for the fast
SimRobot and tests: time only moves when advanced, explicitly (`advance`) or, with
`auto=True`, to the earliest pending sleep once every other task has had a chance to run.
"""
from __future__ import annotations

import asyncio
import heapq
import itertools
import time
from typing import List, Optional, Tuple


class Clock:
    """Interface: `now()` in seconds and `await sleep(dt)`."""

    def now(self) -> float:
        raise NotImplementedError

    async def sleep(self, dt: float) -> None:
        raise NotImplementedError


class RealClock(Clock):
    """Monotonic wall clock, optionally scaled (time_scale 2.0 runs twice as fast)."""

    def __init__(self, time_scale: float = 1.0) -> None:
        if time_scale <= 0:
            raise ValueError("time_scale must be > 0, got %r" % (time_scale,))
        self.time_scale = time_scale
        self._t0 = time.monotonic()

    def now(self) -> float:
        return (time.monotonic() - self._t0) * self.time_scale

    async def sleep(self, dt: float) -> None:
        await asyncio.sleep(max(0.0, dt) / self.time_scale)


class VirtualClock(Clock):
    """Simulated time. Sleeps wake in order of their wake time, never early.

    With auto=True a ticker task lets ready tasks run (a few event-loop passes), then jumps
    time to the earliest pending wake-up; this makes an in-process simulation run as fast
    as the CPU allows. Tasks waiting on real I/O are not seen by the ticker: use explicit
    `advance` when mixing virtual time with real I/O.
    """

    # Event-loop passes the ticker yields before it concludes everyone is asleep.
    IDLE_PASSES = 8

    def __init__(self, start: float = 0.0, auto: bool = False) -> None:
        self._t = float(start)
        self.auto = auto
        self._timers: List[Tuple[float, int, asyncio.Future]] = []
        self._seq = itertools.count()
        self._ticker: Optional[asyncio.Task] = None

    def now(self) -> float:
        return self._t

    def advance(self, dt: float) -> None:
        """Move time forward by dt and wake every sleeper due by then."""
        if dt < 0:
            raise ValueError("virtual time cannot go backwards (dt=%r)" % (dt,))
        self._fire_until(self._t + dt)

    def _fire_until(self, t: float) -> None:
        while self._timers and self._timers[0][0] <= t:
            wake, _, fut = heapq.heappop(self._timers)
            self._t = max(self._t, wake)
            if not fut.done():
                fut.set_result(None)
        self._t = max(self._t, t)

    @property
    def pending(self) -> int:
        return sum(1 for _, _, f in self._timers if not f.done())

    async def sleep(self, dt: float) -> None:
        if dt <= 0:
            await asyncio.sleep(0)
            return
        loop = asyncio.get_running_loop()
        fut = loop.create_future()
        heapq.heappush(self._timers, (self._t + dt, next(self._seq), fut))
        if self.auto and (self._ticker is None or self._ticker.done()):
            self._ticker = loop.create_task(self._tick())
        await fut

    async def _tick(self) -> None:
        while True:
            for _ in range(self.IDLE_PASSES):
                await asyncio.sleep(0)
            # Drop sleepers cancelled while we yielded.
            while self._timers and self._timers[0][2].done():
                heapq.heappop(self._timers)
            if not self._timers:
                return
            self._fire_until(self._timers[0][0])
