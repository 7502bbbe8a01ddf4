"""The co-occurrence knowledge graph G = (V, E, W) of the GRIP paper (Symbolic Anchoring).

V are object categories, an edge joins two categories seen together in at least one scene,
and its weight is

    w(o_i, o_j) = co_freq(o_i, o_j) / max_{k,l} co_freq(o_k, o_l)

where co_freq counts the scenes in which both occur (a label counts once per scene however
many instances it has). A "scene" is whatever the builder calls one: the simulator's rooms
by default (the paper's AI2-THOR scenes are single rooms; whole apartments make everything
co-occur with everything), or plain label lists. The graph is updatable online from what the
robot itself saw (observe_scene), and is clustered into semantic communities with Louvain,
reporting the modularity Q of the paper.

File format (versioned JSON, see to_dict): labels, per-label scene counts, per-pair counts,
the number of scenes, provenance (source, split, seeds, unit) and the clustering with Q.
"""
from __future__ import annotations

import difflib
import json
import logging
from dataclasses import dataclass
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple

import numpy as np

from runtime.atomicio import atomic_write_json

log = logging.getLogger(__name__)

FORMAT = "grip-cooccurrence"
VERSION = 1


class KnowledgeGraphError(ValueError):
    """A knowledge-graph file or input that cannot be used (the message says why)."""


class UnknownLabelError(KnowledgeGraphError):
    def __init__(self, label: str, suggestions: Sequence[str], what: str = "label") -> None:
        self.label = label
        self.suggestions = list(suggestions)
        hint = ("; did you mean: " + ", ".join(repr(s) for s in self.suggestions)
                if self.suggestions else "; no similar label is known")
        super().__init__("unknown %s %r in the knowledge graph%s" % (what, label, hint))


@dataclass(frozen=True)
class Clustering:
    """Louvain communities of the graph and the modularity Q of that partition."""

    communities: Tuple[Tuple[str, ...], ...]
    modularity: float
    seed: int
    resolution: float

    def cluster_of(self, label: str) -> int:
        for i, members in enumerate(self.communities):
            if label in members:
                return i
        return -1

    def explain(self) -> str:
        lines = ["%d clusters, modularity Q = %.4f (Louvain, seed %d, resolution %g)"
                 % (len(self.communities), self.modularity, self.seed, self.resolution)]
        for i, members in enumerate(self.communities):
            lines.append("  C%d (%d): %s" % (i, len(members), ", ".join(members)))
        return "\n".join(lines)


def _clean_label(label: Any, where: str) -> str:
    if not isinstance(label, str) or not label.strip():
        raise KnowledgeGraphError("%s: got %r, expected a non-empty label string" % (where, label))
    return label.strip()


class CooccurrenceGraph:
    """Counts of scenes per label and per label pair; weights derived on demand."""

    def __init__(self, labels: Iterable[str] = (), provenance: Optional[Dict[str, Any]] = None,
                 cluster_seed: int = 0, cluster_resolution: float = 1.0) -> None:
        self.labels: List[str] = sorted({_clean_label(l, "labels") for l in labels})
        self._index: Dict[str, int] = {l: i for i, l in enumerate(self.labels)}
        n = len(self.labels)
        # _co[i, j] (i != j): scenes holding both; _co[i, i]: scenes holding label i
        self._co = np.zeros((n, n), dtype=np.int64)
        self.num_scenes = 0
        self.provenance: Dict[str, Any] = dict(provenance or {})
        self.online_scenes = 0
        self.cluster_seed = int(cluster_seed)
        self.cluster_resolution = float(cluster_resolution)
        self._clustering: Optional[Clustering] = None
        self._weights: Optional[np.ndarray] = None
        # label -> room type -> scenes (when scenes are typed rooms): explains clusters
        self.room_types: Dict[str, Dict[str, int]] = {}

    # --- building -----------------------------------------------------------------

    @classmethod
    def from_scenes(cls, scenes: Iterable[Iterable[str]], provenance: Optional[Dict[str, Any]]
                    = None, room_types: Optional[Sequence[Optional[str]]] = None,
                    **kw: Any) -> "CooccurrenceGraph":
        """The graph of these scenes; room_types (parallel to scenes) records what kind of
        room each scene was, to explain the clusters."""
        scene_sets = [{_clean_label(l, "scene %d" % i) for l in s} for i, s in enumerate(scenes)]
        if room_types is not None and len(room_types) != len(scene_sets):
            raise KnowledgeGraphError("room_types: got %d for %d scenes, expected one per "
                                      "scene" % (len(room_types), len(scene_sets)))
        g = cls(set().union(*scene_sets) if scene_sets else (), provenance, **kw)
        for k, s in enumerate(scene_sets):
            g._add(s)
            rt = room_types[k] if room_types is not None else None
            if rt:
                for l in s:
                    h = g.room_types.setdefault(l, {})
                    h[rt] = h.get(rt, 0) + 1
        return g

    def dominant_room(self, labels: Iterable[str]) -> Optional[Tuple[str, float]]:
        """The room type most of these labels' scenes were, and its share."""
        total: Dict[str, int] = {}
        for l in labels:
            for rt, n in self.room_types.get(l, {}).items():
                total[rt] = total.get(rt, 0) + n
        if not total:
            return None
        rt, n = max(total.items(), key=lambda kv: (kv[1], kv[0]))
        return rt, n / float(sum(total.values()))

    def _grow(self, new_labels: Iterable[str]) -> None:
        merged = sorted(set(self.labels) | set(new_labels))
        if len(merged) == len(self.labels):
            return
        co = np.zeros((len(merged), len(merged)), dtype=np.int64)
        pos = np.array([merged.index(l) for l in self.labels], dtype=np.int64)
        if len(pos):
            co[np.ix_(pos, pos)] = self._co
        self.labels, self._co = merged, co
        self._index = {l: i for i, l in enumerate(merged)}

    def _add(self, labels: Iterable[str]) -> None:
        idx = np.array(sorted(self._index[l] for l in set(labels)), dtype=np.int64)
        if len(idx):
            self._co[np.ix_(idx, idx)] += 1
        self.num_scenes += 1
        self._weights = None
        self._clustering = None

    def observe_scene(self, labels: Iterable[str]) -> None:
        """Count one more scene (e.g. a room the robot has seen) with these labels."""
        clean = {_clean_label(l, "observed scene") for l in labels}
        self._grow(clean)
        self._add(clean)
        self.online_scenes += 1
        log.debug("knowledge graph: observed scene %s (%d scenes)", sorted(clean),
                  self.num_scenes)

    # --- queries ------------------------------------------------------------------

    def __contains__(self, label: object) -> bool:
        return label in self._index

    def __len__(self) -> int:
        return len(self.labels)

    def suggestions(self, label: str, n: int = 3) -> List[str]:
        return difflib.get_close_matches(label.lower(), self.labels, n=n, cutoff=0.5)

    def index(self, label: str) -> int:
        try:
            return self._index[label]
        except KeyError:
            raise UnknownLabelError(label, self.suggestions(label)) from None

    def co_freq(self, a: str, b: str) -> int:
        i, j = self.index(a), self.index(b)
        return 0 if i == j else int(self._co[i, j])

    def scene_count(self, label: str) -> int:
        i = self.index(label)
        return int(self._co[i, i])

    @property
    def max_co_freq(self) -> int:
        n = len(self.labels)
        if n < 2:
            return 0
        off = self._co[~np.eye(n, dtype=bool)]
        return int(off.max()) if off.size else 0

    def weights(self) -> np.ndarray:
        """The n x n weight matrix w (zero diagonal; zero where nothing co-occurred)."""
        if self._weights is None:
            n = len(self.labels)
            w = self._co.astype(np.float64)
            np.fill_diagonal(w, 0.0)
            top = self.max_co_freq
            self._weights = w / top if top > 0 else np.zeros((n, n))
            self._weights.setflags(write=False)
        return self._weights

    def weight(self, a: str, b: str) -> float:
        return float(self.weights()[self.index(a), self.index(b)])

    def neighbours(self, label: str, top: Optional[int] = None) -> List[Tuple[str, float]]:
        """Co-occurring labels by decreasing weight (ties by name)."""
        row = self.weights()[self.index(label)]
        out = [(self.labels[j], float(row[j])) for j in np.nonzero(row > 0)[0]]
        out.sort(key=lambda t: (-t[1], t[0]))
        return out[:top] if top is not None else out

    def explain_weight(self, a: str, b: str) -> str:
        return ("w(%s, %s) = co_freq %d / max co_freq %d = %.3f (over %d scenes)"
                % (a, b, self.co_freq(a, b), self.max_co_freq, self.weight(a, b),
                   self.num_scenes))

    # --- clustering ---------------------------------------------------------------

    def to_networkx(self) -> Any:
        import networkx as nx
        g = nx.Graph()
        g.add_nodes_from(self.labels)
        w = self.weights()
        rows, cols = np.nonzero(np.triu(w, 1))
        g.add_weighted_edges_from((self.labels[i], self.labels[j], float(w[i, j]))
                                  for i, j in zip(rows, cols))
        return g

    def clusters(self) -> Clustering:
        """Louvain communities (fixed seed, deterministic) and their modularity Q."""
        if self._clustering is None:
            from networkx.algorithms.community import louvain_communities, modularity
            g = self.to_networkx()
            if g.number_of_edges() == 0:
                parts = [{l} for l in self.labels]
                q = 0.0
            else:
                parts = louvain_communities(g, weight="weight", seed=self.cluster_seed,
                                            resolution=self.cluster_resolution)
                q = float(modularity(g, parts, weight="weight",
                                     resolution=self.cluster_resolution))
            comms = sorted((tuple(sorted(p)) for p in parts), key=lambda c: (-len(c), c))
            self._clustering = Clustering(tuple(comms), q, self.cluster_seed,
                                          self.cluster_resolution)
        return self._clustering

    # --- persistence --------------------------------------------------------------

    def to_dict(self) -> Dict[str, Any]:
        n = len(self.labels)
        pairs = [[self.labels[i], self.labels[j], int(self._co[i, j])]
                 for i in range(n) for j in range(i + 1, n) if self._co[i, j] > 0]
        c = self.clusters()
        prov = dict(self.provenance)
        prov["online_scenes"] = self.online_scenes
        return {
            "format": FORMAT,
            "version": VERSION,
            "num_scenes": self.num_scenes,
            "max_co_freq": self.max_co_freq,
            "labels": list(self.labels),
            "label_counts": {l: int(self._co[i, i]) for i, l in enumerate(self.labels)},
            "pairs": pairs,
            "provenance": prov,
            "clustering": {"method": "louvain", "seed": c.seed, "resolution": c.resolution,
                           "modularity": c.modularity,
                           "clusters": [list(m) for m in c.communities]},
            "room_types": {l: dict(sorted(h.items())) for l, h in sorted(self.room_types.items())},
        }

    @classmethod
    def from_dict(cls, d: Any, source: str = "<dict>") -> "CooccurrenceGraph":
        def bad(where: str, got: Any, expected: str) -> KnowledgeGraphError:
            return KnowledgeGraphError("%s: %s: got %s, expected %s"
                                       % (source, where, _short(got), expected))
        if not isinstance(d, dict):
            raise bad("top level", d, "a JSON object")
        if d.get("format") != FORMAT:
            raise bad("format", d.get("format"), repr(FORMAT))
        ver = d.get("version")
        if not isinstance(ver, int) or isinstance(ver, bool):
            raise bad("version", ver, "an integer")
        if ver > VERSION:
            raise bad("version", ver, "at most %d (this file was written by a newer GRIP-R)"
                      % VERSION)
        labels = d.get("labels")
        if not isinstance(labels, list):
            raise bad("labels", labels, "a list of label strings")
        for i, l in enumerate(labels):
            if not isinstance(l, str) or not l.strip():
                raise bad("labels[%d]" % i, l, "a non-empty string")
        if len(set(labels)) != len(labels):
            dup = sorted({l for l in labels if labels.count(l) > 1})
            raise bad("labels", dup, "unique labels")
        num = d.get("num_scenes")
        if not isinstance(num, int) or isinstance(num, bool) or num < 0:
            raise bad("num_scenes", num, "a non-negative integer")
        clus = d.get("clustering", {})
        if not isinstance(clus, dict):
            raise bad("clustering", clus, "an object")
        prov = d.get("provenance", {})
        if not isinstance(prov, dict):
            raise bad("provenance", prov, "an object")
        g = cls(labels, prov, cluster_seed=int(clus.get("seed", 0)),
                cluster_resolution=float(clus.get("resolution", 1.0)))
        g.num_scenes = num
        g.online_scenes = int(prov.get("online_scenes", 0))
        counts = d.get("label_counts")
        if not isinstance(counts, dict):
            raise bad("label_counts", counts, "an object label -> number of scenes")
        for l in labels:
            c = counts.get(l)
            if not isinstance(c, int) or isinstance(c, bool) or not 0 <= c <= num:
                raise bad("label_counts[%r]" % l, c, "an integer in [0, num_scenes=%d]" % num)
            g._co[g._index[l], g._index[l]] = c
        pairs = d.get("pairs")
        if not isinstance(pairs, list):
            raise bad("pairs", pairs, "a list of [label, label, count]")
        for k, p in enumerate(pairs):
            where = "pairs[%d]" % k
            if not (isinstance(p, list) and len(p) == 3):
                raise bad(where, p, "[label, label, count]")
            a, b, c = p
            if a not in g._index or b not in g._index:
                raise bad(where, p, "labels listed in 'labels'")
            if a == b:
                raise bad(where, p, "two different labels")
            i, j = g._index[a], g._index[b]
            lim = min(g._co[i, i], g._co[j, j])
            if not isinstance(c, int) or isinstance(c, bool) or not 0 < c <= lim:
                raise bad(where, p, "a count in [1, %d] (scenes holding both labels)" % lim)
            if g._co[i, j]:
                raise bad(where, p, "each pair listed once")
            g._co[i, j] = g._co[j, i] = c
        rts = d.get("room_types", {})
        if not isinstance(rts, dict):
            raise bad("room_types", rts, "an object label -> {room type: scenes}")
        for l, h in rts.items():
            if l not in g._index or not isinstance(h, dict) or not all(
                    isinstance(k, str) and isinstance(v, int) and not isinstance(v, bool)
                    and v >= 0 for k, v in h.items()):
                raise bad("room_types[%r]" % l, h, "a known label -> {room type: count}")
            g.room_types[l] = dict(h)
        return g

    def save(self, path: str) -> None:
        atomic_write_json(path, self.to_dict())
        log.info("knowledge graph saved to %s (%d labels, %d scenes)", path, len(self.labels),
                 self.num_scenes)

    @classmethod
    def load(cls, path: str) -> "CooccurrenceGraph":
        try:
            with open(path, "r", encoding="utf-8") as fh:
                data = json.load(fh)
        except FileNotFoundError:
            raise KnowledgeGraphError("%s: no such knowledge-graph file (build one with "
                                      "`grip kg build --split train --out FILE`)" % path) from None
        except (OSError, UnicodeDecodeError) as exc:
            raise KnowledgeGraphError("%s: cannot read: %s" % (path, exc)) from None
        except json.JSONDecodeError as exc:
            raise KnowledgeGraphError("%s: not valid JSON (%s)" % (path, exc)) from None
        return cls.from_dict(data, path)

    def summary(self) -> str:
        n_edges = int(np.count_nonzero(np.triu(self.weights(), 1)))
        prov = ", ".join("%s=%s" % (k, _short(v)) for k, v in sorted(self.provenance.items()))
        return ("%d labels, %d co-occurrence edges, %d scenes (%d observed online), max "
                "co_freq %d; provenance: %s" % (len(self.labels), n_edges, self.num_scenes,
                                                self.online_scenes, self.max_co_freq,
                                                prov or "none"))


def _short(v: Any, limit: int = 60) -> str:
    s = repr(v)
    return s if len(s) <= limit else s[:limit - 3] + "..."


# --- scene sources ---------------------------------------------------------------------

def scene_label_sets(scene: Any, unit: str = "room",
                     vocabulary: Optional[Iterable[str]] = None) -> List[List[str]]:
    """Label sets of a simulator Scene: one per room (unit 'room') or one per apartment.

    Only objects whose label is in `vocabulary` count when one is given (structural
    furniture the detector cannot report must not enter the graph).
    """
    return [labels for _, labels in typed_label_sets(scene, unit, vocabulary)]


def typed_label_sets(scene: Any, unit: str = "room",
                     vocabulary: Optional[Iterable[str]] = None
                     ) -> List[Tuple[Optional[str], List[str]]]:
    """(room type or None, labels) per room or per apartment of a simulator Scene."""
    if unit not in ("room", "apartment"):
        raise KnowledgeGraphError("unit: got %r, expected 'room' or 'apartment'" % (unit,))
    keep = set(vocabulary) if vocabulary is not None else None
    groups: Dict[Any, set] = {}
    for obj in scene.objects:
        label = getattr(obj, "label", None)
        if not isinstance(label, str) or (keep is not None and label not in keep):
            continue
        key = getattr(obj, "room", None) if unit == "room" else 0
        groups.setdefault(key, set()).add(label)
    rtype = {getattr(r, "id", None): getattr(r, "type", None)
             for r in getattr(scene, "rooms", [])}
    return [(rtype.get(k) if unit == "room" else None, sorted(s))
            for k, s in sorted(groups.items(), key=lambda kv: str(kv[0])) if s]


def parse_labels_file(path: str) -> List[List[str]]:
    """Scenes from a text file: one scene per line, labels comma-separated, '#' comments."""
    scenes: List[List[str]] = []
    try:
        with open(path, "r", encoding="utf-8") as fh:
            lines = fh.readlines()
    except OSError as exc:
        raise KnowledgeGraphError("%s: cannot read labels file: %s" % (path, exc)) from None
    for n, line in enumerate(lines, 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        labels = [l.strip() for l in line.split(",")]
        if any(not l for l in labels):
            raise KnowledgeGraphError("%s:%d: empty label in %r (expected labels separated by "
                                      "single commas)" % (path, n, line))
        scenes.append(labels)
    if not scenes:
        raise KnowledgeGraphError("%s: no scenes (expected one line of comma-separated labels "
                                  "per scene)" % path)
    return scenes
