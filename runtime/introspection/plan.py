"""RepairPlan: what introspection hands back to navigation (a soft reset of the anchors)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import List, Optional

from runtime.introspection.diagnosis import Diagnosis
from runtime.planning.subgoals import ValidationReport


@dataclass
class RepairPlan:
    """The revised relay chain; navigation keeps its pose, map and scene graph."""

    source: str                              # "rules" or "llm"
    goal: str
    chain: List[str]                         # relays to visit, in order (goal implied last)
    dropped: List[str] = field(default_factory=list)
    search_radius: Optional[float] = None    # new search radius when widened
    diagnoses: List[Diagnosis] = field(default_factory=list)
    validation: Optional[ValidationReport] = None
    reasons: List[str] = field(default_factory=list)
    fallback: Optional[str] = None           # why the LLM answer was not used

    @property
    def anchors(self) -> List[str]:
        return list(self.chain) + [self.goal]

    def explain(self) -> str:
        lines = ["repair (%s): %s" % (self.source, " -> ".join(self.anchors))]
        if self.fallback:
            lines.append("  LLM not used: %s" % self.fallback)
        for d in self.diagnoses:
            lines.append("  diagnosis: " + d.explain())
        if self.dropped:
            lines.append("  dropped: " + ", ".join(self.dropped))
        if self.search_radius is not None:
            lines.append("  search radius widened to %.2f m" % self.search_radius)
        lines += ["  " + r for r in self.reasons]
        if self.validation is not None and self.validation.decisions:
            lines += ["  " + d.explain() for d in self.validation.decisions]
        return "\n".join(lines)
