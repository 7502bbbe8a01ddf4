"""DovSG fed by the simulated robot: detections -> localise -> scene graph, end to end."""
import math

import numpy as np
import pytest

from drivers.sim.generator import generate_scene
from drivers.sim.sim_robot import SimRobot
from runtime.config import Settings
from runtime.memory.dovsg import SceneGraph, SceneGraphParams
from runtime.memory.evidence import ViewCone
from runtime.perception.localise import Localiser
from runtime.perception.vocabulary import Vocabulary
from runtime.types import Primitive


async def _sweep(seed, noise, turns=16):
    s = Settings()
    scene = generate_scene(seed)
    robot = SimRobot(s, scene=scene, seed=1, noise=noise)
    await robot.start()
    loc = Localiser(s)
    cam = s.robot.camera
    fov = 2.0 * math.atan(0.5 * s.hardware.camera.width / cam.fx)
    graph = SceneGraph(Vocabulary.load(), SceneGraphParams(half_life_s=0.0))
    for r in scene.rooms:
        graph.add_region(r.id, r.type, r.polygon)
    try:
        for _ in range(turns):
            scan = await robot.next_scan()
            frame = await robot.next_frame()
            pose = robot.world.pose
            obs = [o for o in (loc.localise(d, scan, pose, frame.stamp)
                               for d in frame.detections or ()) if o is not None]
            view = ViewCone(pose.x, pose.y, pose.theta + math.radians(cam.yaw_deg), fov,
                            cam.max_range)
            graph.update(obs, frame.stamp, view)
            await robot.execute(Primitive.rotate(2 * math.pi / turns))
    finally:
        await robot.close()
    return scene, graph


def _to_footprint(poly, x, y):
    """Distance from (x, y) to a footprint polygon (0 inside): big objects such as beds
    are localised at the face the LiDAR sees, not at their centre."""
    from runtime.memory.relations import point_in_polygon
    if point_in_polygon(x, y, poly):
        return 0.0
    best = math.inf
    for (x1, y1), (x2, y2) in zip(poly, poly[1:] + poly[:1]):
        dx, dy = x2 - x1, y2 - y1
        t = max(0.0, min(1.0, ((x - x1) * dx + (y - y1) * dy) / (dx * dx + dy * dy or 1.0)))
        best = min(best, math.hypot(x - x1 - t * dx, y - y1 - t * dy))
    return best


def _nearest(scene, label, xy):
    d = [_to_footprint(list(o.footprint()), xy[0], xy[1])
         for o in scene.objects if o.label == label]
    return min(d) if d else math.inf


@pytest.mark.parametrize("seed", [11, 20])
async def test_sweep_builds_a_graph_of_real_objects(seed):
    scene, graph = await _sweep(seed, noise=False)
    true = {}
    for o in scene.objects:
        true[o.label] = true.get(o.label, 0) + 1
    assert graph.nodes and {n.label for n in graph.nodes.values()} <= set(true)
    # repeated sightings merge into one node instead of piling up duplicates
    assert max(n.count for n in graph.nodes.values()) >= 2
    for label in {n.label for n in graph.nodes.values()}:
        assert len(graph.find(label)) <= true[label] + 1, graph.explain()
    # positions: the localiser's error, fused; most nodes lie on their object's footprint
    errors = [_nearest(scene, n.label, n.position[:2]) for n in graph.nodes.values()]
    assert np.median(errors) < 0.3, (errors, graph.explain())
    for e in graph.edges():
        if e.relation == "in-room":
            assert graph.regions[e.dst].contains(*graph.nodes[e.src].position[:2])


async def test_noisy_sweep_still_grounds_seen_objects():
    scene, graph = await _sweep(3, noise=True)
    assert graph.nodes
    best = max(graph.nodes.values(), key=lambda n: (n.count, -n.id))
    g = graph.ground(best.label)
    assert g.node.label == best.label and g.label_sim > 0.99
    assert _nearest(scene, best.label, g.node.position[:2]) < 1.0
