"""The semantic occupancy grid M_t (H x W x C) of GRIP, at settings.mapping.resolution.

Layers:
- occupancy: log-odds per cell (float32), from LiDAR scans (raycast.py); a cell is
  occupied above occupied_threshold, free below free_threshold, unknown in between;
- semantic: one confidence layer in [0, 1] per object label seen (created on first
  sight), written from localised detections (ObjectObservation) as a disc of radius sigma,
  fused by noisy-OR so repeated sightings add up.

Indexing: cell (row, col) = (y, x): col = floor((x - origin_x) / res), row = floor((y -
origin_y) / res); a cell's centre is origin + (index + 0.5) * res. The grid grows (never
crops) when a scan, the robot or an observation falls outside it, in chunks of half its
size, up to mapping.max_size; growing moves `origin` and bumps `geometry_version` so
planners holding cell indices know to rebuild.

Decay: evidence not refreshed fades with a half-life (mapping.decay_half_life_s): a
cell's log-odds is multiplied by 2^(-dt / half_life) for the time dt since it was last
updated, so a moved chair or a person who walked off returns to unknown instead of
blocking a corridor forever; semantic confidences fade the same way. Decay is applied
lazily and exactly: decay(t1) then decay(t2) equals decay(t2).

Traversability (cost grid for the planners, see runtime.planning.graph_rules): inf within
inflation_radius of an occupied cell's centre (robot radius plus margin); then a soft band
of width cost_falloff whose multiplier falls linearly from 1 + cost_scale to 1, so paths
keep clear of walls when they can; 1 elsewhere in free space; unknown cells are inf, or
unknown_cost when plan_through_unknown.

Versions: `occupancy_version` bumps when log-odds change (scans, decay, growth),
`semantic_version` when a semantic layer does (detections, decay), `version` on either.
Geometry caches key on the occupancy version only, so a detection costs no rebuild.

Incremental layers (the default; runtime.mapping.layers): state, truncated distance,
cost and the scan matcher's likelihood field are updated in the box the last scans
touched, the cells whose cost changed are journaled for D* Lite (cost_changes_since),
Reachable(o) reuses its flood while passability holds, and frontiers are searched in the
box of cells ever touched, so a step costs what the sensor reached, not the map's area.
incremental=False recomputes everything over the whole grid per query: the reference
the property tests and bench/bench_step.py compare against. Code that writes `logodds`
directly must bump `version` (as before); that triggers a full rebuild of the layers.

Not thread-safe: the navigation loop owns the grid. traversability() is the grid's live
cost layer (read-only, updated in place as the map changes): copy it to plan in an
executor while scans keep arriving.
"""
from __future__ import annotations

import logging
import math
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
from numba import njit

from runtime.config import MappingConfig
from runtime.atomicio import atomic_open
from runtime.mapping.distance import distance_to_occupied
from runtime.mapping.frontiers import FREE, OCCUPIED, UNKNOWN, FrontierRegion, extract_frontiers
from runtime.mapping.layers import Box, GeometryLayers, union
from runtime.mapping.raycast import integrate_scan_kernel, open_no_return_beams
from runtime.mapping.reachability import (disc_window, flood_tagged, nearest_in_disc,
                                          nearest_in_window, reachable_mask)
from runtime.types import ObjectObservation, Pose, Scan

log = logging.getLogger(__name__)

Cell = Tuple[int, int]


def _logit(p: float) -> float:
    return math.log(p / (1.0 - p))


@njit(cache=True, _nrt=False)
def _decay_kernel(logodds, tref, stamp, half_life):
    h, w = logodds.shape
    k = -0.6931471805599453 / half_life
    for r in range(h):
        for c in range(w):
            dt = stamp - tref[r, c]
            if dt > 0.0:
                if logodds[r, c] != 0.0:  # unknown cells have nothing to fade
                    logodds[r, c] = logodds[r, c] * math.exp(k * dt)
                tref[r, c] = stamp


def _quality(q) -> np.ndarray:
    """Scan quality as int64, refusing what a cast would silently change (0.5 -> 0)."""
    a = np.asarray(q)
    if a.dtype.kind not in "iubf":
        raise ValueError("scan quality must be whole numbers 0..63, got dtype %s" % a.dtype)
    # negative: the kernel would take it for a return (!= 0), growth and the layers'
    # dirty box for none (> 0), so its hit could land outside what the layers update
    if a.dtype.kind == "f":
        bad = ~(np.isfinite(a) & (a == np.floor(a)) & (a >= 0))
    else:
        bad = a < 0
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError("scan quality must be whole numbers 0..63 (0 = no return), got %r "
                         "at beam %d" % (float(a[i]), i))
    return np.ascontiguousarray(a, dtype=np.int64)


class SemanticGrid:
    """Occupancy + semantic layers, with inflation, frontiers and Reachable(o)."""

    def __init__(self, settings: MappingConfig, labels: Optional[Sequence[str]] = None,
                 origin: Optional[Tuple[float, float]] = None, footprint_radius: float = 0.10,
                 incremental: bool = True) -> None:
        self.cfg = settings
        # False: every query recomputes over the whole grid (the reference the property
        # tests and bench/bench_step.py compare the incremental layers with)
        self.incremental = bool(incremental)
        self.resolution = float(settings.resolution)
        if not (self.resolution > 0):
            raise ValueError("mapping.resolution must be > 0, got %r" % self.resolution)
        n = max(1, int(math.ceil(settings.size / self.resolution)))
        if origin is None:
            origin = (-0.5 * n * self.resolution, -0.5 * n * self.resolution)
        self._origin = (float(origin[0]), float(origin[1]))
        self.footprint_radius = float(footprint_radius)
        self.logodds = np.zeros((n, n), np.float32)
        self._tref = np.zeros((n, n), np.float64)
        self._mark = np.zeros((n, n), np.int32)
        self._scan_tag = 0
        self._labels: Dict[str, int] = {}
        self._semantic = np.zeros((0, n, n), np.float32)
        self._sem_tref: List[float] = []
        self._l_occ = _logit(settings.occupied_threshold)
        self._l_free = _logit(settings.free_threshold)
        self._version = 0           # bumps on every change of content (see `version`)
        self.occupancy_version = 0  # bumps when log-odds change: geometry caches key on it
        self.semantic_version = 0   # bumps when a semantic layer changes
        self.geometry_version = 0   # bumps when origin or shape change (indices shift)
        self._cost_cache: Optional[Tuple[int, np.ndarray]] = None
        self._reach_cache = None   # ((version, start cell), reachable mask)
        self._match_field = None   # scan_match's likelihood field, keyed by occupancy
        self._layers: Optional[GeometryLayers] = None   # incremental derived layers
        self._layers_epoch = 0     # bumps when the layers are rebuilt from scratch
        self._layers_version = -1  # occupancy_version the layers reflect
        self._dirty: Optional[Box] = None   # cells changed since, when known
        self._dirty_all = True     # a change with no known box: rebuild
        self._warned_cap = False
        self.last_stamp = 0.0
        for label in labels or ():
            self._layer(label)

    # --- versions ----------------------------------------------------------------------

    @property
    def version(self) -> int:
        """Bumps on every change of content, occupancy or semantic."""
        return self._version

    @version.setter
    def version(self, value: int) -> None:
        # Code that writes `logodds` directly bumps `version` to say so (the benchmarks
        # do): treat it as an occupancy change so no geometry cache outlives it.
        self._version = int(value)
        self.occupancy_version += 1
        self._dirty_all = True

    def _occupancy_changed(self, box: Optional[Box] = None) -> None:
        """Log-odds changed, only inside `box` (rows r0:r1, cols c0:c1) when given."""
        self._version += 1
        self.occupancy_version += 1
        if box is None:
            self._dirty_all = True
        else:
            self._dirty = union(self._dirty, box)

    def _semantics_changed(self) -> None:
        self._version += 1
        self.semantic_version += 1

    # --- geometry ----------------------------------------------------------------------

    @property
    def origin(self) -> Tuple[float, float]:
        """World (x, y) of the outer corner of cell (0, 0)."""
        return self._origin

    @property
    def shape(self) -> Tuple[int, int]:
        return self.logodds.shape  # type: ignore[return-value]

    @property
    def labels(self) -> List[str]:
        return sorted(self._labels, key=self._labels.get)

    def world_to_cell(self, x: float, y: float) -> Cell:
        """(row, col) of the cell containing world point (x, y) (may lie outside)."""
        return (int(math.floor((y - self._origin[1]) / self.resolution)),
                int(math.floor((x - self._origin[0]) / self.resolution)))

    def cell_to_world(self, row: int, col: int) -> Tuple[float, float]:
        """World (x, y) of the centre of cell (row, col)."""
        return (self._origin[0] + (col + 0.5) * self.resolution,
                self._origin[1] + (row + 0.5) * self.resolution)

    def in_bounds(self, cell: Cell) -> bool:
        return 0 <= cell[0] < self.shape[0] and 0 <= cell[1] < self.shape[1]

    def contains(self, x: float, y: float) -> bool:
        return self.in_bounds(self.world_to_cell(x, y))

    def ensure_contains(self, xmin: float, ymin: float, xmax: float, ymax: float) -> bool:
        """Grow the grid so the world box lies inside it (up to mapping.max_size).
        Returns True if the grid grew."""
        for v in (xmin, ymin, xmax, ymax):
            if not math.isfinite(v):
                raise ValueError("grid bounds must be finite numbers, got %r"
                                 % ((xmin, ymin, xmax, ymax),))
        h, w = self.shape
        r0, c0 = self.world_to_cell(xmin, ymin)
        r1, c1 = self.world_to_cell(xmax, ymax)
        need_top = max(0, -r0)
        need_left = max(0, -c0)
        need_bottom = max(0, r1 - (h - 1))
        need_right = max(0, c1 - (w - 1))
        if not (need_top or need_left or need_bottom or need_right):
            return False
        cap = int(math.floor(self.cfg.max_size / self.resolution))
        # grow in chunks of half the current size to amortise the copies
        grow = lambda need, n: 0 if need == 0 else max(need, n // 2)  # noqa: E731
        top, bottom = grow(need_top, h), grow(need_bottom, h)
        left, right = grow(need_left, w), grow(need_right, w)

        def fit(a: int, b: int, n: int) -> Tuple[int, int]:
            room = max(0, cap - n)
            if a + b <= room:
                return a, b
            if not self._warned_cap:
                log.warning("grid reached mapping.max_size = %g m; data beyond it is dropped",
                            self.cfg.max_size)
                self._warned_cap = True
            a2 = min(a, room)
            return a2, min(b, room - a2)

        top, bottom = fit(top, bottom, h)
        left, right = fit(left, right, w)
        if not (top or bottom or left or right):
            return False
        self._resize(top, bottom, left, right)
        return True

    def _resize(self, top: int, bottom: int, left: int, right: int) -> None:
        h, w = self.shape
        nh, nw = h + top + bottom, w + left + right

        def move(a: np.ndarray, fill: float) -> np.ndarray:
            out = np.full(a.shape[:-2] + (nh, nw), fill, a.dtype)
            out[..., top:top + h, left:left + w] = a
            return out

        self.logodds = move(self.logodds, 0.0)
        self._tref = move(self._tref, self.last_stamp)
        self._mark = move(self._mark, 0)
        self._semantic = move(self._semantic, 0.0)
        self._origin = (self._origin[0] - left * self.resolution,
                        self._origin[1] - top * self.resolution)
        self.geometry_version += 1
        self._occupancy_changed()
        self._semantics_changed()
        log.info("grid grew to %d x %d cells (%.1f x %.1f m), origin (%.2f, %.2f)", nh, nw,
                 nh * self.resolution, nw * self.resolution, *self._origin)

    # --- updates -----------------------------------------------------------------------

    def integrate_scan(self, scan: Scan, lidar_pose: Pose, stamp: Optional[float] = None
                       ) -> int:
        """Ray-cast one revolution taken from `lidar_pose` (the LiDAR's own pose in the
        world, mount offset applied). Returns the number of cell updates."""
        if not isinstance(scan, Scan):
            raise TypeError("integrate_scan needs a runtime.types.Scan, got %s"
                            % type(scan).__name__)
        t = float(scan.stamp if stamp is None else stamp)
        if not (math.isfinite(lidar_pose.x) and math.isfinite(lidar_pose.y)
                and math.isfinite(lidar_pose.theta)):
            raise ValueError("lidar pose must be finite, got %r" % (lidar_pose,))
        if not math.isfinite(t):
            raise ValueError("scan stamp must be finite, got %r" % t)
        for name in ("angles", "ranges", "quality"):
            if np.ma.isMaskedArray(getattr(scan, name)):
                raise ValueError("scan %s is a masked array; its mask would be lost: mark "
                                 "masked beams as no return (range inf, quality 0) instead"
                                 % name)
        angles = np.ascontiguousarray(scan.angles, dtype=np.float64)
        ranges = np.ascontiguousarray(scan.ranges, dtype=np.float64)
        quality = _quality(scan.quality)
        if np.isnan(ranges).any() or not np.isfinite(angles).all():
            raise ValueError("scan has NaN ranges or non-finite angles; expected metres "
                             "(inf for no return) and finite radians")
        rmin, rmax = float(scan.range_min), float(scan.range_max)
        clear = min(float(self.cfg.max_clear_range), rmax)
        nr_clear = min(float(self.cfg.no_return_clear), rmax)
        returned = np.isfinite(ranges) & (quality > 0)
        closed = returned & (ranges <= rmax)
        if nr_clear > 0.0 and not returned.all():
            open_ok = open_no_return_beams(angles, closed,
                                           math.radians(self.cfg.no_return_window_deg))
        else:
            open_ok = np.zeros(ranges.shape[0], np.uint8)
        # how far each beam reaches into the grid (for growth), per the kernel's classes
        reach = np.where(returned, np.where(closed, ranges, clear),
                         np.where(open_ok != 0, nr_clear, 0.0))
        reach = np.where(returned & (ranges < rmin), 0.0, reach)
        m = self.resolution
        if reach.size:
            a = lidar_pose.theta + angles
            xs = lidar_pose.x + reach * np.cos(a)
            ys = lidar_pose.y + reach * np.sin(a)
            box = (min(xs.min(), lidar_pose.x) - m, min(ys.min(), lidar_pose.y) - m,
                   max(xs.max(), lidar_pose.x) + m, max(ys.max(), lidar_pose.y) + m)
        else:
            box = (lidar_pose.x, lidar_pose.y, lidar_pose.x, lidar_pose.y)
        self.ensure_contains(*box)
        self._scan_tag += 2
        if self._scan_tag > 2 ** 30:
            self._mark.fill(0)
            self._scan_tag = 2
        n = integrate_scan_kernel(
            self.logodds, self._tref, self._mark, self._scan_tag, self._origin[0],
            self._origin[1], self.resolution, float(lidar_pose.x), float(lidar_pose.y),
            float(lidar_pose.theta), angles, ranges, quality, rmin, rmax, clear,
            float(self.cfg.l_occ), float(self.cfg.l_free), float(self.cfg.l_min),
            float(self.cfg.l_max), t,
            float(self.cfg.decay_half_life_s), self.footprint_radius / self.resolution,
            open_ok, nr_clear)
        self.last_stamp = max(self.last_stamp, t)
        # every cell the kernel may touch: the beams' extent and the footprint around them
        pad = max(m, self.footprint_radius) + m
        r0, c0 = self.world_to_cell(min(box[0], lidar_pose.x) - pad,
                                    min(box[1], lidar_pose.y) - pad)
        r1, c1 = self.world_to_cell(max(box[2], lidar_pose.x) + pad,
                                    max(box[3], lidar_pose.y) + pad)
        h, w = self.shape
        self._occupancy_changed((max(0, r0), min(h, r1 + 1), max(0, c0), min(w, c1 + 1)))
        return int(n)

    def _layer(self, label: str) -> int:
        if not isinstance(label, str) or not label.strip():
            raise ValueError("object label must be a non-empty string, got %r" % (label,))
        i = self._labels.get(label)
        if i is None:
            i = len(self._labels)
            self._labels[label] = i
            self._semantic = np.concatenate(
                [self._semantic, np.zeros((1,) + self.shape, np.float32)], axis=0)
            self._sem_tref.append(self.last_stamp)
        return i

    def add_observation(self, obs: ObjectObservation) -> int:
        """Write a localised detection into its label's layer: a disc of radius
        max(sigma, resolution) around obs.position, fused by noisy-OR with obs.score.
        Returns the number of cells written."""
        x, y = float(obs.position[0]), float(obs.position[1])
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError("observation of %r has a non-finite position %r"
                             % (obs.label, obs.position))
        if not (0.0 <= obs.score <= 1.0):
            raise ValueError("observation of %r has score %r; expected 0..1"
                             % (obs.label, obs.score))
        if not (math.isfinite(obs.sigma) and obs.sigma >= 0):
            raise ValueError("observation of %r has sigma %r; expected a finite value >= 0"
                             % (obs.label, obs.sigma))
        i = self._layer(obs.label)
        rad = max(float(obs.sigma), self.resolution)
        self.ensure_contains(x - rad, y - rad, x + rad, y + rad)
        self._decay_layer(i, float(obs.stamp))
        cr = (y - self._origin[1]) / self.resolution
        cc = (x - self._origin[0]) / self.resolution
        rc = rad / self.resolution
        h, w = self.shape
        r0, r1 = max(0, int(math.floor(cr - rc))), min(h, int(math.ceil(cr + rc)) + 1)
        c0, c1 = max(0, int(math.floor(cc - rc))), min(w, int(math.ceil(cc + rc)) + 1)
        rr, cc_ = np.mgrid[r0:r1, c0:c1]
        disc = (rr + 0.5 - cr) ** 2 + (cc_ + 0.5 - cc) ** 2 <= rc * rc
        layer = self._semantic[i, r0:r1, c0:c1]
        layer[disc] = 1.0 - (1.0 - layer[disc]) * (1.0 - np.float32(obs.score))
        self._semantics_changed()  # occupancy untouched: geometry caches stay valid
        return int(disc.sum())

    def _decay_layer(self, i: int, stamp: float) -> None:
        hl = self.cfg.decay_half_life_s
        dt = stamp - self._sem_tref[i]
        if hl > 0 and dt > 0:
            self._semantic[i] *= np.float32(0.5 ** (dt / hl))
        if dt > 0:
            self._sem_tref[i] = stamp

    def decay(self, stamp: float) -> None:
        """Fade all evidence not refreshed since its last update to time `stamp`."""
        stamp = float(stamp)
        if not math.isfinite(stamp):
            raise ValueError("decay stamp must be finite, got %r" % stamp)
        if self.cfg.decay_half_life_s > 0:
            _decay_kernel(self.logodds, self._tref, stamp, float(self.cfg.decay_half_life_s))
            for i in range(len(self._sem_tref)):
                self._decay_layer(i, stamp)
            # only non-zero log-odds fade: the cells ever touched since the layers' build
            layers = self._layers if self._layers_version >= 0 else None
            known = None if layers is None else union(layers.known, self._dirty)
            self._occupancy_changed(known if known is not None else (0, 0, 0, 0))
            self.semantic_version += 1
        self.last_stamp = max(self.last_stamp, stamp)

    def rebase(self, now: float) -> float:
        """Shift every decay stamp so the grid's latest is `now`: a grid saved by another
        process carries that process's clock (a monotonic clock restarts), and without this
        its cells would look newer than the new clock and not fade until it caught up. The
        time between the processes counts as none (as SceneGraph.rebase). Returns the shift."""
        now = float(now)
        if not math.isfinite(now):
            raise ValueError("rebase stamp must be finite, got %r" % now)
        shift = now - self.last_stamp
        self._tref += shift
        self._sem_tref = [t + shift for t in self._sem_tref]
        marks = self.__dict__.get("_blocked_marks")
        if marks:
            self._blocked_marks = [(x, y, r, t + shift) for x, y, r, t in marks]
        self.last_stamp = now
        return shift

    # --- queries -----------------------------------------------------------------------

    def probability(self) -> np.ndarray:
        """Occupancy probability per cell (0.5 = unknown)."""
        return 1.0 / (1.0 + np.exp(-self.logodds))

    def state(self) -> np.ndarray:
        """uint8 per cell: frontiers.UNKNOWN (0), FREE (1) or OCCUPIED (2)."""
        st = np.full(self.shape, UNKNOWN, np.uint8)
        st[self.logodds < self._l_free] = FREE
        st[self.logodds > self._l_occ] = OCCUPIED
        return st

    def occupied(self) -> np.ndarray:
        return self.logodds > self._l_occ

    def free(self) -> np.ndarray:
        return self.logodds < self._l_free

    def unknown(self) -> np.ndarray:
        return ~(self.occupied() | self.free())

    def semantic_layer(self, label: str) -> np.ndarray:
        """The label's confidence layer (read-only view; zeros if never seen)."""
        i = self._labels.get(label)
        if i is None:
            return np.zeros(self.shape, np.float32)
        v = self._semantic[i]
        v.flags.writeable = False
        return v

    def label_cells(self, label: str, threshold: float = 0.5) -> np.ndarray:
        """(n, 2) (row, col) cells whose confidence for `label` is at least threshold."""
        i = self._labels.get(label)
        if i is None:
            return np.empty((0, 2), np.int64)
        return np.argwhere(self._semantic[i] >= threshold)

    def multi_hot(self, threshold: float = 0.5) -> np.ndarray:
        """The paper's M_t: bool (H, W, 2 + K) = [free, obstacle, o_1 .. o_K] (labels
        in self.labels order)."""
        out = np.empty(self.shape + (2 + len(self._labels),), bool)
        out[..., 0] = self.free()
        out[..., 1] = self.occupied()
        for j, label in enumerate(self.labels):
            out[..., 2 + j] = self._semantic[self._labels[label]] >= threshold
        return out

    def _geometry(self) -> GeometryLayers:
        """The derived layers (runtime.mapping.layers), brought up to date: rebuilt after
        a change of shape or an unannounced write, else updated in the changed box."""
        layers = self._layers
        if layers is not None and self._layers_version == self.occupancy_version:
            return layers
        if self._dirty_all or layers is None or layers.shape != self.shape:
            layers = GeometryLayers(self.logodds, self.cfg, self.resolution, self._l_free,
                                    self._l_occ)
            self._layers = layers
            self._layers_epoch += 1
        elif self._dirty is not None:
            layers.update(self.logodds, self._dirty)
        self._dirty = None
        self._dirty_all = False
        self._layers_version = self.occupancy_version
        return layers

    def cost_token(self) -> Tuple[int, int]:
        """Where the cost grid is now, for cost_changes_since (incremental planners)."""
        layers = self._geometry()
        return (self._layers_epoch, layers.seq)

    def cost_changes_since(self, token: Tuple[int, int]) -> Optional[np.ndarray]:
        """(K, 2) (row, col) cells, row-major, whose cost changed since cost_token()
        returned `token`; None when that is unknown (grid rebuilt or grew, journal too
        short, or incremental=False): then diff the whole cost grid."""
        if not self.incremental:
            return None
        layers = self._geometry()
        if token[0] != self._layers_epoch:
            return None
        flat = layers.changes_since(token[1])
        if flat is None:
            return None
        w = self.shape[1]
        return np.stack([flat // w, flat % w], axis=1)

    def traversability(self) -> np.ndarray:
        """Inflated cost grid for the planners (read-only). Incremental mode returns the
        grid's live cost layer: it changes with the map, so copy it to keep a snapshot."""
        if self.incremental:
            return self._geometry().cost
        return self._traversability_full()

    def _traversability_full(self) -> np.ndarray:
        """The cost grid computed over the whole grid (the incremental layer's reference;
        cached until occupancy changes)."""
        if self._cost_cache is not None and self._cost_cache[0] == self.occupancy_version:
            return self._cost_cache[1]
        res = self.resolution
        occ = self.occupied()
        dist = distance_to_occupied(occ) * res
        cost = np.ones(self.shape, np.float64)
        band = self.cfg.cost_falloff
        if band > 0 and self.cfg.cost_scale > 0:
            t = np.clip(1.0 - (dist - self.cfg.inflation_radius) / band, 0.0, 1.0)
            cost += self.cfg.cost_scale * t
        if not self.cfg.plan_through_unknown:
            cost[self.unknown()] = np.inf
        else:
            unk = self.unknown()
            cost[unk] = np.maximum(cost[unk], self.cfg.unknown_cost)
        cost[dist <= self.cfg.inflation_radius] = np.inf
        cost.flags.writeable = False
        self._cost_cache = (self.occupancy_version, cost)
        return cost

    inflated_cost = traversability

    def frontiers(self, min_cells: Optional[int] = None) -> List[FrontierRegion]:
        """Frontier regions (free cells 4-adjacent to unknown ones), largest first."""
        k = self.cfg.frontier_min_cells if min_cells is None else int(min_cells)
        out = []
        if self.incremental:
            # every free cell lies in the box of cells ever touched; one more ring of
            # (unknown) cells around it is all the 4-neighbour test reads
            layers = self._geometry()
            if layers.known is None:
                return out
            h, w = self.shape
            r0, r1, c0, c1 = layers.known
            r0, r1, c0, c1 = max(0, r0 - 1), min(h, r1 + 1), max(0, c0 - 1), min(w, c1 + 1)
            found = [(cells + np.array([r0, c0]), i) for cells, i in
                     extract_frontiers(layers.state[r0:r1, c0:c1], k)]
        else:
            found = extract_frontiers(self.state(), k)
        if not found:
            return out
        # every region's mean and its member nearest the mean, for all regions at once
        # (sums of integer indices are exact, so this is the per-region mean bit for bit)
        sizes = np.array([len(c) for c, _ in found])
        starts = np.concatenate(([0], np.cumsum(sizes)[:-1]))
        allc = np.concatenate([c for c, _ in found]).astype(np.float64)
        means = np.add.reduceat(allc, starts, axis=0) / sizes[:, None]
        d2 = ((allc - np.repeat(means, sizes, axis=0)) ** 2).sum(axis=1)
        hit = np.flatnonzero(d2 == np.repeat(np.minimum.reduceat(d2, starts), sizes))
        _, first = np.unique(np.searchsorted(starts, hit, side="right") - 1,
                             return_index=True)
        nearest = hit[first] - starts
        res, (ox, oy) = self.resolution, self._origin
        for (cells, _), mean, j in zip(found, means.tolist(), nearest.tolist()):
            out.append(FrontierRegion(cells, (float(ox + (mean[1] + 0.5) * res),
                                              float(oy + (mean[0] + 0.5) * res)),
                                      (int(cells[j, 0]), int(cells[j, 1])), int(len(cells))))
        return out

    def reachable_cell(self, point_xy: Tuple[float, float], epsilon: float,
                       robot_xy: Tuple[float, float]) -> Optional[Cell]:
        """Reachable(o): the known-free, traversable cell nearest `point_xy` within
        `epsilon` metres of it that the robot at `robot_xy` can reach; None if none."""
        px, py = float(point_xy[0]), float(point_xy[1])
        rx, ry = float(robot_xy[0]), float(robot_xy[1])
        if not all(math.isfinite(v) for v in (px, py, rx, ry)):
            raise ValueError("reachable_cell needs finite points, got %r and %r"
                             % (point_xy, robot_xy))
        if not (epsilon >= 0 and math.isfinite(epsilon)):
            raise ValueError("epsilon must be a finite distance >= 0, got %r" % (epsilon,))
        start = self.world_to_cell(rx, ry)
        if not self.in_bounds(start):
            return None
        cr = (py - self._origin[1]) / self.resolution
        cc = (px - self._origin[0]) / self.resolution
        if self.incremental:
            return self._reachable_incremental(start, cr, cc, epsilon / self.resolution)
        cost = self._traversability_full()
        key = (self.occupancy_version, start)
        cache = self._reach_cache
        if cache is None or cache[0] != key:
            cache = (key, reachable_mask(cost, start))
            self._reach_cache = cache
        ok = cache[1] & self.free() & np.isfinite(cost)
        return nearest_in_disc(ok, (cr, cc), epsilon / self.resolution)

    def _reachable_incremental(self, start: Cell, cr: float, cc: float, radius: float
                               ) -> Optional[Cell]:
        """reachable_cell on the live layers: the flood from the robot is reused while no
        cell changed passability and the robot stays inside it (a finite-cost start's
        flood is its connected component, the same from any of its cells); only the
        disc around the point is read."""
        layers = self._geometry()
        cost = layers.cost
        key = layers.reach_key
        finite = bool(cost[start] < math.inf)
        if not (key is not None and key[0] == layers.passability_seq and
                (key[1] == start or (key[2] and finite
                                     and layers.reach_stamp[start] == layers.reach_tag))):
            if layers.reach_queue is None:
                layers.reach_queue = np.empty(cost.size, np.int64)
            layers.reach_tag += 1
            if layers.reach_tag >= 2 ** 31 - 1:
                layers.reach_stamp.fill(0)
                layers.reach_tag = 1
            flood_tagged(cost, start[0], start[1], layers.reach_stamp, layers.reach_tag,
                         layers.reach_queue)
            layers.reach_key = (layers.passability_seq, start, finite)
        win = disc_window(self.shape, (cr, cc), radius)
        if win is None:
            return None
        r0, r1, c0, c1 = win
        ok = ((layers.reach_stamp[r0:r1, c0:c1] == layers.reach_tag)
              & (layers.state[r0:r1, c0:c1] == FREE) & np.isfinite(cost[r0:r1, c0:c1]))
        return nearest_in_window(ok, r0, c0, (cr, cc), radius)

    def reachable(self, point_xy: Tuple[float, float], epsilon: float,
                  robot_xy: Tuple[float, float]) -> bool:
        return self.reachable_cell(point_xy, epsilon, robot_xy) is not None

    # --- persistence -------------------------------------------------------------------

    def save(self, path: str) -> None:
        """Write the grid atomically (temp file, fsync, rename) as .npz, with the bump /
        stall marks held (a restarted service would otherwise let the next scans erase
        obstacles only a bump had found, and bump into them again)."""
        blocked = np.asarray(self.blocked_marks, np.float64).reshape(-1, 4)
        with atomic_open(path, "wb") as fh:
            np.savez_compressed(fh, logodds=self.logodds, tref=self._tref,
                                semantic=self._semantic,
                                sem_tref=np.asarray(self._sem_tref, np.float64),
                                labels=np.asarray(self.labels, dtype=str),
                                origin=np.asarray(self._origin),
                                resolution=self.resolution, last_stamp=self.last_stamp,
                                blocked=blocked)

    @classmethod
    def load(cls, path: str, settings: MappingConfig) -> "SemanticGrid":
        """A grid saved by save(); ValueError if the file does not match the settings."""
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except (OSError, ValueError) as exc:
            raise ValueError("cannot read grid file %s: %s" % (path, exc))
        need = {"logodds", "tref", "semantic", "sem_tref", "labels", "origin", "resolution"}
        if not need <= set(data):
            raise ValueError("grid file %s lacks %s" % (path, ", ".join(sorted(need - set(data)))))
        if not math.isclose(float(data["resolution"]), settings.resolution):
            raise ValueError("grid file %s has resolution %g m, settings say %g m"
                             % (path, float(data["resolution"]), settings.resolution))
        g = cls(settings, origin=tuple(data["origin"]))
        g.logodds = data["logodds"].astype(np.float32)
        g._tref = data["tref"].astype(np.float64)
        g._mark = np.zeros(g.logodds.shape, np.int32)
        g._semantic = data["semantic"].astype(np.float32)
        g._sem_tref = [float(v) for v in data["sem_tref"]]
        g._labels = {str(l): i for i, l in enumerate(data["labels"])}
        g.last_stamp = float(data.get("last_stamp", 0.0))
        blocked = np.asarray(data.get("blocked", np.zeros((0, 4))), np.float64)
        if blocked.ndim != 2 or blocked.shape[1] != 4 or not np.all(np.isfinite(blocked)) \
                or np.any(blocked[:, 2] <= 0):
            raise ValueError("grid file %s: blocked marks must be rows of finite (x, y, "
                             "radius > 0, stamp), got an array of shape %s"
                             % (path, blocked.shape))
        if blocked.shape[0]:   # files written before the marks were saved have none
            g.__dict__["_blocked_marks"] = [tuple(float(v) for v in row) for row in blocked]
        return g

    # --- obstacles the LiDAR cannot see (bumps, stalls; used by runtime/nav) ------------

    def mark_blocked(self, x: float, y: float, radius: float, stamp: float) -> int:
        """Mark the disc of `radius` m around world (x, y) occupied: a bump or a stall
        found an obstacle there that the scan plane misses (too low, or overhanging).
        The mark is re-asserted after every scan (reassert_marks) so free-space beams
        passing over the obstacle do not erase it. Returns the cells marked."""
        for v in (x, y, radius, stamp):
            if not math.isfinite(float(v)):
                raise ValueError("mark_blocked needs finite x, y, radius and stamp, got %r"
                                 % ((x, y, radius, stamp),))
        if radius <= 0:
            raise ValueError("mark_blocked radius must be > 0 m, got %r" % (radius,))
        marks = self.__dict__.setdefault("_blocked_marks", [])
        marks.append((float(x), float(y), float(radius), float(stamp)))
        return self._assert_mark(float(x), float(y), float(radius))

    def _assert_mark(self, x: float, y: float, radius: float) -> int:
        self.ensure_contains(x - radius, y - radius, x + radius, y + radius)
        cr = (y - self._origin[1]) / self.resolution
        cc = (x - self._origin[0]) / self.resolution
        rc = max(radius / self.resolution, 0.5)
        h, w = self.shape
        r0, r1 = max(0, int(math.floor(cr - rc))), min(h, int(math.ceil(cr + rc)) + 1)
        c0, c1 = max(0, int(math.floor(cc - rc))), min(w, int(math.ceil(cc + rc)) + 1)
        if r0 >= r1 or c0 >= c1:
            return 0
        rr, kk = np.mgrid[r0:r1, c0:c1]
        disc = (rr + 0.5 - cr) ** 2 + (kk + 0.5 - cc) ** 2 <= rc * rc
        sub = self.logodds[r0:r1, c0:c1]
        changed = disc & (sub < np.float32(self.cfg.l_max))
        sub[disc] = np.float32(self.cfg.l_max)
        if changed.any():  # only this box changed: the derived layers update in place
            self._occupancy_changed((r0, r1, c0, c1))
        return int(disc.sum())

    def reassert_marks(self, stamp: float, hold_s: float) -> int:
        """Re-mark every blocked disc younger than `hold_s` seconds at `stamp`; older
        marks are forgotten (the obstacle may have been moved away: the next scans and
        bumps decide). Returns the marks still held."""
        marks = self.__dict__.get("_blocked_marks", [])
        keep = [m for m in marks if stamp - m[3] <= hold_s]
        self.__dict__["_blocked_marks"] = keep
        for x, y, r, _ in keep:
            self._assert_mark(x, y, r)
        return len(keep)

    @property
    def blocked_marks(self) -> List[Tuple[float, float, float, float]]:
        """(x, y, radius, stamp) of the bump / stall marks held."""
        return list(self.__dict__.get("_blocked_marks", []))
