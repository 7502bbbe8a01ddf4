"""The grid's derived geometry layers, kept up to date in the region a scan changed.

From the log-odds the grid derives, per cell: the state (unknown / free / occupied), the
distance to the nearest occupied cell, the planners' cost and the scan matcher's
likelihood field. Rebuilding them over the whole grid after every scan makes a step's
cost grow with the map's area; here a scan's bounding box is re-classified, and only
where a cell's occupancy flipped are distance, cost and field recomputed, in a window
that reaches as far as a flip can matter.

Why a window is exact: cost and field only depend on the distance up to a cut-off
``reach`` (beyond inflation_radius + cost_falloff the cost is 1; beyond 5 sigma the
likelihood is taken as 0), so the distance is kept truncated (inf beyond ``reach``).
A flip inside box B changes truncated distances only within B + reach, and those depend
only on occupied cells within B + 2 reach: an exact distance transform of that window
gives them bit for bit. Cost is then the same float expression as the full computation
(grid.SemanticGrid._traversability_full), so the two agree exactly; the likelihood field
differs from the untruncated one by less than exp(-12.5) per beam.

Every cell whose cost changed goes to a journal, so an incremental planner (D* Lite) is
fed just those cells instead of diffing the whole cost grid.
"""
from __future__ import annotations

import math
from typing import List, Optional, Tuple

import numpy as np
from numba import njit

from runtime.mapping.distance import distance_to_occupied
from runtime.mapping.frontiers import FREE, OCCUPIED, UNKNOWN

Box = Tuple[int, int, int, int]   # rows r0:r1, cols c0:c1 (half-open)

FIELD_CUTOFF_SIGMAS = 5.0   # likelihood exp(-12.5) = 4e-6 beyond: taken as 0
JOURNAL_LENGTH = 256        # syncs remembered for planners that fall behind


@njit(cache=True, _nrt=False)
def _classify_box(logodds, state, l_free, l_occ, r0, r1, c0, c1, out):
    """Re-classify cells of the box from log-odds into `state`. out = [n flips into
    occupied minus out of it, occupancy-flip box r0 r1 c0 c1, any-change box r0 r1 c0 c1]
    (empty boxes have r0 >= r1)."""
    out[0] = 0
    out[1] = r1
    out[2] = r0
    out[3] = c1
    out[4] = c0
    out[5] = r1
    out[6] = r0
    out[7] = c1
    out[8] = c0
    for r in range(r0, r1):
        for c in range(c0, c1):
            v = logodds[r, c]
            s = UNKNOWN
            if v < l_free:
                s = FREE
            if v > l_occ:
                s = OCCUPIED
            old = state[r, c]
            if s == old:
                continue
            state[r, c] = s
            out[5] = min(out[5], r)
            out[6] = max(out[6], r + 1)
            out[7] = min(out[7], c)
            out[8] = max(out[8], c + 1)
            if (s == OCCUPIED) != (old == OCCUPIED):
                out[0] += 1 if s == OCCUPIED else -1
                out[1] = min(out[1], r)
                out[2] = max(out[2], r + 1)
                out[3] = min(out[3], c)
                out[4] = max(out[4], c + 1)


@njit(cache=True, _nrt=False)
def _cost_box(dist, state, cost, res, infl, band, scale, use_band, through_unknown,
              unknown_cost, r0, r1, c0, c1):
    """Cost of the box's cells from distance (cells) and state: the same float operations,
    in the same order, as the whole-grid numpy expression in grid.py."""
    for r in range(r0, r1):
        for c in range(c0, c1):
            d = dist[r, c] * res
            v = 1.0
            if use_band:
                t = 1.0 - (d - infl) / band
                if t < 0.0:
                    t = 0.0
                elif t > 1.0:
                    t = 1.0
                v = v + scale * t
            if state[r, c] == UNKNOWN:
                if not through_unknown:
                    v = np.inf
                elif v < unknown_cost:
                    v = unknown_cost
            if d <= infl:
                v = np.inf
            cost[r, c] = v


@njit(cache=True, _nrt=False)
def _field_box(dist, field, res, sigma, cutoff, r0, r1, c0, c1):
    """Likelihood exp(-d^2 / 2 sigma^2), 0 beyond `cutoff` cells."""
    for r in range(r0, r1):
        for c in range(c0, c1):
            d = dist[r, c]
            if d > cutoff:
                field[r, c] = 0.0
            else:
                q = d * res / sigma
                field[r, c] = math.exp(-0.5 * q * q)


def _grow(box: Box, m: int, shape: Tuple[int, int]) -> Box:
    return (max(0, box[0] - m), min(shape[0], box[1] + m),
            max(0, box[2] - m), min(shape[1], box[3] + m))


def union(a: Optional[Box], b: Optional[Box]) -> Optional[Box]:
    if a is None or a[0] >= a[1] or a[2] >= a[3]:
        return b
    if b is None or b[0] >= b[1] or b[2] >= b[3]:
        return a
    return (min(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), max(a[3], b[3]))


class GeometryLayers:
    """State, truncated distance, cost and likelihood field of one grid shape."""

    def __init__(self, logodds: np.ndarray, cfg, resolution: float,
                 l_free: float, l_occ: float) -> None:
        self.cfg = cfg
        self.res = float(resolution)
        self.l_free = np.float32(l_free)   # compared in float32, as numpy does
        self.l_occ = np.float32(l_occ)
        infl, band = float(cfg.inflation_radius), float(cfg.cost_falloff)
        self.use_band = band > 0 and cfg.cost_scale > 0
        cost_reach = (infl + band) if self.use_band else infl
        self.sigma = float(cfg.match_sigma)
        self.field_cutoff = FIELD_CUTOFF_SIGMAS * self.sigma / self.res
        # one cell of slack so a distance past `reach` gives cost 1 whatever the rounding
        self.reach = int(max(math.ceil(cost_reach / self.res) + 1,
                             math.ceil(self.field_cutoff)))
        shape = logodds.shape
        self.shape = shape
        self.state = np.full(shape, UNKNOWN, np.uint8)
        self.state[logodds < self.l_free] = FREE
        self.state[logodds > self.l_occ] = OCCUPIED
        occ = self.state == OCCUPIED
        self.n_occupied = int(occ.sum())
        self.dist = self._truncate(distance_to_occupied(occ))
        self._cost = np.empty(shape, np.float64)
        self.cost = self._cost.view()
        self.cost.flags.writeable = False
        self._field = np.empty(shape, np.float64)
        self.field = self._field.view()
        self.field.flags.writeable = False
        h, w = shape
        self._cost_of((0, h, 0, w))
        _field_box(self.dist, self._field, self.res, self.sigma, self.field_cutoff, 0, h, 0, w)
        nz = np.argwhere(logodds != 0)
        self.known: Optional[Box] = None if nz.size == 0 else (
            int(nz[:, 0].min()), int(nz[:, 0].max()) + 1,
            int(nz[:, 1].min()), int(nz[:, 1].max()) + 1)
        self._out = np.zeros(9, np.int64)
        self.seq = 0                      # bumps on every sync that changed some cost
        self.floor = 0                    # journal complete from this seq on
        self.passability_seq = 0          # last seq that made a cell (im)passable
        self._journal: List[Tuple[int, np.ndarray]] = []
        # reachability flood buffers (reachability.flood_tagged)
        self.reach_stamp = np.zeros(shape, np.int32)
        self.reach_queue: Optional[np.ndarray] = None
        self.reach_tag = 0
        self.reach_key: Optional[Tuple[int, Tuple[int, int]]] = None

    def _truncate(self, d: np.ndarray) -> np.ndarray:
        d[d > self.reach] = np.inf
        return d

    def _cost_of(self, b: Box) -> None:
        cfg = self.cfg
        _cost_box(self.dist, self.state, self._cost, self.res, float(cfg.inflation_radius),
                  float(cfg.cost_falloff), float(cfg.cost_scale), self.use_band,
                  bool(cfg.plan_through_unknown), float(cfg.unknown_cost), b[0], b[1], b[2],
                  b[3])

    def update(self, logodds: np.ndarray, box: Box) -> int:
        """Bring the layers up to date after log-odds changed only inside `box`. Returns
        the number of cells whose cost changed."""
        self.known = union(self.known, box)
        o = self._out
        _classify_box(logodds, self.state, self.l_free, self.l_occ, box[0], box[1], box[2],
                      box[3], o)
        if o[5] >= o[6]:
            return 0
        self.n_occupied += int(o[0])
        changed: Box = (int(o[5]), int(o[6]), int(o[7]), int(o[8]))
        region = changed
        if o[1] < o[2]:
            flips: Box = (int(o[1]), int(o[2]), int(o[3]), int(o[4]))
            inner = _grow(flips, self.reach, self.shape)
            win = _grow(flips, 2 * self.reach, self.shape)
            d = distance_to_occupied(self.state[win[0]:win[1], win[2]:win[3]] == OCCUPIED)
            d = self._truncate(d[inner[0] - win[0]:inner[1] - win[0],
                                 inner[2] - win[2]:inner[3] - win[2]])
            self.dist[inner[0]:inner[1], inner[2]:inner[3]] = d
            _field_box(self.dist, self._field, self.res, self.sigma, self.field_cutoff,
                       *inner)
            region = union(region, inner)
        r0, r1, c0, c1 = region
        before = self._cost[r0:r1, c0:c1].copy()
        self._cost_of(region)
        after = self._cost[r0:r1, c0:c1]
        diff = np.argwhere(before != after)
        if diff.shape[0] == 0:
            return 0
        self.seq += 1
        if (np.isinf(before[diff[:, 0], diff[:, 1]])
                != np.isinf(after[diff[:, 0], diff[:, 1]])).any():
            self.passability_seq = self.seq
        flat = (diff[:, 0] + r0) * self.shape[1] + (diff[:, 1] + c0)
        self._journal.append((self.seq, flat))
        if len(self._journal) > JOURNAL_LENGTH:
            self.floor = self._journal.pop(0)[0]
        return int(diff.shape[0])

    def changes_since(self, seq: int) -> Optional[np.ndarray]:
        """Sorted flat indices of the cells whose cost changed after sync `seq`, or None
        when the journal no longer reaches back that far."""
        if seq < self.floor or seq > self.seq:
            return None
        parts = [f for s, f in self._journal if s > seq]
        if not parts:
            return np.empty(0, np.int64)
        return np.unique(np.concatenate(parts))
