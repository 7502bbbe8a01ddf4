"""NavEpisode end to end on SimRobot in small fixed scenes (realistic noise)."""
from __future__ import annotations

import asyncio
import math

from drivers.sim.simple_scenes import room_scene
from drivers.sim.sim_robot import SimRobot
from runtime.config import Settings
from runtime.mapping.grid import SemanticGrid
from runtime.nav import NavEpisode, TraceWriter
from runtime.nav.pose_tracker import PoseTracker
from runtime.types import Pose, Primitive


def _backpack_room(furniture=()):
    return room_scene(depth=5.0, width=3.0, furniture=list(furniture), objects=[
        {"name": "backpack", "pos": (4.4, 1.5, 0.22), "size": (0.3, 0.2, 0.44)}])


def _run(scene, start, settings=None, seed=3):
    s = settings or Settings()
    s.nav.max_steps = 300

    async def go():
        robot = SimRobot(s, scene=scene, seed=seed, start_pose=start)
        await robot.start()
        tw = TraceWriter()
        ep = NavEpisode(robot, s, "my backpack", trace=tw)
        res = await ep.run()
        await robot.close()
        return robot, res, tw, ep
    return asyncio.run(go())


def test_episode_in_a_small_room_finds_and_declares():
    start = Pose(0.6, 1.5, math.pi)  # facing away from the backpack
    robot, res, tw, ep = _run(_backpack_room(), start)
    assert res.goal == "backpack"
    assert res.declared_success and res.end_reason == "declared"
    w = robot.world.pose
    assert math.hypot(w.x - 4.4, w.y - 1.5) <= Settings().nav.success_radius
    assert res.primitives == res.forward_primitives + res.rotate_primitives > 0
    kinds = {e["event"] for e in tw.events}
    assert {"start", "decision", "primitive", "end"} <= kinds
    states = [e["state"] for e in tw.of_kind("decision")]
    assert states[0] == "look_around" and states[-1] == "declare"
    assert all("reason" in e for e in tw.of_kind("decision"))


def test_low_barrier_the_lidar_misses_forces_a_repair_and_still_succeeds():
    # a 10 cm high barrier across most of the room: below the LiDAR plane (18 cm), above
    # what the robot can drive over; the gap is at the far side (y 2.2 .. 3.0)
    barrier = {"name": "coffee table", "pos": (2.5, 1.05, 0.05), "size": (0.2, 2.1, 0.10)}
    start = Pose(0.8, 1.0, 0.0)
    robot, res, tw, ep = _run(_backpack_room([barrier]), start)
    assert res.bumps >= 1 and tw.of_kind("bump_mark")
    assert res.dstar_repairs >= 1
    assert res.declared_success
    w = robot.world.pose
    assert math.hypot(w.x - 4.4, w.y - 1.5) <= Settings().nav.success_radius


def test_slips_are_caught_and_the_pose_stays_within_10_cm():
    s = Settings()
    s.sim.slip_prob = 0.5
    start = Pose(1.0, 1.5, 0.0)

    async def go():
        robot = SimRobot(s, scene=room_scene(depth=4.0, width=3.0), seed=11,
                         start_pose=start)
        await robot.start()
        t = PoseTracker(s)
        g = SemanticGrid(s.mapping, footprint_radius=s.robot.radius)
        g.integrate_scan(await robot.next_scan(since=robot.clock.now()), t.lidar_pose())
        worst = 0.0
        plan = [Primitive.rotate(math.pi / 2), Primitive.forward(0.1)] * 3 + \
            [Primitive.rotate(-math.pi / 2), Primitive.forward(0.1), Primitive.forward(0.1)] * 3
        for p in plan:
            r = await robot.execute(p)
            t.predict(r)
            scan = await robot.next_scan(since=robot.clock.now())
            t.correct(g, scan)
            g.integrate_scan(scan, t.lidar_pose())
            truth = robot.world.pose.relative_to(start)
            worst = max(worst, truth.distance_to(t.pose))
        return t, worst
    t, worst = asyncio.run(go())
    assert t.slips >= 1
    assert worst < 0.10


def test_map_survives_a_long_episode_without_decay():
    """The loop never calls SemanticGrid.decay(): after minutes of robot time (well past
    mapping.decay_half_life_s) the space explored first is still free and the walls are
    still walls; only bump marks fade (nav.blocked_mark_s, tested in test_nav_units)."""
    s = Settings()
    s.nav.max_steps = 300
    s.nav.explore_policy = "random-walk"       # never runs out of places to go
    scene = room_scene(depth=4.0, width=3.0)   # no umbrella anywhere: it searches on

    async def go():
        robot = SimRobot(s, scene=scene, seed=5, start_pose=Pose(1.0, 1.5, 0.0))
        await robot.start()
        ep = NavEpisode(robot, s, "umbrella")
        first = {}
        orig = ep._sense
        calls = [0]

        async def sense(since, matched=True):
            await orig(since, matched)
            calls[0] += 1
            if calls[0] == 6:  # a few scans in: the first view of the room is mapped
                first["free"] = ep.grid.free().copy()
                first["occ"] = ep.grid.occupied().copy()
                first["origin"] = ep.grid.origin
        ep._sense = sense
        res = await ep.run()
        return ep, res, first
    ep, res, first = asyncio.run(go())
    assert res.duration_s > 2 * s.mapping.decay_half_life_s
    assert not res.declared_success
    g = ep.grid
    assert g.origin == first["origin"]
    free_then = first["free"]
    still = g.free()[free_then].mean()
    # wall cells (within 10 cm of the room's true walls, in the map frame: start at
    # (1, 1.5) heading +x) that were occupied early are occupied still
    import numpy as np
    h, w = g.shape
    xs = g.origin[0] + (np.arange(w) + 0.5) * g.resolution
    ys = g.origin[1] + (np.arange(h) + 0.5) * g.resolution
    X, Y = np.meshgrid(xs, ys)
    inside = (X > -1.1) & (X < 3.1) & (Y > -1.6) & (Y < 1.6)
    near_wall = inside & ((np.abs(X + 1.0) < 0.1) | (np.abs(X - 3.0) < 0.1) |
                          (np.abs(Y + 1.5) < 0.1) | (np.abs(Y - 1.5) < 0.1))
    early_walls = first["occ"] & near_wall
    assert early_walls.sum() > 50
    walls = g.occupied()[early_walls].mean()
    # (grazing beams thin a wall face by a cell here and there: that is mapping, not fade)
    assert still > 0.97 and walls > 0.75
    # the contrast: decaying at the end of the episode would have faded the explored room
    # to unknown (what the loop's policy avoids)
    import copy
    g2 = copy.deepcopy(g)
    g2.decay(g.last_stamp + 4 * s.mapping.decay_half_life_s)
    assert g2.free()[free_then].mean() < 0.5


def test_random_choices_are_the_same_in_every_process():
    # hash() of a str is salted per process; the episode's generator must not depend on
    # it, or random-relay / random-walk records differ between serial, pool and Ray runs
    import subprocess
    import sys
    code = ("from drivers.sim.simple_scenes import room_scene\n"
            "from drivers.sim.sim_robot import SimRobot\n"
            "from runtime.config import Settings\n"
            "from runtime.nav import NavEpisode\n"
            "s = Settings()\n"
            "r = SimRobot(s, scene=room_scene(depth=3.0, width=3.0))\n"
            "print(NavEpisode(r, s, 'backpack').rng.random())\n")
    draws = set()
    for salt in ("1", "2", "3"):
        env = dict(__import__("os").environ, PYTHONHASHSEED=salt)
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             env=env, timeout=120)
        assert out.returncode == 0, out.stderr[-2000:]
        draws.add(out.stdout.strip().splitlines()[-1])
    assert len(draws) == 1, draws


def test_a_second_episode_recalls_the_goal_the_kept_scene_graph_holds():
    """The service keeps map and scene graph between episodes: an episode whose goal the
    graph already holds surveys, then heads for it as a place to look (not as a sighting:
    it still needs fresh ones before it declares), and gets there sooner than with the
    same map and a graph that lacks it. A robot process restarted with the same state
    (its clock at 0, the graph's stamps from the old clock) must not take the recalled
    goal for one seen a frame ago (it would face it from across the wall and park it)."""
    import copy
    from drivers.sim.simple_scenes import two_rooms_scene
    from runtime.clock import VirtualClock
    s = Settings()
    s.nav.max_steps = 300
    start = Pose(0.5, 2.5, math.pi)
    scene = two_rooms_scene(depth=6.0, width=3.0, split=3.0, door=(0.6, 0.9), objects=[
        {"name": "backpack", "pos": (5.6, 2.6, 0.22), "size": (0.3, 0.2, 0.44)}])

    async def episode(symbolic, grid, clock=None):
        robot = SimRobot(s, scene=scene, seed=3, start_pose=start, clock=clock)
        await robot.start()
        tw = TraceWriter()
        ep = NavEpisode(robot, s, "backpack", symbolic=symbolic, grid=grid, trace=tw)
        res = await ep.run()
        end = robot.clock.now()
        await robot.close()
        return res, tw, ep, end

    async def go():
        r1, _, first, end = await episode(None, None)
        kept = lambda: (copy.deepcopy(first.symbolic), copy.deepcopy(first.grid))  # noqa
        # the map frame is the first start's: the robot is back there for each run
        recall = await episode(*kept(), clock=VirtualClock(start=end + 1.0, auto=True))
        sym, grid = kept()
        for n in sym.graph.find("backpack"):   # the same state, without the goal node
            del sym.graph.nodes[n.id]
        sym.graph._arr = sym.graph._rel = sym.graph._edges = None
        without = await episode(sym, grid, clock=VirtualClock(start=end + 1.0, auto=True))
        restarted = await episode(*kept(), clock=VirtualClock(start=0.0, auto=True))
        return r1, recall, without, restarted
    r1, (r2, tw, second, _), (r3, _, _, _), (r4, tw4, _, _) = asyncio.run(go())
    assert r1.declared_success and r2.declared_success and r3.declared_success
    recalled = tw.of_kind("start")[0]["recalled"]
    assert len(recalled) == 1 and recalled[0]["hits"] == 0
    # map frame: the start pose faces away from it, so the backpack is 5.1 m behind
    assert math.hypot(recalled[0]["x"] + 5.1, recalled[0]["y"] + 0.1) < 0.5
    assert second.memory.best().hits >= 2          # declared on fresh sightings
    assert r2.primitives < r3.primitives
    for trace in (tw, tw4):
        states = [e["state"] for e in trace.of_kind("decision")]
        first_other = next(st for st in states if st != "look_around")
        assert states[0] == "look_around" and first_other == "approach"
        assert not trace.of_kind("park")
    assert r4.declared_success


def test_squeeze_turns_only_when_a_turn_brings_the_heading_nearer():
    # the lattice follower found no route (the robot stands in an inflated cell): the
    # squeeze turned whenever the path was over 30 deg off, so at 45 deg off a 90 deg
    # step overshot to 45 deg off the other side and the next squeeze turned back
    s = Settings()
    robot = SimRobot(s, scene=_backpack_room(), seed=3, start_pose=Pose(0.6, 1.5, 0.0))
    ep = NavEpisode(robot, s, "backpack")
    g = ep.grid
    g.ensure_contains(-2.0, -2.0, 2.0, 2.0)
    pose = Pose(0.0, 0.0, 0.0)
    for off_deg, want in ((44.0, "forward"), (-40.0, "forward"), (20.0, "forward"),
                          (60.0, "rotate"), (-120.0, "rotate")):
        a = math.radians(off_deg)
        path = [g.world_to_cell(0.05 * k * math.cos(a), 0.05 * k * math.sin(a))
                for k in range(6)]
        (prim,) = ep._squeeze(pose, path)
        assert prim.kind.value == want, (off_deg, prim)
        if want == "rotate":
            assert math.copysign(1.0, prim.amount) == math.copysign(1.0, a)
