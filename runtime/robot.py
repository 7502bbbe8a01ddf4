"""The one seam between the navigation core and the hardware.

The core (perception, mapping, memory, planning, nav, introspection) talks only to a
Robot. Implementations:

- HardwareRobot (drivers, real devices on the Jetson or their fakes on a desktop);
- SimRobot (drivers/sim: the simulated apartment in process, on a VirtualClock).

Both must behave identically to the core; only time and transport differ.
"""
from __future__ import annotations

import abc
from typing import List, Optional

from runtime.clock import Clock
from runtime.types import Frame, ImuSample, Primitive, PrimitiveResult, Scan


class RobotError(RuntimeError):
    """A device or link failure the core can report and recover from."""


class Robot(abc.ABC):
    """What the navigation core may ask of a robot.

    Lifecycle: ``await start()`` before anything else, ``await close()`` at the end (it
    stops the motors). All waits are on ``self.clock``.
    """

    clock: Clock

    @abc.abstractmethod
    async def start(self) -> None:
        """Open devices, check versions, start sensor streams."""

    @abc.abstractmethod
    async def close(self) -> None:
        """Stop motors and release devices. Safe to call more than once."""

    @abc.abstractmethod
    async def execute(self, primitive: Primitive) -> PrimitiveResult:
        """Run one motion primitive to completion and report what it measured.

        Never raises for a motion failure: a collision, stall, timeout or link error is a
        PrimitiveResult with the matching Outcome.
        """

    @abc.abstractmethod
    async def stop(self) -> None:
        """Stop the motors now (aborts a running primitive)."""

    @abc.abstractmethod
    async def next_scan(self, timeout: Optional[float] = None,
                        since: Optional[float] = None) -> Scan:
        """The next full LiDAR revolution completed after this call.

        With `since` (a clock stamp), the first revolution that STARTED at or after it:
        stop-and-go sensing passes the end of a primitive so the scan is not skewed by
        the motion. Raises asyncio.TimeoutError after `timeout` seconds of clock time.
        """

    @abc.abstractmethod
    async def next_frame(self, timeout: Optional[float] = None,
                         since: Optional[float] = None) -> Frame:
        """The newest camera frame captured after this call (older ones are dropped).

        With `since`, the first frame captured at or after that clock stamp."""

    @abc.abstractmethod
    def imu_since(self, stamp: float) -> List[ImuSample]:
        """Buffered IMU samples with stamp > `stamp`, oldest first (bounded buffer)."""

    def health(self) -> dict:
        """Per-device status for `grip doctor`, the shell and sd_notify. Override."""
        return {}


class RobotProxy(Robot):
    """A Robot that forwards everything to `inner`; wrappers (the service's motion gate,
    the HIL rig's frame labeller) subclass it and override only what they change."""

    def __init__(self, inner: Robot) -> None:
        self.inner = inner
        self.clock = inner.clock

    async def start(self) -> None:
        await self.inner.start()

    async def close(self) -> None:
        await self.inner.close()

    async def execute(self, primitive: Primitive) -> PrimitiveResult:
        return await self.inner.execute(primitive)

    async def stop(self) -> None:
        await self.inner.stop()

    async def next_scan(self, timeout: Optional[float] = None,
                        since: Optional[float] = None) -> Scan:
        return await self.inner.next_scan(timeout, since)

    async def next_frame(self, timeout: Optional[float] = None,
                         since: Optional[float] = None) -> Frame:
        return await self.inner.next_frame(timeout, since)

    def imu_since(self, stamp: float) -> List[ImuSample]:
        return self.inner.imu_since(stamp)

    def health(self) -> dict:
        return self.inner.health()
