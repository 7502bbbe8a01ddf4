"""The Navigator: an explicit state machine that picks what the robot does next.

States (each decision names one and says why):
  look_around   rotate in place to survey (at start, on reaching a relay)
  approach      the goal was seen: drive to within the approach radius of its estimate
  face          near the goal: turn so the camera looks at it (verification)
  declare       the stop rule holds: stop and declare success
  go_to_relay   head for a relay anchor the relay policy chose
  explore       head for the exploration goal (or take a random-walk step)
  recover       back off after repeated bumps / stalls, apply an introspection repair
  give_up       nothing left to explore or try

Hysteresis: a relay or exploration goal is kept until it is reached, fails (more primitives
than GOAL_STEP_LIMIT, or GOAL_STEPS_PER_M per metre of a long trip), loses most of its
value, or a new candidate beats it by SWITCH_FACTOR and going there first still pays
(exploration.detour_pays); the approach is kept while the goal hypothesis lives. The
navigator only decides; the episode executes and senses.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Set, Tuple

import numpy as np

from runtime.nav import stop_rule
from runtime.nav.exploration import ExploreGoal, detour_pays
from runtime.nav.relay_policy import RelayChoice
from runtime.nav.target_memory import ELEVATED_MIN_RANGE, Hypothesis
from runtime.types import Pose, wrap_angle

LOOK_AROUND = "look_around"
APPROACH = "approach"
FACE = "face"
DECLARE = "declare"
GO_TO_RELAY = "go_to_relay"
EXPLORE = "explore"
RECOVER = "recover"
GIVE_UP = "give_up"
STATES = (LOOK_AROUND, APPROACH, FACE, DECLARE, GO_TO_RELAY, EXPLORE, RECOVER, GIVE_UP)

SWITCH_FACTOR = 1.6      # a new exploration goal must beat the current one by this
KEEP_FRACTION = 0.35     # drop the current goal when it keeps less of its utility
REACHED_M = 0.25         # an exploration goal this close is reached
RELAY_REACHED_M = 1.0    # within this of a relay anchor: reached, look around
GOAL_STEP_LIMIT = 80     # primitives towards one goal without reaching it: it failed
GOAL_STEPS_PER_M = 20    # ... or this many per metre of its path when chosen, if more
RECHOOSE_EVERY = 4       # primitives between re-evaluations of an exploration goal
FACE_TOLERANCE = 0.30    # fraction of the horizontal fov off-axis that still counts faced
VERIFY_FRAMES = 3        # frames at the goal before a miss counts against declaring
SIGHTING_FRAMES = 6      # frames facing a single sighting before it is parked
SURE_HITS, SURE_CONFIDENCE = 3, 0.9   # a goal this established may be declared unseen
SEEN_FROM_M = 0.3        # this near the camera spot of the last sighting: at that view
SURVEY_SPOT_M = 0.3      # this near where a survey was cut short: resume it there
PARK_STEPS = 60          # primitives on one hypothesis without a new hit: park it
RECALL_PARK_STEPS = 150  # ... one only recalled (a goal remembered across the apartment)
VIEW_BAND = 1.0          # m: the view ring of an ungrounded goal is [lo, lo + VIEW_BAND]
CLOSE_IN_M = 1.5         # a goal with no reachable cell near it yet: get this close first
RETRY_STEPS = 10         # primitives between two failed approaches to one goal that count
LOOK_AGAIN = 1           # sweeps of the whole map again once all of it was looked at


@dataclass
class Decision:
    state: str
    reason: str
    goal_cell: Optional[Tuple[int, int]] = None
    goal_xy: Optional[Tuple[float, float]] = None
    face_xy: Optional[Tuple[float, float]] = None      # turn towards this (face / look)
    rotate: float = 0.0                                # look_around: rotate by this
    alternatives: List[Dict[str, Any]] = field(default_factory=list)
    target: Optional[str] = None                       # what the goal is (label / kind)


class Navigator:
    def __init__(self, settings: Any, explorer: Any, relays: Any, memory: Any,
                 hfov: float) -> None:
        self.settings = settings
        self.nav = settings.nav
        self._view: Any = None   # (ctx, blacklist, the explorer's choice for them)
        self.explorer = explorer
        self.relays = relays
        self.memory = memory
        self.hfov = hfov
        self.state = LOOK_AROUND
        self.look_left = self._look_count()
        self.survey_xy: Optional[Tuple[float, float]] = None   # where the survey stands
        self.explore_goal: Optional[ExploreGoal] = None
        self.explore_value0 = 0.0
        self.relay: Optional[RelayChoice] = None
        self.goal_steps = 0               # primitives spent on the current goal
        self.verify_frames = 0
        self.approach_failures: Dict[int, int] = {}
        self._failed_at: Dict[int, int] = {}   # hypothesis id -> primitive of its last failure
        self.closed_in: Set[int] = set()       # hypotheses the robot came CLOSE_IN_M near
        self.primitives = 0                    # executed in the episode
        self.recover_left = 0
        self.retries = 0                  # blacklist resets before giving up
        self.looks_again = 0              # second sweeps of an all-looked-at map
        # hypotheses set aside until a new sighting: id -> hits when parked (a goal that
        # cannot be confirmed from where the robot can stand must not hold it forever)
        self.parked: Dict[int, int] = {}
        self.events: List[Dict[str, Any]] = []        # for the trace (the episode drains)
        self.unparked_all = False
        self._goal_mark: Tuple[int, int] = (-1, -1)   # (hypothesis id, hits) being pursued
        self._goal_mark_steps = 0

    def _survey_step(self, what: str, pose: Pose, target: Optional[str] = None) -> Decision:
        """One more look step of the survey in progress (the first one notes where it
        stands)."""
        if self.survey_xy is None:
            self.survey_xy = (pose.x, pose.y)
        self.state = LOOK_AROUND
        self.look_left = max(0, self.look_left - 1)
        return Decision(LOOK_AROUND, "%s: %d view(s) left" % (what, self.look_left),
                        rotate=math.radians(self.nav.look_step_deg), target=target)

    def _look_count(self) -> int:
        step = self.nav.look_step_deg
        return max(0, int(round(360.0 / step)) - 1)

    def start_look_around(self) -> None:
        self.state = LOOK_AROUND
        self.look_left = self._look_count()
        self.survey_xy = None

    def _at_survey_spot(self, pose: Pose) -> bool:
        """Still where a survey cut short stood (it turned to face a sighting there)."""
        return self.survey_xy is not None and math.hypot(
            self.survey_xy[0] - pose.x, self.survey_xy[1] - pose.y) <= SURVEY_SPOT_M

    def start_recover(self) -> None:
        self.state = RECOVER
        self.recover_left = 1

    def spent(self) -> None:
        """One primitive was executed towards the current goal."""
        self.goal_steps += 1
        self.primitives += 1
        if self.state in (APPROACH, FACE):
            self._goal_mark_steps += 1

    def park(self, h: Hypothesis, why: str) -> None:
        """Set h aside until it is seen again (then it is pursued afresh)."""
        self.parked[h.id] = h.hits
        self.verify_frames = 0
        self.events.append({"kind": "park", "hypothesis": h.id, "xy": [h.x, h.y],
                            "hits": h.hits, "reason": why})

    def _approach_failed(self, h: Hypothesis, why: str) -> None:
        """Count a failed approach to h; the third drops it from memory (traced). Failures
        count at most once per RETRY_STEPS primitives: decided again with an unchanged
        map, an approach fails again, and three decisions in a row are not three tries
        (the map around a large goal grows while the robot explores beside it)."""
        last = self._failed_at.get(h.id)
        if last is not None and self.primitives - last < RETRY_STEPS:
            return
        self._failed_at[h.id] = self.primitives
        n = self.approach_failures.get(h.id, 0) + 1
        self.approach_failures[h.id] = n
        if n >= 3:
            self.memory.forget(h.id)
            self.events.append({"kind": "forget", "hypothesis": h.id, "xy": [h.x, h.y],
                                "hits": h.hits, "reason": why})

    def active_hypothesis(self) -> Optional[Hypothesis]:
        """The best goal hypothesis that is not parked (a new hit unparks)."""
        best = None
        for h in self.memory.hypotheses:
            if h.id in self.parked:
                if h.hits <= self.parked[h.id]:
                    continue
                del self.parked[h.id]
            if best is None or self.memory.rank(h) > self.memory.rank(best):
                best = h
        if best is not None:
            mark = (best.id, best.hits)
            if mark != self._goal_mark:
                self._goal_mark = mark
                self._goal_mark_steps = 0
            elif self._goal_mark_steps > (PARK_STEPS if best.hits else RECALL_PARK_STEPS):
                self.park(best, "%d primitives without a new sighting"
                          % self._goal_mark_steps)
                return self.active_hypothesis()
        return best

    def _new_goal(self) -> None:
        self.goal_steps = 0

    # --- the decision -------------------------------------------------------------

    def _best_view(self, ctx: Any) -> Any:
        """The explorer's choice for this decision: computed once per context and
        blacklist (a relay's rival and the exploration step ask the same question)."""
        banned = tuple(self.explorer.blacklist)
        if self._view is None or self._view[0] is not ctx or self._view[1] != banned:
            pose = ctx.pose
            self._view = (ctx, banned, self.explorer.choose(
                ctx.grid, ctx.looked, ctx.dist, (pose.x, pose.y), ctx.prior_at,
                self.nav.forward_step, ctx.turns(), ctx.room_weight, ctx.room_done))
        return self._view[2]

    def decide(self, ctx: Any) -> Decision:
        pose = ctx.pose
        h = self.active_hypothesis()
        if self.state == RECOVER and self.recover_left > 0:
            self.recover_left -= 1
            return Decision(RECOVER, "back off after repeated failed primitives",
                            rotate=math.pi)
        # a goal only recalled from an earlier episode waits for the survey: the survey
        # is cheap, and the goal may have moved into view or out of it
        surveying = self.state == LOOK_AROUND and self.look_left > 0
        if h is not None and not (surveying and h.hits == 0):
            d = self._goal_decision(ctx, h)
            if d is not None:
                return d
        self.verify_frames = 0
        if self.state == LOOK_AROUND and self.look_left > 0:
            return self._survey_step("survey", pose)
        if self.look_left > 0 and self._at_survey_spot(pose):
            # a sighting cut the survey short and came to nothing from where it stood
            return self._survey_step("survey (resumed)", pose)
        # a relay in progress (hysteresis: kept until reached or failed)
        if self.relay is not None:
            r = self.relay
            dist = math.hypot(r.xy[0] - pose.x, r.xy[1] - pose.y)
            at_cell = math.hypot(*(np.subtract(ctx.grid.cell_to_world(*r.cell),
                                               (pose.x, pose.y))))
            if dist <= RELAY_REACHED_M or at_cell <= REACHED_M:
                self.relays.reached(r)
                ctx.visit(r.label, "reached", r.xy)
                self.relay = None
                self.start_look_around()
                return self._survey_step("reached relay %s: look around" % r.label, pose,
                                         target=r.label)
            if self.goal_steps > GOAL_STEP_LIMIT or not math.isfinite(
                    float(ctx.dist[r.cell])):
                self.relays.unreachable(r)
                ctx.visit(r.label, "unreachable", r.xy)
                self.relay = None
            else:
                return Decision(GO_TO_RELAY, "continue to relay %s (%s)" % (r.label, r.reason),
                                r.cell, r.xy, target=r.label)
        choice = self.relays.choose(ctx.grid, (pose.x, pose.y), ctx.dist, ctx.view_gain)
        if choice is not None and self.relays.policy == "scored":
            # a scored relay competes with the best exploration goal in the same units
            rival = self._best_view(ctx)
            if rival is not None and rival.utility > choice.score:
                choice = None
        if choice is not None:
            self.relay = choice
            self._new_goal()
            self.explore_goal = None
            self.state = GO_TO_RELAY
            return Decision(GO_TO_RELAY, "relay %s: %s" % (choice.label, choice.reason),
                            choice.cell, choice.xy, alternatives=choice.alternatives,
                            target=choice.label)
        return self._explore(ctx)

    def view_ring(self, h: Hypothesis) -> Tuple[float, float]:
        """Planar distances from which the camera can frame h: its centre inside the
        usable vertical field of view, and far enough that the top of its support does not
        hide it (target_memory's visibility rules), up to VIEW_BAND farther."""
        m = self.memory
        up, down = m.elevation_limits()
        dz = h.z - m.camera_z
        lo = 0.6
        if dz > 0.0:
            lo = max(lo, dz / math.tan(up)) if up > 0.0 else m.look_range
        elif dz < 0.0:
            lo = max(lo, -dz / math.tan(down)) if down > 0.0 else m.look_range
        if m.elevated(h):   # (+ the camera's offset ahead of the robot's centre)
            lo = max(lo, ELEVATED_MIN_RANGE + 0.15)
        lo = min(lo, 0.8 * m.look_range)
        return lo, min(m.look_range, lo + VIEW_BAND)

    def _verify_decision(self, ctx: Any, h: Hypothesis) -> Optional[Decision]:
        """An ungrounded sighting: go where the camera can frame it, face it and look.
        A second sighting grounds it; misses in clear view drop it (target memory); a
        spot that cannot be seen from the ring parks it until it is seen again."""
        pose = ctx.pose
        lo, hi = self.view_ring(h)
        slack = 0.5 * self.nav.forward_step
        d = math.hypot(h.x - pose.x, h.y - pose.y)
        fresh = _seen_in_last_frame(h, ctx)
        seen = h.seen_from
        at_seen = seen is not None and math.hypot(seen[0] - pose.x, seen[1] - pose.y) <= \
            SEEN_FROM_M
        if fresh or at_seen or lo - slack <= d <= hi + slack:
            # where it was seen from (or seen a frame ago): no better view is known
            off = wrap_angle(math.atan2(h.y - pose.y, h.x - pose.x) - pose.theta)
            if abs(off) > self._face_tolerance():
                self.state = FACE
                return Decision(FACE, "sighting %.2f m away (1 of %d hits needed): turn to "
                                "face it (%.0f deg)" % (d, stop_rule.MIN_HITS,
                                                         math.degrees(off)),
                                face_xy=h.xy, target=self.memory.goal)
            visible = ctx.can_see(h)
            if not visible.visible and not (fresh or at_seen) and self.verify_frames == 0:
                self.park(h, "cannot be seen from the view ring (%s)" % visible.reason)
                return None
            again = self._look_again(h, SIGHTING_FRAMES, "facing the sighting from %.2f m" % d)
            if again is not None:
                return again
            self.park(h, "faced from %.2f m, not seen again in %d frames"
                      % (d, SIGHTING_FRAMES))
            return None
        self.verify_frames = 0
        cell = None
        if seen is not None:   # back to the view that showed it, when reachable
            c = ctx.grid.world_to_cell(*seen)
            if ctx.grid.in_bounds(c) and ctx.grid.free()[c] and np.isfinite(ctx.dist[c]):
                cell = c
        if cell is None:
            cell = ctx.cell_near(h.xy, hi, inner=lo)
        if cell is None:
            cell = ctx.cell_near(h.xy, hi)
        if cell is None:
            self.park(h, "no reachable cell within %.1f m of the sighting" % hi)
            return None
        return self._approach(ctx, h, cell, "goal sighted once (conf %.2f, sigma %.2f m) "
                              "%.2f m away: go to a view %.1f-%.1f m from it"
                              % (h.confidence, h.sigma, d, lo, hi))

    def _approach(self, ctx: Any, h: Hypothesis, cell: Tuple[int, int],
                  reason: str) -> Decision:
        """Drive to `cell` for hypothesis h (the approach keeps its goal while h lives)."""
        if self.state != APPROACH:
            self._new_goal()
        self.state = APPROACH
        self.relay = None
        self.explore_goal = None
        return Decision(APPROACH, reason, cell, ctx.grid.cell_to_world(*cell), face_xy=h.xy,
                        target=self.memory.goal)

    def _look_again(self, h: Hypothesis, limit: int, what: str) -> Optional[Decision]:
        """Another frame facing h (frames cost no primitive), up to `limit` in a row; None
        (and the count reset) once they are used up."""
        self.verify_frames += 1
        if self.verify_frames > limit:
            self.verify_frames = 0
            return None
        self.state = FACE
        return Decision(FACE, "%s: look again (%d/%d)" % (what, self.verify_frames, limit),
                        face_xy=h.xy, target=self.memory.goal)

    def _face_tolerance(self) -> float:
        # with coarse rotations, within half a step is as faced as it gets
        return max(FACE_TOLERANCE * self.hfov,
                   0.5 * math.radians(self.nav.look_step_deg) + math.radians(1.0))

    def _goal_decision(self, ctx: Any, h: Hypothesis) -> Optional[Decision]:
        if not stop_rule.grounded(h):
            return self._verify_decision(ctx, h)
        pose = ctx.pose
        sr = self.nav.success_radius
        r = stop_rule.approach_radius(sr, h, ctx.pose_sigma)
        cell = ctx.cell_near(h.xy, r)
        if cell is None:  # a large object: its centre is farther from any free cell
            r = stop_rule.loose_radius(sr, h, ctx.pose_sigma)
            cell = ctx.cell_near(h.xy, r)
        close = math.hypot(h.x - pose.x, h.y - pose.y) <= \
            CLOSE_IN_M + 0.5 * self.nav.forward_step
        # once closed in, the goal's surroundings are in the map: stay "close" for it, or
        # a path to its side that first leads away flips the approach back to closing
        # in at every step across the CLOSE_IN_M circle
        if close:
            self.closed_in.add(h.id)
        close = close or h.id in self.closed_in
        if cell is None and close and h.sigma + ctx.pose_sigma <= stop_rule.REACH_MAX_SIGMA:
            # from close by its surroundings are mapped: a well-placed large object
            r = stop_rule.reach_radius(sr, self.nav.forward_step)
            cell = ctx.cell_near(h.xy, r)
        # the lattice of forward steps ends within half a step of the chosen cell
        arrive = r + 0.5 * self.nav.forward_step
        v = stop_rule.verdict(h, pose, ctx.pose_sigma, sr, arrive)
        if v.distance <= arrive:
            bearing = math.atan2(h.y - pose.y, h.x - pose.x)
            off = wrap_angle(bearing - pose.theta)
            if abs(off) > self._face_tolerance():
                self.state = FACE
                return Decision(FACE, "near the goal (%.2f m): turn to face it (%.0f deg)"
                                % (v.distance, math.degrees(off)), face_xy=h.xy,
                                target=self.memory.goal)
            fresh = _seen_in_last_frame(h, ctx)
            visible = ctx.can_see(h)
            if v.declare and (fresh or not visible.visible):
                self.state = DECLARE
                self.verify_frames = 0
                return Decision(DECLARE, v.reason + ("; seen from here" if fresh else
                                                     "; cannot be seen from here (%s)"
                                                     % visible.reason),
                                goal_xy=h.xy, target=self.memory.goal)
            # faced, in view, but not seen in the latest frame: look again (frames cost
            # no primitive); a wrong estimate collects misses
            if not visible.visible and not v.declare:
                self.park(h, "near it but cannot see it (%s)" % visible.reason)
                return None
            again = self._look_again(h, VERIFY_FRAMES, "facing the goal estimate, %s" % (
                "not seen in the last frame" if v.declare else v.reason))
            if again is not None:
                return again
            if v.declare and h.hits >= SURE_HITS and h.confidence >= SURE_CONFIDENCE:
                # seen clearly and often before, poorly framed from this spot (frames
                # from one spot count as one miss: they share the occlusion)
                self.state = DECLARE
                return Decision(DECLARE, v.reason + "; not seen in the last %d frames from "
                                "here, seen %d times before" % (VERIFY_FRAMES, h.hits),
                                goal_xy=h.xy, target=self.memory.goal)
            self.park(h, "faced from %.2f m, not seen again in %d frames" % (v.distance,
                                                                           VERIFY_FRAMES))
            return None
        # approach: the reachable cell within the radius nearest by path
        if cell is None and not close:
            # seen from afar, its surroundings not mapped yet: close in and judge again
            near = ctx.cell_near(h.xy, CLOSE_IN_M)
            if near is not None:
                return self._approach(ctx, h, near, "goal seen (%d hits, conf %.2f) %.2f m "
                                      "away, no reachable cell within %.2f m of it yet: "
                                      "close in to <= %.2f m" % (h.hits, h.confidence,
                                                                 v.distance, r, CLOSE_IN_M))
        if cell is None:
            self._approach_failed(h, "no reachable cell within %.2f m of it" % r)
            return None
        return self._approach(ctx, h, cell, "goal seen (%d hits, conf %.2f, sigma %.2f m) "
                              "%.2f m away: approach to <= %.2f m"
                              % (h.hits, h.confidence, h.sigma, v.distance, r))

    def _explore(self, ctx: Any) -> Decision:
        pose = ctx.pose
        if self.explorer.policy == "random-walk":
            self.state = EXPLORE
            return Decision(EXPLORE, "random walk", target="random-walk")
        cur = self.explore_goal
        keep = None
        if cur is not None:
            reached = math.hypot(cur.xy[0] - pose.x, cur.xy[1] - pose.y) <= REACHED_M
            if reached:
                self.explorer.forbid(cur.xy, 0.3)
            elif self.goal_steps > max(GOAL_STEP_LIMIT, GOAL_STEPS_PER_M * cur.path):
                # a long trip (the next room down a hallway) is allowed its length
                self.explorer.forbid(cur.xy, 0.5)
            elif self.goal_steps % RECHOOSE_EVERY and np.isfinite(ctx.dist[cur.cell]):
                # between re-evaluations the goal stands (hysteresis; and the whole-map
                # gain and utility are the costliest part of a decision)
                self.state = EXPLORE
                return Decision(EXPLORE, "continue exploring towards (%.1f, %.1f)" % cur.xy,
                                cur.cell, cur.xy, target=cur.kind)
            else:
                if self.explorer.policy == "nearest":
                    st = ctx.grid.state()
                    still = bool(_is_frontier(st, cur.cell)) and np.isfinite(ctx.dist[cur.cell])
                    keep = cur if still else None
                else:
                    u = self.explorer.utility_of(ctx.grid, ctx.looked, ctx.dist, cur,
                                                 cur.prior, weight=ctx.room_weight)
                    if u >= KEEP_FRACTION * self.explore_value0:
                        keep = cur
                        cur_u = u
        new = self._best_view(ctx)
        if keep is not None and new is not None and self.explorer.policy == "semantic":
            if new.utility > SWITCH_FACTOR * cur_u and new.cell != keep.cell and (
                    new.kind != "view" or self._detour_pays(ctx, keep, cur_u, new)):
                keep = None
        if keep is not None:
            self.state = EXPLORE
            return Decision(EXPLORE, "continue exploring towards (%.1f, %.1f)" % keep.xy,
                            keep.cell, keep.xy, target=keep.kind)
        if new is None and self.explorer.blacklist and self.retries < 2:
            # everything left was blacklisted: the map has changed since, try them again
            self.retries += 1
            self.explorer.blacklist = []
            new = self._best_view(ctx)
        if new is None and self.parked and not self.unparked_all:
            self.unparked_all = True   # once: a sighting that fails again ends it
            # nothing left to explore: the sightings set aside are all that is left
            for hid in list(self.parked):
                self.events.append({"kind": "unpark", "hypothesis": hid,
                                    "reason": "nothing left to explore"})
            self.parked.clear()
            self._goal_mark = (-1, -1)
            h = self.active_hypothesis()
            if h is not None:
                d = self._goal_decision(ctx, h)
                if d is not None:
                    return d
        if new is None and self.explorer.policy == "semantic" and \
                self.looks_again < LOOK_AGAIN:
            # every mapped floor cell has been looked at and the goal was not boxed: the
            # detector misses (a far or partly framed object), so sweep the map once more
            # while the budget lasts rather than stop
            self.looks_again += 1
            ctx.look_again()
            self._view = None
            self.explorer.blacklist = []
            self.events.append({"kind": "look_again", "reason": "everything looked at, "
                                "goal not found: sweep again"})
            new = self._best_view(ctx)
        if new is None and self.look_left > 0:
            # a survey cut short by a sighting that came to nothing (in the first frames
            # the map is one scan deep: no cell is free yet, so nothing to approach or
            # explore): finish it before the map is judged explored
            return self._survey_step("survey (resumed)", pose)
        if new is None:
            self.state = GIVE_UP
            return Decision(GIVE_UP, "nothing left to explore: no reachable %s"
                            % ("frontier" if self.explorer.policy == "nearest" else
                               "unseen floor or frontier"))
        if new.kind == "turn":
            self.state = EXPLORE
            return Decision(EXPLORE, "turn %+.0f deg to look at %.1f m2 of unseen floor"
                            % (math.degrees(new.turn), new.gain), rotate=new.turn,
                            alternatives=new.alternatives, target="turn")
        self.explore_goal = new
        self.explore_value0 = new.utility
        self._new_goal()
        self.state = EXPLORE
        return Decision(EXPLORE, "explore (%.1f, %.1f): gain %.1f m2, path %.1f m, prior %.2f"
                        % (new.xy + (new.gain, new.path, new.prior)), new.cell, new.xy,
                        alternatives=new.alternatives, target=new.kind)

    def _detour_pays(self, ctx: Any, cur: ExploreGoal, cur_u: float,
                     new: ExploreGoal) -> bool:
        """Switch to `new` only if going there first and then on to the current goal
        yields more per primitive than the current goal alone: a near patch that lies the
        other way from a long trip then waits (val s1006-chair-02 left the trip to the
        unentered kitchen for patch after patch of a room it had seen most of)."""
        r, c = cur.cell
        return detour_pays(cur_u, float(ctx.dist[r, c]), new,
                           float(ctx.dist_from(new.cell)[r, c]), self.nav.forward_step)

    def goal_failed(self, decision: Decision) -> None:
        """The planner found no way to the decision's goal: never choose it again."""
        if decision.state == EXPLORE and self.explore_goal is not None:
            self.explorer.forbid(self.explore_goal.xy, 0.5)
            self.explore_goal = None
        elif decision.state == GO_TO_RELAY and self.relay is not None:
            self.relays.unreachable(self.relay)
            self.relay = None
        elif decision.state == APPROACH:
            h = self.active_hypothesis()
            if h is not None:
                self._approach_failed(h, "no plan to it")


def _seen_in_last_frame(h: Hypothesis, ctx: Any) -> bool:
    """The last frame hit the goal (a recalled goal, never hit, has its old stamp only)."""
    return h.hits > 0 and h.last_seen >= ctx.last_frame_stamp - 1e-9


def _is_frontier(state: np.ndarray, cell: Tuple[int, int]) -> bool:
    r, c = cell
    h, w = state.shape
    if state[r, c] != 1:
        return False
    for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        rr, cc = r + dr, c + dc
        if 0 <= rr < h and 0 <= cc < w and state[rr, cc] == 0:
            return True
    return False
