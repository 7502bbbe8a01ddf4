"""The paper's SR / SPL / SAE on hand-made episode records (runtime/eval/metrics.py)."""
import math

import pytest

from runtime.eval import metrics as M


def rec(success=True, declared=None, p=5.0, l=4.0, a=60, lp=40, target="tv", eid=None):
    declared = success if declared is None else declared
    return {"episode_id": eid or "e-%s-%s-%s" % (target, p, a), "target": target,
            "success": success, "declared_success": declared, "path_length": p,
            "geodesic": l, "primitives": a, "min_primitives": lp}


def test_success_terms_are_the_paper_ratios():
    r = rec(p=5.0, l=4.0, a=80, lp=40)
    assert M.episode_terms(r) == (1.0, pytest.approx(0.8), pytest.approx(0.5))
    # a path shorter than... equal to the geodesic is perfect
    assert M.episode_terms(rec(p=4.0, l=4.0, a=40, lp=40)) == (1.0, 1.0, 1.0)


def test_failure_contributes_zero_to_all_three():
    assert M.episode_terms(rec(success=False, p=1.0, l=4.0, a=10, lp=40)) == (0.0, 0.0, 0.0)


def test_means_over_episodes():
    rs = [rec(p=8.0, l=4.0, a=80, lp=40), rec(success=False, p=2.0)]
    assert M.sr(rs) == 0.5
    assert M.spl(rs) == pytest.approx(0.25)
    assert M.sae(rs) == pytest.approx(0.25)


def test_success_on_a_path_shorter_than_the_geodesic_is_an_error():
    with pytest.raises(M.MetricError, match="shorter than the"):
        M.spl([rec(p=2.0, l=4.0)])
    # within the discretisation tolerance it is accepted and counted as optimal
    assert M.spl([rec(p=3.95, l=4.0)]) == 1.0


def test_fewer_primitives_than_the_lattice_minimum_is_allowed():
    # finer rotations can beat the 90-degree lattice: max(a, l) caps the term at 1
    assert M.sae([rec(a=30, lp=40)]) == 1.0


def test_zero_geodesic():
    assert M.spl_term(True, 0.0, 0.0) == 1.0     # nothing to drive, nothing driven
    assert M.spl_term(True, 0.0, 1.5) == 0.0     # the formula: 0 / max(p, 0)
    assert M.sae_term(True, 0, 0) == 1.0
    assert M.sae_term(True, 0, 7) == 0.0
    assert M.spl_term(False, 0.0, 0.0) == 0.0


def test_declared_success_far_from_the_target_is_a_failure():
    assert not M.judged_success(True, 2.5, 1.0)
    assert M.judged_success(True, 0.99, 1.0)
    assert not M.judged_success(False, 0.1, 1.0)   # reached but not declared
    assert not M.judged_success(True, math.inf, 1.0)
    # a record claiming success without a declaration is inconsistent
    with pytest.raises(M.MetricError, match="without a declaration"):
        M.sr([rec(success=True, declared=False)])


def test_invalid_values_name_the_episode():
    with pytest.raises(M.MetricError, match="e-bad.*geodesic inf"):
        M.spl([rec(l=math.inf, eid="e-bad")])
    with pytest.raises(M.MetricError, match="lacks 'path_length'"):
        r = rec()
        del r["path_length"]
        M.spl([r])
    with pytest.raises(M.MetricError, match="zero episodes"):
        M.sr([])


def test_summary_intervals_contain_the_mean_and_are_seeded():
    rs = [rec(p=5.0 + i * 0.1, eid="e%d" % i) for i in range(12)] + \
        [rec(success=False, eid="f%d" % i) for i in range(8)]
    s1 = M.full_summary(rs)
    s2 = M.full_summary(rs)
    assert s1 == s2
    a = s1["all"]
    assert a["n"] == 20 and a["sr"] == pytest.approx(0.6)
    for k in ("sr", "spl", "sae"):
        lo, hi = a[k + "_ci"]
        assert lo <= a[k] <= hi and lo < hi
    assert set(s1["per_target"]) == {"tv"}


def test_long_horizon_subset_uses_minimal_primitives():
    rs = [rec(lp=4, a=4, p=0.3, l=0.3, eid="short"), rec(lp=5, a=10, eid="long"),
          rec(success=False, lp=50, eid="longfail")]
    s = M.full_summary(rs)
    assert s["all"]["n"] == 3 and s["long"]["n"] == 2
    assert s["long"]["sr"] == 0.5


def test_compare_paired_difference_and_significance():
    a = [rec(success=False, eid="e%d" % i) for i in range(30)]
    b = [rec(eid="e%d" % i, p=4.0, l=4.0, a=40, lp=40) for i in range(30)]
    d = M.compare(a, b)
    assert d["sr"]["diff"] == 1.0 and d["sr"]["paired"] and d["sr"]["significant"]
    same = M.compare(b, b)
    assert same["spl"]["diff"] == 0.0 and not same["spl"]["significant"]
