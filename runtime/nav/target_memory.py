"""Target memory: where the goal was seen, kept until there is evidence it is not there.

A sighting (an ObjectObservation of the goal label) starts or strengthens a hypothesis:
positions fuse by inverse variance; confidence is a log-odds sum: a detection is strong
evidence (the detector rarely reports a goal that is not there: about +HIT_LOGODDS scaled
by its score), a miss in clear view weak evidence (a visible object is missed often: small
boxes, partial views; -MISS_LOGODDS, less for a goal only seen at a low score), so twelve sightings are not undone by eight misses. A frame
that does not show the goal lowers a hypothesis only when that spot was really visible
from where the camera stood: inside the horizontal AND vertical field of view (an object
on a table is above the view when the robot is close), within the look range, not behind
the first LiDAR return along its bearing, and not behind furniture the scene graph knows
(a table top hides what stands on it or behind it from a camera 12 cm above the floor).
Anything else is "could not see it", which changes nothing. Misses are counted once per
view (camera place and heading): frames from the same spot share their occlusions.

A look-alike is evidence too: a frame that boxes another label of a similar size at the
goal's spot, and not the goal there, reads that object as something else (a detector that
once calls a suitcase a backpack calls it a suitcase in most other frames). Each such
rival reading counts against the hypothesis as a sighting counts for it; a hypothesis
dropped on rival readings keeps them if the goal label shows up there again.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Iterable, List, NamedTuple, Optional, Sequence, Set, Tuple

import numpy as np

from runtime.nav.coverage import free_range_at
from runtime.perception.object_sizes import prior, typical_height
from runtime.types import ObjectObservation, Pose, Scan

# Furniture whose top or body hides objects from a low camera (COCO names).
OCCLUDERS = ("dining table", "bed", "couch", "chair", "desk", "refrigerator", "oven",
             "toilet", "sink", "bench", "potted plant", "tv")
SUPPORT_MIN_Z = 0.15     # an object whose bottom is higher than this stands on something
ELEVATED_MIN_RANGE = 1.6  # closer than this, the support's top hides it from below
PRIOR_LOGODDS = -1.5      # before any sighting
HIT_LOGODDS = 3.0         # a detection at score 1 (scaled by the score)
MISS_LOGODDS = 0.8        # a miss in clear view of a goal seen at score SCORE_REF
SCORE_REF = 0.7
MISS_MIN, MISS_MAX = 0.3, 1.2
SAME_VIEW_M = 0.25        # a miss from within this of an earlier miss's camera ...
SAME_VIEW_RAD = 0.35      # ... and heading is the same view: counted once
RECALL_MAX = 0.5          # a goal remembered from an earlier episode: it may have moved
RECALL_MIN = 0.1          # scene-graph nodes less sure than this are not recalled
RIVAL_SIZE_RATIO = 2.5    # a label within this ratio of the goal's largest dimension could
                          # be the same object (a couch read as a chair; a bed under a
                          # backpack could not)
RIVAL_GATE_M = (0.25, 0.45)  # planar gate (min, max) around the goal's spot for a rival,
RIVAL_GATE_EXTENT = 0.4   # the max at least this share of the goal's largest dimension (a
                          # chair read as a couch is placed a couch's depth behind its face)
RIVAL_DZ_M = 0.3          # ... and at about the same height (a support's centre is lower)


def miss_logodds(h: "Hypothesis") -> float:
    """How much a miss in clear view counts against h. The detector finds an object it
    scored s about in proportion to s, so a miss says little about a goal only ever seen
    at a low score (a small or partly hidden box) and much about one seen clearly: the
    log-odds of missing, -ln(1 - p), with p growing with the best score, scaled so a
    goal seen at SCORE_REF costs MISS_LOGODDS (so does one only recalled, not seen)."""
    best = h.best_score if h.hits > 0 else SCORE_REF

    def weight(score: float) -> float:
        return -math.log(max(1e-3, 1.0 - 0.85 * min(score, 0.99)))
    w = MISS_LOGODDS * weight(best) / weight(SCORE_REF)
    return max(MISS_MIN, min(MISS_MAX, w))


def _extent(label: str) -> float:
    """A label's largest typical dimension (m): height or the footprint's longest side."""
    p = prior(label)
    return max(p.height, p.length or p.width)


def _sigmoid(x: float) -> float:
    return 1.0 / (1.0 + math.exp(-max(-30.0, min(30.0, x))))


@dataclass
class Hypothesis:
    id: int
    x: float
    y: float
    z: float
    sigma: float
    confidence: float
    hits: int = 1
    misses: int = 0
    best_score: float = 0.0
    first_seen: float = 0.0
    last_seen: float = 0.0
    range_source: str = "lidar"
    logodds: float = 0.0
    # camera poses (x, y, theta) of the misses counted: another frame from nearly the
    # same place shows the same occlusion or partial view, so it is not new evidence
    miss_views: List[Tuple[float, float, float]] = field(default_factory=list)
    seen_from: Optional[Tuple[float, float]] = None   # camera (x, y) of the last sighting
    rivals: int = 0       # frames that boxed a look-alike label here and not the goal

    @property
    def xy(self) -> Tuple[float, float]:
        return (self.x, self.y)

    def to_dict(self) -> dict:
        return {"id": self.id, "x": self.x, "y": self.y, "z": self.z, "sigma": self.sigma,
                "confidence": self.confidence, "hits": self.hits, "misses": self.misses,
                "rivals": self.rivals}


class Fused(NamedTuple):
    hit: List[int]        # hypotheses the frame's goal boxes hit
    rivaled: List[int]    # hypotheses at whose spot it boxed a look-alike instead


@dataclass
class VisibilityCheck:
    visible: bool
    reason: str


class TargetMemory:
    def __init__(self, goal: str, hfov: float, vfov: float, camera_z: float,
                 look_range: float, merge_radius: float = 0.6,
                 drop_below: float = 0.08, pitch: float = 0.0) -> None:
        self.goal = goal
        self.hfov = float(hfov)
        self.vfov = float(vfov)
        self.camera_z = float(camera_z)
        self.pitch = float(pitch)   # rad, positive looks down (robot.camera.pitch_deg)
        self.look_range = float(look_range)
        self.merge_radius = float(merge_radius)
        self.drop_below = float(drop_below)
        self.hypotheses: List[Hypothesis] = []
        self.goal_height = typical_height(goal)[0]
        self.goal_extent = _extent(goal)
        self.dropped: List[Hypothesis] = []
        self._read_as_other: Set[int] = set()   # dropped on look-alike readings
        self._next = 1

    def elevation_limits(self) -> Tuple[float, float]:
        """(up, down), rad: how far above and below the horizon the usable view reaches
        (the image's top and bottom rows cut boxes off; a camera pitched down by p sees
        0.4 vfov - p above the horizon and 0.4 vfov + p below it)."""
        return 0.4 * self.vfov - self.pitch, 0.4 * self.vfov + self.pitch

    def elevated(self, h: Hypothesis) -> bool:
        """Does h stand on furniture (its bottom, from the label's typical height, is above
        the floor)? A toilet's or a chair's centre is high, its bottom is not."""
        return h.z - 0.5 * self.goal_height > SUPPORT_MIN_Z

    def recall(self, nodes: Iterable[Tuple[Sequence[float], float, float, float]]
               ) -> List[int]:
        """Hypotheses from where the scene graph remembers the goal (position, sigma,
        confidence and when last seen, per node, from earlier episodes of a long-running
        service or a resumed one): places to
        look first, not sightings. They carry no hits, so the stop rule still needs two
        fresh ones; their confidence is capped at RECALL_MAX and misses in clear view
        lower it as for a goal seen at SCORE_REF."""
        out: List[int] = []
        for pos, sigma, conf, seen in nodes:
            conf = min(float(conf), RECALL_MAX)
            x, y, z = (float(v) for v in pos)
            if not conf >= RECALL_MIN or not all(
                    math.isfinite(v) for v in (x, y, z, float(sigma), float(seen))):
                continue   # unsure, or a corrupt node (NaN would spread through fusion)
            lo = math.log(conf / (1.0 - conf))
            h = Hypothesis(self._next, x, y, z, max(float(sigma), 0.05), conf, 0, 0, 0.0,
                           float(seen), float(seen), "memory", lo)
            self._next += 1
            self.hypotheses.append(h)
            out.append(h.id)
        return out

    def observe(self, observations: Iterable[ObjectObservation], stamp: float,
                camera_xy: Optional[Tuple[float, float]] = None) -> Fused:
        """Fuse the goal's sightings and the frame's look-alike readings; returns the ids
        of the hypotheses they hit and of those read as a look-alike.
        camera_xy: where the camera stood (a view known to show the goal)."""
        observations = list(observations)
        hit: List[int] = []
        for o in observations:
            if o.label != self.goal:
                continue
            x, y, z = (float(v) for v in o.position)
            sig = max(float(o.sigma), 0.05)
            best = self._nearest(self.hypotheses, x, y, sig)
            if best is None:
                best = self._nearest([h for h in self.dropped if h.id in self._read_as_other],
                                     x, y, sig)
                if best is not None:   # read as a look-alike before: its readings stand
                    self.dropped.remove(best)
                    self._read_as_other.discard(best.id)
                    self.hypotheses.append(best)
            if best is None:
                lo = PRIOR_LOGODDS + HIT_LOGODDS * float(o.score)
                best = Hypothesis(self._next, x, y, z, sig, _sigmoid(lo), 1, 0,
                                  float(o.score), stamp, stamp, o.range_source, lo)
                self._next += 1
                self.hypotheses.append(best)
            else:
                v0, v1 = best.sigma ** 2, sig ** 2
                k = v0 / (v0 + v1)
                best.x += k * (x - best.x)
                best.y += k * (y - best.y)
                best.z += k * (z - best.z)
                best.sigma = max(math.sqrt(v0 * v1 / (v0 + v1)), 0.03)
                best.logodds = min(best.logodds + HIT_LOGODDS * float(o.score), 12.0)
                best.confidence = _sigmoid(best.logodds)
                best.hits += 1
                best.best_score = max(best.best_score, float(o.score))
                best.last_seen = stamp
                if o.range_source == "lidar":
                    best.range_source = "lidar"
            if camera_xy is not None:
                best.seen_from = (float(camera_xy[0]), float(camera_xy[1]))
            if best.id not in hit:
                hit.append(best.id)
        return Fused(hit, self._rival_readings(observations, hit))

    def _nearest(self, hyps: Sequence[Hypothesis], x: float, y: float, sig: float
                 ) -> Optional[Hypothesis]:
        best, bd = None, math.inf
        for h in hyps:
            d = math.hypot(h.x - x, h.y - y)
            if d <= max(self.merge_radius, 2.0 * math.hypot(h.sigma, sig)) and d < bd:
                best, bd = h, d
        return best

    def lookalike(self, label: str) -> bool:
        """Could a box of `label` be the goal under another name (a similar size)?"""
        if label == self.goal:
            return False
        a, b = _extent(label), self.goal_extent
        return max(a, b) <= RIVAL_SIZE_RATIO * min(a, b)

    def _rival_readings(self, observations: Sequence[ObjectObservation],
                        hit: Sequence[int]) -> List[int]:
        """Lower each hypothesis not hit in this frame at whose spot the frame boxed a
        look-alike label: once per frame, by what a sighting at its score adds. Returns
        their ids."""
        out: List[int] = []
        lo, hi = RIVAL_GATE_M
        hi = max(hi, RIVAL_GATE_EXTENT * self.goal_extent)
        rivals = [o for o in observations if self.lookalike(o.label)]
        for h in list(self.hypotheses) if rivals else ():
            if h.id in hit:
                continue
            score = 0.0
            for o in rivals:
                x, y, z = (float(v) for v in o.position)
                gate = max(lo, min(hi, 2.0 * math.hypot(h.sigma, float(o.sigma))))
                if math.hypot(h.x - x, h.y - y) <= gate and abs(h.z - z) <= RIVAL_DZ_M:
                    score = max(score, float(o.score))
            if score <= 0.0:
                continue
            h.rivals += 1
            out.append(h.id)
            h.logodds -= HIT_LOGODDS * score
            h.confidence = _sigmoid(h.logodds)
            if h.confidence < self.drop_below and h.rivals > h.hits:
                self._drop(h)
                self._read_as_other.add(h.id)
        return out

    def visibility(self, h: Hypothesis, camera: Pose, scan: Optional[Scan],
                   lidar_pose: Optional[Pose],
                   occluders: Sequence[Tuple[float, float]] = ()) -> VisibilityCheck:
        """Could the camera at `camera` have seen hypothesis h (and so missed it)?"""
        dx, dy = h.x - camera.x, h.y - camera.y
        d = math.hypot(dx, dy)
        if d > self.look_range:
            return VisibilityCheck(False, "beyond the look range (%.1f m)" % d)
        if d < 0.35:
            return VisibilityCheck(False, "too close to frame")
        rel = math.atan2(dy, dx) - camera.theta
        rel = (rel + math.pi) % (2 * math.pi) - math.pi
        if abs(rel) > 0.4 * self.hfov:  # the edges of the image truncate boxes
            return VisibilityCheck(False, "outside the horizontal field of view")
        up, down = self.elevation_limits()
        if not -down <= math.atan2(h.z - self.camera_z, d) <= up:
            return VisibilityCheck(False, "outside the vertical field of view")
        if self.elevated(h) and d < ELEVATED_MIN_RANGE:
            return VisibilityCheck(False, "on a support, hidden by its top from this close")
        if scan is not None and lidar_pose is not None:
            free = float(free_range_at(scan, lidar_pose, np.array([math.atan2(dy, dx)]),
                                       camera)[0])
            if free < d - max(0.3, 2.0 * h.sigma):
                return VisibilityCheck(False, "behind a LiDAR return at %.2f m" % free)
        for ox, oy in occluders:
            # furniture between the camera and the spot, near the line of sight
            t = ((ox - camera.x) * dx + (oy - camera.y) * dy) / max(d * d, 1e-9)
            if 0.0 < t < 1.0 and d * (1.0 - t) > 0.25:
                px, py = camera.x + t * dx, camera.y + t * dy
                if math.hypot(ox - px, oy - py) < 0.5:
                    return VisibilityCheck(False, "behind furniture at (%.1f, %.1f)" % (ox, oy))
        return VisibilityCheck(True, "in view")

    def missed(self, camera: Pose, scan: Optional[Scan], lidar_pose: Optional[Pose],
               hit_ids: Sequence[int], stamp: float,
               occluders: Sequence[Tuple[float, float]] = ()) -> List[int]:
        """Lower the hypotheses that were visible in this frame but not detected; drop
        those that fall below drop_below after several such misses. Returns their ids."""
        out = []
        for h in list(self.hypotheses):
            if h.id in hit_ids:
                continue
            if not self.visibility(h, camera, scan, lidar_pose, occluders).visible:
                continue
            if any(math.hypot(camera.x - x, camera.y - y) < SAME_VIEW_M and
                   abs((camera.theta - t + math.pi) % (2 * math.pi) - math.pi) < SAME_VIEW_RAD
                   for x, y, t in h.miss_views):
                continue
            h.miss_views.append((camera.x, camera.y, camera.theta))
            h.logodds -= miss_logodds(h)
            h.confidence = _sigmoid(h.logodds)
            h.misses += 1
            out.append(h.id)
            if h.confidence < self.drop_below and h.misses >= 3:
                self._drop(h)
        return out

    @staticmethod
    def rank(h: Hypothesis) -> Tuple[float, int, float, int]:
        """Order of hypotheses: confidence times (capped) sightings, then sightings, then
        confidence (recalled ones have no sightings)."""
        return (h.confidence * min(h.hits, 3), h.hits, h.confidence, -h.id)

    def best(self) -> Optional[Hypothesis]:
        if not self.hypotheses:
            return None
        return max(self.hypotheses, key=self.rank)

    def _drop(self, h: Hypothesis) -> None:
        self.hypotheses.remove(h)
        self.dropped.append(h)

    def forget(self, hid: int) -> None:
        for h in list(self.hypotheses):
            if h.id == hid:
                self._drop(h)
