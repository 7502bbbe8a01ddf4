"""SimRobot: the Robot contract, virtual time, primitive noise, collisions, sensors."""
import asyncio
import inspect
import math

import numpy as np
import pytest

from drivers.sim.simple_scenes import room_scene
from drivers.sim.sim_robot import SimRobot
from runtime.clock import VirtualClock
from runtime.config import Settings
from runtime.robot import Robot, RobotError
from runtime.types import Frame, Outcome, Pose, Primitive, Scan

OPEN = room_scene(depth=8.0, width=8.0)


def _robot(pose=Pose(4.0, 4.0, 0.0), noise=True, seed=0, settings=None, scene=OPEN, **kw):
    return SimRobot(settings or Settings(), scene=scene, seed=seed, noise=noise,
                    start_pose=pose, **kw)


def test_implements_the_robot_abc():
    r = _robot()
    assert isinstance(r, Robot) and not inspect.isabstract(SimRobot)
    for name in ("start", "close", "execute", "stop", "next_scan", "next_frame"):
        assert inspect.iscoroutinefunction(getattr(r, name)), name
    assert isinstance(r.clock, VirtualClock)
    assert set(r.health()) >= {"lidar", "camera", "imu", "motors"}


async def test_virtual_clock_advances_by_the_primitive_durations():
    r = _robot(noise=False)
    await r.start()
    for p in (Primitive.forward(0.10), Primitive.rotate(math.pi / 2),
              Primitive.rotate(-math.pi / 2), Primitive.forward(0.25)):
        t0 = r.clock.now()
        res = await r.execute(p)
        assert res.outcome is Outcome.DONE
        assert r.clock.now() - t0 == pytest.approx(r.primitive_duration(p), abs=1e-9)
        assert res.duration == pytest.approx(r.primitive_duration(p), abs=1e-9)
    # Realistic durations: about 0.7-1.2 s for 10 cm, about 1.2 s for 90 degrees.
    assert 0.6 < r.primitive_duration(Primitive.forward(0.10)) < 1.5
    assert 0.8 < r.primitive_duration(Primitive.rotate(math.pi / 2)) < 2.0
    await r.close()


async def test_forward_and_rotate_move_by_the_configured_amounts_within_noise():
    s = Settings()
    s.sim.slip_prob = 0.0
    r = _robot(settings=s, seed=3)
    await r.start()
    start = Pose(4.0, 4.0, 0.3)
    fwd, lat, rot = [], [], []
    for _ in range(60):
        r.world.set_pose(start)
        res = await r.execute(Primitive.forward(0.10))
        d = r.world.pose.relative_to(start)
        fwd.append(d.x)
        lat.append(d.theta)
        assert res.odom.x == pytest.approx(0.10, abs=2e-4)   # encoders reach the target
        r.world.set_pose(start)
        await r.execute(Primitive.rotate(math.pi / 2))
        rot.append(math.degrees(r.world.pose.relative_to(start).theta))
    fwd, rot = np.array(fwd), np.array(rot)
    assert abs(fwd.mean() - 0.10) < 0.002 and 0.0015 < fwd.std() < 0.006
    assert abs(np.degrees(np.mean(lat))) < 0.5 and np.degrees(np.std(lat)) < 1.5
    assert abs(rot.mean() - 90.0) < 1.0 and 1.0 < rot.std() < 3.5
    await r.close()


async def test_slip_moves_less_than_the_encoders_say():
    s = Settings()
    s.sim.slip_prob = 1.0
    r = _robot(settings=s)
    await r.start()
    start = r.world.pose
    res = await r.execute(Primitive.forward(0.10))
    assert res.ok and res.odom.x == pytest.approx(0.10, abs=2e-4)
    assert r.world.pose.distance_to(start) < 0.085
    await r.close()


async def test_collision_fails_and_leaves_the_robot_outside_obstacles():
    scene = room_scene(depth=4.0, width=3.0,
                       objects=[dict(name="couch", pos=(2.6, 1.5), size=(0.9, 2.0, 0.85))])
    r = _robot(scene=scene, pose=Pose(1.6, 1.5, 0.0))
    await r.start()
    outcomes = []
    for _ in range(12):
        res = await r.execute(Primitive.forward(0.10))
        outcomes.append(res.outcome)
        assert r.world.clearance(r.world.pose.x, r.world.pose.y) >= r.settings.robot.radius - 1e-9
    assert Outcome.BLOCKED in outcomes and outcomes[0] is Outcome.DONE
    blocked = [o for o in outcomes if o is Outcome.BLOCKED]
    assert len(blocked) >= 3            # it keeps failing against the couch
    # The couch's face is at x = 2.15: the robot's centre stops a radius short of it.
    assert 2.15 - 0.10 - 0.01 <= r.world.pose.x <= 2.15 - 0.10 + 1e-9
    res = await r.execute(Primitive.forward(0.10))
    assert not res.ok and res.outcome is Outcome.BLOCKED and res.odom.x < 0.10
    assert "collision" in res.detail
    assert res.duration < r.primitive_duration(Primitive.forward(0.10)) + 0.3
    # Turning away frees it.
    await r.execute(Primitive.rotate(math.pi))
    assert (await r.execute(Primitive.forward(0.10))).ok
    await r.close()


async def test_bad_commands_are_rejected_without_motion():
    r = _robot()
    res = await r.execute(Primitive.forward(0.1))
    assert res.outcome is Outcome.ERROR and "not started" in res.detail
    await r.start()
    before = r.world.pose
    for p in (Primitive.forward(float("nan")), Primitive.forward(5.0), Primitive.forward(0.0),
              Primitive.rotate(7.0), "forward"):
        res = await r.execute(p)
        assert res.outcome is Outcome.ERROR and "rejected" in res.detail
    assert r.world.pose == before
    with pytest.raises(ValueError):
        r.primitive_duration(Primitive.rotate(10.0))
    await r.close()
    res = await r.execute(Primitive.forward(0.1))
    assert res.outcome is Outcome.ERROR
    with pytest.raises(RobotError):
        await r.next_scan()


async def test_stop_aborts_a_running_primitive():
    r = _robot(noise=False)
    await r.start()
    start = r.world.pose
    task = asyncio.ensure_future(r.execute(Primitive.forward(0.5)))
    await r.clock.sleep(1.0)
    await r.stop()
    res = await task
    assert res.outcome is Outcome.ABORTED
    moved = r.world.pose.distance_to(start)
    assert 0.05 < moved < 0.3 and res.odom.x == pytest.approx(moved, abs=1e-6)
    await r.close()


async def test_scans_frames_and_imu_on_the_virtual_clock():
    r = _robot()
    await r.start()
    scan = await r.next_scan()
    assert isinstance(scan, Scan) and scan.stamp == pytest.approx(1 / 5.5)
    scan2 = await r.next_scan()
    assert scan2.stamp == pytest.approx(2 / 5.5)
    frame = await r.next_frame()
    assert isinstance(frame, Frame) and frame.image is None
    assert all(d.score < 0.6 for d in frame.detections)   # empty room: false positives only
    assert frame.stamp > scan2.stamp - 1e-9 or frame.stamp == pytest.approx(6 / 15)
    with pytest.raises(asyncio.TimeoutError):
        await r.next_scan(timeout=0.01)
    rest = r.imu_since(0.0)
    assert len(rest) >= 30
    acc = np.array([s.accel for s in rest])
    assert abs(acc[:, 2].mean() - 9.80665) < 0.05 and np.all(np.diff([s.stamp for s in rest]) > 0)
    t0 = r.clock.now()
    res = await r.execute(Primitive.rotate(math.pi / 2))
    during = [s for s in r.imu_since(t0) if s.stamp <= t0 + res.duration]
    yaw = sum(s.gyro[2] for s in during) * 0.01
    assert yaw == pytest.approx(math.pi / 2, abs=math.radians(8))
    assert res.imu_yaw == pytest.approx(yaw, abs=1e-6)
    assert max(abs(s.gyro[2]) for s in during) > 1.5      # the rates while turning
    await r.close()


async def test_frames_with_images_when_asked():
    scene = room_scene(depth=6.0, width=3.0, objects=[
        dict(name="suitcase", pos=(3.0, 1.5), size=(0.45, 0.26, 0.66), yaw=math.pi / 2)])
    r = _robot(scene=scene, pose=Pose(1.0, 1.5, 0.0), noise=False, render=True)
    await r.start()
    f = await r.next_frame()
    assert f.image.shape == (480, 640, 3) and f.size == (640, 480)
    assert [d.label for d in f.detections] == ["suitcase"]
    await r.close()


def test_generated_scene_and_default_start():
    s = Settings()
    s.sim.scene_seed = 3
    r = SimRobot(s, seed=5)
    assert r.scene.name == "apt-00003"
    gt = r.world.ground_truth()
    assert gt.is_free(r.world.pose.x, r.world.pose.y)
