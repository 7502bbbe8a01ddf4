"""Turn a planned cell path into the robot's primitives (forward 10 cm, rotate 90 deg).

The robot can only drive straight and turn on the spot by a right angle, so from its
current pose it moves on a square lattice of forward_step spacing aligned with its current
heading (whatever that heading is in the world). The path's cells are snapped to that
lattice; consecutive snapped nodes differ by at most one step per axis because a path
step (5 or 7 cm) is shorter than a lattice step. A diagonal node step becomes two
axis-aligned legs through one of the two corner nodes: the one whose legs stay on
traversable cells, preferring the leg that keeps the current heading (fewer turns).
Turns of 180 deg are two +90 deg rotations.
"""
from __future__ import annotations

import logging
import math
from typing import List, Optional, Sequence, Tuple

import numpy as np

from runtime.types import Pose, Primitive

log = logging.getLogger(__name__)

Cell = Tuple[int, int]
_DIRS = ((1, 0), (0, 1), (-1, 0), (0, -1))  # lattice axis steps for headings 0..3


class _Frame:
    """Cell <-> world conversion and traversability from a SemanticGrid or a resolution."""

    def __init__(self, grid, origin: Optional[Tuple[float, float]]) -> None:
        if isinstance(grid, (int, float)):
            if not (grid > 0 and math.isfinite(grid)):
                raise ValueError("resolution must be a positive number of metres, got %r"
                                 % (grid,))
            self.res = float(grid)
            self.origin = (0.0, 0.0) if origin is None else (float(origin[0]),
                                                              float(origin[1]))
            self.cost = None
        else:
            self.res = float(grid.resolution)
            self.origin = grid.origin if origin is None else origin
            self.cost = grid.traversability()

    def world(self, cell: Cell) -> Tuple[float, float]:
        return (self.origin[0] + (cell[1] + 0.5) * self.res,
                self.origin[1] + (cell[0] + 0.5) * self.res)

    def leg_cost(self, a: Tuple[float, float], b: Tuple[float, float]) -> float:
        """Worst cell cost along the straight segment a -> b (1.0 without a cost grid)."""
        if self.cost is None:
            return 1.0
        n = max(2, int(math.ceil(math.hypot(b[0] - a[0], b[1] - a[1]) / (0.5 * self.res))) + 1)
        t = np.linspace(0.0, 1.0, n)
        cols = np.floor((a[0] + t * (b[0] - a[0]) - self.origin[0]) / self.res).astype(int)
        rows = np.floor((a[1] + t * (b[1] - a[1]) - self.origin[1]) / self.res).astype(int)
        h, w = self.cost.shape
        inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        if not inside.all():
            return math.inf
        return float(self.cost[rows, cols].max())


def _check_path(path_cells: Sequence[Cell]) -> List[Cell]:
    cells = []
    for i, c in enumerate(path_cells):
        try:
            r, k = int(c[0]), int(c[1])
        except (TypeError, ValueError, IndexError):
            raise ValueError("path cell %d must be a (row, col) pair, got %r" % (i, c))
        cells.append((r, k))
        if i and max(abs(r - cells[-2][0]), abs(k - cells[-2][1])) > 1:
            raise ValueError("path cells %d and %d are not 8-neighbours: %r -> %r"
                             % (i - 1, i, cells[-2], cells[-1]))
    return cells


def path_to_primitives(path_cells: Sequence[Cell], start_pose: Pose, grid,
                       forward_step: float = 0.10, rotate_step: float = math.pi / 2,
                       origin: Optional[Tuple[float, float]] = None) -> List[Primitive]:
    """Primitives that take the robot from start_pose along the path to its last cell.

    grid: a SemanticGrid (its origin and traversability are used), or the cell size in
    metres (then `origin` is the world corner of cell (0, 0), default (0, 0), and legs are
    not checked). The robot ends on the lattice node nearest the goal (within
    forward_step / sqrt(2)).
    """
    if not (forward_step > 0 and math.isfinite(forward_step)):
        raise ValueError("forward_step must be a positive distance, got %r" % (forward_step,))
    if not math.isclose(abs(rotate_step), math.pi / 2, rel_tol=1e-6):
        raise ValueError("rotate_step %.1f deg is not supported: the lattice follower needs "
                         "90 deg rotations" % math.degrees(rotate_step))
    if not all(math.isfinite(v) for v in (start_pose.x, start_pose.y, start_pose.theta)):
        raise ValueError("start pose must be finite, got %r" % (start_pose,))
    cells = _check_path(path_cells)
    if len(cells) < 2:
        return []
    frame = _Frame(grid, origin)
    ux, uy = math.cos(start_pose.theta), math.sin(start_pose.theta)
    step = float(forward_step)

    def node_world(n: Tuple[int, int]) -> Tuple[float, float]:
        return (start_pose.x + step * (n[0] * ux - n[1] * uy),
                start_pose.y + step * (n[0] * uy + n[1] * ux))

    nodes: List[Tuple[int, int]] = [(0, 0)]
    for c in cells[1:]:
        x, y = frame.world(c)
        dx, dy = x - start_pose.x, y - start_pose.y
        n = (int(round((dx * ux + dy * uy) / step)), int(round((-dx * uy + dy * ux) / step)))
        if n != nodes[-1]:
            nodes.append(n)

    heading = 0
    moves: List[int] = []  # lattice heading index of each unit move
    for a, b in zip(nodes, nodes[1:]):
        di, dj = b[0] - a[0], b[1] - a[1]
        if abs(di) > 1 or abs(dj) > 1:  # cannot happen for an 8-connected path; be safe
            raise ValueError("path jumps more than one lattice step between %r and %r" % (a, b))
        if di == 0 or dj == 0:
            moves.append(_DIRS.index((di, dj)))
            continue
        options = []
        for first in ((di, 0), (0, dj)):
            corner = (a[0] + first[0], a[1] + first[1])
            worst = max(frame.leg_cost(node_world(a), node_world(corner)),
                        frame.leg_cost(node_world(corner), node_world(b)))
            d1 = _DIRS.index(first)
            d2 = _DIRS.index((di - first[0], dj - first[1]))
            turns = (d1 != (moves[-1] if moves else heading)) + (d1 != d2)
            options.append((worst, turns, d1, d2))
        worst, _, d1, d2 = min(options)
        if not math.isfinite(worst):
            log.debug("no traversable corner between lattice nodes %r and %r", a, b)
        moves += [d1, d2]

    prims: List[Primitive] = []
    for d in moves:
        turn = (d - heading) % 4
        if turn == 1:
            prims.append(Primitive.rotate(math.pi / 2))
        elif turn == 3:
            prims.append(Primitive.rotate(-math.pi / 2))
        elif turn == 2:
            prims += [Primitive.rotate(math.pi / 2), Primitive.rotate(math.pi / 2)]
        heading = d
        prims.append(Primitive.forward(step))
    return prims


def execute(start_pose: Pose, primitives: Sequence[Primitive]) -> List[Pose]:
    """The ideal poses after each primitive (for checks and previews; no noise)."""
    poses = [start_pose]
    p = start_pose
    for prim in primitives:
        if prim.kind.value == "forward":
            p = p.compose(Pose(prim.amount, 0.0, 0.0))
        else:
            p = p.compose(Pose(0.0, 0.0, prim.amount))
        poses.append(p)
    return poses
