"""Ground truth for evaluation: occupancy, geodesic distances, reachable starts.

The grid has the mapping resolution; row = y, col = x, cell (r, c) centred at
(origin_x + (c + 0.5) res, origin_y + (r + 0.5) res). A cell is free when its centre is
inside the apartment outline and its clearance (exact signed distance to the nearest
primitive a robot of ``robot_height`` can hit) is at least the robot radius: this is the
occupancy grid inflated by the robot radius, and it matches SimWorld's collision model.

Success region of a label: free cells of the main component within ``success_radius``
(metres, planar) of the centre of any instance of that label. Geodesic distance is a
Dijkstra over 16-connected moves (axial, diagonal and knight moves; at most ~3 % above
the Euclidean length in open space). The minimal number of primitives is a BFS over the
robot's own action lattice (forward `step`, rotate +-90 deg) anchored at the start pose
(``min_primitives``), or for every cell and the four axis headings at once
(``primitive_field``).

Evaluation (SPL): l_i = ``gt.distance(start, label, success_radius)``.
"""
from __future__ import annotations

import heapq
import math
from typing import Dict, List, Optional, Tuple

import numpy as np
from numba import njit

from drivers.sim.geometry import compile_scene
from drivers.sim.raycast import clearance_grid
from drivers.sim.scene import Scene, SceneObject
from runtime.types import Pose

_MOVES = np.array([[0, 1], [1, 0], [0, -1], [-1, 0], [1, 1], [1, -1], [-1, 1], [-1, -1],
                   [1, 2], [2, 1], [-1, 2], [-2, 1], [1, -2], [2, -1], [-1, -2], [-2, -1]],
                  dtype=np.int64)


@njit(cache=True)
def _dijkstra(free, seeds, res, moves, out):
    rows, cols = free.shape
    heap = [(0.0, 0, 0)]
    heap.pop()
    for r in range(rows):
        for c in range(cols):
            out[r, c] = np.inf
            if seeds[r, c] and free[r, c]:
                out[r, c] = 0.0
                heap.append((0.0, r, c))
    heapq.heapify(heap)
    while len(heap) > 0:
        d, r, c = heapq.heappop(heap)
        if d > out[r, c]:
            continue
        for k in range(moves.shape[0]):
            dr = moves[k, 0]
            dc = moves[k, 1]
            nr = r + dr
            nc = c + dc
            if nr < 0 or nc < 0 or nr >= rows or nc >= cols or not free[nr, nc]:
                continue
            if abs(dr) + abs(dc) == 3:
                # Knight move: both cells it passes between must be free.
                ar = r + (dr // 2 if abs(dr) == 2 else 0)
                ac = c + (dc // 2 if abs(dc) == 2 else 0)
                br = r + (dr if abs(dr) == 1 else dr // 2)
                bc = c + (dc if abs(dc) == 1 else dc // 2)
                if not free[ar, ac] or not free[br, bc]:
                    continue
            elif dr != 0 and dc != 0:
                if not free[r + dr, c] or not free[r, c + dc]:
                    continue
            nd = d + res * math.sqrt(dr * dr + dc * dc)
            if nd < out[nr, nc]:
                out[nr, nc] = nd
                heapq.heappush(heap, (nd, nr, nc))


@njit(cache=True)
def _components(free, labels):
    """8-connected components of free cells; returns the number of components."""
    rows, cols = free.shape
    labels[:, :] = -1
    stack = np.empty(rows * cols, dtype=np.int64)
    n = 0
    for r0 in range(rows):
        for c0 in range(cols):
            if not free[r0, c0] or labels[r0, c0] >= 0:
                continue
            top = 0
            stack[0] = r0 * cols + c0
            labels[r0, c0] = n
            while top >= 0:
                idx = stack[top]
                top -= 1
                r = idx // cols
                c = idx % cols
                for dr in range(-1, 2):
                    for dc in range(-1, 2):
                        nr = r + dr
                        nc = c + dc
                        if nr < 0 or nc < 0 or nr >= rows or nc >= cols:
                            continue
                        if free[nr, nc] and labels[nr, nc] < 0:
                            labels[nr, nc] = n
                            top += 1
                            stack[top] = nr * cols + nc
            n += 1
    return n


@njit(cache=True)
def _lattice_bfs(free, x0, y0, res, sx, sy, sth, step, goals, radius, max_half):
    """Fewest primitives from (sx, sy, sth) to within `radius` of any goal point.

    Lattice states (i, j, h): position start + step (i u + j v) in the start frame,
    heading sth + h pi/2. Returns -1 when unreachable.
    """
    rows, cols = free.shape
    side = 2 * max_half + 1
    dist = np.full(side * side * 4, -1, dtype=np.int64)
    queue = np.empty(side * side * 4, dtype=np.int64)
    ux = math.cos(sth)
    uy = math.sin(sth)
    head_i = np.array([1, 0, -1, 0])
    head_j = np.array([0, 1, 0, -1])

    def cell_free(px, py):
        c = int(math.floor((px - x0) / res))
        r = int(math.floor((py - y0) / res))
        if r < 0 or c < 0 or r >= rows or c >= cols:
            return False
        return free[r, c]

    def is_goal(px, py):
        for g in range(goals.shape[0]):
            if (px - goals[g, 0]) ** 2 + (py - goals[g, 1]) ** 2 <= radius * radius:
                return True
        return False

    if not cell_free(sx, sy):
        return -1
    s0 = ((max_half * side) + max_half) * 4
    dist[s0] = 0
    queue[0] = s0
    qh = 0
    qt = 1
    while qh < qt:
        s = queue[qh]
        qh += 1
        h = s % 4
        ij = s // 4
        i = ij // side - max_half
        j = ij % side - max_half
        px = sx + step * (i * ux - j * uy)
        py = sy + step * (i * uy + j * ux)
        if is_goal(px, py):
            return dist[s]
        # rotations
        for dh in (1, 3):
            ns = ij * 4 + (h + dh) % 4
            if dist[ns] < 0:
                dist[ns] = dist[s] + 1
                queue[qt] = ns
                qt += 1
        ni = i + head_i[h]
        nj = j + head_j[h]
        if abs(ni) > max_half or abs(nj) > max_half:
            continue
        qx = sx + step * (ni * ux - nj * uy)
        qy = sy + step * (ni * uy + nj * ux)
        if not cell_free(qx, qy) or not cell_free(0.5 * (px + qx), 0.5 * (py + qy)):
            continue
        ns = ((ni + max_half) * side + (nj + max_half)) * 4 + h
        if dist[ns] < 0:
            dist[ns] = dist[s] + 1
            queue[qt] = ns
            qt += 1
    return -1


@njit(cache=True)
def _primitive_field(free, goal, k, out):
    """Reverse BFS on the axis-aligned action lattice: out[h, r, c] = fewest primitives
    from cell (r, c) facing h (0 +x, 1 +y, 2 -x, 3 -y) to a goal cell; -1 unreachable.
    A forward moves k cells; every cell it passes must be free."""
    rows, cols = free.shape
    dr = np.array([0, 1, 0, -1])
    dc = np.array([1, 0, -1, 0])
    out[:, :, :] = -1
    q = np.empty(4 * rows * cols, dtype=np.int64)
    qt = 0
    for r in range(rows):
        for c in range(cols):
            if goal[r, c] and free[r, c]:
                for h in range(4):
                    out[h, r, c] = 0
                    q[qt] = (h * rows + r) * cols + c
                    qt += 1
    qh = 0
    while qh < qt:
        s = q[qh]
        qh += 1
        c = s % cols
        r = (s // cols) % rows
        h = s // (rows * cols)
        d = out[h, r, c]
        # Predecessors: the same cell facing h -+ 1 (a rotation), or k cells behind.
        for hh in ((h + 1) % 4, (h + 3) % 4):
            if out[hh, r, c] < 0:
                out[hh, r, c] = d + 1
                q[qt] = (hh * rows + r) * cols + c
                qt += 1
        ok = True
        for m in range(1, k + 1):
            pr = r - dr[h] * m
            pc = c - dc[h] * m
            if pr < 0 or pc < 0 or pr >= rows or pc >= cols or not free[pr, pc]:
                ok = False
                break
        if ok:
            pr = r - dr[h] * k
            pc = c - dc[h] * k
            if out[h, pr, pc] < 0:
                out[h, pr, pc] = d + 1
                q[qt] = (h * rows + pr) * cols + pc
                qt += 1


def _points_in_polygon(xs: np.ndarray, ys: np.ndarray, poly) -> np.ndarray:
    inside = np.zeros(xs.shape, dtype=bool)
    n = len(poly)
    for i in range(n):
        x1, y1 = poly[i]
        x2, y2 = poly[(i + 1) % n]
        if y1 == y2:
            continue
        cross = (y1 > ys) != (y2 > ys)
        xi = x1 + (ys - y1) * (x2 - x1) / (y2 - y1)
        inside ^= cross & (xs < xi)
    return inside


class GroundTruth:
    """Occupancy, reachability and geodesic distances of one scene for one robot."""

    def __init__(self, scene: Scene, resolution: float = 0.05, robot_radius: float = 0.10,
                 robot_height: float = 0.22, pad: float = 0.5) -> None:
        if not (resolution > 0 and robot_radius >= 0 and robot_height > 0):
            raise ValueError("resolution, robot_height must be > 0 and robot_radius >= 0, got "
                             "%r, %r, %r" % (resolution, robot_height, robot_radius))
        self.scene = scene
        self.resolution = float(resolution)
        self.robot_radius = float(robot_radius)
        xmin, ymin, xmax, ymax = scene.bounds()
        self.origin = (xmin - pad, ymin - pad)
        cols = int(math.ceil((xmax - xmin + 2 * pad) / resolution))
        rows = int(math.ceil((ymax - ymin + 2 * pad) / resolution))
        geom = compile_scene(scene)
        boxes, circles = geom.below(robot_height)
        self.clearance = np.empty((rows, cols), dtype=np.float64)
        clearance_grid(self.origin[0], self.origin[1], self.resolution, boxes, circles,
                       self.clearance)
        cx = self.origin[0] + (np.arange(cols) + 0.5) * resolution
        cy = self.origin[1] + (np.arange(rows) + 0.5) * resolution
        self.xs, self.ys = np.meshgrid(cx, cy)
        self.inside = _points_in_polygon(self.xs, self.ys, scene.outline)
        self.obstacle = self.inside & (self.clearance <= 0.0)   # raw, uninflated
        free = self.inside & (self.clearance >= self.robot_radius)
        labels = np.empty((rows, cols), dtype=np.int64)
        n = _components(free, labels)
        if n == 0:
            self.free = free
            self.main_label = -1
        else:
            counts = np.bincount(labels[labels >= 0], minlength=n)
            self.main_label = int(np.argmax(counts))
            self.free = labels == self.main_label   # reachable free space
        self.components = labels
        self.n_components = n
        self._geo: Dict[Tuple[str, float], np.ndarray] = {}

    # --- grid ------------------------------------------------------------------------

    @property
    def shape(self) -> Tuple[int, int]:
        return self.clearance.shape  # type: ignore[return-value]

    @property
    def occupied(self) -> np.ndarray:
        """The inflated occupancy grid: True where the robot's centre cannot be."""
        return ~(self.inside & (self.clearance >= self.robot_radius))

    def cell(self, x: float, y: float) -> Tuple[int, int]:
        return (int(math.floor((y - self.origin[1]) / self.resolution)),
                int(math.floor((x - self.origin[0]) / self.resolution)))

    def is_free(self, x: float, y: float) -> bool:
        """True when (x, y) is a reachable free cell (main component)."""
        r, c = self.cell(x, y)
        rows, cols = self.shape
        return 0 <= r < rows and 0 <= c < cols and bool(self.free[r, c])

    # --- success regions and distances -----------------------------------------------

    def goal_points(self, label: str) -> np.ndarray:
        pts = [(o.position[0], o.position[1]) for o in self.scene.objects if o.label == label]
        return np.array(pts, dtype=np.float64).reshape(-1, 2)

    def goal_distance(self, x: float, y: float, label: str) -> float:
        """Planar distance from (x, y) to the nearest instance centre of label: an
        episode succeeds when this is <= the success radius (the same test that defines
        the success region)."""
        pts = self.goal_points(label)
        if len(pts) == 0:
            raise KeyError("label %r is not in scene %s" % (label, self.scene.name))
        return float(np.min(np.hypot(pts[:, 0] - x, pts[:, 1] - y)))

    def success_region(self, label: str, success_radius: float) -> np.ndarray:
        """Reachable free cells within success_radius of any instance of label."""
        mask = np.zeros(self.shape, dtype=bool)
        for gx, gy in self.goal_points(label):
            mask |= (self.xs - gx) ** 2 + (self.ys - gy) ** 2 <= success_radius ** 2
        return mask & self.free

    def geodesic(self, label: str, success_radius: float) -> np.ndarray:
        """Metres from every cell to the label's success region (inf: unreachable)."""
        key = (label, float(success_radius))
        if key not in self._geo:
            if label not in self.scene.labels:
                raise KeyError("label %r is not in scene %s (present: %s)"
                               % (label, self.scene.name, ", ".join(self.scene.labels)))
            out = np.empty(self.shape, dtype=np.float64)
            _dijkstra(self.free, self.success_region(label, success_radius),
                      self.resolution, _MOVES, out)
            self._geo[key] = out
        return self._geo[key]

    def distance(self, pose: Pose, label: str, success_radius: float) -> float:
        """Shortest path length (m) from pose to the success region; inf if unreachable."""
        r, c = self.cell(pose.x, pose.y)
        rows, cols = self.shape
        if not (0 <= r < rows and 0 <= c < cols):
            return math.inf
        return float(self.geodesic(label, success_radius)[r, c])

    def min_primitives(self, pose: Pose, label: str, success_radius: float,
                       step: float = 0.10) -> int:
        """Fewest primitives (forward `step`, rotate +-90 deg) to success; -1 if none."""
        goals = self.goal_points(label)
        if len(goals) == 0:
            raise KeyError("label %r is not in scene %s" % (label, self.scene.name))
        rows, cols = self.shape
        half = int(math.ceil(math.hypot(rows, cols) * self.resolution / step)) + 1
        return int(_lattice_bfs(self.free, self.origin[0], self.origin[1], self.resolution,
                                pose.x, pose.y, pose.theta, step, goals,
                                float(success_radius), half))

    def primitive_field(self, label: str, success_radius: float, step: float = 0.10
                        ) -> np.ndarray:
        """Fewest primitives from every cell for axis-aligned headings: array (4, rows,
        cols) indexed by heading 0 (+x), 1 (+y), 2 (-x), 3 (-y); -1 where unreachable.
        The forward step must be a whole number of cells."""
        k = step / self.resolution
        if abs(k - round(k)) > 1e-6 or round(k) < 1:
            raise ValueError("step %g m is not a whole number of %g m cells"
                             % (step, self.resolution))
        if label not in self.scene.labels:
            raise KeyError("label %r is not in scene %s" % (label, self.scene.name))
        out = np.empty((4,) + self.shape, dtype=np.int64)
        _primitive_field(self.free, self.success_region(label, success_radius),
                         int(round(k)), out)
        return out

    def object_reachable(self, obj: SceneObject, success_radius: float) -> bool:
        x, y = obj.position[0], obj.position[1]
        near = (self.xs - x) ** 2 + (self.ys - y) ** 2 <= success_radius ** 2
        return bool(np.any(near & self.free))

    def rooms_connected(self) -> bool:
        """Every room has reachable free cells (all in the one main component)."""
        for room in self.scene.rooms:
            inside = _points_in_polygon(self.xs, self.ys, room.polygon)
            if not np.any(inside & self.free):
                return False
        return True

    # --- starts ----------------------------------------------------------------------

    def sample_start_poses(self, n: int, seed: int, label: Optional[str] = None,
                           success_radius: float = 1.0, min_distance: float = 0.0,
                           axis_aligned: bool = False) -> List[Pose]:
        """n reachable start poses (deterministic for a seed).

        With a label: only starts whose geodesic distance to its success region is finite
        and greater than min_distance (so an episode is not won at the start).
        """
        if n < 0:
            raise ValueError("n must be >= 0, got %r" % (n,))
        ok = self.free.copy()
        if label is not None:
            d = self.geodesic(label, success_radius)
            ok &= np.isfinite(d) & (d > min_distance)
        idx = np.flatnonzero(ok)
        if len(idx) == 0:
            raise ValueError("no reachable start cell in scene %s%s" % (
                self.scene.name, " for label %r" % label if label else ""))
        rng = np.random.default_rng(seed)
        picks = rng.choice(idx, size=n, replace=len(idx) < n)
        out = []
        for k in picks:
            r, c = divmod(int(k), self.shape[1])
            th = (rng.integers(4) * 0.5 * math.pi - math.pi) if axis_aligned \
                else rng.uniform(-math.pi, math.pi)
            out.append(Pose(float(self.xs[r, c]), float(self.ys[r, c]), float(th)))
        return out
