"""Turn a planned cell path into the robot's primitives (forward 10 cm, rotate 90 deg).

The robot can only drive straight and turn on the spot by a right angle, so from its
current pose it moves on a square lattice of forward_step spacing aligned with its current
heading (whatever that heading is in the world). Snapping the path to that lattice is not
safe: rounding moves a node up to 7 cm, enough to put it inside the inflated zone along a
wall. Instead the route is searched on the lattice itself, in a corridor of lattice nodes
around the planned path: a node is usable when its cell is traversable, a leg between two
neighbouring nodes when every cell it crosses is (sampled every half cell), and a state is
(node, heading) so turns cost something (turn_cost, in lattice steps) and the result has
few of them. The route ends at the usable corridor node nearest the path's goal; when the
corridor does not connect to it (a gap narrower than the lattice allows), it is widened
once, and failing that the route goes to the reachable node furthest along the path (none
when it cannot get further than it stands: the caller then creeps), so the robot makes
progress and replans from its new pose. Turns of 180 deg are two +90 deg rotations.
"""
from __future__ import annotations

import heapq
import logging
import math
from typing import Dict, List, Optional, Sequence, Set, Tuple

import numpy as np

from runtime.types import Pose, Primitive

log = logging.getLogger(__name__)

Cell = Tuple[int, int]
Node = Tuple[int, int]
_DIRS = ((1, 0), (0, 1), (-1, 0), (0, -1))  # lattice steps for headings 0..3 (CCW)
_SAMPLES = 5  # points per 10 cm leg: every 2.5 cm, half a 5 cm cell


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
            self.cost: Optional[np.ndarray] = None
        else:
            self.res = float(grid.resolution)
            self.origin = grid.origin if origin is None else origin
            self.cost = grid.traversability()

    def world(self, cell: Cell) -> Tuple[float, float]:
        return (self.origin[0] + (cell[1] + 0.5) * self.res,
                self.origin[1] + (cell[0] + 0.5) * self.res)

    def costs_at(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """Cell cost at world points (inf outside the grid; 1 without a cost grid)."""
        if self.cost is None:
            return np.ones(np.shape(xs))
        cols = np.floor((xs - self.origin[0]) / self.res).astype(np.int64)
        rows = np.floor((ys - self.origin[1]) / self.res).astype(np.int64)
        h, w = self.cost.shape
        inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        out = np.full(np.shape(xs), np.inf)
        out[inside] = self.cost[rows[inside], cols[inside]]
        return out


def _check_path(path_cells: Sequence[Cell]) -> List[Cell]:
    cells: List[Cell] = []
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


class _Lattice:
    """The robot's lattice: node (i, j) is start + step * (i * u + j * v)."""

    def __init__(self, start: Pose, step: float) -> None:
        self.x0, self.y0 = start.x, start.y
        self.ux, self.uy = math.cos(start.theta), math.sin(start.theta)
        self.step = step

    def world(self, i, j):
        s = self.step
        return (self.x0 + s * (i * self.ux - j * self.uy),
                self.y0 + s * (i * self.uy + j * self.ux))

    def coords(self, x: float, y: float) -> Tuple[float, float]:
        dx, dy = x - self.x0, y - self.y0
        return ((dx * self.ux + dy * self.uy) / self.step,
                (-dx * self.uy + dy * self.ux) / self.step)


def _corridor(points: List[Tuple[float, float]], radius: int) -> Set[Node]:
    nodes: Set[Node] = set()
    for fi, fj in points:
        ci, cj = int(round(fi)), int(round(fj))
        for di in range(-radius, radius + 1):
            for dj in range(-radius, radius + 1):
                nodes.add((ci + di, cj + dj))
    nodes.add((0, 0))
    return nodes


def _furthest_along(done: Set[Tuple[int, int]], best: Dict[Tuple[int, int], float],
                    ij: np.ndarray, points: List[Tuple[float, float]],
                    start: int) -> Optional[Tuple[int, int]]:
    """The reached (node, heading) furthest along the path: its nearest path point has the
    highest index (ties: nearer that point, then cheaper). None when no reached node is
    further along than the start. Progress is measured along the path, not as distance to
    its goal: a path that first leads away from the goal (out of a room, round a wall)
    would otherwise send the robot back the way the path goes, and the next replan, from
    there, forward again (a see-saw seen for 55 primitives in a bedroom corner)."""
    pts = np.asarray(points, dtype=np.float64)
    nodes = sorted({s[0] for s in done} | {start})
    d2 = ((ij[nodes][:, None, :] - pts[None, :, :]) ** 2).sum(axis=2)
    k = d2.argmin(axis=1)
    where = {n: (int(k[m]), float(d2[m, k[m]])) for m, n in enumerate(nodes)}
    s = max(sorted(done), key=lambda s: (where[s[0]][0], -where[s[0]][1], -best[s]))
    return s if where[s[0]][0] > where[start][0] else None


def _route(lat: _Lattice, frame: _Frame, nodes: Set[Node], goal_xy: Tuple[float, float],
           turn_cost: float, points: List[Tuple[float, float]]) -> Tuple[List[int], bool]:
    """Headings of the unit moves from (0, 0) heading 0 to the usable node nearest the
    goal (True) or, if that is cut off, to the reachable node furthest along the path
    `points` (lattice coordinates) (False; no moves when none is further than the start)."""
    order = sorted(nodes)
    index = {n: k for k, n in enumerate(order)}
    ij = np.array(order, dtype=np.float64)
    wx, wy = lat.world(ij[:, 0], ij[:, 1])
    usable = np.isfinite(frame.costs_at(wx, wy))
    usable[index[(0, 0)]] = True  # the robot may stand in an inflated cell; it may leave
    # legs to the +i and +j neighbours, every one sampled along its length
    t = np.linspace(0.0, 1.0, _SAMPLES)
    legs: Dict[Tuple[int, int], float] = {}
    for d, (di, dj) in enumerate(_DIRS[:2]):
        nb = np.array([index.get((int(a) + di, int(b) + dj), -1) for a, b in order])
        ok = (nb >= 0)
        src = np.flatnonzero(ok)
        dst = nb[ok]
        if src.size == 0:
            continue
        ax, ay = wx[src][:, None], wy[src][:, None]
        bx, by = wx[dst][:, None], wy[dst][:, None]
        c = frame.costs_at(ax + t * (bx - ax), ay + t * (by - ay))
        c[:, 0] = np.where(src == index[(0, 0)], 1.0, c[:, 0])  # leaving the start is fine
        worst = c.max(axis=1)
        mean = c.mean(axis=1)
        for a, b, wv, mv in zip(src.tolist(), dst.tolist(), worst.tolist(), mean.tolist()):
            if wv < math.inf and usable[a] and usable[b]:
                legs[(a, b)] = legs[(b, a)] = mv
    gi, gj = lat.coords(*goal_xy)
    dist = np.hypot(ij[:, 0] - gi, ij[:, 1] - gj)
    target = int(np.argmin(np.where(usable, dist, np.inf)))
    start = index[(0, 0)]
    # Dijkstra over (node, heading); a forward move costs its mean cell cost (one step
    # on free floor), a quarter turn turn_cost
    best: Dict[Tuple[int, int], float] = {(start, 0): 0.0}
    parent: Dict[Tuple[int, int], Optional[Tuple[int, int]]] = {(start, 0): None}
    heap = [(0.0, start, 0)]
    done: Set[Tuple[int, int]] = set()
    reached: Optional[Tuple[int, int]] = None
    while heap:
        cst, u, hd = heapq.heappop(heap)
        if (u, hd) in done:
            continue
        done.add((u, hd))
        if u == target:
            reached = (u, hd)
            break
        moves = [((u, (hd + 1) % 4), turn_cost), ((u, (hd + 3) % 4), turn_cost)]
        di, dj = _DIRS[hd]
        v = index.get((order[u][0] + di, order[u][1] + dj))
        if v is not None and (u, v) in legs:
            moves.append(((v, hd), legs[(u, v)]))
        for state, c in moves:
            nc = cst + c
            if nc < best.get(state, math.inf):
                best[state] = nc
                parent[state] = (u, hd)
                heapq.heappush(heap, (nc, state[0], state[1]))
    complete = reached is not None
    if reached is None:
        reached = _furthest_along(done, best, ij, points, start)
        if reached is None:
            return [], False
    states = []
    s: Optional[Tuple[int, int]] = reached
    while s is not None:
        states.append(s)
        s = parent[s]
    states.reverse()
    moves_out = [b[1] for a, b in zip(states, states[1:]) if a[0] != b[0]]
    return moves_out, complete


def path_to_primitives(path_cells: Sequence[Cell], start_pose: Pose, grid,
                       forward_step: float = 0.10, rotate_step: float = math.pi / 2,
                       origin: Optional[Tuple[float, float]] = None,
                       turn_cost: float = 1.0) -> List[Primitive]:
    """Primitives that take the robot from start_pose along the path to its last cell.

    grid: a SemanticGrid (its origin and traversability are used, and no leg enters an
    impassable cell), or the cell size in metres (then `origin` is the world corner of
    cell (0, 0), default (0, 0), and every leg is allowed). The robot ends on the usable
    lattice node nearest the goal (within forward_step / sqrt(2) in open space).
    """
    if not (forward_step > 0 and math.isfinite(forward_step)):
        raise ValueError("forward_step must be a positive distance, got %r" % (forward_step,))
    if not math.isclose(abs(rotate_step), math.pi / 2, rel_tol=1e-6):
        raise ValueError("rotate_step %.1f deg is not supported: the lattice follower needs "
                         "90 deg rotations" % math.degrees(rotate_step))
    if not all(math.isfinite(v) for v in (start_pose.x, start_pose.y, start_pose.theta)):
        raise ValueError("start pose must be finite, got %r" % (start_pose,))
    if not (turn_cost >= 0 and math.isfinite(turn_cost)):
        raise ValueError("turn_cost must be a finite number >= 0, got %r" % (turn_cost,))
    cells = _check_path(path_cells)
    if len(cells) < 2:
        return []
    frame = _Frame(grid, origin)
    lat = _Lattice(start_pose, float(forward_step))
    points = [lat.coords(*frame.world(c)) for c in cells]
    goal_xy = frame.world(cells[-1])
    moves: List[int] = []
    for radius in (2, 4):
        moves, complete = _route(lat, frame, _corridor(points, radius), goal_xy, turn_cost,
                                 points)
        if complete:
            break
    else:
        log.warning("no lattice route to the goal of a %d-cell path; going as far along it "
                    "as the corridor allows (%d moves)", len(cells), len(moves))
    prims: List[Primitive] = []
    heading = 0
    for d in moves:
        turn = (d - heading) % 4
        if turn == 1:
            prims.append(Primitive.rotate(math.pi / 2))
        elif turn == 3:
            prims.append(Primitive.rotate(-math.pi / 2))
        elif turn == 2:
            prims += [Primitive.rotate(math.pi / 2), Primitive.rotate(math.pi / 2)]
        heading = d
        prims.append(Primitive.forward(forward_step))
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
