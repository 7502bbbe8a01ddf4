"""The Dynamic Open-Vocabulary Scene Graph G_t = (V, E, A) of the GRIP paper.

Nodes v = (label l, embedding f, position p in R^3, bounding box b) plus confidence,
observation count and first/last seen; regions (rooms) are nodes too. Edges e_ij =
(relation, rho_ij) with on-top-of, next-to and in-room (runtime/memory/relations.py).

Per frame (update):
  1. match each detection j to a node i by
        sim(v_i, v_j) = lambda <f_i, f_j> + (1 - lambda) 1[||p_i - p_j|| < eps]
     one-to-one, greedily by decreasing sim, accepting sim >= match_threshold (with the
     defaults lambda = 0.5, threshold 0.9 a match needs both proximity and a label whose
     embedding is within cos 0.8);
  2. update matched nodes: inverse-variance fusion of the position (the observation's
     sigma against the node's), running mean of the embedding, label votes, noisy-or
     confidence; add unmatched detections as new nodes. Views from nearly the same place
     share their errors (the same face, the same size prior, the same occluder), so the
     fused sigma is floored by fusing only the best sigma per viewpoint (bins of
     view_bin_deg of bearing from the node and 1 m of range; frames given without a view
     cannot be told apart and fuse as independent): twenty frames from one spot are worth
     one, and a better view (a lower sigma: closer, LiDAR-ranged) still pulls the node;
  3. negative evidence: nodes the frame should have shown (ViewCone.expects: in 3-D,
     inside both fields of view, within range, not occluded) that were not detected lose
     confidence (miss_factor), and the looked-at places are recorded per label;
  4. prune nodes whose confidence, decayed with the time since last seen (half-life), is
     below prune_confidence.
Language grounding:
     v* = argmax_j alpha Sim(q, l_j) + (1 - alpha) max_{e_kj} rho_kj 1[rel_kj ~ q]
where rel ~ q means: the query names that relation, the node plays the query's role in the
edge, and the other end matches the query's reference (label or room similarity >=
ref_threshold).
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from runtime.memory.evidence import NegativeEvidence, ViewCone
from runtime.memory.matching import similarity
from runtime.memory.query import ParsedQuery, parse_query
from runtime.memory.relations import (RELATION_CODES, RELATION_NAMES, REL_IN_ROOM,
                                      compute_relations, point_in_polygon)
from runtime.types import ObjectObservation

log = logging.getLogger(__name__)

FORMAT = "grip-dovsg"
VERSION = 1


@dataclass(frozen=True)
class SceneGraphParams:
    match_lambda: float = 0.5
    match_epsilon: float = 0.5
    match_threshold: float = 0.9
    sigma: float = 1.0
    ground_alpha: float = 0.6
    ref_threshold: float = 0.5
    on_top_radius: float = 0.45
    next_to_radius: float = 1.0
    min_dz: float = 0.05
    half_life_s: float = 600.0
    miss_factor: float = 0.6
    prune_confidence: float = 0.05
    min_position_sigma: float = 0.02   # floor so repeated sightings do not freeze a node
    evidence_cell: float = 0.25
    view_bin_deg: float = 30.0         # viewpoints this far apart in bearing are independent

    @classmethod
    def from_config(cls, memory: Any) -> "SceneGraphParams":
        """From settings.memory (runtime.config.MemoryConfig)."""
        return cls(match_lambda=memory.match_lambda, match_epsilon=memory.match_epsilon,
                   match_threshold=memory.match_threshold, sigma=memory.sigma,
                   ground_alpha=memory.ground_alpha, on_top_radius=memory.on_top_radius,
                   next_to_radius=memory.next_to_radius,
                   half_life_s=memory.half_life_s, miss_factor=memory.miss_factor,
                   prune_confidence=memory.prune_confidence)


@dataclass
class Node:
    id: int
    label: str
    embedding: np.ndarray
    position: np.ndarray          # x, y, z in the world frame, metres
    box: Tuple[float, float, float, float]   # last image box b (x1, y1, x2, y2), pixels
    confidence: float             # as of conf_stamp; see SceneGraph.confidence
    variance: float               # isotropic position variance, m^2
    count: int
    first_seen: float
    last_seen: float
    misses: int = 0
    votes: Dict[str, float] = field(default_factory=dict)
    kind: str = "object"
    conf_stamp: float = 0.0       # when `confidence` was last set (it decays from there)
    # best observation sigma per viewpoint bin ("bearing bin:range bin")
    view_sigma: Dict[str, float] = field(default_factory=dict)

    def describe(self) -> str:
        x, y, z = self.position
        return ("#%d %s at (%.2f, %.2f, %.2f) +-%.2f m, conf %.2f, seen %dx, misses %d"
                % (self.id, self.label, x, y, z, math.sqrt(self.variance), self.confidence,
                   self.count, self.misses))


@dataclass(frozen=True)
class Region:
    id: str
    type: str
    polygon: Tuple[Tuple[float, float], ...]

    def contains(self, x: float, y: float) -> bool:
        return point_in_polygon(x, y, self.polygon)


@dataclass(frozen=True)
class Edge:
    src: int
    dst: Any                       # node id, or a region id for in-room
    relation: str
    rho: float


@dataclass
class UpdateReport:
    stamp: float
    matched: List[Tuple[int, int, float]] = field(default_factory=list)  # node, obs, sim
    added: List[int] = field(default_factory=list)
    missed: List[int] = field(default_factory=list)
    pruned: List[Tuple[int, str]] = field(default_factory=list)

    def explain(self) -> str:
        parts = ["t=%.2f" % self.stamp]
        if self.matched:
            parts.append("matched " + ", ".join("obs%d->#%d (sim %.2f)" % (o, n, s)
                                                for n, o, s in self.matched))
        if self.added:
            parts.append("added " + ", ".join("#%d" % n for n in self.added))
        if self.missed:
            parts.append("in view but unseen " + ", ".join("#%d" % n for n in self.missed))
        if self.pruned:
            parts.append("pruned " + ", ".join("#%d %s" % p for p in self.pruned))
        return "; ".join(parts)


@dataclass(frozen=True)
class Grounding:
    node: Node
    score: float
    label_sim: float
    relation_term: float
    via: Optional[Edge]
    query: ParsedQuery
    alternatives: Tuple[Tuple[int, str, float], ...] = ()

    def explain(self, alpha: float) -> str:
        rel = ("%s edge to %s, rho %.3f" % (self.via.relation, self.via.dst, self.via.rho)
               if self.via is not None else "no matching relation")
        alts = ", ".join("#%d %s %.3f" % a for a in self.alternatives)
        return ("%r (%s) -> #%d %s: Score %.3f = %.2f * Sim %.3f + %.2f * %.3f (%s)%s"
                % (self.query.text, self.query.describe(), self.node.id, self.node.label,
                   self.score, alpha, self.label_sim, 1 - alpha, self.relation_term, rel,
                   "; next: " + alts if alts else ""))


def text_similarity(vocab: Any, text: str, label: str) -> float:
    """Sim(q, l) through the vocabulary: free text if it can, else label to label."""
    try:
        if hasattr(vocab, "similarity_to_text"):
            return float(vocab.similarity_to_text(text, label))
        return float(vocab.similarity(text, label))
    except (KeyError, ValueError):
        return 0.0


def _unit(v: Any) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64).ravel()
    n = float(np.linalg.norm(a))
    if not math.isfinite(n) or n == 0.0:
        raise ValueError("embedding: got a zero or non-finite vector, expected a unit vector")
    return a / n


class SceneGraph:
    """G_t: nodes, regions, relations, negative evidence; updated once per frame."""

    def __init__(self, vocabulary: Any, params: Optional[SceneGraphParams] = None) -> None:
        if not (hasattr(vocabulary, "embedding") and hasattr(vocabulary, "similarity")):
            raise TypeError("SceneGraph needs a vocabulary with embedding(label) and "
                            "similarity(a, b); got %r" % (vocabulary,))
        self.vocab = vocabulary
        self.params = params or SceneGraphParams()
        self.nodes: Dict[int, Node] = {}
        self.regions: Dict[str, Region] = {}
        self.evidence = NegativeEvidence(self.params.evidence_cell, self.params.match_epsilon)
        self.next_id = 1
        self.stamp = 0.0
        self._edges: Optional[List[Edge]] = None
        # structure-of-arrays view of the nodes (ids, positions, embeddings), rebuilt when
        # nodes are added or pruned, patched in place when one is fused
        self._arr: Optional[Tuple[List[int], np.ndarray, np.ndarray]] = None
        self._rel: Optional[Tuple[List[int], np.ndarray, np.ndarray]] = None
        self._emb_cache: Dict[str, np.ndarray] = {}

    # --- basic access ---------------------------------------------------------------

    def _embed(self, label: str) -> np.ndarray:
        e = self._emb_cache.get(label)
        if e is None:
            e = _unit(self.vocab.embedding(label))
            self._emb_cache[label] = e
        return e

    def confidence(self, node: Node, stamp: Optional[float] = None) -> float:
        """Confidence decayed with the time since the node was last seen."""
        t = self.stamp if stamp is None else stamp
        hl = self.params.half_life_s
        if hl <= 0:
            return node.confidence
        return node.confidence * 0.5 ** (max(0.0, t - node.conf_stamp) / hl)

    def rebase(self, now: float) -> float:
        """Shift every stamp so the graph's latest is `now`: a graph saved by another
        process carries that process's clock (a monotonic clock restarts), and without
        this its old nodes would look newer than what the new process sees, and decay
        would favour them. The time between the processes is not known: it counts as
        none. Returns the shift."""
        shift = float(now) - self.stamp
        for n in self.nodes.values():
            n.first_seen += shift
            n.last_seen += shift
            n.conf_stamp += shift
        self.stamp += shift
        return shift

    def find(self, label: str, min_confidence: float = 0.0) -> List[Node]:
        """Nodes with this label, most confident first."""
        out = [n for n in self.nodes.values()
               if n.label == label and self.confidence(n) >= min_confidence]
        out.sort(key=lambda n: (-self.confidence(n), n.id))
        return out

    def add_region(self, region_id: str, region_type: str,
                   polygon: Sequence[Tuple[float, float]]) -> Region:
        poly = tuple((float(x), float(y)) for x, y in polygon)
        if len(poly) < 3:
            raise ValueError("region %r: got %d polygon vertices, expected at least 3"
                             % (region_id, len(poly)))
        r = Region(str(region_id), str(region_type), poly)
        self.regions[r.id] = r
        self._edges = None
        return r

    def room_of(self, node: Node) -> Optional[Region]:
        for r in self.regions.values():
            if r.contains(float(node.position[0]), float(node.position[1])):
                return r
        return None

    # --- incremental update -----------------------------------------------------------

    def _arrays(self) -> Tuple[List[int], np.ndarray, np.ndarray]:
        if self._arr is None:
            ids = sorted(self.nodes)
            if ids:
                pos = np.stack([self.nodes[i].position for i in ids])
                emb = np.stack([self.nodes[i].embedding for i in ids])
            else:
                pos, emb = np.zeros((0, 3)), np.zeros((0, 0))
            self._arr = (ids, pos, emb)
        return self._arr

    def similarity_matrix(self, observations: Sequence[ObjectObservation],
                          ids: Optional[Sequence[int]] = None) -> np.ndarray:
        """sim(v_i, v_j) for nodes (rows; all by default, sorted by id) and observations."""
        return self._similarity(observations, ids)[0]

    def _similarity(self, observations: Sequence[ObjectObservation],
                    ids: Optional[Sequence[int]] = None) -> Tuple[np.ndarray, np.ndarray]:
        p = self.params
        all_ids, p_all, f_all = self._arrays()
        if ids is None or list(ids) == all_ids:
            ids, p_nodes, f_nodes = all_ids, p_all, f_all
        else:
            p_nodes = np.stack([self.nodes[i].position for i in ids]) if ids else p_all[:0]
            f_nodes = np.stack([self.nodes[i].embedding for i in ids]) if ids else f_all[:0]
        if not len(ids) or not observations:
            z = np.zeros((len(ids), len(observations)))
            return z, z.copy()
        f_obs = np.stack([self._embed(o.label) for o in observations])
        p_obs = np.array([o.position for o in observations], dtype=np.float64)
        return similarity(f_nodes, p_nodes, f_obs, p_obs, p.match_lambda, p.match_epsilon)

    def update(self, observations: Sequence[ObjectObservation], stamp: float,
               view: Optional[ViewCone] = None) -> UpdateReport:
        """Integrate one frame's localised detections (and the view it was taken from).

        Raises ValueError naming the first bad observation, before changing anything."""
        p = self.params
        for k, o in enumerate(observations):
            if len(o.position) != 3 or not all(math.isfinite(v) for v in o.position):
                raise ValueError("observation %d (%s): got position %r, expected 3 finite "
                                 "world coordinates" % (k, o.label, o.position))
            if not (o.sigma > 0 and math.isfinite(o.sigma)):
                raise ValueError("observation %d (%s): got sigma %r, expected > 0 m"
                                 % (k, o.label, o.sigma))
            if not 0.0 <= o.score <= 1.0:
                raise ValueError("observation %d (%s): got score %r, expected [0, 1]"
                                 % (k, o.label, o.score))
            try:  # every embedding up front: a frame is applied whole or not at all
                self._embed(o.label)
            except (KeyError, ValueError, TypeError) as exc:
                raise ValueError("observation %d (%s): no embedding for the label: %s"
                                 % (k, o.label, exc)) from None
        self.stamp = max(self.stamp, float(stamp))
        report = UpdateReport(float(stamp))
        ids, pos_n, _ = self._arrays()
        ids = list(ids)
        pos_n = pos_n.copy()
        sim, dist = self._similarity(observations)
        taken_nodes, taken_obs = set(), set()
        if sim.size:
            order = sorted(zip(*np.nonzero(sim >= p.match_threshold)),
                           key=lambda rc: (-sim[rc], dist[rc], rc))
            for r, c in order:
                if r in taken_nodes or c in taken_obs:
                    continue
                taken_nodes.add(r)
                taken_obs.add(c)
                self._fuse(self.nodes[ids[r]], observations[c], stamp, view)
                if self._arr is not None:
                    self._arr[1][r] = self.nodes[ids[r]].position
                    self._arr[2][r] = self.nodes[ids[r]].embedding
                report.matched.append((ids[r], int(c), float(sim[r, c])))
        for c, o in enumerate(observations):
            if c not in taken_obs:
                report.added.append(self._add(o, stamp, view))
                self._arr = None
        if view is not None:
            seen_ids = {n for n, _, _ in report.matched} | set(report.added)
            inview = view.expects(pos_n, [self.nodes[i].label for i in ids]) if ids \
                else np.zeros(0, bool)
            for nid, vis in zip(ids, inview.tolist()):
                node = self.nodes[nid]
                if nid in seen_ids:
                    continue
                if vis:
                    node.confidence = self.confidence(node, stamp) * p.miss_factor
                    node.conf_stamp = max(node.conf_stamp, float(stamp))
                    node.misses += 1
                    report.missed.append(nid)
            self.evidence.record(view, [(o.label, (o.position[0], o.position[1]))
                                        for o in observations])
        for nid in list(self.nodes):
            node = self.nodes[nid]
            if self.confidence(node, stamp) < p.prune_confidence:
                del self.nodes[nid]
                report.pruned.append((nid, node.label))
                self._arr = None
        self._edges = None
        self._rel = None
        if report.added or report.pruned:
            log.debug("scene graph: %s", report.explain())
        return report

    def _view_key(self, o: ObjectObservation, view: Optional[ViewCone]) -> Optional[str]:
        if view is None:
            return None
        dx, dy = view.x - o.position[0], view.y - o.position[1]
        b = int(math.floor(math.degrees(math.atan2(dy, dx)) / self.params.view_bin_deg))
        return "%d:%d" % (b, int(math.hypot(dx, dy)))

    def _add(self, o: ObjectObservation, stamp: float, view: Optional[ViewCone] = None) -> int:
        nid = self.next_id
        self.next_id += 1
        self.nodes[nid] = Node(
            id=nid, label=o.label, embedding=self._embed(o.label).copy(),
            position=np.array(o.position, dtype=np.float64), box=tuple(o.box),
            confidence=float(o.score), variance=max(o.sigma, self.params.min_position_sigma) ** 2,
            count=1, first_seen=float(stamp), last_seen=float(stamp),
            votes={o.label: float(o.score)}, conf_stamp=float(stamp),
            view_sigma={})
        key = self._view_key(o, view)
        if key is not None:
            self.nodes[nid].view_sigma[key] = float(o.sigma)
        return nid

    def _fuse(self, node: Node, o: ObjectObservation, stamp: float,
              view: Optional[ViewCone] = None) -> None:
        var_o = max(o.sigma, self.params.min_position_sigma) ** 2
        z = np.array(o.position, dtype=np.float64)
        gain = node.variance / (node.variance + var_o)
        node.position = node.position + gain * (z - node.position)
        key = self._view_key(o, view)
        floor = 0.0
        if key is not None:
            node.view_sigma[key] = min(node.view_sigma.get(key, math.inf), float(o.sigma))
            # correlated views: no better than one (the best) observation per viewpoint
            floor = 1.0 / sum(1.0 / max(v, self.params.min_position_sigma) ** 2
                              for v in node.view_sigma.values())
        node.variance = max(node.variance * var_o / (node.variance + var_o), floor,
                            self.params.min_position_sigma ** 2)
        node.embedding = _unit(node.embedding * node.count + self._embed(o.label))
        node.votes[o.label] = node.votes.get(o.label, 0.0) + float(o.score)
        node.label = max(node.votes.items(), key=lambda kv: (kv[1], kv[0]))[0]
        node.confidence = 1.0 - (1.0 - self.confidence(node, stamp)) * (1.0 - float(o.score))
        node.count += 1
        node.conf_stamp = max(node.conf_stamp, float(stamp))
        node.last_seen = max(node.last_seen, float(stamp))
        node.misses = 0
        node.box = tuple(o.box)

    # --- relations ------------------------------------------------------------------

    def relations(self) -> Tuple[List[int], np.ndarray, np.ndarray]:
        """(ids, rel, rho): relation codes and affinities between nodes (numba kernel)."""
        if self._rel is None:
            ids, pos, _ = self._arrays()
            p = self.params
            rel, aff = compute_relations(pos, p.on_top_radius, p.next_to_radius, p.sigma,
                                         p.min_dz)
            self._rel = (list(ids), rel, aff)
        return self._rel

    def edges(self) -> List[Edge]:
        """Every edge: node relations (rel_ij, rho_ij), then in-room edges to regions."""
        if self._edges is None:
            ids, rel, aff = self.relations()
            out = [Edge(ids[a], ids[b], RELATION_NAMES[int(rel[a, b])], float(aff[a, b]))
                   for a, b in zip(*np.nonzero(rel))]
            for i in ids:
                room = self.room_of(self.nodes[i])
                if room is not None:
                    out.append(Edge(i, room.id, RELATION_NAMES[REL_IN_ROOM], 1.0))
            self._edges = out
        return self._edges

    def edges_of(self, node_id: int) -> List[Edge]:
        """Edges with this node at either end."""
        return [e for e in self.edges() if e.src == node_id or e.dst == node_id]

    # --- language grounding -----------------------------------------------------------

    def _end_label_sim(self, end: Any, reference: str) -> float:
        if isinstance(end, str):  # a region
            r = self.regions.get(end)
            if r is None:
                return 0.0
            return 1.0 if reference in (r.type.lower(), r.id.lower()) else \
                text_similarity(self.vocab, reference, r.type)
        return text_similarity(self.vocab, reference, self.nodes[end].label)

    def ground(self, query: str, min_confidence: float = 0.0,
               top: int = 3) -> Optional[Grounding]:
        """v* = argmax Score(v | q); None when the graph holds no eligible node."""
        q = parse_query(query)
        alpha = self.params.ground_alpha
        ids, rel, aff = self.relations()
        if not ids:
            return None
        labels = [self.nodes[i].label for i in ids]
        sim_of: Dict[str, float] = {}
        for lab in set(labels):
            sim_of[lab] = text_similarity(self.vocab, q.target, lab)
        n = len(ids)
        best_rho = np.zeros(n)
        best_k = np.full(n, -1, np.int64)
        via: List[Optional[Edge]] = [None] * n
        if q.relation in ("on-top-of", "next-to"):
            code = RELATION_CODES[q.relation]
            ref = {lab: text_similarity(self.vocab, q.reference or "", lab)
                   for lab in set(labels)}
            ref_ok = np.array([ref[lab] >= self.params.ref_threshold for lab in labels])
            if q.relation == "next-to" or q.target_is_subject:
                m = np.where((rel == code) & ref_ok[None, :], aff, 0.0)   # row a -> dst b
            else:
                m = np.where((rel.T == code) & ref_ok[None, :], aff.T, 0.0)  # src k of a
            np.fill_diagonal(m, 0.0)
            best_k = np.argmax(m, axis=1)
            best_rho = m[np.arange(n), best_k]
            for a in np.nonzero(best_rho > 0)[0]:
                k = int(best_k[a])
                src, dst = (a, k) if (q.relation == "next-to" or q.target_is_subject) else (k, a)
                via[a] = Edge(ids[src], ids[dst], q.relation, float(best_rho[a]))
        elif q.relation == "in-room":
            for a, nid in enumerate(ids):
                room = self.room_of(self.nodes[nid])
                if room is not None and self._end_label_sim(room.id, q.reference or "") >= \
                        self.params.ref_threshold:
                    best_rho[a] = 1.0
                    via[a] = Edge(nid, room.id, "in-room", 1.0)
        scored = []
        for a, nid in enumerate(ids):
            node = self.nodes[nid]
            if self.confidence(node) < min_confidence:
                continue
            s = sim_of[node.label]
            r = float(best_rho[a])
            scored.append((alpha * s + (1.0 - alpha) * r, s, r, via[a], node))
        if not scored:
            return None
        scored.sort(key=lambda t: (-t[0], -self.confidence(t[4]), t[4].id))
        score, s, r, v, node = scored[0]
        alts = tuple((t[4].id, t[4].label, t[0]) for t in scored[1:1 + top])
        return Grounding(node, score, s, r, v, q, alts)

    # --- introspection and persistence -----------------------------------------------

    def summary(self, max_nodes: int = 30) -> Dict[str, Any]:
        """A compact, JSON-able view for prompts and the debug shell."""
        nodes = sorted(self.nodes.values(), key=lambda n: (-self.confidence(n), n.id))
        return {
            "stamp": self.stamp,
            "nodes": [{"id": n.id, "label": n.label,
                       "position": [round(float(v), 2) for v in n.position],
                       "confidence": round(self.confidence(n), 3), "seen": n.count,
                       "room": getattr(self.room_of(n), "type", None)}
                      for n in nodes[:max_nodes]],
            "relations": [[e.src, e.relation, e.dst, round(e.rho, 3)] for e in self.edges()
                          if e.src in {n.id for n in nodes[:max_nodes]}][:3 * max_nodes],
            "regions": [{"id": r.id, "type": r.type} for r in self.regions.values()],
            "looked_area_m2": round(self.evidence.looked_area(), 2),
        }

    def explain(self) -> str:
        lines = ["scene graph at t=%.2f: %d nodes, %d edges, %d regions, %.1f m^2 looked at"
                 % (self.stamp, len(self.nodes), len(self.edges()), len(self.regions),
                    self.evidence.looked_area())]
        for n in sorted(self.nodes.values(), key=lambda n: n.id):
            lines.append("  " + n.describe().replace("conf %.2f" % n.confidence,
                                                     "conf %.2f" % self.confidence(n)))
        for e in self.edges():
            dst = ("#%d %s" % (e.dst, self.nodes[e.dst].label) if isinstance(e.dst, int)
                   else "room %s" % e.dst)
            lines.append("  #%d %s %s %s (rho %.3f)" % (e.src, self.nodes[e.src].label,
                                                         e.relation, dst, e.rho))
        return "\n".join(lines)

    def to_dict(self) -> Dict[str, Any]:
        return {
            "format": FORMAT, "version": VERSION, "stamp": self.stamp, "next_id": self.next_id,
            "params": {k: getattr(self.params, k) for k in SceneGraphParams.__dataclass_fields__},
            "nodes": [{"id": n.id, "label": n.label, "kind": n.kind,
                       "embedding": [float(v) for v in n.embedding],
                       "position": [float(v) for v in n.position], "box": list(n.box),
                       "confidence": n.confidence, "variance": n.variance, "count": n.count,
                       "first_seen": n.first_seen, "last_seen": n.last_seen,
                       "misses": n.misses, "votes": dict(n.votes),
                       "conf_stamp": n.conf_stamp, "view_sigma": dict(n.view_sigma)}
                      for n in sorted(self.nodes.values(), key=lambda n: n.id)],
            "regions": [{"id": r.id, "type": r.type, "polygon": [list(v) for v in r.polygon]}
                        for r in self.regions.values()],
            "edges": [[e.src, e.relation, e.dst, e.rho] for e in self.edges()],
            "negative_evidence": self.evidence.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: Dict[str, Any], vocabulary: Any,
                  params: Optional[SceneGraphParams] = None) -> "SceneGraph":
        """Rebuild a graph from to_dict() output; raises KeyError/TypeError/ValueError on
        malformed input (the store turns those into SceneGraphFileError)."""
        if params is None:
            params = SceneGraphParams(**{k: v for k, v in d.get("params", {}).items()
                                         if k in SceneGraphParams.__dataclass_fields__})
        g = cls(vocabulary, params)
        g.stamp = float(d["stamp"])
        g.next_id = int(d["next_id"])
        for k, nd in enumerate(d["nodes"]):
            try:
                g._load_node(k, nd)
            except (KeyError, TypeError, ValueError) as exc:
                what = "missing field %s" % exc if isinstance(exc, KeyError) else str(exc)
                raise ValueError("nodes[%d]: %s" % (k, what)) from None
        for rd in d["regions"]:
            g.add_region(rd["id"], rd["type"], [tuple(v) for v in rd["polygon"]])
        g.evidence = NegativeEvidence.from_dict(d["negative_evidence"])
        return g

    def _load_node(self, k: int, nd: Dict[str, Any]) -> None:
        pos = np.array(nd["position"], dtype=np.float64)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise ValueError("position: got %r, expected 3 finite numbers" % (nd["position"],))
        conf = float(nd["confidence"])
        if not 0.0 <= conf <= 1.0:
            raise ValueError("confidence: got %r, expected [0, 1]" % conf)
        box = tuple(float(v) for v in nd["box"])
        if len(box) != 4:
            raise ValueError("box: got %r, expected 4 numbers" % (nd["box"],))
        node = Node(id=int(nd["id"]), label=str(nd["label"]), embedding=_unit(nd["embedding"]),
                    position=pos, box=box,  # type: ignore[arg-type]
                    confidence=conf, variance=float(nd["variance"]), count=int(nd["count"]),
                    first_seen=float(nd["first_seen"]), last_seen=float(nd["last_seen"]),
                    misses=int(nd["misses"]),
                    votes={str(a): float(b) for a, b in nd["votes"].items()},
                    kind=str(nd.get("kind", "object")), conf_stamp=float(nd["conf_stamp"]),
                    view_sigma={str(a): float(b)
                                for a, b in nd.get("view_sigma", {}).items()})
        if node.id in self.nodes or node.id >= self.next_id:
            raise ValueError("id: got %d, expected a unique id below next_id %d"
                             % (node.id, self.next_id))
        self.nodes[node.id] = node
