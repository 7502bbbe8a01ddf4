"""GatedRobot: the Robot the service hands to the navigation core, with a motion switch.

Every primitive of the service (an episode's, `goto`'s, `teleop`'s) goes through here, so
one place can refuse motion while the service is unhealthy or stopping, knows which
primitive is running (for `status` and the shutdown order), and dead-reckons a pose from
the primitives' wheel odometry for when nobody better knows it. Sensors pass through.
"""
from __future__ import annotations

import asyncio
import logging
from typing import Callable, List, Optional

from runtime.robot import Robot, RobotProxy
from runtime.types import Outcome, Pose, Primitive, PrimitiveResult

log = logging.getLogger(__name__)


class GatedRobot(RobotProxy):
    def __init__(self, inner: Robot) -> None:
        super().__init__(inner)
        self.blocked: str = ""                 # why motion is refused ("" = allowed)
        self.current: Optional[Primitive] = None
        self.executed = 0
        self.refused = 0
        self.last_result: Optional[PrimitiveResult] = None
        self.odom_pose = Pose()                # dead reckoning, map frame
        self.listeners: List[Callable[[PrimitiveResult], None]] = []

    def block(self, why: str) -> None:
        if not self.blocked:
            log.info("motion disabled: %s", why)
        self.blocked = why

    def unblock(self) -> None:
        if self.blocked:
            log.info("motion enabled again (was: %s)", self.blocked)
        self.blocked = ""

    async def close(self) -> None:
        self.block("closing")
        await self.inner.close()

    async def execute(self, primitive: Primitive) -> PrimitiveResult:
        if self.blocked:
            self.refused += 1
            return PrimitiveResult(primitive, Outcome.ABORTED,
                                   detail="motion disabled: %s" % self.blocked)
        if self.current is not None:   # one primitive at a time, whoever asks
            self.refused += 1
            return PrimitiveResult(primitive, Outcome.ERROR,
                                   detail="refused: %s is still running" % self.current)
        self.current = primitive
        try:
            result = await self.inner.execute(primitive)
        finally:
            self.current = None
        self.executed += 1
        self.last_result = result
        self.odom_pose = self.odom_pose.compose(result.odom)
        for fn in list(self.listeners):
            try:
                fn(result)
            except Exception:  # a listener's bug never fails a primitive
                log.exception("primitive listener failed")
        return result

    async def stop_now(self, timeout: float) -> bool:
        """Stop the motors within `timeout` real seconds; False if the board did not
        answer in time (its own watchdog then stops them once the link goes quiet)."""
        try:
            await asyncio.wait_for(self.inner.stop(), timeout)
            return True
        except Exception as exc:
            log.error("STOP not confirmed within %.1f s (%s); the firmware watchdog stops "
                      "the motors when the link goes quiet", timeout, exc or type(exc).__name__)
            return False
