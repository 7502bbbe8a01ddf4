"""Occupancy and semantics are versioned apart: a detection leaves geometry caches alone."""
from mapping_scenes import cast, room_with_furniture
from runtime.config import MappingConfig
from runtime.mapping.grid import SemanticGrid
from runtime.mapping.scan_match import match_scan
from runtime.types import ObjectObservation, Pose


def _mapped():
    g = SemanticGrid(MappingConfig(size=8.0, decay_half_life_s=0.0))
    for _ in range(3):
        g.integrate_scan(cast(room_with_furniture(), 0.0, 0.0, 0.0), Pose())
    return g


def test_add_observation_keeps_the_geometry_caches():
    g = _mapped()
    cost = g.traversability()
    g.reachable_cell((1.0, 0.0), 0.3, (0.0, 0.0))
    reach = g._reach_cache
    match_scan(g, cast(room_with_furniture(), 0.02, 0.0, 0.0), Pose(0.02, 0.0, 0.0))
    layers, epoch = g._layers, g._layers_epoch
    occ, sem, ver = g.occupancy_version, g.semantic_version, g.version
    g.add_observation(ObjectObservation("cup", 0.8, (1.0, 0.5, 0.7), 0.1, 0.0))
    assert g.occupancy_version == occ and g.semantic_version == sem + 1
    assert g.version == ver + 1
    assert g.traversability() is cost
    g.reachable_cell((1.0, 0.0), 0.3, (0.0, 0.0))
    assert g._reach_cache is reach
    match_scan(g, cast(room_with_furniture(), 0.02, 0.0, 0.0), Pose(0.02, 0.0, 0.0))
    assert g._layers is layers and g._layers_epoch == epoch and g._layers.seq == 0


def test_add_observation_keeps_the_reference_caches_too():
    g = SemanticGrid(MappingConfig(size=8.0, decay_half_life_s=0.0), incremental=False)
    for _ in range(3):
        g.integrate_scan(cast(room_with_furniture(), 0.0, 0.0, 0.0), Pose())
    cost = g.traversability()
    match_scan(g, cast(room_with_furniture(), 0.02, 0.0, 0.0), Pose(0.02, 0.0, 0.0))
    field = g._match_field
    g.add_observation(ObjectObservation("cup", 0.8, (1.0, 0.5, 0.7), 0.1, 0.0))
    assert g.traversability() is cost
    match_scan(g, cast(room_with_furniture(), 0.02, 0.0, 0.0), Pose(0.02, 0.0, 0.0))
    assert g._match_field is field


def test_a_scan_or_an_external_version_bump_invalidates_them():
    g = _mapped()
    cost = g.traversability().copy()
    occ = g.occupancy_version
    g.integrate_scan(cast(room_with_furniture(), 0.0, 0.0, 0.0), Pose())
    assert g.occupancy_version == occ + 1
    g.logodds[:] = -2.0   # direct writes are announced by bumping version
    g.version += 1
    new = g.traversability()
    assert (new == 1.0).all() and not (cost == 1.0).all()
