"""Rooms of the map as it stands, and which of them the camera has already looked through.

The explorer ranks views cell by cell, so a room is swept patch by patch before the next
one is entered (on val, 43 of 150 episodes spent 100+ forward steps in one wrong room).
Deciding per room needs rooms: the known free space is cut at its narrow places. Cells
with CORE_CLEARANCE m of free space around them form room cores (a doorway, at most
0.95 m wide, has no core; a 1.3 m hallway does); cores smaller than MIN_CORE_M2 are
dropped (gaps between furniture), and every free cell belongs to the nearest core
(Euclidean: the nearest core lies behind a wall only where furniture fills the room's own
edge, which this tolerates).

A room is looked through when the mean view weight of its free cells (capped at 1,
coverage.py) reaches ROOM_DONE. Leaving every such room (its views wait like leftovers,
exploration.py, unless they reach into a wide unknown through a frontier) lost kitchen
goals that stood in the last quarter of their room (val, 83 episodes: SR -6.0), so only
a wrong room is left early: one where the labels seen in it, by the knowledge graph's room
lifts (room_prior.py), at least halve the goal's odds (WRONG_ODDS).
"""
from __future__ import annotations

import math
from typing import Any, Callable, Dict, Iterable, Optional, Tuple

import cv2
import numpy as np

CORE_CLEARANCE = 0.50   # m of free space all around: a room's inside, not a doorway
MIN_CORE_M2 = 0.15      # m^2: a smaller core is a gap between furniture
MERGE_BORDER_M = 1.3    # m of shared border: wider than any doorway, one room
MAX_PASSES = 120        # cells a room grows from its core (6 m at 5 cm)
MIN_ROOM_M2 = 1.0       # m^2 of free floor before a room can be called looked through
ROOM_DONE = 0.75        # mean view weight (capped at 1) of a looked-through room
WRONG_ODDS = 0.5        # the labels in a room halve the odds of the goal there: wrong
NODE_REACH_M = 0.6      # m around an object where its room is read


def segment(free: np.ndarray, resolution: float) -> np.ndarray:
    """int32 room id per cell (0, 1, ...; -1 where not free or no core is known)."""
    out = np.full(free.shape, -1, np.int32)
    rows, cols = np.nonzero(free.any(axis=1))[0], np.nonzero(free.any(axis=0))[0]
    if rows.size == 0:
        return out
    # the free space's bounding box (plus a non-free border) is all that matters
    r0, r1 = max(0, rows[0] - 1), rows[-1] + 2
    c0, c1 = max(0, cols[0] - 1), cols[-1] + 2
    out[r0:r1, c0:c1] = _segment(free[r0:r1, c0:c1], resolution)
    return out


def _segment(free: np.ndarray, resolution: float) -> np.ndarray:
    out = np.full(free.shape, -1, np.int32)
    f8 = np.ascontiguousarray(free, np.uint8)
    # distance in cells to the nearest cell that is not free (wall, furniture, unknown)
    clear = cv2.distanceTransform(f8, cv2.DIST_L2, 5) * resolution
    core = (clear >= CORE_CLEARANCE).astype(np.uint8)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(core, connectivity=8)
    keep = stats[:, cv2.CC_STAT_AREA] * resolution ** 2 >= MIN_CORE_M2
    keep[0] = False   # background
    if not keep.any():
        return out
    ids = np.zeros(n, np.uint16)
    ids[keep] = np.arange(1, int(keep.sum()) + 1, dtype=np.uint16)
    lab = ids[lab]   # 0: no room yet; room k is k + 1 here
    # every free cell joins the core it is nearest to along free space (a wave front one
    # cell per pass: rooms meet in their doorways, never across a wall)
    kernel = np.ones((3, 3), np.uint8)
    for _ in range(MAX_PASSES):
        todo = free & (lab == 0)
        if not todo.any():
            break
        grown = cv2.dilate(lab, kernel)
        fill = todo & (grown > 0)
        if not fill.any():
            break
        lab[fill] = grown[fill]
    out[free] = lab[free].astype(np.int32) - 1
    return _merge_wide(out, resolution)


def _merge_wide(rooms: np.ndarray, resolution: float) -> np.ndarray:
    """One room where two touch along more than MERGE_BORDER_M: a doorway is narrower,
    so a longer shared border is one room cut by its furniture (a dining table's two
    sides)."""
    n = int(rooms.max()) + 1
    if n < 2:
        return rooms
    pairs = []
    for a, b in ((rooms[1:, :], rooms[:-1, :]), (rooms[:, 1:], rooms[:, :-1])):
        m = (a >= 0) & (b >= 0) & (a != b)
        lo, hi = np.minimum(a[m], b[m]), np.maximum(a[m], b[m])
        pairs.append(lo.astype(np.int64) * n + hi)
    keys, counts = np.unique(np.concatenate(pairs), return_counts=True)
    parent = list(range(n))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for k, c in zip(keys.tolist(), counts.tolist()):
        if c * resolution >= MERGE_BORDER_M:
            ra, rb = root(k // n), root(k % n)
            if ra != rb:
                parent[max(ra, rb)] = min(ra, rb)
    roots = np.array([root(i) for i in range(n)], np.int32)
    _, dense = np.unique(roots, return_inverse=True)
    out = rooms.copy()
    ok = rooms >= 0
    out[ok] = dense.astype(np.int32)[rooms[ok]]
    return out


def room_of(rooms: np.ndarray, cell: Tuple[int, int], reach: int) -> int:
    """The room most of the free cells within `reach` cells of `cell` belong to (an
    object's own cells are obstacles, in no room); -1 if none."""
    h, w = rooms.shape
    r, c = cell
    sub = rooms[max(0, r - reach):min(h, r + reach + 1), max(0, c - reach):min(w, c + reach + 1)]
    ids = sub[sub >= 0]
    return int(np.bincount(ids).argmax()) if ids.size else -1


def wrong_rooms(rooms: np.ndarray, grid: Any, nodes: Iterable[Tuple[str, Tuple[float, float],
                                                                   float]],
                log_lift: Callable[[str], float]) -> np.ndarray:
    """bool per room id: the labels seen in it argue against the goal there (their
    confidence-weighted log lifts, room_prior.py, sum to under log WRONG_ODDS; each
    label counts once per room, at its best confidence)."""
    n = int(rooms.max()) + 1
    best: Dict[Tuple[int, str], float] = {}
    reach = max(1, int(round(NODE_REACH_M / grid.resolution)))
    for label, xy, conf in nodes:
        if conf <= 0:
            continue
        cell = grid.world_to_cell(*xy)
        if not grid.in_bounds(cell):
            continue
        k = room_of(rooms, cell, reach)
        if k >= 0:
            best[(k, label)] = max(best.get((k, label), 0.0), float(conf))
    score = np.zeros(max(n, 0))
    for (k, label), conf in best.items():
        score[k] += conf * log_lift(label)
    return score < math.log(WRONG_ODDS)


def looked_through(rooms: np.ndarray, looked: np.ndarray, resolution: float,
                   wrong: Optional[np.ndarray] = None) -> Tuple[np.ndarray, np.ndarray]:
    """(done per cell, mean view weight per room id): a cell is done when its room is
    looked through (ROOM_DONE) and has at least MIN_ROOM_M2 of floor; with `wrong`
    (per room id), only a wrong room is ever done."""
    ok = rooms >= 0
    if not ok.any():
        return np.zeros(rooms.shape, bool), np.zeros(0)
    r = rooms[ok]
    n = np.bincount(r).astype(np.float64)
    s = np.bincount(r, weights=np.minimum(looked[ok], 1.0).astype(np.float64),
                    minlength=n.size)
    frac = s / np.maximum(n, 1.0)
    done_room = (frac >= ROOM_DONE) & (n * resolution ** 2 >= MIN_ROOM_M2)
    if wrong is not None:
        done_room &= wrong[:n.size]
    done = np.zeros(rooms.shape, bool)
    done[ok] = done_room[r]
    return done, frac
