"""The oracle-grid variant's map: ground-truth occupancy in the robot's map frame.

The map frame is the robot's start pose (runtime/nav contract), so every cell of a fresh
SemanticGrid is sampled from the ground truth at start.compose(cell centre): a raw
obstacle (anything the robot can hit, uninflated: the grid inflates itself) or a cell
outside the apartment outline is occupied, everything else inside is free. Semantic layers
stay empty: the objects are still unknown, as in the paper's "Static Grid (Oracle)".
"""
from __future__ import annotations

import math

import numpy as np

from runtime.config import Settings
from runtime.mapping.grid import SemanticGrid
from runtime.types import Pose


def oracle_grid(gt, start: Pose, settings: Settings) -> SemanticGrid:
    """A SemanticGrid in the map frame of a robot starting at `start` (world frame)."""
    cfg = settings.mapping
    grid = SemanticGrid(cfg, footprint_radius=settings.robot.radius)
    inv = start.inverse()
    rows, cols = gt.shape
    x0, y0 = gt.origin
    corners = [(x0, y0), (x0 + cols * gt.resolution, y0),
               (x0, y0 + rows * gt.resolution),
               (x0 + cols * gt.resolution, y0 + rows * gt.resolution)]
    mc = [inv.compose(Pose(x, y, 0.0)) for x, y in corners]
    grid.ensure_contains(min(p.x for p in mc), min(p.y for p in mc),
                         max(p.x for p in mc), max(p.y for p in mc))
    h, w = grid.shape
    gx0, gy0 = grid.origin
    mx, my = np.meshgrid(gx0 + (np.arange(w) + 0.5) * grid.resolution,
                         gy0 + (np.arange(h) + 0.5) * grid.resolution)
    c, s = math.cos(start.theta), math.sin(start.theta)
    wx = start.x + c * mx - s * my
    wy = start.y + s * mx + c * my
    r = np.floor((wy - y0) / gt.resolution).astype(np.int64)
    k = np.floor((wx - x0) / gt.resolution).astype(np.int64)
    valid = (r >= 0) & (r < rows) & (k >= 0) & (k < cols)
    rr, kk = np.where(valid, r, 0), np.where(valid, k, 0)
    inside = valid & gt.inside[rr, kk]
    obstacle = inside & gt.obstacle[rr, kk]
    logodds = np.full((h, w), cfg.l_max, np.float32)        # outside: occupied
    logodds[inside & ~obstacle] = cfg.l_min
    grid.logodds = logodds
    grid.version += 1
    return grid


__all__ = ["oracle_grid"]
