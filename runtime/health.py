"""What the service watches to decide it is healthy (and may ping systemd's watchdog).

SensorWatch follows the robot's streams the way any consumer does (the LiDAR and camera
bridges hand every waiter the newest item, so watching steals nothing from the navigation
loop) and keeps rates and the last values for `grip shell sensors`. assess() turns that,
the robot's device health and the event loop's lateness into a list of problems: empty
means healthy.
"""
from __future__ import annotations

import asyncio
import collections
import logging
import math
from typing import Any, Deque, Dict, List, Optional

from runtime.robot import Robot

log = logging.getLogger(__name__)


class _Stream:
    def __init__(self, name: str) -> None:
        self.name = name
        self.count = 0
        self.last_stamp: Optional[float] = None     # robot clock at receipt
        self.stamps: Deque[float] = collections.deque(maxlen=32)
        self.last: Dict[str, Any] = {}
        self.errors = 0

    def seen(self, now: float, last: Dict[str, Any]) -> None:
        self.count += 1
        self.last_stamp = now
        self.stamps.append(now)
        self.last = last

    def rate(self) -> float:
        if len(self.stamps) < 2 or self.stamps[-1] <= self.stamps[0]:
            return 0.0
        return (len(self.stamps) - 1) / (self.stamps[-1] - self.stamps[0])

    def age(self, now: float) -> Optional[float]:
        return None if self.last_stamp is None else now - self.last_stamp

    def report(self, now: float) -> Dict[str, Any]:
        age = self.age(now)
        return {"count": self.count, "rate_hz": round(self.rate(), 2),
                "age_s": None if age is None else round(age, 3), "last": self.last,
                "errors": self.errors}


class SensorWatch:
    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self.clock = robot.clock
        self.lidar = _Stream("lidar")
        self.camera = _Stream("camera")
        self.imu = _Stream("imu")
        self.started_at = self.clock.now()
        self.latest_scan: Any = None
        self.scan_listeners: List[Any] = []

    async def _watch(self, stream: "_Stream", fetch: Any, on_item: Any) -> None:
        """Wait for each item from `fetch(timeout=...)` and hand it to `on_item`; a
        timeout is not an error, a driver error is health (counted), never a crash."""
        while True:
            try:
                item = await fetch(timeout=1.0)
            except asyncio.TimeoutError:
                continue
            except asyncio.CancelledError:
                raise
            except Exception as exc:
                stream.errors += 1
                log.debug("%s watch: %s", stream.name, exc)
                await self.clock.sleep(0.5)
                continue
            on_item(item)

    async def watch_lidar(self) -> None:
        await self._watch(self.lidar, self.robot.next_scan, self._on_scan)

    def _on_scan(self, scan: Any) -> None:
        valid = scan.ranges[scan.valid]
        self.latest_scan = scan
        self.lidar.seen(self.clock.now(), {
            "beams": int(len(scan.ranges)), "returns": int(len(valid)),
            "nearest_m": round(float(valid.min()), 3) if len(valid) else None})
        for fn in list(self.scan_listeners):
            fn(scan)

    async def watch_camera(self) -> None:
        await self._watch(self.camera, self.robot.next_frame, self._on_frame)

    def _on_frame(self, frame: Any) -> None:
        self.camera.seen(self.clock.now(), {
            "seq": frame.seq, "size": list(frame.size),
            "detections": None if frame.detections is None else len(frame.detections)})

    async def watch_imu(self, period: float = 0.2) -> None:
        last = self.clock.now()
        while True:
            await self.clock.sleep(period)
            samples = self.robot.imu_since(last)
            for s in samples:
                self.imu.stamps.append(s.stamp)
            if samples:
                s = samples[-1]
                last = s.stamp
                self.imu.count += len(samples)
                self.imu.last_stamp = self.clock.now()
                self.imu.last = {"gyro_z_dps": round(math.degrees(s.gyro[2]), 2),
                                 "accel": [round(a, 2) for a in s.accel],
                                 "temperature_c": round(s.temperature, 1)
                                 if math.isfinite(s.temperature) else None}

    def report(self) -> Dict[str, Any]:
        now = self.clock.now()
        return {"lidar": self.lidar.report(now), "camera": self.camera.report(now),
                "imu": self.imu.report(now)}


def assess(watch: SensorWatch, devices: Dict[str, Any], cfg: Any, loop_lag_s: float
           ) -> List[str]:
    """Problems that make the service unhealthy (empty list: healthy).

    cfg: settings.service. A stream never seen counts from the watch's start, so a sensor
    that never delivers goes stale too. The IMU is judged only when it exists: without
    it the robot still moves (primitives go unvalidated), which hardware_robot logs.
    """
    now = watch.clock.now()
    problems: List[str] = []
    for stream, bound in ((watch.lidar, cfg.lidar_stale_s), (watch.camera, cfg.camera_stale_s),
                          (watch.imu, cfg.imu_stale_s)):
        if stream is watch.imu and devices.get("imu", {}).get("state") == "absent":
            continue
        age = stream.age(now)
        since = now - watch.started_at if age is None else age
        if since > bound:
            problems.append("%s stale: %s for %.1f s (bound %.1f s)"
                            % (stream.name, "nothing received" if age is None else
                               "no data", since, bound))
    link = devices.get("rp2040", {})
    if link.get("state") != "connected":
        problems.append("motor link %s%s" % (link.get("state", "absent"),
                                              (": " + str(link["error"])) if link.get("error")
                                              else ""))
    if loop_lag_s > cfg.loop_stall_s:
        problems.append("event loop stalled %.2f s (bound %.2f s)" % (loop_lag_s,
                                                                      cfg.loop_stall_s))
    return problems
