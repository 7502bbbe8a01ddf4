"""The paper's ObjectNav metrics, computed from episode records judged by the ground truth.

Definitions (paper, Sec. "Evaluation Metrics"; N episodes, i = 1..N):

- Success S_i: the robot DECLARED success and its true final position is within
  ``nav.success_radius`` (planar distance to the centre of any instance of the target:
  GroundTruth.goal_distance, the same test that defines the success region). A declared
  success far from the target is a failure; reaching the target without declaring is too.
  SR = (1/N) sum_i S_i.
- SPL = (1/N) sum_i S_i * l_i / max(p_i, l_i), in metres: l_i the geodesic (shortest path)
  distance from the start to the target's success region (GroundTruth.distance), p_i the
  length of the path the robot truly drove.
- SAE = (1/N) sum_i S_i * l_i / max(a_i, l_i), in primitives: l_i the fewest primitives
  (forward one step, rotate 90 deg) that reach the success region (GroundTruth.min_primitives),
  a_i every primitive executed (rotations included).
- L >= 5: the subset of episodes whose l_i (primitives) is at least 5.

Edge cases, fixed here so every report agrees:
- l_i = 0 (start already in the success region): the term is S_i when max(p_i, l_i) = 0
  (nothing to drive, nothing driven), else S_i * 0 / p_i = 0 as the formula says.
- A success with p_i < l_i beyond the ground truth's discretisation tolerance is impossible
  (nobody reaches the region on a path shorter than the shortest one): it means a broken
  trajectory or ground truth, and raises MetricError instead of being clipped silently.
  a_i < l_i is possible (finer rotation steps cut corners) and is handled by the max.

Intervals: 95 % percentile bootstrap over episodes (seeded, so reports are reproducible).
"""
from __future__ import annotations

import math
from typing import Callable, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

import numpy as np

LONG_THRESHOLD = 5            # L >= 5 in primitives
BOOTSTRAP_SAMPLES = 2000
BOOTSTRAP_SEED = 0
CONFIDENCE = 0.95
# Geodesics are Dijkstra on 5 cm cells over 16 moves (<= ~3 % above Euclidean) measured
# from cell centres: a true path may undercut them by this much without anything wrong.
PATH_REL_TOL = 0.05
PATH_ABS_TOL = 0.15           # m (start and end cell discretisation, success-disc edge)


class MetricError(ValueError):
    """A record the metrics cannot judge honestly (impossible or missing values)."""


def _get(rec, key: str):
    if isinstance(rec, Mapping):
        if key not in rec:
            raise MetricError("episode record lacks %r (have: %s)" % (key, ", ".join(rec)))
        return rec[key]
    if not hasattr(rec, key):
        raise MetricError("episode record %r lacks %r" % (type(rec).__name__, key))
    return getattr(rec, key)


def judged_success(declared: bool, final_distance: float, success_radius: float) -> bool:
    """S_i: declared AND truly within the success radius of an instance centre."""
    return bool(declared) and math.isfinite(final_distance) and \
        final_distance <= success_radius


def _check_success_flag(rec) -> bool:
    s = bool(_get(rec, "success"))
    if s and not bool(_get(rec, "declared_success")):
        raise MetricError("episode %s: success without a declaration; success means the "
                          "robot declared it" % _ident(rec))
    return s


def _ident(rec) -> str:
    for k in ("episode_id", "seed"):
        try:
            return str(_get(rec, k))
        except MetricError:
            continue
    return "?"


def spl_term(success: bool, geodesic: float, path_length: float, ident: str = "?") -> float:
    """S_i l_i / max(p_i, l_i) for one episode (metres)."""
    l, p = float(geodesic), float(path_length)
    if not (math.isfinite(l) and l >= 0):
        raise MetricError("episode %s: geodesic %r m, expected a finite distance >= 0 "
                          "(an unreachable target is not a valid episode)" % (ident, l))
    if not (math.isfinite(p) and p >= 0):
        raise MetricError("episode %s: path length %r m, expected a finite distance >= 0"
                          % (ident, p))
    if not success:
        return 0.0
    if p < l - (PATH_REL_TOL * l + PATH_ABS_TOL):
        raise MetricError("episode %s: succeeded on a %.3f m path, shorter than the %.3f m "
                          "geodesic: impossible (broken trajectory or ground truth)"
                          % (ident, p, l))
    m = max(p, l)
    return 1.0 if m == 0.0 else l / m


def sae_term(success: bool, min_primitives: int, primitives: int, ident: str = "?") -> float:
    """S_i l_i / max(a_i, l_i) for one episode (primitives)."""
    l, a = int(min_primitives), int(primitives)
    if l < 0:
        raise MetricError("episode %s: minimal primitives %d (unreachable); expected >= 0"
                          % (ident, l))
    if a < 0:
        raise MetricError("episode %s: %d primitives executed; expected >= 0" % (ident, a))
    if not success:
        return 0.0
    m = max(a, l)
    return 1.0 if m == 0 else l / m


def episode_terms(rec) -> Tuple[float, float, float]:
    """(S_i, SPL_i, SAE_i) of one record."""
    ident = _ident(rec)
    s = _check_success_flag(rec)
    return (1.0 if s else 0.0,
            spl_term(s, _get(rec, "geodesic"), _get(rec, "path_length"), ident),
            sae_term(s, _get(rec, "min_primitives"), _get(rec, "primitives"), ident))


def _terms(records: Sequence) -> np.ndarray:
    if isinstance(records, Mapping) or hasattr(records, "episode_id"):
        raise MetricError("expected a list of episode records, got one record")
    return np.array([episode_terms(r) for r in records], dtype=np.float64).reshape(-1, 3)


def sr(records: Sequence) -> float:
    """Success rate (fraction, 0..1)."""
    return _mean(_terms(records)[:, 0])


def spl(records: Sequence) -> float:
    return _mean(_terms(records)[:, 1])


def sae(records: Sequence) -> float:
    return _mean(_terms(records)[:, 2])


def _mean(v: np.ndarray) -> float:
    if len(v) == 0:
        raise MetricError("no episodes: a metric over zero episodes is undefined")
    return float(np.mean(v))


def bootstrap_ci(values: np.ndarray, samples: int = BOOTSTRAP_SAMPLES,
                 seed: int = BOOTSTRAP_SEED, confidence: float = CONFIDENCE
                 ) -> Tuple[float, float]:
    """Percentile bootstrap interval of the mean of `values` (rows resampled)."""
    v = np.asarray(values, dtype=np.float64)
    if len(v) == 0:
        raise MetricError("no episodes to bootstrap")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(v), size=(samples, len(v)))
    means = v[idx].mean(axis=1)
    a = (1.0 - confidence) / 2.0
    return float(np.quantile(means, a)), float(np.quantile(means, 1.0 - a))


def summarize(records: Sequence, seed: int = BOOTSTRAP_SEED,
              samples: int = BOOTSTRAP_SAMPLES) -> Dict[str, object]:
    """{n, sr, spl, sae, sr_ci, spl_ci, sae_ci} over `records` (fractions; CI 95 %)."""
    t = _terms(records)
    out: Dict[str, object] = {"n": int(len(t))}
    if len(t) == 0:
        for k in ("sr", "spl", "sae"):
            out[k] = None
            out[k + "_ci"] = None
        return out
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(t), size=(samples, len(t)))
    means = t[idx].mean(axis=1)            # (samples, 3): one resample for all three
    a = (1.0 - CONFIDENCE) / 2.0
    for j, k in enumerate(("sr", "spl", "sae")):
        out[k] = float(t[:, j].mean())
        out[k + "_ci"] = [float(np.quantile(means[:, j], a)),
                          float(np.quantile(means[:, j], 1.0 - a))]
    return out


def is_long(rec, threshold: int = LONG_THRESHOLD) -> bool:
    return int(_get(rec, "min_primitives")) >= threshold


def group_by(records: Iterable, key: Callable) -> Dict[str, List]:
    out: Dict[str, List] = {}
    for r in records:
        out.setdefault(str(key(r)), []).append(r)
    return dict(sorted(out.items()))


def full_summary(records: Sequence, seed: int = BOOTSTRAP_SEED,
                 threshold: int = LONG_THRESHOLD) -> Dict[str, object]:
    """ALL and L >= threshold, overall and per target, for one variant's records."""
    long_recs = [r for r in records if is_long(r, threshold)]
    per_target = {}
    for t, recs in group_by(records, lambda r: _get(r, "target")).items():
        per_target[t] = {"all": summarize(recs, seed),
                         "long": summarize([r for r in recs if is_long(r, threshold)], seed)}
    return {"all": summarize(records, seed), "long": summarize(long_recs, seed),
            "long_threshold": threshold, "per_target": per_target}


def compare(a: Sequence, b: Sequence, seed: int = BOOTSTRAP_SEED,
            samples: int = BOOTSTRAP_SAMPLES, key: Optional[Callable] = None
            ) -> Dict[str, Dict[str, object]]:
    """Differences B - A of SR / SPL / SAE with 95 % bootstrap intervals.

    When both sides hold the same episodes (matched by `key`, default episode_id) the
    bootstrap resamples episode pairs (a paired test); otherwise each side separately.
    """
    key = key or (lambda r: _get(r, "episode_id"))
    ka = {key(r): r for r in a}
    kb = {key(r): r for r in b}
    common = sorted(set(ka) & set(kb))
    rng = np.random.default_rng(seed)
    out: Dict[str, Dict[str, object]] = {}
    alpha = (1.0 - CONFIDENCE) / 2.0
    if common and len(common) == len(ka) == len(kb):
        ta = _terms([ka[k] for k in common])
        tb = _terms([kb[k] for k in common])
        d = tb - ta
        idx = rng.integers(0, len(d), size=(samples, len(d)))
        means = d[idx].mean(axis=1)
        paired = True
    else:
        ta, tb = _terms(list(a)), _terms(list(b))
        if len(ta) == 0 or len(tb) == 0:
            raise MetricError("compare needs episodes on both sides (got %d and %d)"
                              % (len(ta), len(tb)))
        ia = rng.integers(0, len(ta), size=(samples, len(ta)))
        ib = rng.integers(0, len(tb), size=(samples, len(tb)))
        means = tb[ib].mean(axis=1) - ta[ia].mean(axis=1)
        paired = False
    for j, k in enumerate(("sr", "spl", "sae")):
        va, vb = float(ta[:, j].mean()), float(tb[:, j].mean())
        lo, hi = float(np.quantile(means[:, j], alpha)), float(np.quantile(means[:, j],
                                                                          1 - alpha))
        out[k] = {"a": va, "b": vb, "diff": vb - va, "ci": [lo, hi],
                  "significant": bool(lo > 0 or hi < 0), "paired": paired,
                  "n_a": int(len(ta)), "n_b": int(len(tb))}
    return out


__all__ = ["sr", "spl", "sae", "spl_term", "sae_term", "episode_terms", "judged_success",
           "summarize", "full_summary", "compare", "bootstrap_ci", "is_long", "group_by",
           "MetricError", "LONG_THRESHOLD"]
