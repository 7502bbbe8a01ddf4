"""Unit behaviour of the navigation loop's parts: PoseTracker, TargetMemory, RelayPolicy,
the trace, bump marks, and target validation before motion."""
from __future__ import annotations

import asyncio
import json
import math

import numpy as np
import pytest

from runtime.config import Settings
from runtime.mapping.grid import SemanticGrid
from runtime.nav.pose_tracker import PoseTracker
from runtime.nav.relay_policy import RelayPolicy
from runtime.nav.target_memory import TargetMemory
from runtime.nav.trace import TraceWriter
from runtime.types import ObjectObservation, Outcome, Pose, Primitive, PrimitiveResult, Scan


def box_scan(pose: Pose, width: float = 3.0, depth: float = 4.0, n: int = 360) -> Scan:
    from drivers.sim.box_room import box_ranges
    a = np.linspace(-math.pi, math.pi, n, endpoint=False)
    return Scan(0.0, a, box_ranges(pose, a, width, depth), np.full(n, 40))


def test_rotation_slip_is_caught_and_heading_follows_the_gyro():
    s = Settings()
    t = PoseTracker(s)
    # encoders say +90 deg, the gyro measured +35 deg: the wheels slipped
    r = PrimitiveResult(Primitive.rotate(math.pi / 2), Outcome.DONE,
                        odom=Pose(0.0, 0.0, math.pi / 2), imu_yaw=math.radians(35.0))
    est = t.predict(r)
    assert est.slip and t.slips == 1
    assert abs(math.degrees(est.pose.theta) - 35.0) < 1e-6
    assert "slip" in est.detail
    # within tolerance: fused, no slip
    r2 = PrimitiveResult(Primitive.rotate(math.pi / 2), Outcome.DONE,
                         odom=Pose(0.0, 0.0, math.pi / 2), imu_yaw=math.radians(88.0))
    est2 = t.predict(r2)
    assert not est2.slip
    assert 35.0 + 88.0 - 0.1 <= math.degrees(est2.pose.theta) <= 35.0 + 90.0


def test_scan_match_pulls_a_drifted_prediction_back():
    s = Settings()
    g = SemanticGrid(s.mapping, footprint_radius=s.robot.radius)
    t = PoseTracker(s)
    truth = Pose(1.0, 1.2, 0.0)  # robot pose in the box room frame (map = start pose)
    mount = t.mount
    for _ in range(3):
        g.integrate_scan(box_scan(truth.compose(mount)), Pose().compose(mount))
    # odometry claims 10 cm forward but the robot slipped and moved only 4 cm
    moved = Pose(truth.x + 0.04, truth.y, 0.0)
    t.predict(PrimitiveResult(Primitive.forward(0.1), Outcome.DONE, odom=Pose(0.1, 0, 0),
                              imu_yaw=0.0))
    assert abs(t.pose.x - 0.10) < 1e-9
    est = t.correct(g, box_scan(moved.compose(mount)))
    assert est.matched
    assert abs(est.pose.x - 0.04) < 0.03 and abs(est.pose.y) < 0.03


def _obs(label, x, y, z, score=0.8, sigma=0.1, stamp=0.0):
    return ObjectObservation(label, score, (x, y, z), sigma, stamp)


def test_goal_on_a_table_is_not_dropped_when_close_or_hidden():
    s = Settings()
    cam = s.robot.camera
    m = TargetMemory("backpack", math.radians(62), math.radians(48), cam.z, 4.0)
    m.observe([_obs("backpack", 3.0, 0.0, 0.85), _obs("backpack", 3.0, 0.0, 0.85)], 1.0)
    h = m.best()
    conf0 = h.confidence
    # one metre away, straight ahead: the table top hides it from a camera at 12 cm
    for k in range(10):
        m.missed(Pose(2.0, 0.0, 0.0), None, None, [], 2.0 + k)
    assert m.best() is h and h.confidence == conf0 and h.misses == 0
    # further off, but a table the scene graph knows stands in the line of sight
    for k in range(10):
        m.missed(Pose(0.5, 0.0, 0.0), None, None, [], 20.0 + k, occluders=[(2.3, 0.1)])
    assert m.best() is h and h.confidence == conf0
    # in clear view on the floor and not detected: that is evidence, it fades and goes
    # (from several places: frames from one spot share their occlusion, counted once)
    m2 = TargetMemory("backpack", math.radians(62), math.radians(48), cam.z, 4.0)
    m2.observe([_obs("backpack", 2.0, 0.0, 0.2)], 1.0)
    h2 = m2.best()
    for k in range(12):
        m2.missed(Pose(0.0, 0.0, 0.0), None, None, [], 2.0 + k)
    assert h2.misses == 1 and m2.best() is h2
    for k in range(12):
        m2.missed(Pose(-0.3 * (k + 1), 0.05 * (k % 2), 0.0), None, None, [], 20.0 + k)
    assert m2.best() is None and m2.dropped


class _Vocab:
    pass


def _symbolic_with(nodes, settings):
    from runtime.memory.layer import SymbolicLayer
    sym = SymbolicLayer.from_settings(settings)
    obs = [_obs(label, x, y, 0.4, score=0.9, stamp=1.0) for label, x, y in nodes]
    for _ in range(3):
        sym.observe(obs, 1.0)
    return sym


def _box_room_grid(s):
    """The map a robot at (1, 1) of a 4 x 3 m room builds from four scans (map frame = its
    start: the room spans x -1..3, y -1..2)."""
    g = SemanticGrid(s.mapping, footprint_radius=s.robot.radius)
    mount = PoseTracker(s).mount
    for _ in range(4):
        g.integrate_scan(box_scan(Pose(1.0, 1.0, 0.0).compose(mount)), Pose().compose(mount))
    return g


def test_unreachable_anchor_is_not_chosen():
    s = Settings()
    g = _box_room_grid(s)
    # map frame = the robot at (1, 1) in a 4 x 3 m room: the room spans x -1..3, y -1..2
    kg_labels = ("bed", "chair", "couch", "dining table", "bench")
    sym = _symbolic_with([], s)
    kg = sym.kg
    goal = "backpack"
    ranked = sorted((l for l in kg_labels if l in kg), key=lambda l: -(
        kg.co_freq(l, goal) / max(kg.scene_count(l), 1)))
    best_label, second = ranked[0], ranked[1]
    # the most promising anchor stands outside the walls (2 m beyond), the other inside
    sym = _symbolic_with([(best_label, 5.0, 0.5), (second, 1.8, 1.0)], s)
    from runtime.nav.path_field import path_distance
    dist = path_distance(g.traversability(), g.world_to_cell(0.0, 0.0), g.resolution)
    pol = RelayPolicy("scored", goal, sym, s)
    choice = pol.choose(g, (0.0, 0.0), dist, lambda xy, r: 5.0)
    assert choice is not None and choice.label == second
    dropped = [a for a in choice.alternatives if a["label"] == best_label]
    assert dropped and "unreachable" in dropped[0]["dropped"]


def test_bump_marks_survive_free_space_beams_and_expire():
    s = Settings()
    g = SemanticGrid(s.mapping, footprint_radius=s.robot.radius)
    mount = PoseTracker(s).mount
    g.integrate_scan(box_scan(Pose(1.0, 1.0, 0.0).compose(mount)), Pose().compose(mount))
    g.mark_blocked(0.5, 0.0, 0.05, 10.0)
    cell = g.world_to_cell(0.5, 0.0)
    for _ in range(5):  # beams pass over the low obstacle and call it free
        g.integrate_scan(box_scan(Pose(1.0, 1.0, 0.0).compose(mount)), Pose().compose(mount))
        g.reassert_marks(20.0, 300.0)
    assert g.occupied()[cell]
    assert not math.isfinite(g.traversability()[cell])
    assert g.reassert_marks(400.0, 300.0) == 0
    for _ in range(14):  # once forgotten, the beams clear it like any moved obstacle
        g.integrate_scan(box_scan(Pose(1.0, 1.0, 0.0).compose(mount)), Pose().compose(mount))
    assert g.free()[cell]


def test_trace_writes_json_lines(tmp_path):
    p = tmp_path / "t.jsonl"
    with TraceWriter(str(p)) as tw:
        tw.write("decision", state="explore", pose=Pose(1, 2, 0.5), score=float("inf"),
                 alternatives=[{"xy": (1.0, 2.0), "utility": np.float64(0.5)}])
    rec = json.loads(p.read_text().splitlines()[0])
    assert rec["event"] == "decision" and rec["pose"] == [1, 2, 0.5]
    assert rec["score"] is None and rec["alternatives"][0]["utility"] == 0.5


def test_bad_target_word_fails_before_any_motion():
    from drivers.sim.simple_scenes import room_scene
    from drivers.sim.sim_robot import SimRobot
    from runtime.nav import NavEpisode
    from runtime.perception.vocabulary import UnknownObjectError
    s = Settings()
    robot = SimRobot(s, scene=room_scene(), seed=1, start_pose=Pose(1.0, 1.5, 0.0))

    async def go():
        await robot.start()
        with pytest.raises(UnknownObjectError) as err:
            NavEpisode(robot, s, "flibbertigibbet")
        return str(err.value)
    msg = asyncio.run(go())
    assert "flibbertigibbet" in msg and "unknown object" in msg
    assert robot.world.pose == Pose(1.0, 1.5, 0.0) and robot.world.bumps == 0
    with pytest.raises(ValueError):
        NavEpisode(robot, s, "   ")


def test_recovery_applies_a_rule_repair_without_touching_map_or_graph():
    from runtime.introspection.diagnosis import AnchorVisit, NavTrace
    from runtime.nav.navigator import Navigator
    from runtime.nav.exploration import Explorer
    from runtime.nav.recovery import Recovery
    from runtime.nav.relay_policy import RelayChoice
    s = Settings()
    s.introspection.enabled = True
    sym = _symbolic_with([("bed", 1.0, 0.0), ("chair", 2.0, 0.0)], s)
    nodes_before = dict(sym.graph.nodes)
    pol = RelayPolicy("scored", "backpack", sym, s)
    mem = TargetMemory("backpack", 1.0, 0.8, 0.12, 4.0)
    nav = Navigator(s, Explorer("semantic"), pol, mem, 1.0)
    bed = next(n for n in sym.graph.nodes.values() if n.label == "bed")
    nav.relay = RelayChoice("bed", bed.id, (1.0, 0.0), (0, 0), 1.0, "test")
    rec = Recovery(s, sym)
    assert rec.due(100, 0, new_failure=True)
    trace = NavTrace("backpack", (0.0, 0.0), chain=["bed"],
                     visits=[AnchorVisit("bed", 1.0, "unreachable", (1.0, 0.0))], steps=100)
    plan = rec.repair(trace, 100)
    done = rec.apply(plan, pol, nav)
    assert "bed" in plan.dropped and "bed" in pol.banned
    assert nav.relay is None and any("drop anchor bed" == d for d in done)
    assert sym.graph.nodes == nodes_before      # the scene graph is kept
    assert not rec.due(110, 1000, new_failure=True)  # cool-down between repairs


class _Ctx:
    """What Navigator.decide reads, over a real grid and the real visibility rules."""

    def __init__(self, grid, memory, pose, stamp, occluders=()):
        from runtime.nav.path_field import path_distance
        self.grid, self.memory, self.pose = grid, memory, pose
        self.pose_sigma = 0.02
        self.dist = path_distance(grid.traversability(), grid.world_to_cell(pose.x, pose.y),
                                  grid.resolution)
        self.looked = np.zeros(grid.shape)
        self.room_weight = None      # nav.room_prior off, as by default
        self.room_done = None        # nav.room_search off, as by default
        self.last_frame_stamp = stamp
        self.occluders = list(occluders)

    def cell_near(self, xy, radius, inner=0.0):
        from runtime.nav.path_field import cell_near
        return cell_near(self.grid, self.dist, xy, radius, inner)

    def look_again(self):
        self.looked = np.zeros(self.grid.shape)

    def dist_from(self, cell):
        from runtime.nav.path_field import path_distance
        return path_distance(self.grid.traversability(), cell, self.grid.resolution)

    def can_see(self, h):
        return self.memory.visibility(h, self.pose, None, None, self.occluders)

    def prior_at(self, xs, ys):
        return np.zeros(np.shape(xs))

    def turns(self):
        return []

    def view_gain(self, xy, radius):
        return 0.0

    def visit(self, *a):
        pass


def test_a_sighting_that_cannot_be_confirmed_is_parked_not_chased_in_a_loop():
    from runtime.nav import navigator as nv
    from runtime.nav.exploration import Explorer
    s = Settings()
    g = _box_room_grid(s)
    cam = s.robot.camera
    mem = TargetMemory("laptop", math.radians(62), math.radians(48), cam.z, 4.0)
    # seen once, on a table top 0.3 m ahead (too close and too high to frame from here)
    mem.observe([_obs("laptop", 0.3, 0.0, 0.76, score=0.7)], 1.0)
    h = mem.best()
    sym = _symbolic_with([], s)
    nav = nv.Navigator(s, Explorer("semantic"), RelayPolicy("scored", "laptop", sym, s),
                       mem, math.radians(62))
    nav.state = nv.EXPLORE
    d = nav.decide(_Ctx(g, mem, Pose(0.0, 0.0, 0.0), stamp=2.0))
    # not "face it" from under the table: back off to where a low camera can frame it
    lo, hi = nav.view_ring(h)
    assert d.state == nv.APPROACH and lo >= 1.6
    gx, gy = d.goal_xy
    assert lo - 0.05 <= math.hypot(gx - h.x, gy - h.y) <= hi + 0.05
    # from that spot a known table stands in the line of sight: park it, and explore on
    # instead of turning back to it decision after decision
    at = Pose(gx, gy, math.atan2(h.y - gy, h.x - gx))
    occ = [(0.5 * (gx + h.x), 0.5 * (gy + h.y))]
    states = [nav.decide(_Ctx(g, mem, at, stamp=3.0 + k, occluders=occ)).state
              for k in range(6)]
    assert h.id in nav.parked and nv.FACE not in states and nv.APPROACH not in states
    assert any(e["kind"] == "park" for e in nav.events)
    # a new sighting unparks it
    mem.observe([_obs("laptop", 0.3, 0.0, 0.76, score=0.7)], 10.0)
    assert nav.active_hypothesis() is h and h.id not in nav.parked


def test_a_large_goal_no_free_cell_comes_near_is_closed_in_on_and_declared_beside():
    from runtime.nav import navigator as nv
    from runtime.nav.exploration import Explorer
    s = Settings()
    g = _box_room_grid(s)       # free floor ends about 0.12 m inside the wall at x = 3
    cam = s.robot.camera

    def bed_nav(sigma):
        mem = TargetMemory("bed", math.radians(62), math.radians(48), cam.z, 4.0)
        for k in range(2):      # a bed beyond the wall: its centre 0.87 m from free floor
            mem.observe([_obs("bed", 3.72, 0.5, 0.25, score=0.9, sigma=sigma)], 1.0 + k)
        nav = nv.Navigator(s, Explorer("semantic"),
                           RelayPolicy("scored", "bed", _symbolic_with([], s), s), mem,
                           math.radians(62))
        return mem, nav
    mem, nav = bed_nav(0.14)
    h = mem.best()
    # from across the room no free cell lies within the loose radius: close in first
    d = nav.decide(_Ctx(g, mem, Pose(-0.5, 0.5, 0.0), stamp=2.0))
    assert d.state == nv.APPROACH and "close in" in d.reason
    assert math.hypot(d.goal_xy[0] - h.x, d.goal_xy[1] - h.y) <= nv.CLOSE_IN_M + 1e-6
    # from close by, a well-placed large goal is approached to its side and declared there
    d = nav.decide(_Ctx(g, mem, Pose(2.3, 0.5, 0.0), stamp=2.0))
    assert d.state == nv.APPROACH
    gx, gy = d.goal_xy
    assert math.hypot(gx - h.x, gy - h.y) <= 0.9
    d = nav.decide(_Ctx(g, mem, Pose(gx, gy, 0.0), stamp=2.0))
    assert d.state == nv.DECLARE, d.reason
    # a poorly placed one is not declared beside: its approach fails and it is forgotten,
    # but after three tries, not three decisions in a row (the map around it still grows)
    mem, nav = bed_nav(0.5)
    states = [nav.decide(_Ctx(g, mem, Pose(2.3, 0.5, 0.0), stamp=2.0)).state
              for _ in range(3)]
    assert nv.DECLARE not in states and mem.best() is not None
    for _ in range(2):
        for _ in range(nv.RETRY_STEPS):
            nav.spent()
        states.append(nav.decide(_Ctx(g, mem, Pose(2.3, 0.5, 0.0), stamp=2.0)).state)
    assert nv.DECLARE not in states and mem.best() is None
    assert any(e["kind"] == "forget" for e in nav.events)


def test_a_large_goal_closed_in_on_keeps_its_side_view_while_the_path_leads_away():
    from runtime.nav import navigator as nv
    from runtime.nav.exploration import Explorer
    s = Settings()
    g = _box_room_grid(s)
    cam = s.robot.camera
    mem = TargetMemory("bed", math.radians(62), math.radians(48), cam.z, 4.0)
    for k in range(2):      # beyond the wall at x = 3, its centre 0.87 m from free floor
        mem.observe([_obs("bed", 3.72, 0.5, 0.25, score=0.9, sigma=0.14)], 1.0 + k)
    h = mem.best()
    nav = nv.Navigator(s, Explorer("semantic"),
                       RelayPolicy("scored", "bed", _symbolic_with([], s), s), mem,
                       math.radians(62))
    d = nav.decide(_Ctx(g, mem, Pose(2.3, 0.5, 0.0), stamp=2.0))
    assert d.state == nv.APPROACH and "close in" not in d.reason
    side = d.goal_xy
    # the way to that view leads out of the CLOSE_IN_M circle for a while: the approach
    # keeps its view instead of turning back to close in again
    away = Pose(h.x - nv.CLOSE_IN_M - 0.3, 0.5, math.pi)
    d = nav.decide(_Ctx(g, mem, away, stamp=2.0))
    assert d.state == nv.APPROACH and "close in" not in d.reason, d.reason
    assert math.hypot(d.goal_xy[0] - side[0], d.goal_xy[1] - side[1]) <= 0.15


def test_two_weak_sightings_do_not_ground_a_goal_but_a_clear_one_does():
    from runtime.nav import stop_rule
    cam = Settings().robot.camera
    m = TargetMemory("clock", math.radians(62), math.radians(48), cam.z, 4.0)
    # two false-positive-like boxes (score 0.45) projected to the same spot
    m.observe([_obs("clock", 2.0, 0.0, 0.5, score=0.45)], 1.0)
    m.observe([_obs("clock", 2.0, 0.0, 0.5, score=0.45)], 2.0)
    h = m.best()
    assert h.hits == 2 and h.confidence >= stop_rule.MIN_CONFIDENCE
    assert not stop_rule.grounded(h)
    m.observe([_obs("clock", 2.0, 0.0, 0.5, score=0.45)], 3.0)
    assert stop_rule.grounded(h)
    m2 = TargetMemory("clock", math.radians(62), math.radians(48), cam.z, 4.0)
    m2.observe([_obs("clock", 2.0, 0.0, 0.5, score=0.8)], 1.0)
    m2.observe([_obs("clock", 2.0, 0.0, 0.5, score=0.45)], 2.0)
    assert stop_rule.grounded(m2.best())


def test_a_look_alike_read_as_something_else_is_not_grounded_as_the_goal():
    from runtime.nav import stop_rule
    cam = Settings().robot.camera
    m = TargetMemory("backpack", math.radians(62), math.radians(48), cam.z, 4.0)
    # a suitcase boxed as a backpack in one frame, as a suitcase in the next two
    m.observe([_obs("backpack", 2.0, 0.0, 0.22)], 1.0)
    fused = m.observe([_obs("suitcase", 2.1, 0.05, 0.33)], 2.0)
    h = m.best()
    assert h.rivals == 1 and fused == ([], [h.id]) and h.confidence < 0.5
    fused = m.observe([_obs("suitcase", 2.0, 0.0, 0.33)], 3.0)
    assert m.best() is None and m.dropped == [h] and fused.rivaled == [h.id]
    # the label showing up there again revives it with its readings: a second look-alike
    # box does not ground it as a fresh hypothesis's two sightings would
    m.observe([_obs("backpack", 2.05, 0.0, 0.22)], 4.0)
    assert m.best() is h and h.hits == 2 and h.rivals == 2 and not stop_rule.grounded(h)
    # not rivals: a support under the goal (a bed's centre is lower and it is far larger),
    # another object beside it, and a look-alike in the same frame as the goal
    m2 = TargetMemory("backpack", math.radians(62), math.radians(48), cam.z, 4.0)
    m2.observe([_obs("backpack", 2.0, 0.0, 0.22)], 1.0)
    m2.observe([_obs("bed", 2.1, 0.0, 0.25), _obs("suitcase", 2.7, 0.0, 0.33)], 2.0)
    m2.observe([_obs("backpack", 2.0, 0.0, 0.22), _obs("handbag", 2.05, 0.0, 0.13)], 3.0)
    h2 = m2.best()
    assert h2.rivals == 0 and h2.hits == 2 and stop_rule.grounded(h2)
    assert not m2.lookalike("bed") and m2.lookalike("suitcase") and not m2.lookalike("backpack")


def test_a_recalled_goal_needs_fresh_sightings_and_clear_misses_drop_it():
    from runtime.nav import stop_rule
    from runtime.nav.target_memory import RECALL_MAX
    cam = Settings().robot.camera
    m = TargetMemory("backpack", math.radians(62), math.radians(48), cam.z, 4.0)
    ids = m.recall([((2.0, 0.0, 0.22), 0.1, 0.95, 5.0), ((0.0, 3.0, 0.22), 0.1, 0.02, 5.0),
                    ((1.0, 1.0, 0.22), float("nan"), 0.9, 5.0)])
    assert len(ids) == 1                       # the unsure and the corrupt node are not
    h = m.best()
    assert h.hits == 0 and h.confidence == RECALL_MAX and not stop_rule.grounded(h)
    m.observe([_obs("backpack", 2.05, 0.0, 0.22, score=0.8)], 10.0)
    m.observe([_obs("backpack", 2.0, 0.05, 0.22, score=0.8)], 11.0)
    assert m.best() is h and h.hits == 2 and stop_rule.grounded(h)
    # a recalled goal that is not there: misses from distinct clear views drop it
    m2 = TargetMemory("backpack", math.radians(62), math.radians(48), cam.z, 4.0)
    m2.recall([((2.0, 0.0, 0.22), 0.1, 0.9, 5.0)])
    for k in range(8):
        m2.missed(Pose(0.0, 0.3 * k - 1.0, math.atan2(-(0.3 * k - 1.0), 2.0)), None, None,
                  [], 10.0 + k)
    assert m2.best() is None and len(m2.dropped) == 1


def test_recalled_goals_rank_by_confidence_as_misses_lower_one():
    cam = Settings().robot.camera
    m = TargetMemory("backpack", math.radians(62), math.radians(48), cam.z, 4.0)
    a, b = m.recall([((2.0, 0.0, 0.22), 0.1, 0.9, 5.0), ((0.0, 3.0, 0.22), 0.1, 0.9, 5.0)])
    assert m.best().id == a
    m.missed(Pose(0.0, 0.0, 0.0), None, None, [], 10.0)   # a clear view of a, no backpack
    assert m.best().id == b


def test_small_leftover_floor_waits_until_larger_unseen_areas_are_visited():
    """A patch of unlooked floor next to the robot (less than MIN_GAIN) waits while a view
    of a larger unseen area exists; once that is looked at, the leftover is still chosen
    (deferred, not dropped)."""
    from runtime.nav.exploration import GAIN_RADIUS, LEFTOVER_GAIN, MIN_GAIN, Explorer
    from runtime.nav.path_field import path_distance
    s = Settings()
    g = _box_room_grid(s)
    dist = path_distance(g.traversability(), g.world_to_cell(0.0, 0.0), g.resolution)
    looked = np.full(g.shape, 2.0, np.float32)

    def mark(x0, x1, y0, y1, value):
        r0, c0 = g.world_to_cell(x0, y0)
        r1, c1 = g.world_to_cell(x1, y1)
        looked[r0:r1, c0:c1] = value

    mark(-0.95, -0.2, -0.9, 0.9, 0.0)    # 1.3 m^2 right behind the robot
    mark(1.2, 2.9, -0.9, 1.9, 0.0)       # a 1.7 x 2.8 m unseen area 1.2 m ahead
    ex = Explorer("semantic")
    gain = ex.gain_map(g, looked)
    assert LEFTOVER_GAIN <= gain[g.world_to_cell(-0.5, 0.0)] < MIN_GAIN
    first = ex.choose(g, looked, dist, (0.0, 0.0))
    assert first is not None and first.gain >= MIN_GAIN and first.xy[0] > 0.0
    mark(1.2, 2.9, -0.9, 1.9, 2.0)       # the large area was looked at
    second = ex.choose(g, looked, dist, (0.0, 0.0))
    assert second is not None and LEFTOVER_GAIN <= second.gain < MIN_GAIN
    # a view of the patch: equal-utility views either side of it tie, and numpy's
    # argsort breaks ties differently across releases (1.24 on the Jetson, 2.x here)
    px = min(max(second.xy[0], -0.95), -0.2)
    py = min(max(second.xy[1], -0.9), 0.9)
    assert math.hypot(second.xy[0] - px, second.xy[1] - py) <= GAIN_RADIUS


def test_a_turn_to_a_leftover_waits_while_a_larger_view_exists():
    from runtime.nav.exploration import MIN_GAIN, Explorer
    from runtime.nav.path_field import path_distance
    s = Settings()
    g = _box_room_grid(s)
    dist = path_distance(g.traversability(), g.world_to_cell(0.0, 0.0), g.resolution)
    looked = np.full(g.shape, 2.0, np.float32)
    r0, c0 = g.world_to_cell(1.2, -0.9)
    r1, c1 = g.world_to_cell(2.9, 1.9)
    looked[r0:r1, c0:c1] = 0.0          # a large unseen area ahead
    ex = Explorer("semantic")
    turns = [(math.pi / 2, 0.6 * MIN_GAIN, 1)]   # one rotation, a leftover's worth
    assert ex.choose(g, looked, dist, (0.0, 0.0), turns=turns).kind == "view"
    looked[r0:r1, c0:c1] = 2.0          # nothing large left: the turn is taken
    assert ex.choose(g, looked, dist, (0.0, 0.0), turns=turns).kind == "turn"


def test_a_camera_pitched_up_sees_a_high_goal_from_nearer():
    # robot.camera.pitch_deg (positive looks down) moves the usable vertical view: a wall
    # clock at 1.2 m, 2.5 m away, is above a level camera's view, inside one pitched up
    # 10 deg, and the view ring from which to confirm it comes nearer
    from runtime.nav import navigator as nv
    from runtime.nav.exploration import Explorer
    s = Settings()
    cam = s.robot.camera
    views = {}
    for pitch_deg in (0.0, -10.0):
        m = TargetMemory("clock", math.radians(62), math.radians(48), cam.z, 4.0,
                         pitch=math.radians(pitch_deg))
        m.observe([_obs("clock", 2.5, 0.0, 1.2)], 1.0)
        h = m.best()
        seen = m.visibility(h, Pose(0.0, 0.0, 0.0), None, None)
        nav = nv.Navigator(s, Explorer("semantic"),
                           RelayPolicy("scored", "clock", _symbolic_with([], s), s),
                           m, math.radians(62))
        views[pitch_deg] = (seen, nav.view_ring(h)[0])
    assert not views[0.0][0].visible and "vertical" in views[0.0][0].reason
    assert views[-10.0][0].visible
    assert views[-10.0][1] < 2.5 < views[0.0][1]


def test_a_goal_grounded_before_the_map_has_free_floor_does_not_end_the_episode():
    # the first frames ground a tv 3 m away while the map is one scan deep (no cell is
    # free yet, so no approach cell and nothing to explore): the survey goes on, the
    # episode does not give up at 0 primitives
    from runtime.nav import navigator as nv
    from runtime.nav.exploration import Explorer
    s = Settings()
    g = SemanticGrid(s.mapping, footprint_radius=s.robot.radius)
    cam = s.robot.camera
    mem = TargetMemory("tv", math.radians(62), math.radians(48), cam.z, 4.0)
    nav = nv.Navigator(s, Explorer("semantic"),
                       RelayPolicy("scored", "tv", _symbolic_with([], s), s),
                       mem, math.radians(62))
    mem.observe([_obs("tv", 3.0, -1.0, 0.5, score=0.8)], 0.2)
    assert nav.decide(_Ctx(g, mem, Pose(0.0, 0.0, -0.3), stamp=0.2)).state == nv.FACE
    mem.observe([_obs("tv", 3.0, -1.0, 0.5, score=0.8)], 0.6)
    d = nav.decide(_Ctx(g, mem, Pose(0.0, 0.0, -0.3), stamp=0.6))
    assert d.state == nv.LOOK_AROUND and d.rotate
    assert mem.best() is not None    # the sighting stays for when the map has grown


def test_a_survey_cut_short_by_a_sighting_that_comes_to_nothing_is_resumed_there():
    # one sighting in the second view of the start survey: the robot turns to it and looks
    # again; not seen again, it is parked, and the robot finishes the survey from where
    # it stands (the views it skipped were never looked at) before it explores
    from runtime.nav import navigator as nv
    from runtime.nav.exploration import Explorer
    s = Settings()
    g = _box_room_grid(s)
    cam = s.robot.camera
    mem = TargetMemory("backpack", math.radians(62), math.radians(48), cam.z, 4.0)
    nav = nv.Navigator(s, Explorer("semantic"),
                       RelayPolicy("scored", "backpack", _symbolic_with([], s), s),
                       mem, math.radians(62))
    at = Pose(0.0, 0.0, 0.0)
    assert nav.decide(_Ctx(g, mem, at, stamp=0.2)).state == nv.LOOK_AROUND
    left = nav.look_left
    at = Pose(0.0, 0.0, math.pi / 2)
    mem.observe([_obs("backpack", 1.0, -0.6, 0.2, score=0.7)], 0.6)   # 121 deg off-axis
    d = nav.decide(_Ctx(g, mem, at, stamp=0.6))
    assert d.state == nv.FACE and "turn to face" in d.reason
    at = Pose(0.0, 0.0, math.atan2(-0.6, 1.0))
    states = [nav.decide(_Ctx(g, mem, at, stamp=1.0 + k)) for k in range(nv.SIGHTING_FRAMES + 1)]
    assert [d.state for d in states[:-1]] == [nv.FACE] * nv.SIGHTING_FRAMES
    assert mem.best().id in nav.parked
    assert states[-1].state == nv.LOOK_AROUND and "resumed" in states[-1].reason
    assert nav.look_left == left - 1
    # the rest of the survey, then exploration
    rest = [nav.decide(_Ctx(g, mem, at, stamp=10.0 + k)).state for k in range(left)]
    assert rest[:left - 1] == [nv.LOOK_AROUND] * (left - 1) and rest[-1] != nv.LOOK_AROUND
    # a survey is not resumed once the robot has driven off (the views would be others)
    nav = nv.Navigator(s, Explorer("semantic"),
                       RelayPolicy("scored", "backpack", _symbolic_with([], s), s),
                       TargetMemory("backpack", math.radians(62), math.radians(48),
                                    cam.z, 4.0), math.radians(62))
    nav.decide(_Ctx(g, nav.memory, Pose(0.0, 0.0, 0.0), stamp=0.2))
    nav.state = nv.APPROACH
    assert nav.decide(_Ctx(g, nav.memory, Pose(1.0, 0.5, 0.0), stamp=0.4)).state \
        != nv.LOOK_AROUND


def _two_rooms_and_a_hallway(s):
    """A map with a hallway (y -0.5..0.5) from a west room (x -3..-0.5) to an east room
    (x 7.5..10), both 3 m deep."""
    g = SemanticGrid(s.mapping, footprint_radius=s.robot.radius)
    g.logodds[:] = 3.0

    def free(x0, x1, y0, y1):
        r0, c0 = g.world_to_cell(x0, y0)
        r1, c1 = g.world_to_cell(x1, y1)
        g.logodds[r0:r1, c0:c1] = -3.0
    free(-3.0, 9.9, -0.5, 0.5)
    free(-3.0, -0.5, -1.5, 1.5)
    free(7.5, 9.9, -1.5, 1.5)
    g.version += 1
    return g


def _exploring_navigator(s, goal="chair"):
    """A Navigator past its start survey, exploring, with an empty scene graph."""
    from runtime.nav import navigator as nv
    from runtime.nav.exploration import Explorer
    mem = TargetMemory(goal, math.radians(62), math.radians(48), s.robot.camera.z, 4.0)
    nav = nv.Navigator(s, Explorer("semantic"),
                       RelayPolicy("scored", goal, _symbolic_with([], s), s), mem,
                       math.radians(62))
    nav.state, nav.look_left = nv.EXPLORE, 0
    return mem, nav


def test_a_long_trip_is_not_given_up_for_a_near_view_the_other_way():
    """Half way down the hallway to an unseen room, unseen floor appears behind the robot.
    Its utility per primitive beats the trip's by more than SWITCH_FACTOR, but going there
    and then back on to the room yields less per primitive than the trip alone: keep the
    trip (val s1006-chair-02 never entered its kitchen)."""
    from runtime.nav import navigator as nv
    from runtime.nav.exploration import detour_pays
    s = Settings()
    g = _two_rooms_and_a_hallway(s)
    mem, nav = _exploring_navigator(s)
    base = np.full(g.shape, 2.0, np.float32)    # looked at everywhere ...

    def unlooked(looked, x0, x1, y0, y1):
        r0, c0 = g.world_to_cell(x0, y0)
        r1, c1 = g.world_to_cell(x1, y1)
        looked[r0:r1, c0:c1] = 0.0
        return looked

    def decide(x, looked):
        ctx = _Ctx(g, mem, Pose(x, 0.0, 0.0), stamp=1.0)
        ctx.looked = looked
        return nav.decide(ctx)

    east = unlooked(base.copy(), 7.5, 9.9, -1.5, 1.5)     # ... but the east room
    d = decide(0.0, east)
    assert d.state == nv.EXPLORE and d.goal_xy[0] > 6.5
    trip = nav.explore_goal
    both = unlooked(east.copy(), -3.0, -1.25, -1.5, 1.5)  # most of the west room
    for _ in range(nv.RECHOOSE_EVERY):
        nav.spent()
    ctx = _Ctx(g, mem, Pose(1.0, 0.0, 0.0), stamp=2.0)
    ctx.looked = both
    west = nav.explorer.choose(g, both, ctx.dist, (1.0, 0.0))
    now = nav.explorer.utility_of(g, both, ctx.dist, trip)
    assert west.xy[0] < 0.0 and west.utility > nv.SWITCH_FACTOR * now
    d = nav.decide(ctx)
    assert nav.explore_goal is trip and d.goal_xy == trip.xy
    # the same view on the way (no path back) is worth the stop
    r, c = trip.cell
    assert not detour_pays(now, ctx.dist[r, c], west, ctx.dist_from(west.cell)[r, c],
                           s.nav.forward_step)
    assert detour_pays(now, ctx.dist[r, c], west, ctx.dist[r, c] - west.path,
                       s.nav.forward_step)


def test_a_long_trip_is_allowed_the_primitives_its_length_needs():
    """GOAL_STEP_LIMIT (80 primitives) cannot take the robot 8.6 m down a hallway: a goal
    is given up only after GOAL_STEPS_PER_M per metre of its path when chosen."""
    from runtime.nav import navigator as nv
    s = Settings()
    g = _two_rooms_and_a_hallway(s)
    mem, nav = _exploring_navigator(s)
    looked = np.full(g.shape, 2.0, np.float32)
    r0, c0 = g.world_to_cell(7.5, -1.5)
    r1, c1 = g.world_to_cell(9.9, 1.5)
    looked[r0:r1, c0:c1] = 0.0

    def decide(x):
        ctx = _Ctx(g, mem, Pose(x, 0.0, 0.0), stamp=1.0)
        ctx.looked = looked
        return nav.decide(ctx)
    decide(0.0)
    trip = nav.explore_goal
    limit = nv.GOAL_STEPS_PER_M * trip.path
    assert trip.xy[0] > 6.5 and limit > 2 * nv.GOAL_STEP_LIMIT
    x = 0.0
    while nav.goal_steps < limit - 1:     # a slow trip: 2 cm per primitive
        nav.spent()
        x += 0.02
        decide(x)
        assert nav.explore_goal is trip and not nav.explorer.blacklist
    for _ in range(2):
        nav.spent()
    decide(x)
    assert nav.explorer.blacklist and nav.explore_goal is not trip


def test_a_map_looked_at_everywhere_is_swept_once_more_before_giving_up():
    """The detector misses (a far or partly framed goal): with every mapped cell looked at
    and the goal not boxed, the navigator forgets the coverage and explores again, once;
    a second time it gives up."""
    from runtime.nav import navigator as nv
    s = Settings()
    g = _box_room_grid(s)
    mem, nav = _exploring_navigator(s)

    def seen_all():
        ctx = _Ctx(g, mem, Pose(0.0, 0.0, 0.0), stamp=1.0)
        ctx.looked = np.full(g.shape, 2.0, np.float32)
        return ctx
    ctx = seen_all()
    d = nav.decide(ctx)
    assert d.state == nv.EXPLORE and d.goal_cell is not None
    assert not ctx.looked.any() and [e["kind"] for e in nav.events] == ["look_again"]
    nav.explore_goal = None
    assert nav.decide(seen_all()).state == nv.GIVE_UP
