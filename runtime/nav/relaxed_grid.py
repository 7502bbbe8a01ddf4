"""The SemanticGrid as the planners see it from the robot's pose.

A bump or a turn can leave the robot inside the inflated band of an obstacle, where every
neighbour is impassable and no plan starts (its own cell inflated, or a pocket of passable
cells the inflation closes in: between chair legs, val s1000-keyboard-01 gave up there
with 307 primitives left); cells within ESCAPE_RADIUS of the robot that are only inflated
(not occupied) become passable at ESCAPE_COST so it can drive out.

Those cells move with the robot, not with the map, so the grid's own cost journal does not
know them. An incremental planner (D* Lite through GridPlanner) that is told only the
grid's changes keeps the escape window of the pose it was built at: from a new inflated
pose it then finds "no path" where the path field (which reads traversability() afresh)
finds one, and the episode gives up with reachable goals left. cost_token() and
cost_changes_since() therefore add the escape windows of the old and the new pose to the
grid's changes.
"""
from __future__ import annotations

import math
from typing import Any, Optional, Tuple

import numpy as np

from runtime.mapping.reachability import reachable_mask

ESCAPE_RADIUS = 0.25     # m around the robot where inflation may be crossed to get out
ESCAPE_COST = 8.0        # cost multiplier of such a cell

Window = Optional[Tuple[int, int, int, int]]   # rows r0:r1, cols c0:c1; None: no escape


def _enclosed(cost: np.ndarray, r: int, c: int, k: int) -> bool:
    """Can the robot at passable cell (r, c) not get k cells away on the planners' graph
    (reachable_mask: no corner cutting, so a diagonal gap between two impassable side
    cells is no way out)?"""
    h, w = cost.shape
    r0, r1, c0, c1 = r - k, r + k + 1, c - k, c + k + 1
    if r0 < 0 or c0 < 0 or r1 > h or c1 > w:
        return False     # at the grid's edge: leave it to the planner
    reach = reachable_mask(cost[r0:r1, c0:c1], (k, k))
    return not (reach[0].any() or reach[-1].any() or reach[:, 0].any() or
                reach[:, -1].any())


class RelaxedGrid:
    """A SemanticGrid (every other attribute is the grid's) whose cost grid lets the robot
    leave the inflated band it stands in."""

    def __init__(self, grid: Any) -> None:
        self.grid = grid
        self.robot_xy = (0.0, 0.0)
        self._cache: Optional[Tuple[Any, np.ndarray]] = None

    def __getattr__(self, name: str) -> Any:
        return getattr(self.grid, name)

    def _radius_cells(self) -> int:
        return int(math.ceil(ESCAPE_RADIUS / self.grid.resolution))

    def _escape(self, cost: np.ndarray) -> Tuple[Tuple[int, int], Window]:
        """The robot's cell and the window its escape cells lie in (None when the robot
        can leave its cell, or is off the grid: nothing is relaxed)."""
        g = self.grid
        r, c = g.world_to_cell(*self.robot_xy)
        if not g.in_bounds((r, c)):
            return (r, c), None
        k = self._radius_cells()
        h, w = cost.shape
        if math.isfinite(cost[r, c]) and not _enclosed(cost, r, c, k + 1):
            return (r, c), None
        return (r, c), (max(0, r - k), min(h, r + k + 1), max(0, c - k), min(w, c + k + 1))

    def traversability(self) -> np.ndarray:
        g = self.grid
        cost = g.traversability()
        (r, c), win = self._escape(cost)
        if win is None:
            return cost
        key = (g.version, g.geometry_version, r, c)
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        out = cost.copy()
        k = self._radius_cells()
        r0, r1, c0, c1 = win
        rr, cc = np.mgrid[r0:r1, c0:c1]
        near = (rr - r) ** 2 + (cc - c) ** 2 <= k * k
        sub = out[r0:r1, c0:c1]
        occ = g.occupied()[r0:r1, c0:c1]
        sub[near & ~occ & ~np.isfinite(sub)] = ESCAPE_COST
        out.flags.writeable = False
        self._cache = (key, out)
        return out

    def cost_token(self) -> Tuple[Any, Window]:
        """The grid's token and the escape window of the current pose."""
        return (self.grid.cost_token(), self._escape(self.grid.traversability())[1])

    def cost_changes_since(self, token: Tuple[Any, Window]) -> Optional[np.ndarray]:
        """(K, 2) cells, row-major, that may differ from the costs at `token`: the grid's
        changes plus every cell of the escape windows then and now (the planner compares
        each cell's cost, so a cell that did not change costs nothing); None when the grid
        cannot say (then the whole cost grid is compared)."""
        base, old = token
        cells = self.grid.cost_changes_since(base)
        if cells is None:
            return None
        new = self._escape(self.grid.traversability())[1]
        if old is None and new is None:
            return cells
        h, w = self.grid.shape
        flat = [cells[:, 0] * w + cells[:, 1]]
        for win in (old, new):
            if win is not None:
                rr, cc = np.mgrid[win[0]:min(win[1], h), win[2]:min(win[3], w)]
                flat.append((rr * w + cc).ravel())
        merged = np.unique(np.concatenate(flat).astype(np.int64))
        return np.stack([merged // w, merged % w], axis=1)
