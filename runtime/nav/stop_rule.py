"""When may the robot declare success? (The evaluation judges it afterwards.)

Only when the goal hypothesis is grounded confidently (seen in at least two frames, since
one frame can carry a look-alike label, with its evidence, misses in clear view counted
against it, still clearly positive), and the robot stands within the success radius
of its estimated centre with room to spare for both uncertainties: the estimate's sigma
and the robot's own pose sigma, each counted twice, plus a fixed margin for a large object
seen by its face (its centre lies behind the face the LiDAR ranged). Where no free cell
comes that near (a bed in mid-room), looser radii follow: one sigma each, then, from close
by and for a goal placed to within REACH_MAX_SIGMA, the fixed margin only.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

from runtime.nav.target_memory import Hypothesis
from runtime.types import Pose

MIN_HITS = 2
MIN_CONFIDENCE = 0.6
CLEAR_SCORE = 0.5
FACE_MARGIN = 0.15
LOOSE_MARGIN = 0.05
REACH_MAX_SIGMA = 0.25


def approach_radius(success_radius: float, h: Hypothesis, pose_sigma: float) -> float:
    """Distance to the estimated centre the approach aims within."""
    slack = FACE_MARGIN + 2.0 * h.sigma + 2.0 * pose_sigma
    return max(0.25, min(success_radius - slack, 0.8 * success_radius))


def loose_radius(success_radius: float, h: Hypothesis, pose_sigma: float) -> float:
    """The radius used when nothing reachable lies within approach_radius (a bed or a
    couch: its centre is farther than that from any free cell): one sigma each."""
    return max(approach_radius(success_radius, h, pose_sigma),
               success_radius - LOOSE_MARGIN - h.sigma - pose_sigma)


def reach_radius(success_radius: float, step: float) -> float:
    """The last radius, for a goal placed to within REACH_MAX_SIGMA (both sigmas) when
    nothing reachable lies within loose_radius: a bed in mid-room, whose side's free cells
    lie its half width plus the inflation (about 0.85 m) from its centre. The fixed margin
    only, and the forward lattice's half step, which the navigator adds back for arrival."""
    return success_radius - LOOSE_MARGIN - 0.5 * step


def grounded(h: Optional[Hypothesis]) -> bool:
    """Confident, seen at least twice, and once clearly (two weak boxes can be two false
    positives projected onto the same furniture: then a third sighting is needed)."""
    if h is None or h.confidence < MIN_CONFIDENCE or h.hits < MIN_HITS:
        return False
    return h.best_score >= CLEAR_SCORE or h.hits >= MIN_HITS + 1


@dataclass(frozen=True)
class StopVerdict:
    declare: bool
    reason: str
    distance: float


def verdict(h: Optional[Hypothesis], pose: Pose, pose_sigma: float,
            success_radius: float, radius: Optional[float] = None) -> StopVerdict:
    if h is None:
        return StopVerdict(False, "goal not seen", math.inf)
    d = math.hypot(h.x - pose.x, h.y - pose.y)
    if not grounded(h):
        return StopVerdict(False, "goal seen %d time(s), confidence %.2f: not grounded yet"
                           % (h.hits, h.confidence), d)
    r = approach_radius(success_radius, h, pose_sigma) if radius is None else radius
    if d > r:
        return StopVerdict(False, "%.2f m from the goal estimate (need <= %.2f m)" % (d, r), d)
    return StopVerdict(True, "goal grounded (%d hits, confidence %.2f) and %.2f m from its "
                       "estimated centre (<= %.2f m allowing sigma %.2f m and pose sigma "
                       "%.2f m)" % (h.hits, h.confidence, d, r, h.sigma, pose_sigma), d)
