"""The planner the navigation loop holds: settings.planning.planner picks D* Lite
(incremental, kept between cycles) or A* (one-shot), on a SemanticGrid's inflated cost.

Each call hands over the grid as it is now; D* Lite then repairs from the cells whose cost
changed since the previous call (the diff is cheap next to a search), and starts afresh
when the goal changes or the grid grew (its cell indices shifted). Plans are pure CPU
work: call plan() from an executor (loop.run_in_executor), not on the event loop.
"""
from __future__ import annotations

import logging
import math
from typing import Optional, Tuple

from runtime.planning.astar import AStar
from runtime.planning.dstar_lite import DStarLite
from runtime.planning.result import Cell, PlanResult

log = logging.getLogger(__name__)


class GridPlanner:
    def __init__(self, planning_settings) -> None:
        kind = getattr(planning_settings, "planner", planning_settings)
        if kind not in ("dstar", "astar"):
            raise ValueError("planning.planner must be 'dstar' or 'astar', got %r" % (kind,))
        self.kind = kind
        self._dstar: Optional[DStarLite] = None
        self._astar = AStar()
        self._geometry: Optional[Tuple[int, int]] = None  # (id(grid), geometry_version)

    def reset(self) -> None:
        """Forget the incremental state (e.g. after relocalisation)."""
        self._dstar = None
        self._geometry = None

    def plan_cells(self, grid, start: Cell, goal: Cell) -> PlanResult:
        """Plan between two cells of `grid` (a SemanticGrid)."""
        for name, c in (("start", start), ("goal", goal)):
            if not grid.in_bounds(c):
                return PlanResult([], math.inf, False, "%s cell %r is outside the %d x %d "
                                  "grid" % (name, tuple(c), grid.shape[0], grid.shape[1]))
        cost = grid.traversability()
        if self.kind == "astar":
            return self._astar.plan(cost, start, goal)
        geometry = (id(grid), grid.geometry_version)
        if self._dstar is None or geometry != self._geometry:
            self._dstar = DStarLite(cost)
            self._geometry = geometry
        else:
            changed = self._dstar.update_costs(cost)
            if changed:
                log.debug("D* Lite: %d cells changed cost since the last plan", changed)
        return self._dstar.plan(start, goal)

    def plan(self, grid, start_xy: Tuple[float, float], goal_xy: Tuple[float, float]
             ) -> PlanResult:
        """Plan between two world points (metres) on `grid`."""
        return self.plan_cells(grid, grid.world_to_cell(*start_xy),
                               grid.world_to_cell(*goal_xy))
