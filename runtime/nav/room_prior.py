"""How likely the goal is in the room around each mapped cell, from what was seen there.

A camera 12 cm above the floor needs tens of primitives to sweep a room; in a bedroom that
is wasted on a toaster. The knowledge graph counts rooms (runtime/planning/cooccurrence.py),
so the lift of a label L,

    lift_L = (co_freq(L, goal) + 1) / (expected + 1),  expected = n_L n_goal / n_rooms,

says how seeing L in a room changes the odds that the goal is in it (add-one smoothed, so
rare labels move little). A cell's room is approximated by line of sight: the scene-graph
nodes whose rays reach it through the LiDAR map within ROOM_RANGE (walls block; a doorway
leaks a cone into the next room). The labels seen there combine once each, naive-Bayes
style, weighted by their confidence:

    weight = exp(clip(sum_L c_L log lift_L, LOG_MIN, LOG_MAX)),  LOG_MAX = 0

Exploration multiplies the unlooked floor by this weight (not the LiDAR frontier: a doorway
out of a wrong room must stay attractive). Floor in a room that looks wrong for the goal
becomes a leftover, swept once nothing better is left: it is deferred, never ruled out.
A likely room is not weighed up (LOG_MAX 0): that made its leftovers swept before the next
room was entered.

Off by default (nav.room_prior): on val (150 episodes, realistic) it measured SR 44.7 /
SPL 18.6 against 46.0 / 19.1 without it, and 42.7 / 17.9 with LOG_MAX = log 2 and a 6 m
range (docs/results.md, 2026-12-22 fifth session).
"""
from __future__ import annotations

import math
from typing import Any, Dict, Iterable, Optional, Tuple

import numpy as np

BLOCK = 4            # cells per side of the coarse grid the rays walk (20 cm at 5 cm)
ROOM_RANGE = 5.0     # m: farther than this a node says nothing about a cell
N_RAYS = 240
SKIP_M = 1.0         # m a ray may start inside its own object's LiDAR footprint
LOG_MIN = math.log(0.15)
LOG_MAX = 0.0


def lift(kg: Any, label: str, goal: str) -> float:
    """P(goal in the room | label in it) / P(goal in a room), add-one smoothed."""
    try:
        n = float(kg.num_scenes)
        if n <= 0:
            return 1.0
        expected = kg.scene_count(label) * kg.scene_count(goal) / n
        return (kg.co_freq(label, goal) + 1.0) / (expected + 1.0)
    except (KeyError, ValueError):
        return 1.0


def coarse_occupied(occupied: np.ndarray, block: int = BLOCK) -> np.ndarray:
    """A coarse cell is occupied when any of its cells is (a one-cell wall still blocks)."""
    h, w = occupied.shape
    hb, wb = -(-h // block), -(-w // block)
    pad = np.zeros((hb * block, wb * block), bool)
    pad[:h, :w] = occupied
    return pad.reshape(hb, block, wb, block).any(axis=(1, 3))


def visible_from(occ: np.ndarray, origin: Tuple[float, float], res: float,
                 xy: Tuple[float, float], max_range: float = ROOM_RANGE,
                 n_rays: int = N_RAYS, skip: float = SKIP_M) -> np.ndarray:
    """bool per coarse cell: reached by a ray from xy before it meets an obstacle. A ray
    first leaves the object's own footprint (within `skip`); the map's edge blocks."""
    h, w = occ.shape
    a = np.linspace(0.0, 2.0 * math.pi, n_rays, endpoint=False)
    s = np.arange(0.5 * res, max_range, 0.5 * res)
    px = xy[0] + np.cos(a)[:, None] * s[None, :]
    py = xy[1] + np.sin(a)[:, None] * s[None, :]
    c = np.floor((px - origin[0]) / res).astype(np.int64)
    r = np.floor((py - origin[1]) / res).astype(np.int64)
    inb = (r >= 0) & (r < h) & (c >= 0) & (c < w)
    hit = np.ones(r.shape, bool)
    hit[inb] = occ[r[inb], c[inb]]
    first = np.argmax(~hit, axis=1)               # first step out of the footprint
    leaves = (~hit).any(axis=1) & (s[first] <= skip)
    after = np.arange(s.size)[None, :] >= first[:, None]
    blocked = np.maximum.accumulate(hit & after, axis=1)
    vis = after & ~blocked & leaves[:, None]
    out = np.zeros(occ.shape, bool)
    out[r[vis], c[vis]] = True
    return out


class RoomPrior:
    """The exploration weight of every cell of the grid for one goal (see the module)."""

    def __init__(self, kg: Any, goal: str) -> None:
        self.kg = kg
        self.goal = goal
        self._lift: Dict[str, float] = {}

    def log_lift(self, label: str) -> float:
        v = self._lift.get(label)
        if v is None:
            v = self._lift[label] = math.log(lift(self.kg, label, self.goal))
        return v

    def weight(self, grid: Any, nodes: Iterable[Tuple[str, Tuple[float, float], float]]
               ) -> Optional[np.ndarray]:
        """float32 per grid cell; None when no seen label moves the odds. nodes are
        (label, (x, y), confidence) of what the scene graph holds."""
        best: Dict[str, list] = {}
        for label, xy, conf in nodes:
            if label == self.goal or label not in self.kg or conf <= 0:
                continue
            if abs(self.log_lift(label)) < 0.05:
                continue
            best.setdefault(label, []).append((xy, float(conf)))
        if not best:
            return None
        occ = coarse_occupied(grid.occupied())
        res = grid.resolution * BLOCK
        score = np.zeros(occ.shape, np.float64)
        for label, seen in best.items():
            conf = np.zeros(occ.shape, np.float64)   # one label counts once per cell
            for xy, c in seen:
                vis = visible_from(occ, grid.origin, res, xy)
                np.maximum(conf, np.where(vis, c, 0.0), out=conf)
            score += conf * self.log_lift(label)
        wgt = np.exp(np.clip(score, LOG_MIN, LOG_MAX)).astype(np.float32)
        h, w = grid.shape
        return np.repeat(np.repeat(wgt, BLOCK, axis=0), BLOCK, axis=1)[:h, :w]
