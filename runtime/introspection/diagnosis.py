"""Failure diagnosis over a navigation trace (GRIP paper, LLM-Based Introspection).

The navigation loop keeps a NavTrace (anchors visited and how each visit ended, progress
counters, the current chain); diagnose() turns it, the scene graph and its negative evidence
into structured Diagnosis records:

  prolonged_search    no progress for >= prolonged_search_steps primitives
  anchor_loop         the same anchor visited again >= loop_revisits times
  unreachable_anchor  an anchor the planner could not reach (reported by navigation, or no
                      longer Reachable on the grid)
  expected_not_found  an anchor expected next to the previous (seen) anchor whose place was
                      looked at >= unseen_views times without seeing it, or a visit that
                      ended "not_found"
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Any, List, Optional, Sequence, Tuple

from runtime.memory.dovsg import SceneGraph

PROLONGED_SEARCH = "prolonged_search"
ANCHOR_LOOP = "anchor_loop"
UNREACHABLE_ANCHOR = "unreachable_anchor"
EXPECTED_NOT_FOUND = "expected_not_found"
KINDS = (PROLONGED_SEARCH, ANCHOR_LOOP, UNREACHABLE_ANCHOR, EXPECTED_NOT_FOUND)

VISIT_OUTCOMES = ("reached", "unreachable", "not_found", "timeout", "in_progress")


@dataclass(frozen=True)
class AnchorVisit:
    label: str
    stamp: float
    outcome: str                      # one of VISIT_OUTCOMES
    position: Optional[Tuple[float, float]] = None

    def __post_init__(self) -> None:
        if self.outcome not in VISIT_OUTCOMES:
            raise ValueError("AnchorVisit.outcome: got %r, expected one of %s"
                             % (self.outcome, ", ".join(VISIT_OUTCOMES)))


@dataclass
class NavTrace:
    """What the navigation loop knows about the episode so far."""

    goal: str
    robot_xy: Tuple[float, float]
    chain: List[str] = field(default_factory=list)     # planned relays still ahead
    visits: List[AnchorVisit] = field(default_factory=list)
    steps: int = 0
    steps_since_progress: int = 0
    search_radius: float = 2.0
    stamp: float = 0.0

    @property
    def visited_labels(self) -> List[str]:
        return [v.label for v in self.visits]

    @property
    def current_anchor(self) -> Optional[str]:
        """The last anchor actually reached (the start of a new chain), if any."""
        for v in reversed(self.visits):
            if v.outcome == "reached":
                return v.label
        return None


@dataclass(frozen=True)
class Diagnosis:
    kind: str
    anchor: Optional[str]
    evidence: str

    def explain(self) -> str:
        return "%s%s: %s" % (self.kind, " (%s)" % self.anchor if self.anchor else "",
                             self.evidence)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "anchor": self.anchor, "evidence": self.evidence}


def diagnose(trace: NavTrace, graph: Optional[SceneGraph], cfg: Any,
             reach: Any = None, epsilon: float = 0.5,
             min_confidence: float = 0.3) -> List[Diagnosis]:
    """Every failure pattern present in the trace; cfg is an IntrospectionConfig."""
    out: List[Diagnosis] = []
    if trace.steps_since_progress >= cfg.prolonged_search_steps:
        out.append(Diagnosis(PROLONGED_SEARCH, None, "%d primitives without progress towards "
                             "%s (threshold %d)" % (trace.steps_since_progress, trace.goal,
                                                    cfg.prolonged_search_steps)))
    counts = Counter(trace.visited_labels)
    for label, n in sorted(counts.items()):
        if n - 1 >= cfg.loop_revisits:
            out.append(Diagnosis(ANCHOR_LOOP, label, "visited %d times (loop after %d "
                                 "revisits): %s" % (n, cfg.loop_revisits,
                                                    " -> ".join(trace.visited_labels))))
    reported = set()
    for v in trace.visits:
        if v.outcome == "unreachable" and v.label not in reported:
            reported.add(v.label)
            out.append(Diagnosis(UNREACHABLE_ANCHOR, v.label, "navigation could not reach it "
                                 "at t=%.1f" % v.stamp))
    if graph is not None and reach is not None:
        for label in trace.chain:
            if label in reported:
                continue
            nodes = [n for n in graph.find(label) if graph.confidence(n) >= min_confidence]
            if nodes and not any(reach.reachable((float(n.position[0]), float(n.position[1])),
                                                 epsilon, trace.robot_xy) for n in nodes):
                reported.add(label)
                out.append(Diagnosis(UNREACHABLE_ANCHOR, label, "no free cell within %.2f m "
                                     "of any of its %d instance(s) connects to the robot"
                                     % (epsilon, len(nodes))))
    not_found = set()
    for v in trace.visits:
        if v.outcome == "not_found" and v.label not in not_found:
            not_found.add(v.label)
            out.append(Diagnosis(EXPECTED_NOT_FOUND, v.label, "searched for at t=%.1f and "
                                 "not seen" % v.stamp))
    if graph is not None:
        seq = ([trace.current_anchor] if trace.current_anchor else []) + list(trace.chain) + \
            [trace.goal]
        for prev, nxt in zip(seq[:-1], seq[1:]):
            if nxt in not_found or graph.find(nxt, min_confidence):
                continue
            places = graph.find(prev, min_confidence)
            if not places:
                continue
            p = places[0].position
            neg = graph.evidence.negative(nxt, float(p[0]), float(p[1]))
            if neg >= cfg.unseen_views:
                not_found.add(nxt)
                out.append(Diagnosis(EXPECTED_NOT_FOUND, nxt, "expected near %s at (%.1f, "
                                     "%.1f), looked at %d times without seeing it"
                                     % (prev, p[0], p[1], neg)))
    return out


def failed_anchors(diagnoses: Sequence[Diagnosis], goal: str) -> List[str]:
    """Anchors a repair should drop (never the goal itself)."""
    seen: List[str] = []
    for d in diagnoses:
        if d.anchor and d.anchor != goal and d.kind != PROLONGED_SEARCH and d.anchor not in seen:
            seen.append(d.anchor)
    return seen
