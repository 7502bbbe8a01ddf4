"""Relay trajectory optimisation over the co-occurrence graph (GRIP paper, Symbolic Anchoring).

    T* = argmax_T  w(o_s, o_r1) + sum_i w(o_ri, o_ri+1) + w(o_rm, o_g)

over simple chains (no repeated object, the goal is never a relay, every step an observed
co-occurrence, w > 0) with at most `max_relays` relays. Weights are non-negative, so the
paper's objective prefers LONGER chains: the hop bound is what keeps chains short, and an
optional per-edge `hop_penalty` (0 = the paper) lets a deployment trade coherence for
length. Ties (equal objective within 1e-9) go to fewer relays, then to alphabetical order
of the relay labels, so the ranking is deterministic.

The search is exact: a depth-first enumeration in a numba kernel with branch and bound,
bounding each partial chain by the best *walk* to the goal with the remaining relays (a DP
that ignores the no-repeat rule, hence an upper bound on every simple completion); it keeps
the top-k chains for replanning. Without a start anchor (the robot is not at an object yet)
the first term is dropped and the chain starts at its first relay.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Dict, Iterable, List, Optional, Sequence, Tuple

import numpy as np
from numba import njit

from runtime.planning.cooccurrence import CooccurrenceGraph, KnowledgeGraphError

log = logging.getLogger(__name__)

TIE_TOL = 1e-9


@njit(cache=True)
def _better(sa, la, na, sb, lb, nb, tol):
    """Chain a ranks above chain b: higher objective, then fewer relays, then lexicographic."""
    if sa > sb + tol:
        return True
    if sb > sa + tol:
        return False
    if la != lb:
        return la < lb
    for i in range(la):
        if na[i] != nb[i]:
            return na[i] < nb[i]
    return False


@njit(cache=True)
def _walk_bounds(W, A, goal, banned, max_relays):
    """ub[r, u]: best objective from u to the goal through at most r more relays (walks)."""
    n = W.shape[0]
    ub = np.full((max_relays + 1, n), -np.inf)
    for u in range(n):
        if A[u, goal]:
            ub[0, u] = W[u, goal]
    for r in range(1, max_relays + 1):
        for u in range(n):
            best = ub[0, u]
            for v in range(n):
                if v != goal and not banned[v] and A[u, v] and ub[r - 1, v] > -np.inf:
                    c = W[u, v] + ub[r - 1, v]
                    if c > best:
                        best = c
            ub[r, u] = best
    return ub


@njit(cache=True)
def _insert(score, length, path, top_s, top_l, top_n, count, k, tol):
    """Insert a finished chain into the sorted top-k arrays; returns the new count."""
    pos = count
    while pos > 0 and _better(score, length, path, top_s[pos - 1], top_l[pos - 1],
                              top_n[pos - 1], tol):
        pos -= 1
    if pos >= k:
        return count
    last = count if count < k else k - 1
    for i in range(last, pos, -1):
        top_s[i] = top_s[i - 1]
        top_l[i] = top_l[i - 1]
        top_n[i, :] = top_n[i - 1, :]
    top_s[pos] = score
    top_l[pos] = length
    top_n[pos, :] = -1
    for i in range(length):
        top_n[pos, i] = path[i]
    return count + 1 if count < k else k


@njit(cache=True)
def relay_topk(W, A, start, goal, banned, max_relays, min_relays, k, tol,
               top_s, top_l, top_n):
    """Exact top-k simple relay chains; start < 0 means no start anchor. Returns (count, nodes
    expanded). top_n[i, :top_l[i]] holds the relays of the i-th chain."""
    n = W.shape[0]
    ub = _walk_bounds(W, A, goal, banned, max_relays)
    path = np.full(max(max_relays, 1), -1, np.int64)
    onpath = np.zeros(n, np.bool_)
    acc = np.zeros(max_relays + 1)
    nxt = np.zeros(max_relays + 1, np.int64)
    onpath[goal] = True
    if start >= 0:
        onpath[start] = True
    count = 0
    expanded = 0
    if start >= 0 and min_relays == 0 and A[start, goal]:
        count = _insert(W[start, goal], 0, path, top_s, top_l, top_n, count, k, tol)
    d = 0
    while True:
        chosen = -1
        if d < max_relays:
            u = start if d == 0 else path[d - 1]
            v = nxt[d]
            while v < n:
                if not onpath[v] and not banned[v] and (u < 0 or A[u, v]):
                    gain = 0.0 if u < 0 else W[u, v]
                    bound = acc[d] + gain + ub[max_relays - d - 1, v]
                    if bound > -np.inf and (count < k or bound >= top_s[k - 1] - tol):
                        chosen = v
                        break
                v += 1
            nxt[d] = v + 1
        if chosen >= 0:
            u = start if d == 0 else path[d - 1]
            gain = 0.0 if u < 0 else W[u, chosen]
            path[d] = chosen
            onpath[chosen] = True
            acc[d + 1] = acc[d] + gain
            d += 1
            nxt[d] = 0
            expanded += 1
            if d >= min_relays and A[chosen, goal]:
                count = _insert(acc[d] + W[chosen, goal], d, path, top_s, top_l, top_n,
                                count, k, tol)
        else:
            if d == 0:
                break
            onpath[path[d - 1]] = False
            d -= 1
    return count, expanded


def warmup() -> None:
    """Compile (or load from the numba cache) the relay kernels on a toy graph, so the first
    real query does not stall the caller; run it at startup, off the event loop."""
    w = np.array([[0.0, 1.0, 0.5], [1.0, 0.0, 1.0], [0.5, 1.0, 0.0]])
    top_s, top_l, top_n = np.zeros(2), np.zeros(2, np.int64), np.full((2, 2), -1, np.int64)
    relay_topk(w, w > 0, 0, 2, np.zeros(3, np.bool_), 2, 0, 2, TIE_TOL, top_s, top_l, top_n)


@dataclass(frozen=True)
class RelayChain:
    """One ranked chain: start anchor (or None), relays, goal, and each edge's weight w."""

    start: Optional[str]
    relays: Tuple[str, ...]
    goal: str
    edge_weights: Tuple[float, ...]
    score: float          # the paper's summed weights
    objective: float      # score - hop_penalty * edges (equals score by default)
    rank: int = 0

    @property
    def anchors(self) -> Tuple[str, ...]:
        """The objects to visit in order: the relays then the goal."""
        return self.relays + (self.goal,)

    @property
    def labels(self) -> Tuple[str, ...]:
        return ((self.start,) if self.start else ()) + self.anchors

    def explain(self) -> str:
        seq = self.labels
        parts = [seq[0]]
        for w, lab in zip(self.edge_weights, seq[1:]):
            parts.append("-(%.3f)-> %s" % (w, lab))
        head = "#%d score %.3f" % (self.rank + 1, self.score)
        if abs(self.objective - self.score) > 1e-12:
            head += " (objective %.3f)" % self.objective
        hops = len(self.relays)
        return "%s, %d relay%s: %s" % (head, hops, "" if hops == 1 else "s", " ".join(parts))


@dataclass(frozen=True)
class ScoredCandidate:
    """FinalScore(o) = beta * LLMScore(o) + (1 - beta) * w(o, o_g)."""

    label: str
    llm_score: float
    kg_weight: float
    final: float
    known: bool = True

    def explain(self, beta: float) -> str:
        note = "" if self.known else " (not in the knowledge graph: w = 0)"
        return ("%s: FinalScore %.3f = %.2f * LLMScore %.3f + %.2f * w %.3f%s"
                % (self.label, self.final, beta, self.llm_score, 1.0 - beta, self.kg_weight,
                   note))


class RelayPlanner:
    """Ranked relay chains and relay candidates over one CooccurrenceGraph."""

    def __init__(self, kg: CooccurrenceGraph, max_relays: int = 3, top_k: int = 5,
                 hop_penalty: float = 0.0) -> None:
        if max_relays < 0:
            raise ValueError("max_relays: got %r, expected >= 0" % (max_relays,))
        if top_k < 1:
            raise ValueError("top_k: got %r, expected >= 1" % (top_k,))
        if hop_penalty < 0:
            raise ValueError("hop_penalty: got %r, expected >= 0" % (hop_penalty,))
        self.kg = kg
        self.max_relays = int(max_relays)
        self.top_k = int(top_k)
        self.hop_penalty = float(hop_penalty)
        self.last_expanded = 0

    @classmethod
    def from_config(cls, kg: CooccurrenceGraph, planning: object) -> "RelayPlanner":
        return cls(kg, planning.relay_max_hops, planning.relay_top_k,  # type: ignore[attr-defined]
                   planning.relay_hop_penalty)  # type: ignore[attr-defined]

    def chains(self, goal: str, start: Optional[str] = None, exclude: Iterable[str] = (),
               top_k: Optional[int] = None, max_relays: Optional[int] = None,
               allowed: Optional[Iterable[str]] = None,
               min_relays: int = 0) -> List[RelayChain]:
        """The top-k chains from `start` (or from nowhere) to `goal`, best first.

        exclude: labels never used as relays (failed anchors); allowed: if given, the only
        labels usable as relays; min_relays: shortest chain considered (without a start
        anchor a chain has at least one relay).
        """
        kg = self.kg
        g = kg.index(goal)
        s = kg.index(start) if start is not None else -1
        if s == g:
            raise KnowledgeGraphError("start anchor and goal are both %r; a relay chain needs "
                                      "two different objects" % goal)
        k = self.top_k if top_k is None else int(top_k)
        h = self.max_relays if max_relays is None else int(max_relays)
        if k < 1 or h < 0:
            raise ValueError("top_k >= 1 and max_relays >= 0 expected, got %r, %r" % (k, h))
        n = len(kg)
        banned = np.zeros(n, np.bool_)
        for lab in exclude:
            if lab in kg:
                banned[kg.index(lab)] = True
        if allowed is not None:
            keep = np.zeros(n, np.bool_)
            for lab in allowed:
                if lab in kg:
                    keep[kg.index(lab)] = True
            banned |= ~keep
        w = kg.weights()
        adj = w > 0
        obj = np.where(adj, w - self.hop_penalty, 0.0)
        min_relays = max(int(min_relays), 1 if s < 0 else 0)
        if min_relays > h:
            return []
        top_s = np.zeros(k)
        top_l = np.zeros(k, np.int64)
        top_n = np.full((k, max(h, 1)), -1, np.int64)
        count, expanded = relay_topk(obj, adj, s, g, banned, h, min_relays, k, TIE_TOL,
                                     top_s, top_l, top_n)
        self.last_expanded = int(expanded)
        out = []
        for r in range(count):
            relays = tuple(kg.labels[int(i)] for i in top_n[r, :top_l[r]])
            seq = ([s] if s >= 0 else []) + [kg.index(x) for x in relays] + [g]
            ew = tuple(float(w[a, b]) for a, b in zip(seq[:-1], seq[1:]))
            out.append(RelayChain(start, relays, goal, ew, float(sum(ew)), float(top_s[r]), r))
        return out

    def best_per_length(self, goal: str, start: Optional[str] = None,
                        exclude: Iterable[str] = ()) -> List[RelayChain]:
        """The best chain for each number of relays 0 (or 1) .. max_relays: the paper's sum
        grows with length, so this shows what each extra hop buys."""
        ex = list(exclude)
        out = []
        for h in range(0 if start is not None else 1, self.max_relays + 1):
            found = self.chains(goal, start, ex, top_k=1, max_relays=h, min_relays=h)
            out += found
        return out

    def best(self, goal: str, start: Optional[str] = None,
             exclude: Iterable[str] = ()) -> Optional[RelayChain]:
        found = self.chains(goal, start, exclude, top_k=1)
        return found[0] if found else None

    def candidates(self, goal: str, exclude: Iterable[str] = (),
                   top: Optional[int] = None) -> List[Tuple[str, float]]:
        """RelayCandidates(o_g) from the graph alone: co-occurring labels by w(o, o_g)."""
        ex = set(exclude)
        out = [(l, w) for l, w in self.kg.neighbours(goal) if l not in ex]
        return out[:top] if top is not None else out

    def final_scores(self, goal: str, llm_scores: Dict[str, float],
                     beta: float) -> List[ScoredCandidate]:
        """Rank LLM-proposed candidates by FinalScore, best first (ties by label)."""
        if not 0.0 <= beta <= 1.0:
            raise ValueError("beta: got %r, expected a value in [0, 1]" % (beta,))
        self.kg.index(goal)
        out = []
        for label, s in llm_scores.items():
            if not 0.0 <= s <= 1.0:
                raise ValueError("LLMScore of %r: got %r, expected a value in [0, 1]"
                                 % (label, s))
            known = label in self.kg and label != goal
            w = self.kg.weight(label, goal) if known else 0.0
            out.append(ScoredCandidate(label, float(s), w, beta * s + (1.0 - beta) * w, known))
        out.sort(key=lambda c: (-c.final, c.label))
        return out

    def explain(self, goal: str, start: Optional[str] = None, top_k: Optional[int] = None,
                exclude: Sequence[str] = ()) -> str:
        chains = self.chains(goal, start, exclude, top_k=top_k)
        frm = "from %s " % start if start else ""
        lines = ["Relay chains %sto %s (at most %d relays, hop penalty %g; the paper's "
                 "objective sums w, so longer chains score higher):"
                 % (frm, goal, self.max_relays, self.hop_penalty)]
        if not chains:
            lines.append("  none: %s has no co-occurrence path%s within %d relays"
                         % (goal, " from " + start if start else "", self.max_relays))
        lines += ["  " + c.explain() for c in chains]
        per = self.best_per_length(goal, start, exclude)
        if per:
            lines.append("Best chain per number of relays (mean w per edge):")
            lines += ["  %d: %s (mean %.3f)" % (len(c.relays), " -> ".join(c.labels),
                                                c.score / len(c.edge_weights)) for c in per]
        cands = self.candidates(goal, exclude, top=top_k or self.top_k)
        if cands:
            lines.append("Direct relay candidates by w(o, %s): %s" % (goal, ", ".join(
                "%s %.3f" % (l, w) for l, w in cands)))
        return "\n".join(lines)
