"""The planner the navigation loop holds: settings.planning.planner picks D* Lite
(incremental, kept between cycles) or A* (one-shot), on a SemanticGrid's inflated cost.

Each call hands over the grid as it is now; D* Lite then repairs from the cells whose cost
changed since the previous call, and starts afresh when the goal changes or the grid grew
(its cell indices shifted). The changed cells come from the grid's journal
(SemanticGrid.cost_changes_since), so a step costs what the scan changed, not the map's
area; without a journal (incremental=False, or a grid that rebuilt its layers) the whole
cost grid is diffed, as before. Both feed D* Lite the same cells in the same order, so
the plans are the same. Plans are pure CPU
work: call plan() from an executor (loop.run_in_executor), not on the event loop.
"""
from __future__ import annotations

import logging
import math
from typing import Optional, Tuple

import numpy as np

from runtime.planning.astar import AStar
from runtime.planning.dstar_lite import DStarLite
from runtime.planning.result import Cell, PlanResult

log = logging.getLogger(__name__)


class GridPlanner:
    def __init__(self, planning_settings, incremental: bool = True) -> None:
        kind = getattr(planning_settings, "planner", planning_settings)
        if kind not in ("dstar", "astar"):
            raise ValueError("planning.planner must be 'dstar' or 'astar', got %r" % (kind,))
        self.kind = kind
        self._dstar: Optional[DStarLite] = None
        self._astar = AStar()
        self._geometry: Optional[Tuple[int, int]] = None  # (id(grid), geometry_version)
        self.incremental = bool(incremental)
        self._token = None   # the grid's cost_token() D* Lite's costs correspond to

    def reset(self) -> None:
        """Forget the incremental state (e.g. after relocalisation)."""
        self._dstar = None
        self._geometry = None
        self._token = None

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
        journal = self.incremental and hasattr(grid, "cost_changes_since")
        if self._dstar is None or geometry != self._geometry:
            self._dstar = DStarLite(cost)
            self._geometry = geometry
        else:
            cells = None
            if journal and self._token is not None:
                cells = grid.cost_changes_since(self._token)
            if cells is None:
                changed = self._dstar.update_costs(cost)
            else:
                changed = self._update_from(cells, cost)
            if changed:
                log.debug("D* Lite: %d cells changed cost since the last plan", changed)
        self._token = grid.cost_token() if journal else None
        return self._dstar.plan(start, goal)

    def _update_from(self, cells: np.ndarray, cost: np.ndarray,
                     rebuild_fraction: float = 0.05) -> int:
        """DStarLite.update_costs restricted to `cells` (row-major), the only ones that
        can differ: the same cells reach update_cells in the same order, and the same
        rule restarts the search when too many changed."""
        d = self._dstar
        if cells.shape[0] == 0:
            return 0
        new = cost[cells[:, 0], cells[:, 1]]
        diff = new != d.cost[cells[:, 0], cells[:, 1]]
        n = int(diff.sum())
        if n == 0:
            return 0
        if n > rebuild_fraction * cost.size:
            self._dstar = DStarLite(cost)
            return -1
        return d.update_cells(cells[diff], new[diff])

    def plan(self, grid, start_xy: Tuple[float, float], goal_xy: Tuple[float, float]
             ) -> PlanResult:
        """Plan between two world points (metres) on `grid`. A point that is not two
        finite numbers gets an unreachable PlanResult saying so, like a point outside the
        grid."""
        for name, p in (("start", start_xy), ("goal", goal_xy)):
            try:
                x, y = (float(v) for v in p)
            except (TypeError, ValueError):
                raise ValueError("%s point must be (x, y) in metres, got %r" % (name, p))
            if not (math.isfinite(x) and math.isfinite(y)):
                return PlanResult([], math.inf, False, "%s point %r is not finite; expected "
                                  "(x, y) in metres" % (name, (x, y)))
        return self.plan_cells(grid, grid.world_to_cell(*start_xy),
                               grid.world_to_cell(*goal_xy))
