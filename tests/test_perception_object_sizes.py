"""One size table for the generator and the localiser's priors (issue 14: the typical
heights disagreed with the generator's objects, e.g. sink 0.20 m against 0.08 m)."""
import pytest

from drivers.sim.generator import generate_scene
from drivers.sim.splits import split_seeds
from runtime.perception.object_sizes import (SIZES, ObjectSize, flat_half_depth, prior,
                                             typical_height)


def test_every_generated_object_lies_within_the_table():
    seen = set()
    for seed in split_seeds("val") + split_seeds("train")[:10]:
        for o in generate_scene(seed).objects:
            s = SIZES.get(o.label)
            assert s is not None, "%s (seed %d) has no size entry" % (o.label, seed)
            for axis, v, lo, hi in zip("wdh", o.size, s.lo, s.hi):
                assert lo - 1e-9 <= v <= hi + 1e-9, (seed, o.label, axis, v, lo, hi)
            seen.add(o.label)
    assert {"sink", "laptop", "tv", "refrigerator", "couch", "bed"} <= seen


def test_priors_read_the_table():
    assert typical_height("sink") == (pytest.approx(0.08), pytest.approx(0.08))
    h, rel = typical_height("tv")
    assert h == pytest.approx(0.5) and rel == pytest.approx(0.2)
    p = prior("couch")
    assert p.mount == "floor" and p.width_max == pytest.approx((2.2 ** 2 + 0.9 ** 2) ** 0.5)
    assert p.half_depth == pytest.approx(0.25 * (1.95 + 0.9))
    assert prior("person").known is False and typical_height("person") == (1.65, 0.12)
    assert typical_height("no such thing") == (0.40, 0.60)
    with pytest.raises(ValueError, match="lo <= hi"):
        ObjectSize((0.2, 0.2, 0.3), (0.1, 0.2, 0.3))


def test_a_flat_things_centre_lies_behind_its_near_end_by_what_its_width_hides():
    # a tv (0.55-1.2 m wide, 0.07-0.16 m thick) seen face-on: half its thickness
    half, sd = flat_half_depth("tv", 1.2)
    assert half == pytest.approx(0.25 * (0.0 + 0.0) + 0.5 * 0.115) and sd < 0.05
    # seen edge-on (0.1 m of it visible): about half its length, as unsure as that is
    half, sd = flat_half_depth("tv", 0.1)
    run = [(n * n - 0.01) ** 0.5 for n in (0.55, 1.2)]
    assert half == pytest.approx(0.25 * sum(run) + 0.5 * 0.115)
    assert sd == pytest.approx(0.25 * (run[1] - run[0]) + 0.03)
    # not flat, or not in the table: no such estimate
    assert flat_half_depth("laptop", 0.2) is None and flat_half_depth("bottle", 0.05) is None
    assert flat_half_depth("no such thing", 0.3) is None
