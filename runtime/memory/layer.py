"""SymbolicLayer: the scene graph, the knowledge graph and the parts that read them, wired
from the settings (the one object the navigation loop holds for the symbolic side).

Startup never fails on symbolic state: a missing or bad knowledge-graph file gives an empty
graph (relay planning then proposes nothing and navigation explores for the goal itself),
and a bad scene-graph file starts an in-memory graph without overwriting it (see store.py);
both are logged as errors with the reason.
"""
from __future__ import annotations

import logging
from typing import Any, Iterable, List, Optional, Sequence, Tuple

from runtime.memory.dovsg import SceneGraph, SceneGraphParams, UpdateReport
from runtime.memory.evidence import ViewCone
from runtime.memory.store import SceneGraphFileError, SceneGraphStore
from runtime.paths import resolve
from runtime.planning.cooccurrence import CooccurrenceGraph, KnowledgeGraphError
from runtime.planning.relay import RelayChain, RelayPlanner
from runtime.planning.subgoals import Reachability, SubgoalValidator, ValidationReport
from runtime.types import ObjectObservation

log = logging.getLogger(__name__)


def load_vocabulary(settings: Any) -> Any:
    """The perception vocabulary (labels and shipped embeddings) named by the settings."""
    from runtime.perception.vocabulary import Vocabulary
    labels = None
    path = resolve(settings.perception.labels_path)
    try:
        with open(path, encoding="utf-8") as fh:
            labels = [ln.strip() for ln in fh if ln.strip()]
    except OSError as exc:
        log.warning("labels file %s unreadable (%s); using the default label list", path, exc)
    return Vocabulary.load(labels=labels, embeddings_path=settings.perception.embeddings_path)


class SymbolicLayer:
    def __init__(self, settings: Any, vocabulary: Any, kg: CooccurrenceGraph,
                 graph: SceneGraph, store: Optional[SceneGraphStore] = None,
                 grid: Optional[Reachability] = None) -> None:
        from runtime.introspection.repair import Introspector
        p = settings.planning
        self.settings = settings
        self.vocab = vocabulary
        self.kg = kg
        self.graph = graph
        self.store = store
        self.planner = RelayPlanner.from_config(kg, p)
        self.validator = SubgoalValidator.from_config(graph, grid, p, vocabulary)
        self.introspector = Introspector(settings.introspection, self.planner, graph,
                                         self.validator, vocabulary=vocabulary)

    @classmethod
    def from_settings(cls, settings: Any, grid: Optional[Reachability] = None,
                      vocabulary: Any = None) -> "SymbolicLayer":
        vocab = vocabulary if vocabulary is not None else load_vocabulary(settings)
        p = settings.planning
        try:
            kg = CooccurrenceGraph.load(resolve(p.kg_path))
            kg.cluster_seed, kg.cluster_resolution = p.kg_cluster_seed, p.kg_cluster_resolution
            log.info("knowledge graph %s: %s", p.kg_path, kg.summary())
        except KnowledgeGraphError as exc:
            log.error("%s; relay planning is off until a graph is available", exc)
            kg = CooccurrenceGraph(getattr(vocab, "labels", ()),
                                   provenance={"source": "empty (no usable file)"})
        params = SceneGraphParams.from_config(settings.memory)
        store = None
        if settings.memory.path:
            store = SceneGraphStore(resolve(settings.memory.path))
            graph, note = store.load_or_new(vocab, params)
            log.info("scene graph: %s", note)
        else:
            graph = SceneGraph(vocab, params)
        return cls(settings, vocab, kg, graph, store, grid)

    @staticmethod
    def warmup() -> None:
        """Load the numba kernels (relay search, relations) before the first query; call it
        at startup in an executor (the first load takes ~0.3-0.5 s on a desktop)."""
        from runtime.memory import matching, relations
        from runtime.planning import relay
        relay.warmup()
        relations.warmup()
        matching.warmup()

    def set_grid(self, grid: Optional[Reachability]) -> None:
        self.validator.reach = grid

    def observe(self, observations: Sequence[ObjectObservation], stamp: float,
                view: Optional[ViewCone] = None) -> UpdateReport:
        return self.graph.update(observations, stamp, view)

    def chains(self, goal: str, start: Optional[str] = None,
               exclude: Iterable[str] = ()) -> List[RelayChain]:
        try:
            return self.planner.chains(goal, start, exclude)
        except KnowledgeGraphError as exc:
            log.warning("no relay chain: %s", exc)
            return []

    def validate(self, anchors: Sequence[str], robot_xy: Tuple[float, float],
                 goal: Optional[str] = None) -> ValidationReport:
        return self.validator.validate(anchors, robot_xy, goal)

    def learn_scene(self, labels: Iterable[str]) -> None:
        """Online knowledge-graph update from a room the robot has seen."""
        self.kg.observe_scene(labels)

    def learn_from_graph(self, region_id: Optional[str] = None,
                         min_confidence: Optional[float] = None) -> List[str]:
        """Count what the scene graph holds (in one region, or everywhere) as one scene of
        the knowledge graph; returns the labels counted (nothing is counted if empty)."""
        thr = self.settings.planning.anchor_min_confidence if min_confidence is None \
            else min_confidence
        region = self.graph.regions.get(region_id) if region_id is not None else None
        if region_id is not None and region is None:
            raise ValueError("region %r: not in the scene graph (known: %s)"
                             % (region_id, ", ".join(sorted(self.graph.regions)) or "none"))
        labels = sorted({n.label for n in self.graph.nodes.values()
                         if self.graph.confidence(n) >= thr and
                         (region is None or region.contains(float(n.position[0]),
                                                            float(n.position[1])))})
        if labels:
            self.kg.observe_scene(labels)
        return labels

    def save(self) -> bool:
        """Persist the scene graph if a path is configured; False (logged) if refused."""
        if self.store is None:
            return False
        try:
            self.store.save(self.graph)
            return True
        except (SceneGraphFileError, OSError) as exc:
            log.error("scene graph not saved: %s", exc)
            return False
