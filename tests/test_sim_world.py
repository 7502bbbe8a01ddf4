"""SimWorld as the HIL rig uses it: wheel ticks, rates for the IMU, magnetometer, poses."""
import math

import numpy as np
import pytest

from drivers.sim.simple_scenes import room_scene
from drivers.sim.world import SimWorld
from runtime.config import Settings
from runtime.types import Pose, wrap_angle

FRIDGE = dict(name="refrigerator", pos=(1.0, 0.45), size=(0.7, 0.7, 1.8), material="glossy")


def _world(pose=Pose(2.0, 1.5, 0.0), noise=False, objects=(), seed=0, settings=None):
    return SimWorld(room_scene(depth=6.0, width=4.0, objects=list(objects)), rng_seed=seed,
                    noise=noise, settings=settings or Settings(), pose=pose)


def test_small_ticks_integrate_to_the_arc_and_set_rates():
    w = _world()
    base = Settings().robot.wheel_base
    # A quarter turn in place in 100 ticks of 10 ms, as the firmware's plant link sends.
    d = 0.25 * math.pi * base / 2 / 100
    for _ in range(100):
        ml, mr, blocked = w.move_wheels(-d, d, 0.01)
        assert not blocked and ml == pytest.approx(-d) and mr == pytest.approx(d)
        assert w.angular_velocity == pytest.approx(d * 2 / base / 0.01)
    assert w.pose.theta == pytest.approx(math.pi / 4, abs=1e-9)
    assert (w.pose.x, w.pose.y) == pytest.approx((2.0, 1.5))
    s = w.imu_sample(1.0)
    assert s.gyro[2] == pytest.approx(w.angular_velocity)
    w.move_wheels(0.0, 0.0, 0.01)     # a zero tick is rest
    assert w.angular_velocity == 0.0 and w.imu_sample(1.01).gyro == (0.0, 0.0, 0.0)
    # Driving straight: v and the forward acceleration of the ramp.
    w.move_wheels(0.001, 0.001, 0.01)
    assert w.linear_velocity == pytest.approx(0.1) and w.linear_accel == pytest.approx(10.0)


def test_blocked_wheels_stop_outside_the_obstacle():
    w = _world(pose=Pose(5.5, 1.5, 0.0))
    ml, mr, blocked = w.move_wheels(1.0, 1.0, 0.5)
    assert blocked and 0.0 < ml < 1.0 and ml == mr
    assert w.pose.x == pytest.approx(5.95 - 0.10, abs=0.006) and w.pose.x <= 5.85 + 1e-9
    assert w.clearance(w.pose.x, w.pose.y) >= 0.10 - 1e-12
    assert w.linear_velocity == 0.0
    # Further pushes stay blocked; backing off is free.
    assert w.move_wheels(0.01, 0.01)[2]
    assert not w.move_wheels(-0.05, -0.05)[2]
    with pytest.raises(ValueError, match="finite wheel travel"):
        w.move_wheels(float("nan"), 0.0)
    with pytest.raises(ValueError, match="dt must be"):
        w.move_wheels(0.01, 0.01, -1.0)


def test_plan_wheels_does_not_move_and_matches_move_wheels():
    w = _world(noise=True, seed=4)
    start = w.pose
    w.begin_motion()
    pose, ml, mr, blocked = w.plan_wheels(0.1, 0.1)
    assert w.pose == start and not blocked
    w.move_wheels(0.1, 0.1)
    assert w.pose == pose


def test_set_pose_refuses_overlap():
    w = _world(objects=[FRIDGE])
    with pytest.raises(ValueError, match="overlap"):
        w.set_pose(Pose(1.0, 0.6, 0.0))
    with pytest.raises(ValueError, match="finite"):
        w.set_pose(Pose(float("inf"), 0.0, 0.0))


def test_imu_at_rest_has_gravity_bias_and_noise():
    s = Settings()
    w = _world(noise=True, seed=2, settings=s)
    samples = [w.imu_sample(0.01 * k) for k in range(400)]
    acc = np.array([x.accel for x in samples])
    gyro = np.array([x.gyro for x in samples])
    assert acc[:, 2].mean() == pytest.approx(9.80665, abs=0.06)
    assert np.all(np.abs(gyro.mean(axis=0)) <= math.radians(s.sim.gyro_bias_dps) + 1e-3)
    assert np.abs(gyro.mean(axis=0)).max() > 1e-4          # a real turn-on bias
    assert gyro[:, 2].std() == pytest.approx(math.radians(s.sim.gyro_noise_dps), rel=0.2)


def test_magnetometer_follows_heading_and_is_disturbed_near_steel():
    far = Pose(5.0, 3.0, 0.0)
    w = _world(pose=far, objects=[FRIDGE])
    m0 = w.magnetic_field(far.x, far.y, 0.0)
    m90 = w.magnetic_field(far.x, far.y, math.pi / 2)
    # Turning the robot CCW turns the field CW in the body frame.
    turn = wrap_angle(math.atan2(m90[1], m90[0]) - math.atan2(m0[1], m0[0]))
    assert turn == pytest.approx(-math.pi / 2, abs=1e-9)
    assert m0[2] < -30.0                                  # vertical component points down
    near = w.magnetic_field(1.0, 0.92, 0.0)    # robot touching the fridge's front
    assert np.linalg.norm(near[:2] - m0[:2]) > 5.0
    empty = _world(pose=far)
    assert np.linalg.norm(empty.magnetic_field(1.0, 0.92, 0.0)[:2]
                          - empty.magnetic_field(far.x, far.y, 0.0)[:2]) < 1e-9
