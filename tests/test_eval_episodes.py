"""Episode generation: reproducible, balanced over targets, starts >= 2 m from success."""
import collections

import pytest

from drivers.sim.groundtruth import GroundTruth
from drivers.sim.generator import generate_scene
from runtime.config import Settings
from runtime.eval.episodes import (MIN_GEODESIC_M, EpisodeSpec, generate_episodes,
                                   parse_seeds, paper_table_episodes, reachable_targets)
from runtime.eval.variants import VARIANTS, apply_overrides, parse_variants

SEEDS = [1000, 1001]


def test_same_arguments_give_the_same_episodes():
    s = Settings()
    a = generate_episodes(SEEDS, 12, s, base_seed=3)
    b = generate_episodes(SEEDS, 12, s, base_seed=3)
    assert a == b
    assert generate_episodes(SEEDS, 12, s, base_seed=4) != a
    assert [EpisodeSpec.from_dict(e.to_dict()) for e in a] == a
    # a prefix of a larger draw is the smaller draw (N can grow without reshuffling)
    assert generate_episodes(SEEDS, 20, s, base_seed=3)[:12] == a


def test_episodes_are_valid_and_balanced():
    s = Settings()
    eps = generate_episodes(SEEDS, 30, s)
    counts = collections.Counter(e.target for e in eps)
    assert max(counts.values()) - min(counts.values()) <= 1
    for e in eps:
        gt = GroundTruth(generate_scene(e.seed), s.mapping.resolution, s.robot.radius,
                         s.sim.robot_height)
        assert e.target in reachable_targets(gt, s.nav.success_radius)
        assert e.geodesic >= MIN_GEODESIC_M and e.min_primitives >= 5
        x, y, th = e.start
        assert gt.is_free(x, y)
        assert gt.goal_distance(x, y, e.target) > s.nav.success_radius


def test_targets_filter_and_errors():
    s = Settings()
    eps = generate_episodes(SEEDS, 4, s, targets=["tv"])
    assert {e.target for e in eps} == {"tv"}
    with pytest.raises(ValueError, match="'giraffe': not reachable"):
        generate_episodes(SEEDS, 4, s, targets=["giraffe"])
    with pytest.raises(ValueError, match="at least 1"):
        generate_episodes(SEEDS, 0, s)


def test_parse_seeds():
    assert parse_seeds("val") == list(range(1000, 1015))
    assert parse_seeds("5000-5003") == [5000, 5001, 5002, 5003]
    assert parse_seeds("7,3,3,10-11") == [3, 7, 10, 11]
    for bad in ("vall", "5-3", "", "a,b"):
        with pytest.raises(ValueError, match="--split"):
            parse_seeds(bad)


def test_paper_table_uses_three_room_test_apartments():
    s = Settings()
    eps = paper_table_episodes(s, trials=2)
    assert collections.Counter(e.target for e in eps) == {
        t: 2 for t in ("laptop", "tv", "refrigerator", "sports ball", "backpack")}
    for e in eps:
        rooms = [r.type for r in generate_scene(e.seed).rooms if r.type != "hallway"]
        assert 2000 <= e.seed < 2030 and len(rooms) == 3


def test_variants_are_valid_settings_of_the_same_runtime():
    s = Settings()
    for v in VARIANTS.values():
        out = v.apply(s)
        for key, value in v.overrides.items():
            sec, k = key.split(".")
            assert getattr(getattr(out, sec), k) == value
    assert VARIANTS["frontier"].apply(s).nav.explore_policy == "nearest"
    assert VARIANTS["no-kg"].apply(s).nav.use_kg is False
    with pytest.raises(ValueError, match="unknown config key 'nav.nope'"):
        apply_overrides(s, {"nav.nope": 1})
    with pytest.raises(ValueError, match="relay_policy"):
        apply_overrides(s, {"nav.relay_policy": "bogus"})
    with pytest.raises(ValueError, match="variant 'fulll'"):
        parse_variants("full,fulll")
    assert [v.name for v in parse_variants("full, frontier,full")] == ["full", "frontier"]


def test_starts_the_action_lattice_cannot_leave_are_drawn_again():
    # seed 7's fork start in apt-01009 first lands where the 10 cm / 90 deg lattice from its
    # heading cannot reach the fork: such a start has no minimal primitive count (no SAE)
    eps = generate_episodes(parse_seeds("val"), 3, Settings(), base_seed=7)
    fork = [e for e in eps if e.episode_id == "s1009-fork-00"]
    assert fork and fork[0].min_primitives >= 5
    assert all(e.min_primitives >= 5 for e in eps)
