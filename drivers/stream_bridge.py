"""Hand sensor data from a driver's reader thread to asyncio without blocking the loop.

Drivers read devices in their own threads (blocking serial, I2C and pipe reads must never
run on the event loop). A thread publishes with `publish(item)`; coroutines wait with
`await next(timeout)`, which resolves with the first item published after the call. Only
the newest item is kept (a slow consumer skips, it never lags). Timeouts are measured on
the injected Clock, so the same code runs on a RealClock or a time-scaled one.
"""
from __future__ import annotations

import asyncio
import collections
import threading
from typing import Any, Deque, Generic, List, Optional, TypeVar

from runtime.clock import Clock

T = TypeVar("T")


async def wait_on_clock(fut: "asyncio.Future", clock: Clock, timeout: Optional[float],
                        what: str = "data") -> Any:
    """Await `fut`, raising asyncio.TimeoutError after `timeout` seconds of clock time."""
    if timeout is None:
        return await fut
    if timeout <= 0 and not fut.done():
        fut.cancel()
        raise asyncio.TimeoutError("no %s (timeout %.3g s)" % (what, timeout))
    sleeper = asyncio.ensure_future(clock.sleep(timeout))
    try:
        done, _ = await asyncio.wait({fut, sleeper}, return_when=asyncio.FIRST_COMPLETED)
    finally:
        sleeper.cancel()
    if fut in done:
        return fut.result()
    fut.cancel()
    raise asyncio.TimeoutError("no %s within %.3g s of clock time" % (what, timeout))


class LatestBridge(Generic[T]):
    """Newest-item-only hand-off from one producer thread to any number of coroutines."""

    def __init__(self, clock: Clock, what: str = "data") -> None:
        self.clock = clock
        self.what = what
        self._loop: Optional[asyncio.AbstractEventLoop] = None
        self._waiters: List[asyncio.Future] = []
        self._latest: Optional[T] = None
        self._lock = threading.Lock()
        self.published = 0

    def attach(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop

    @property
    def latest(self) -> Optional[T]:
        with self._lock:
            return self._latest

    def publish(self, item: T) -> None:
        """Thread-safe; never blocks the producer."""
        with self._lock:
            self._latest = item
            self.published += 1
        loop = self._loop
        if loop is None or loop.is_closed():
            return
        try:
            loop.call_soon_threadsafe(self._wake, item)
        except RuntimeError:  # the loop closed between the check and the call
            pass

    def _wake(self, item: T) -> None:
        waiters, self._waiters = self._waiters, []
        for fut in waiters:
            if not fut.done():
                fut.set_result(item)

    async def next(self, timeout: Optional[float] = None) -> T:
        if self._loop is None:
            self._loop = asyncio.get_running_loop()
        fut = self._loop.create_future()
        self._waiters.append(fut)
        return await wait_on_clock(fut, self.clock, timeout, self.what)


class RingBuffer(Generic[T]):
    """Bounded, thread-safe buffer of stamped items (IMU samples), oldest dropped first."""

    def __init__(self, maxlen: int) -> None:
        if maxlen < 1:
            raise ValueError("RingBuffer needs maxlen >= 1, got %r" % (maxlen,))
        self._items: Deque[Any] = collections.deque(maxlen=maxlen)
        self._lock = threading.Lock()

    def append(self, item: T) -> None:
        with self._lock:
            self._items.append(item)

    def since(self, stamp: float) -> List[T]:
        """Items with item.stamp > stamp, oldest first."""
        with self._lock:
            items = list(self._items)
        # Stamps are monotonic, so scan from the end and stop at the first old one.
        out: List[T] = []
        for item in reversed(items):
            if item.stamp <= stamp:
                break
            out.append(item)
        out.reverse()
        return out

    def between(self, t0: float, t1: float) -> List[T]:
        return [s for s in self.since(t0) if s.stamp <= t1]

    def __len__(self) -> int:
        with self._lock:
            return len(self._items)
