"""Three-stage subgoal validation: scene grounding, spatial feasibility, redundancy.

Each relay anchor proposed by the relay planner (or by the LLM) passes, in order:
  1. scene grounding: the label names a known object (free text is resolved through the
     vocabulary, "sofa" -> couch) and the scene graph G_t holds an instance with confidence
     >= min_confidence, or the anchor is marked expected-but-unseen (a prior says it should
     be here; it becomes something to search for, with no position yet). An instance that
     was seen but has faded below the confidence bar is rejected, not trusted;
  2. spatial feasibility: Reachable(o_r) of the paper, a free cell within epsilon of the
     anchor's position connected to the robot, asked of the occupancy grid through the
     Reachability protocol (the mapping engineer's SemanticGrid implements it). Instances are
     tried most confident first; expected-but-unseen anchors cannot be checked yet and pass
     as unverified;
  3. redundancy: an anchor is dropped when it grounds to the same node as an earlier one or
     its label similarity to an earlier anchor (or the goal) is >= redundancy_similarity.
Every decision is kept with its reason (ValidationReport.explain()).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any, Iterable, List, Optional, Sequence, Tuple

try:
    from typing import Protocol
except ImportError:  # pragma: no cover - Python 3.7
    Protocol = object  # type: ignore[assignment]

from runtime.memory.dovsg import SceneGraph

log = logging.getLogger(__name__)

ACCEPTED = "accepted"
REJECTED = "rejected"


class Reachability(Protocol):
    """What subgoal validation needs from the occupancy grid."""

    def reachable(self, point_xy: Tuple[float, float], epsilon: float,
                  robot_xy: Tuple[float, float]) -> bool:
        ...


@dataclass(frozen=True)
class SubgoalDecision:
    anchor: str                 # as proposed
    label: Optional[str]        # resolved detector label (None if unknown)
    status: str                 # accepted / rejected
    stage: str                  # grounding / spatial / redundancy / passed
    grounded: bool              # an instance is in the scene graph
    expected: bool              # accepted without being seen (to be searched for)
    node_id: Optional[int] = None
    position: Optional[Tuple[float, float, float]] = None
    confidence: float = 0.0
    reachable: Optional[bool] = None    # None: not checked
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.status == ACCEPTED

    def explain(self) -> str:
        where = ""
        if self.position is not None:
            where = " #%d at (%.2f, %.2f) conf %.2f" % (self.node_id or -1, self.position[0],
                                                        self.position[1], self.confidence)
        name = self.anchor if self.label in (None, self.anchor) else "%s (%s)" % (
            self.anchor, self.label)
        return "%-8s %s%s [%s]: %s" % (self.status, name, where, self.stage, self.reason)


@dataclass
class ValidationReport:
    decisions: List[SubgoalDecision] = field(default_factory=list)

    @property
    def accepted(self) -> List[SubgoalDecision]:
        return [d for d in self.decisions if d.ok]

    @property
    def rejected(self) -> List[SubgoalDecision]:
        return [d for d in self.decisions if not d.ok]

    @property
    def labels(self) -> List[str]:
        return [d.label for d in self.accepted if d.label is not None]

    def explain(self) -> str:
        return "\n".join(d.explain() for d in self.decisions) or "no anchors proposed"


class SubgoalValidator:
    def __init__(self, graph: SceneGraph, reach: Optional[Reachability] = None,
                 vocabulary: Any = None, min_confidence: float = 0.3, epsilon: float = 0.5,
                 redundancy_similarity: float = 0.9) -> None:
        self.graph = graph
        self.reach = reach
        self.vocab = vocabulary if vocabulary is not None else graph.vocab
        self.min_confidence = float(min_confidence)
        self.epsilon = float(epsilon)
        self.redundancy_similarity = float(redundancy_similarity)

    @classmethod
    def from_config(cls, graph: SceneGraph, reach: Optional[Reachability], planning: Any,
                    vocabulary: Any = None) -> "SubgoalValidator":
        return cls(graph, reach, vocabulary, planning.anchor_min_confidence,
                   planning.reachable_epsilon, planning.redundancy_similarity)

    def _resolve(self, anchor: str) -> Optional[str]:
        labels = getattr(self.vocab, "labels", None)
        if labels is not None and anchor in labels:
            return anchor
        if hasattr(self.vocab, "resolve"):
            try:
                return str(self.vocab.resolve(anchor))
            except ValueError:
                return None
        return anchor

    def _similar(self, a: str, b: str) -> float:
        if a == b:
            return 1.0
        try:
            return float(self.vocab.similarity(a, b))
        except (KeyError, ValueError):
            return 0.0

    def validate(self, anchors: Sequence[str], robot_xy: Tuple[float, float],
                 goal: Optional[str] = None,
                 expected: Optional[Iterable[str]] = None) -> ValidationReport:
        """Decide on each anchor in order. expected: labels that may be accepted unseen (None:
        any known label may be)."""
        exp = set(expected) if expected is not None else None
        report = ValidationReport()
        kept: List[SubgoalDecision] = []
        goal_label = self._resolve(goal) if goal else None
        for anchor in anchors:
            d = self._one(anchor, robot_xy, exp)
            if d.ok:
                d = self._redundancy(d, kept, goal_label)
            if d.ok:
                kept.append(d)
            report.decisions.append(d)
        log.debug("subgoal validation:\n%s", report.explain())
        return report

    def _one(self, anchor: str, robot_xy: Tuple[float, float],
             expected: Optional[set]) -> SubgoalDecision:
        label = self._resolve(anchor)
        if label is None:
            return SubgoalDecision(anchor, None, REJECTED, "grounding", False, False,
                                   reason="names no object the detector knows")
        all_nodes = self.graph.find(label)
        nodes = [n for n in all_nodes if self.graph.confidence(n) >= self.min_confidence]
        if not nodes:
            if all_nodes:
                n = all_nodes[0]
                return SubgoalDecision(
                    anchor, label, REJECTED, "grounding", True, False, n.id,
                    tuple(float(v) for v in n.position), self.graph.confidence(n),
                    reason="seen but faded to confidence %.2f < %.2f (missed %d times in view)"
                    % (self.graph.confidence(n), self.min_confidence, n.misses))
            if expected is not None and label not in expected:
                return SubgoalDecision(anchor, label, REJECTED, "grounding", False, False,
                                       reason="not in the scene graph and not expected here")
            return SubgoalDecision(anchor, label, ACCEPTED, "passed", False, True,
                                   reason="expected but unseen: search for it (reachability "
                                   "unverified)")
        if self.reach is None:
            n = nodes[0]
            return SubgoalDecision(anchor, label, ACCEPTED, "passed", True, False, n.id,
                                   tuple(float(v) for v in n.position),
                                   self.graph.confidence(n), None,
                                   "grounded; no grid to check reachability")
        for n in nodes:
            xy = (float(n.position[0]), float(n.position[1]))
            if self.reach.reachable(xy, self.epsilon, (float(robot_xy[0]), float(robot_xy[1]))):
                tried = "" if n is nodes[0] else " (after %d unreachable instance(s))" % \
                    nodes.index(n)
                return SubgoalDecision(anchor, label, ACCEPTED, "passed", True, False, n.id,
                                       tuple(float(v) for v in n.position),
                                       self.graph.confidence(n), True,
                                       "grounded and reachable within %.2f m%s"
                                       % (self.epsilon, tried))
        n = nodes[0]
        return SubgoalDecision(anchor, label, REJECTED, "spatial", True, False, n.id,
                               tuple(float(v) for v in n.position), self.graph.confidence(n),
                               False, "no free cell within %.2f m connected to the robot (%d "
                               "instance(s) checked)" % (self.epsilon, len(nodes)))

    def _redundancy(self, d: SubgoalDecision, kept: List[SubgoalDecision],
                    goal_label: Optional[str]) -> SubgoalDecision:
        assert d.label is not None
        if goal_label is not None:
            s = self._similar(d.label, goal_label)
            if s >= self.redundancy_similarity:
                return _reject(d, "redundancy", "equivalent to the goal %s (similarity %.2f)"
                               % (goal_label, s))
        for k in kept:
            if d.node_id is not None and d.node_id == k.node_id:
                return _reject(d, "redundancy", "same scene-graph node #%d as %s"
                               % (d.node_id, k.anchor))
            s = self._similar(d.label, k.label or "")
            if s >= self.redundancy_similarity:
                return _reject(d, "redundancy", "equivalent to earlier anchor %s "
                               "(similarity %.2f >= %.2f)" % (k.anchor, s,
                                                              self.redundancy_similarity))
        return d


def _reject(d: SubgoalDecision, stage: str, reason: str) -> SubgoalDecision:
    return SubgoalDecision(d.anchor, d.label, REJECTED, stage, d.grounded, d.expected,
                           d.node_id, d.position, d.confidence, d.reachable, reason)
