"""The knowledge graph learned from the simulator's generated apartments."""
import pytest

from runtime.planning.cooccurrence import CooccurrenceGraph, typed_label_sets
from runtime.planning.relay import RelayPlanner


def _train_seeds():
    try:
        from drivers.sim.splits import split_seeds
        return list(split_seeds("train"))
    except ImportError:          # before the splits landed: the documented train range
        return list(range(75))


@pytest.fixture(scope="module")
def kg():
    from drivers.sim.generator import generate_scene
    typed = []
    for seed in _train_seeds():
        typed += typed_label_sets(generate_scene(seed))
    return CooccurrenceGraph.from_scenes([l for _, l in typed],
                                         room_types=[t for t, _ in typed])


def test_clusters_put_kitchen_objects_together(kg):
    c = kg.clusters()
    assert c.modularity > 0.15
    kitchen = c.cluster_of("refrigerator")
    for label in ("oven", "sink", "toaster", "microwave", "bowl"):
        if label in kg:
            assert c.cluster_of(label) == kitchen, label
    for label in ("bed", "toilet", "couch", "tv"):
        assert c.cluster_of(label) != kitchen, label
    room, share = kg.dominant_room(c.communities[kitchen])
    assert room == "kitchen" and share > 0.6


def test_learned_priors_are_plausible(kg):
    assert kg.weight("mouse", "laptop") > kg.weight("mouse", "refrigerator")
    assert kg.weight("oven", "refrigerator") > kg.weight("oven", "bed")
    assert kg.weight("toothbrush", "toilet") > kg.weight("toothbrush", "couch")
    chain = RelayPlanner(kg, max_relays=1).best("mouse", "laptop")
    assert chain is not None and chain.edge_weights[-1] > 0
