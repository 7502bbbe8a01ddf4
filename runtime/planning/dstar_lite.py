"""D* Lite (Koenig and Likhachev 2002, optimised version) on the 8-connected grid graph.

The search runs backwards from the goal, so g[u] is the cost from u to the goal and the
plan repairs incrementally: when cells change cost (update_cells / update_costs) only the
vertices whose shortest paths changed are re-expanded, and when the robot moves
(move_start) the key modifier km keeps the queue valid without reordering it. Cost model,
corner rule and heuristic: see graph_rules. All loops are numba kernels over arrays
allocated once per grid shape.
"""
from __future__ import annotations

import logging
import math
from typing import Optional, Tuple

import numpy as np
from numba import njit

from runtime.planning import heap as hq
from runtime.planning.graph_rules import (diag_ok, octile, offsets, orth_mask, padded,
                                          row_of, validate_cell, validate_cost_grid)
from runtime.planning.result import Cell, PlanResult

log = logging.getLogger(__name__)

# Kernel state: gr[2u] = g(u) and gr[2u + 1] = rhs(u) (interleaved: every visit reads
# both), u a flat index into the padded grid cp (graph_rules.padded / offsets).


@njit(cache=True, _nrt=False, inline="always")
def _is_border(p, wp, n):
    """True for the padding ring around the grid (never a vertex)."""
    c = p % wp
    return p < wp or p >= n - wp or c == 0 or c == wp - 1


@njit(cache=True, _nrt=False, inline="always")
def _best_successor(cp, gr, u, offs):
    """rhs(u) = min over successors v of c(u, v) + g(v)."""
    best = np.inf
    mask = orth_mask(cp, u, offs)
    for k in range(8):
        v = u + offs[k]
        cv = cp[v]
        if cv == np.inf:
            continue
        if k >= 4:
            if not diag_ok(mask, k):
                continue
            cv *= 1.4142135623730951
        val = cv + gr[2 * v]
        if val < best:
            best = val
    return best


@njit(cache=True, _nrt=False, inline="always")
def _update_vertex(gr, heap, pos, k1, k2, size, u, wp, inv, sr, sc, km):
    if gr[2 * u] != gr[2 * u + 1]:
        m = min(gr[2 * u], gr[2 * u + 1])
        ur = row_of(u, wp, inv)
        hq.push(heap, pos, k1, k2, size, u, m + octile(sr, sc, ur, u - ur * wp) + km, m)
    else:
        hq.remove(heap, pos, k1, k2, size, u)


@njit(cache=True, _nrt=False)
def _compute(cp, wp, offs, gr, heap, pos, k1, k2, size, s, goal, km, ties):
    """ComputeShortestPath() on the flat padded grid; returns the number of expansions."""
    inv = 1.0 / wp
    sr = s // wp
    sc = s - sr * wp
    expansions = 0
    while size[0] > 0:
        ms = min(gr[2 * s], gr[2 * s + 1])
        ks1 = ms + km
        ko1 = k1[0]
        ko2 = k2[0]
        u = heap[0]
        # Keys are sums of floats, so an exact tie on k1 (which k2 must break) can come
        # out an ulp either way and leave a vertex that k2 should have put first below
        # the top. k1 is therefore compared with a tolerance; a tie can still be
        # misordered in the heap itself, so plan() checks the extracted path and, if a
        # tie left it incomplete, resumes with ties=True, which expands every vertex
        # tied with the start (never wrong, only more work).
        if ks1 < np.inf:
            tol = 1e-9 * (1.0 + ks1)
            if ties:
                go = ko1 <= ks1 + tol
            else:
                go = ko1 < ks1 - tol or (ko1 <= ks1 + tol and ko2 < ms)
            gs, rs = gr[2 * s], gr[2 * s + 1]
            if not (go or rs > gs or (u == s and gs != rs)):
                # a stale key (computed before the start moved) that merely ties with the
                # start's is no reason to stop: refresh it and look again
                if km > 0.0 and u != s:
                    ur = row_of(u, wp, inv)
                    mu = min(gr[2 * u], gr[2 * u + 1])
                    kn1 = mu + octile(sr, sc, ur, u - ur * wp) + km
                    if kn1 > ko1 + tol:
                        hq.push(heap, pos, k1, k2, size, u, kn1, mu)
                        continue
                break
        if km > 0.0:  # the start moved since some keys were computed: they may be stale
            ur = row_of(u, wp, inv)
            mu = min(gr[2 * u], gr[2 * u + 1])
            kn1 = mu + octile(sr, sc, ur, u - ur * wp) + km
            if ko1 < kn1 or (ko1 == kn1 and ko2 < mu):
                hq.push(heap, pos, k1, k2, size, u, kn1, mu)
                continue
        expansions += 1
        cu = cp[u]
        mask = orth_mask(cp, u, offs) if cu < np.inf else 0
        if gr[2 * u] > gr[2 * u + 1]:
            gr[2 * u] = gr[2 * u + 1]
            hq.remove(heap, pos, k1, k2, size, u)
            gu = gr[2 * u]
            for k in range(8):
                if cu == np.inf:
                    break  # nothing enters an impassable cell
                c = cu
                if k >= 4:
                    if not diag_ok(mask, k):
                        continue
                    c = 1.4142135623730951 * cu
                p = u + offs[k]
                if cp[p] == np.inf and _is_border(p, wp, cp.size):
                    continue
                val = c + gu
                # only a lowered rhs changes p's queue state (its key is min(g, rhs))
                if p != goal and val < gr[2 * p + 1]:
                    gr[2 * p + 1] = val
                    _update_vertex(gr, heap, pos, k1, k2, size, p, wp, inv, sr, sc, km)
        else:
            gold = gr[2 * u]
            gr[2 * u] = np.inf
            for k in range(8):
                if cu == np.inf:
                    break
                c = cu
                if k >= 4:
                    if not diag_ok(mask, k):
                        continue
                    c = 1.4142135623730951 * cu
                p = u + offs[k]
                if cp[p] == np.inf and _is_border(p, wp, cp.size):
                    continue
                # p's rhs can only have rested on u if it equals c + g_old; otherwise
                # neither its rhs nor its g changed and its queue state stays valid
                if p != goal and gr[2 * p + 1] >= (c + gold) * (1.0 - 1e-12):
                    gr[2 * p + 1] = _best_successor(cp, gr, p, offs)
                    _update_vertex(gr, heap, pos, k1, k2, size, p, wp, inv, sr, sc, km)
            if u != goal:
                gr[2 * u + 1] = _best_successor(cp, gr, u, offs)
            _update_vertex(gr, heap, pos, k1, k2, size, u, wp, inv, sr, sc, km)
    return expansions


@njit(cache=True, _nrt=False)
def _check_changes(cells, values, h, w):
    """(0, -1) if every cell is inside and every value >= 1 (inf allowed), else (1, i)
    for cell i outside or (2, i) for a bad value (NaN fails the test too)."""
    for i in range(cells.shape[0]):
        if not (0 <= cells[i, 0] < h and 0 <= cells[i, 1] < w):
            return 1, i
        if not values[i] >= 1.0:
            return 2, i
    return 0, -1


@njit(cache=True, _nrt=False)
def _apply_changes(cp, cells, values, wp, offs, gr, heap, pos, k1, k2, size, s, goal,
                   km, active, stamp, tag, todo):
    """Write new costs of unpadded `cells` into the flat padded grid cp; if a search is
    active, repair rhs of every vertex whose outgoing edges changed: the 8 neighbours of a
    changed cell (edges into it, and diagonals passing its corner), each once (stamp[v]
    == tag marks it queued in todo). Returns the number of cells whose cost changed."""
    inv = 1.0 / wp
    sr = s // wp
    sc = s - sr * wp
    changed = 0
    n = 0
    for i in range(cells.shape[0]):
        x = (cells[i, 0] + 1) * wp + cells[i, 1] + 1
        new = values[i]
        if cp[x] == new:
            continue
        cp[x] = new
        changed += 1
        if not active:
            continue
        for k in range(8):
            p = x + offs[k]
            if stamp[p] == tag:
                continue
            if cp[p] == np.inf and _is_border(p, wp, cp.size):
                continue
            stamp[p] = tag
            todo[n] = p
            n += 1
    for i in range(n):
        p = todo[i]
        if p != goal:
            gr[2 * p + 1] = _best_successor(cp, gr, p, offs)
        _update_vertex(gr, heap, pos, k1, k2, size, p, wp, inv, sr, sc, km)
    return changed


@njit(cache=True, _nrt=False)
def _extract(cp, wp, offs, gr, s, goal, out):
    """Greedy descent on c + g from start, as unpadded (row, col) rows; returns
    (n cells, total cost) or (0, inf)."""
    u = s
    r = s // wp
    out[0, 0] = r - 1
    out[0, 1] = s - r * wp - 1
    n = 1
    total = 0.0
    limit = out.shape[0]
    while u != goal:
        if n >= limit:
            return 0, np.inf
        best = np.inf
        bk = -1
        bec = 0.0
        mask = orth_mask(cp, u, offs)
        for k in range(8):
            ec = cp[u + offs[k]]
            if ec == np.inf:
                continue
            if k >= 4:
                if not diag_ok(mask, k):
                    continue
                ec *= 1.4142135623730951
            val = ec + gr[2 * (u + offs[k])]
            if val < best:
                best = val
                bk = k
                bec = ec
        if bk < 0:
            return 0, np.inf
        total += bec
        u = u + offs[bk]
        r = u // wp
        out[n, 0] = r - 1
        out[n, 1] = u - r * wp - 1
        n += 1
    return n, total


class DStarLite:
    """Incremental planner on one cost grid (copied; change it through this object).

    Typical use on the robot: ``plan(robot_cell, goal_cell)`` each cycle; between cycles
    ``update_costs(new_cost_grid)`` (or ``update_cells``) with what the map learned. A new
    goal or a new grid shape starts a fresh search; a new start only moves the start.
    """

    def __init__(self, cost_grid: np.ndarray) -> None:
        self._alloc(validate_cost_grid(cost_grid))

    def _alloc(self, cost: np.ndarray) -> None:
        self._cp2 = padded(cost)
        self._wp = self._cp2.shape[1]
        self._cp = self._cp2.ravel()
        self._offs = offsets(self._wp)
        n = self._cp.size
        # g and rhs interleaved: the kernels read both for every neighbour they touch, so
        # one cache line serves both (g = _gr[0::2], rhs = _gr[1::2])
        self._gr = np.full(2 * n, np.inf)
        self._g = self._gr[0::2]
        self._rhs = self._gr[1::2]
        self._heap, self._pos, self._k1, self._k2, self._size = hq.allocate(n)
        self._out = np.empty((cost.size, 2), np.int32)
        self._stamp = np.zeros(n, np.int32)
        self._todo = np.empty(n, np.int32)  # each vertex queued at most once per update
        self._tag = 0
        self._goal: Optional[Cell] = None
        self._start: Optional[Cell] = None
        self._last: Optional[Cell] = None
        self._km = 0.0
        self.last_expansions = 0
        # Box (r0, r1, c0, c1) of every cell that had a finite cost since allocation: only
        # vertices next to one (or the goal) ever get a finite g or rhs, so a new goal
        # resets that box, not the whole grid (a 60 m map is 1.44M vertices).
        fin = np.isfinite(cost)
        rows, cols = np.flatnonzero(fin.any(axis=1)), np.flatnonzero(fin.any(axis=0))
        self._finite_box: Optional[Tuple[int, int, int, int]] = None if rows.size == 0 else (
            int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1)

    def _grow_finite_box(self, r0: int, r1: int, c0: int, c1: int) -> None:
        b = self._finite_box
        self._finite_box = (r0, r1, c0, c1) if b is None else (
            min(b[0], r0), max(b[1], r1), min(b[2], c0), max(b[3], c1))

    @property
    def cost(self) -> np.ndarray:
        """The planner's cost grid (a read-only view; change it with update_cells)."""
        v = self._cp2[1:-1, 1:-1]
        v.flags.writeable = False
        return v

    @property
    def shape(self) -> Tuple[int, int]:
        return (self._cp2.shape[0] - 2, self._cp2.shape[1] - 2)

    def _index(self, cell: Cell) -> int:
        return (cell[0] + 1) * self._wp + cell[1] + 1

    @property
    def goal(self) -> Optional[Cell]:
        return self._goal

    @property
    def start(self) -> Optional[Cell]:
        return self._start

    def _reset(self, goal: Cell, start: Cell) -> None:
        if self._goal is not None:
            self._grow_finite_box(self._goal[0], self._goal[0] + 1, self._goal[1],
                                  self._goal[1] + 1)
        b = self._finite_box
        if b is not None:  # padded rows/cols b[0] .. b[1] + 1 cover the box and its ring
            g3 = self._gr.reshape(self._cp2.shape[0], self._wp, 2)
            g3[b[0]:b[1] + 2, b[2]:b[3] + 2].fill(np.inf)
        hq.clear(self._heap, self._pos, self._size)
        self._km = 0.0
        self._goal = goal
        self._start = self._last = start
        gi = self._index(goal)
        self._rhs[gi] = 0.0
        hq.push(self._heap, self._pos, self._k1, self._k2, self._size, gi,
                octile(start[0], start[1], goal[0], goal[1]), 0.0)

    def move_start(self, cell: Cell) -> None:
        """The robot is now at `cell`; the next plan() repairs from there."""
        c = validate_cell(cell, self.shape, "start cell")
        if self._goal is None:
            self._start = self._last = c
            return
        if c != self._start:
            self._km += octile(self._last[0], self._last[1], c[0], c[1])
            self._last = c
            self._start = c

    def update_cells(self, cells, new_costs) -> int:
        """Set the cost of `cells` ((K, 2) rows/cols) to `new_costs` (K values or one).

        Returns how many cells actually changed. Costs follow graph_rules (>= 1 or inf).
        """
        for name, v in (("cells", cells), ("new_costs", new_costs)):
            if np.ma.isMaskedArray(v):
                raise ValueError("%s is a masked array; its mask would be ignored: pass only "
                                 "the cells to change" % name)
        idx = np.asarray(cells)
        if idx.size == 0:
            return 0
        if idx.ndim != 2 or idx.shape[1] != 2:
            raise ValueError("cells must be a (K, 2) array of (row, col), got shape %s"
                             % (idx.shape,))
        if not np.issubdtype(idx.dtype, np.integer):
            f = idx.astype(np.float64)
            if not np.all(f == np.floor(f)):
                raise ValueError("cells must be integer (row, col) indices")
        idx = np.ascontiguousarray(idx, dtype=np.int64)
        h, w = self.shape
        vals = np.asarray(new_costs, dtype=np.float64)
        if vals.ndim == 0 or vals.shape != (idx.shape[0],):
            vals = np.broadcast_to(vals, (idx.shape[0],))
        vals = np.ascontiguousarray(vals)
        code, i = _check_changes(idx, vals, h, w)
        if code == 1:
            raise ValueError("cell %r is outside the %d x %d grid" % (tuple(idx[i]), h, w))
        if code == 2:
            raise ValueError("new cost %r for cell %r: expected a multiplier >= 1.0 or inf"
                             % (float(vals[i]), tuple(idx[i])))
        fin = np.isfinite(vals)
        if fin.any():
            r, c = idx[fin, 0], idx[fin, 1]
            self._grow_finite_box(int(r.min()), int(r.max()) + 1, int(c.min()),
                                  int(c.max()) + 1)
        active = self._goal is not None
        si = self._index(self._start) if active else 0
        gi = self._index(self._goal) if active else -1
        self._tag += 1
        if self._tag >= 2 ** 31 - 1:
            self._stamp.fill(0)
            self._tag = 1
        return int(_apply_changes(self._cp, idx, vals, self._wp, self._offs, self._gr,
                                  self._heap, self._pos, self._k1, self._k2,
                                  self._size, si, gi, self._km, active, self._stamp,
                                  self._tag, self._todo))

    def update_costs(self, cost_grid: np.ndarray, rebuild_fraction: float = 0.05) -> int:
        """Adopt a whole new cost grid: only the cells that differ are repaired.

        A different shape (the map grew), or more than rebuild_fraction of the cells
        changed (a relocalised map: repairing would cost more than a new search), restarts
        the search on the next plan(). Returns the number of changed cells, -1 after a
        restart.
        """
        new = validate_cost_grid(cost_grid)
        if new.shape != self.shape:
            log.debug("cost grid changed shape %s -> %s: planning afresh", self.shape,
                      new.shape)
            self._alloc(new)
            return -1
        diff = np.argwhere(new != self._cp2[1:-1, 1:-1])
        if diff.shape[0] == 0:
            return 0
        if diff.shape[0] > rebuild_fraction * new.size:
            log.debug("%d of %d cells changed cost: planning afresh", diff.shape[0], new.size)
            self._alloc(new)
            return -1
        return self.update_cells(diff, new[diff[:, 0], diff[:, 1]])

    def plan(self, start_cell: Cell, goal_cell: Cell) -> PlanResult:
        """Shortest path start -> goal, repaired incrementally since the last call."""
        s = validate_cell(start_cell, self.shape, "start cell")
        t = validate_cell(goal_cell, self.shape, "goal cell")
        if t != self._goal:
            self._reset(t, s)
        else:
            self.move_start(s)
        gi = self._index(t)
        si = self._index(s)
        exp = _compute(self._cp, self._wp, self._offs, self._gr, self._heap,
                       self._pos, self._k1, self._k2, self._size, si, gi, self._km, False)
        self.last_expansions = int(exp)
        if s == t:
            return PlanResult([s], 0.0, True, "start is the goal", int(exp))
        if not math.isfinite(self._cp2[t[0] + 1, t[1] + 1]):
            return PlanResult([], math.inf, False, "goal cell %r is impassable" % (t,),
                              int(exp))
        # the optimised D* Lite stops once rhs(start) is exact; g(start) may lag behind
        if not math.isfinite(self._rhs[si]):
            return PlanResult([], math.inf, False,
                              "goal %r is not connected to start %r through passable cells"
                              % (t, s), int(exp))
        best = float(self._rhs[si])
        n, total = _extract(self._cp, self._wp, self._offs, self._gr, si, gi, self._out)
        if n == 0 or not math.isclose(total, best, rel_tol=1e-9, abs_tol=1e-9):
            exp += _compute(self._cp, self._wp, self._offs, self._gr, self._heap,
                            self._pos, self._k1, self._k2, self._size, si, gi, self._km,
                            True)
            n, total = _extract(self._cp, self._wp, self._offs, self._gr, si, gi, self._out)
        self.last_expansions = int(exp)
        if n == 0:  # cannot happen after the tie pass; report rather than loop
            log.warning("D* Lite path extraction failed from %r to %r", s, t)
            return PlanResult([], math.inf, False, "path extraction failed", int(exp))
        out = self._out[:n]
        path = list(zip(out[:, 0].tolist(), out[:, 1].tolist()))
        return PlanResult(path, float(total), True, "ok", int(exp))

    def cost_to_goal(self, cell: Cell) -> float:
        """Cost from `cell` to the goal as far as the last plan() established it: exact for
        the start and the cells on its path; other cells may be stale (inf if unknown)."""
        c = validate_cell(cell, self.shape, "cell")
        i = self._index(c)
        return float(min(self._g[i], self._rhs[i]))
