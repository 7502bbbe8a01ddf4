"""Where to explore next (nav.explore_policy).

semantic (default): every reachable free cell (on a 3-cell lattice) is a candidate
    viewpoint. Its utility is information per primitive,
        gain x (1 + W_PRIOR x prior) / (path / forward_step + COST_OFFSET)
    with gain the floor within GAIN_RADIUS the camera has not looked at plus FRONTIER_DEPTH
    m^2 per metre of LiDAR frontier there (m^2, the information the next views can add; the
    unknown behind a wall is no gain), path the distance
    the robot must drive (path_field, not Euclidean) and prior the co-occurrence of what
    the scene graph saw near the candidate with the goal (P(goal | label) x confidence,
    within PRIOR_RADIUS). Turning in place is a candidate too: the unlooked floor the
    camera would cover at each other heading, per rotation. A candidate whose
    prior-weighted gain is under MIN_GAIN is a leftover (a patch the room's earlier views
    missed): leftovers compete only once no larger view is left, so a room is not swept
    patch by patch before the next one is entered; a turn that uncovers less than MIN_GAIN
    waits the same way. With nav.room_search, every view in a room the camera has
    looked through (rooms.py) waits the same way unless it reaches DOOR_FRONTIER of
    open frontier (onto a wide unknown: the next room, not a LiDAR shadow), and so do
    turns in such a room. Candidates that failed (no path, no progress) are blacklisted
    with a radius.
nearest: the LiDAR frontier cell (free next to unknown) nearest by path, no semantics.
random-walk: no goal: a collision-avoiding random walk (the primitive is chosen here).
"""
from __future__ import annotations

import math
import random
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import cv2
import numpy as np

from runtime.nav.coverage import box_sum

POLICIES = ("semantic", "nearest", "random-walk")
GAIN_RADIUS = 1.2      # m
FRONTIER_DEPTH = 1.0   # m^2 of new floor expected per metre of frontier
COST_OFFSET = 6.0      # primitives: turning towards a far goal and settling cost this
W_PRIOR = 3.0
PRIOR_RADIUS = 2.0     # m
MIN_GAIN = 3.0         # m^2 (prior-weighted): less is a leftover, visited last
LEFTOVER_GAIN = 1.0    # m^2: less than this is not worth driving to at all
MIN_TURN_GAIN = 0.5    # m^2 a turn in place must uncover
LATTICE = 3            # candidate every 3rd cell
DOOR_FRONTIER = 0.6    # m^2 (0.6 m of open frontier): a view out of a looked-through room
OPEN_UNKNOWN_M = 0.3   # m: unknown this deep is a region beyond, not a LiDAR shadow


_SPECK = np.ones((3, 3), np.uint8)   # unknown narrower than 3 cells is a speck


@dataclass
class ExploreGoal:
    cell: Tuple[int, int]
    xy: Tuple[float, float]
    utility: float
    gain: float
    path: float
    prior: float
    kind: str
    alternatives: List[Dict[str, Any]] = field(default_factory=list)
    turn: float = 0.0          # kind "turn": rotate by this instead of driving


def detour_pays(cur_utility: float, cur_path: float, new: ExploreGoal, between: float,
                step: float) -> bool:
    """Is driving to `new` first and then on to the current goal (utility cur_utility,
    cur_path m away; `between` m of path from new to it) more information per primitive
    than the current goal alone? A candidate on the way passes; one the other way from a
    long trip does not, however near it is."""
    cur_value = cur_utility * (cur_path / step + COST_OFFSET)   # its prior-weighted gain
    value = new.gain * (1.0 + W_PRIOR * new.prior)
    return (value + cur_value) / ((new.path + between) / step + 2.0 * COST_OFFSET) > \
        cur_utility


class Explorer:
    def __init__(self, policy: str, rng: Optional[random.Random] = None) -> None:
        if policy not in POLICIES:
            raise ValueError("nav.explore_policy: got %r, expected one of %s"
                             % (policy, ", ".join(POLICIES)))
        self.policy = policy
        self.rng = rng or random.Random(0)
        self.blacklist: List[Tuple[float, float, float]] = []   # (x, y, radius)
        self._gain: Optional[Tuple[Any, Any, list]] = None   # per map state

    def forbid(self, xy: Tuple[float, float], radius: float = 0.5) -> None:
        self.blacklist.append((float(xy[0]), float(xy[1]), float(radius)))

    def _allowed(self, grid: Any, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        ok = np.ones(rows.shape, bool)
        if not self.blacklist:
            return ok
        xs = grid.origin[0] + (cols + 0.5) * grid.resolution
        ys = grid.origin[1] + (rows + 0.5) * grid.resolution
        for bx, by, br in self.blacklist:
            ok &= (xs - bx) ** 2 + (ys - by) ** 2 > br * br
        return ok

    def gain_map(self, grid: Any, looked: np.ndarray,
                 weight: Optional[np.ndarray] = None) -> np.ndarray:
        return self._maps(grid, looked, weight)[0]

    def frontier_map(self, grid: Any, looked: np.ndarray,
                     weight: Optional[np.ndarray] = None) -> np.ndarray:
        """m^2 of gain_map's LiDAR frontier that opens onto a wide unknown region (at
        least 2 OPEN_UNKNOWN_M across: the next room, not a LiDAR shadow behind a chair
        leg or a table's end); computed on first use per map state."""
        maps = self._maps(grid, looked, weight)
        if maps[2] is None:
            res = grid.resolution
            k = max(1, int(round(OPEN_UNKNOWN_M / res)))
            u8 = np.ascontiguousarray(grid.unknown(), np.uint8)
            deep = (cv2.distanceTransform(u8, cv2.DIST_L2, 3) >= k).astype(np.uint8)
            disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * k + 3, 2 * k + 3))
            opening = maps[1] & (cv2.dilate(deep, disc) > 0)
            r = max(1, int(round(GAIN_RADIUS / res)))
            maps[2] = FRONTIER_DEPTH * box_sum(opening, r) * res
        return maps[2]

    def _maps(self, grid: Any, looked: np.ndarray, weight: Optional[np.ndarray]) -> list:
        """[gain, frontier cells, open frontier gain or None] for this map state; the
        weight is compared by identity and kept with the cache, so a later array cannot
        reuse the id of a freed one and hit a stale entry."""
        key = (id(grid), grid.version, id(looked), float(looked.sum()))
        if self._gain is not None and self._gain[0] == key and self._gain[1] is weight:
            return self._gain[2]
        gain, frontier = self._gain_map(grid, looked, weight)
        out = [gain, frontier, None]
        self._gain = (key, weight, out)
        return out

    def _gain_map(self, grid: Any, looked: np.ndarray,
                  weight: Optional[np.ndarray] = None) -> Tuple[np.ndarray, np.ndarray]:
        """(gain, frontier cells): m^2 of information around every cell, unlooked free
        floor (times the room prior's weight, room_prior.py) plus FRONTIER_DEPTH m^2 per
        metre of LiDAR frontier (free next to unknown: what lies beyond it; the unknown
        behind a wall is no gain)."""
        res = grid.resolution
        r = max(1, int(round(GAIN_RADIUS / res)))
        free = grid.free()
        # unknown specks no beam has settled yet (the far ends of the first, sparse scans
        # pepper free space with them) are not frontier: 849 frontier cells around one
        # early view, 75 without them, and a 45 m^2 "gain" drew the robot past its goal's
        # room on its first decision (val s1005-oven-02)
        unknown = cv2.morphologyEx(grid.unknown().astype(np.uint8), cv2.MORPH_OPEN,
                                   _SPECK) > 0
        near_unknown = np.zeros_like(unknown)
        near_unknown[1:, :] |= unknown[:-1, :]
        near_unknown[:-1, :] |= unknown[1:, :]
        near_unknown[:, 1:] |= unknown[:, :-1]
        near_unknown[:, :-1] |= unknown[:, 1:]
        frontier = free & near_unknown
        floor = free * (1.0 - np.minimum(looked, 1.0))
        if weight is not None:
            floor = floor * weight
        return (box_sum(floor, r) * res * res
                + FRONTIER_DEPTH * box_sum(frontier, r) * res), frontier

    def choose(self, grid: Any, looked: np.ndarray, dist: np.ndarray, robot_xy,
               prior_at: Optional[Callable[[np.ndarray, np.ndarray], np.ndarray]] = None,
               step: float = 0.10, turns: Sequence[Tuple[float, float, int]] = (),
               weight: Optional[np.ndarray] = None,
               done: Optional[np.ndarray] = None) -> Optional[ExploreGoal]:
        """turns: (angle, unlooked m^2 the camera would see there, rotations needed);
        weight: the room prior per cell (None: 1 everywhere); done: per cell, its room
        was looked through (rooms.py; None: no room is)."""
        if self.policy == "nearest":
            return self._nearest(grid, dist)
        if self.policy != "semantic":
            return None
        res = grid.resolution
        gain = self.gain_map(grid, looked, weight)
        free = grid.free()
        h, w = grid.shape
        mask = free & np.isfinite(dist) & (dist > 0.3)
        lat = np.zeros((h, w), bool)
        lat[::LATTICE, ::LATTICE] = True
        mask &= lat & (gain >= LEFTOVER_GAIN)
        rows, cols = np.nonzero(mask)
        ok = self._allowed(grid, rows, cols)
        rows, cols = rows[ok], cols[ok]
        best: Optional[ExploreGoal] = None
        has_main = False
        alts: List[Dict[str, Any]] = []
        if rows.size:
            g = gain[rows, cols]
            d = dist[rows, cols]
            xs = grid.origin[0] + (cols + 0.5) * res
            ys = grid.origin[1] + (rows + 0.5) * res
            pr = prior_at(xs, ys) if prior_at is not None else np.zeros(rows.size)
            # small leftover patches away from likely places wait until nothing larger
            # is left: sweeping them room by room costs more than the next room
            wg = g * (1.0 + W_PRIOR * pr)   # prior-weighted gain
            main = wg >= MIN_GAIN
            if done is not None:
                # a looked-through room's patches wait too, unless the view reaches
                # out of it into unknown space (a doorway to the next room)
                fg = self.frontier_map(grid, looked, weight)[rows, cols]
                main &= ~done[rows, cols] | (fg >= DOOR_FRONTIER)
            has_main = bool(main.any())
            if has_main:
                rows, cols, g, wg, d, xs, ys, pr = (a[main] for a in (rows, cols, g, wg, d,
                                                                      xs, ys, pr))
            util = wg / (d / step + COST_OFFSET)
            order = np.argsort(-util, kind="stable")
            k = int(order[0])
            alts = [{"xy": [round(float(xs[j]), 2), round(float(ys[j]), 2)],
                     "utility": round(float(util[j]), 3), "gain_m2": round(float(g[j]), 2),
                     "path_m": round(float(d[j]), 2), "prior": round(float(pr[j]), 3)}
                    for j in order[:5].tolist()]
            best = ExploreGoal((int(rows[k]), int(cols[k])), (float(xs[k]), float(ys[k])),
                               float(util[k]), float(g[k]), float(d[k]), float(pr[k]),
                               "view", alts)
        here_done = False
        if done is not None and has_main:
            rc = grid.world_to_cell(*robot_xy)
            here_done = grid.in_bounds(rc) and bool(done[rc])
        for angle, tg, n in turns:
            if tg < MIN_TURN_GAIN or (has_main and (tg < MIN_GAIN or here_done)):
                continue   # a turn to a leftover waits like a drive to one
            tu = tg / (float(n) + 1.0)   # the rotation(s), then one frame's worth
            alts.append({"turn_deg": round(math.degrees(angle)), "utility": round(tu, 3),
                         "gain_m2": round(tg, 2)})
            if best is None or tu > best.utility:
                here = grid.world_to_cell(*robot_xy)
                best = ExploreGoal(here, (float(robot_xy[0]), float(robot_xy[1])), tu, tg,
                                   0.0, 0.0, "turn", alts, angle)
        return best

    def utility_of(self, grid: Any, looked: np.ndarray, dist: np.ndarray, goal: ExploreGoal,
                   prior: float = 0.0, step: float = 0.10,
                   weight: Optional[np.ndarray] = None) -> float:
        """The current utility of a goal chosen earlier (for hysteresis)."""
        r, c = goal.cell
        if not grid.in_bounds(goal.cell) or not math.isfinite(dist[r, c]):
            return 0.0
        gain = float(self.gain_map(grid, looked, weight)[r, c])
        if gain < LEFTOVER_GAIN:
            return 0.0
        return gain * (1.0 + W_PRIOR * prior) / (float(dist[r, c]) / step + COST_OFFSET)

    def _nearest(self, grid: Any, dist: np.ndarray) -> Optional[ExploreGoal]:
        best = None
        for f in grid.frontiers():
            cells = f.cells
            d = dist[cells[:, 0], cells[:, 1]]
            ok = np.isfinite(d) & (d > 0.3) & self._allowed(grid, cells[:, 0], cells[:, 1])
            if not ok.any():
                continue
            j = int(np.argmin(np.where(ok, d, np.inf)))
            if best is None or d[j] < best[0]:
                best = (float(d[j]), (int(cells[j, 0]), int(cells[j, 1])))
        if best is None:
            return None
        xy = grid.cell_to_world(*best[1])
        return ExploreGoal(best[1], xy, -best[0], 0.0, best[0], 0.0, "frontier")

    def random_walk_turn(self) -> int:
        """-1 or +1: which way the random walk turns when it must."""
        return -1 if self.rng.random() < 0.5 else 1
