"""What a geometric planner returns."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import List, Tuple

Cell = Tuple[int, int]


@dataclass(frozen=True)
class PlanResult:
    """A path of (row, col) cells from start to goal inclusive, and its cost.

    reachable False means no path exists under the current costs: path is empty, cost is
    inf and reason says why (e.g. "goal cell is impassable", "goal not connected to start").
    expansions counts the vertices the search expanded (for benchmarks and debugging).
    """

    path: List[Cell] = field(default_factory=list)
    cost: float = float("inf")
    reachable: bool = False
    reason: str = ""
    expansions: int = 0

    def __bool__(self) -> bool:
        return self.reachable
