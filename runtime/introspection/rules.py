"""Rule-based plan repair, the default (and the fallback of LLM repair).

In order: drop the failed anchors (diagnosed unreachable, not found or looping) and the
anchors already reached; take the next-best relay chain from the current anchor among the
top-k of the relay planner whose relays survive subgoal validation (rejected relays are
removed from it), preferring a chain whose first relay is already in the scene graph and
reachable (the paper's "confidence-based anchor scoring" enhancement); widen the search radius when the search is prolonged or no chain is left,
in which case navigation searches for the goal itself.
"""
from __future__ import annotations

import logging
from typing import List, Optional, Sequence

from runtime.introspection.diagnosis import (PROLONGED_SEARCH, Diagnosis, NavTrace,
                                             failed_anchors)
from runtime.introspection.plan import RepairPlan
from runtime.planning.cooccurrence import KnowledgeGraphError
from runtime.planning.relay import RelayPlanner
from runtime.planning.subgoals import SubgoalValidator

log = logging.getLogger(__name__)


def rule_repair(trace: NavTrace, diagnoses: Sequence[Diagnosis], planner: RelayPlanner,
                validator: Optional[SubgoalValidator], widen_factor: float = 1.5,
                extra_exclude: Sequence[str] = ()) -> RepairPlan:
    goal = trace.goal
    failed = failed_anchors(diagnoses, goal)
    reached = [v.label for v in trace.visits if v.outcome == "reached" and v.label != goal]
    exclude = set(failed) | set(reached) | set(extra_exclude)
    plan = RepairPlan("rules", goal, [], dropped=list(failed), diagnoses=list(diagnoses))
    start = trace.current_anchor
    if start is not None and (start not in planner.kg or start == goal):
        start = None
    try:
        chains = planner.chains(goal, start, exclude=exclude)
    except KnowledgeGraphError as exc:
        chains = []
        plan.reasons.append("no relay chain: %s" % exc)
    chosen: Optional[List[str]] = None
    # pass 1 prefers chains whose first relay is already grounded (seen and reachable):
    # the robot can head there now; pass 2 takes any chain with surviving relays
    for grounded_first in ((True, False) if validator is not None else (False,)):
        for c in chains:
            if not c.relays:
                chosen = []
                plan.reasons.append("next-best chain %s: go straight for the goal"
                                    % c.explain())
                break
            if validator is None:
                chosen = list(c.relays)
                plan.reasons.append("next-best chain " + c.explain())
                break
            rep = validator.validate(c.relays, trace.robot_xy, goal=goal)
            if not rep.accepted or (grounded_first and not (rep.decisions[0].ok and
                                                            rep.decisions[0].grounded)):
                continue
            chosen = rep.labels
            plan.validation = rep
            plan.dropped += [d.anchor for d in rep.rejected if d.anchor not in plan.dropped]
            plan.reasons.append("next-best chain %s%s%s" % (
                c.explain(), " (first relay already seen)" if grounded_first else "",
                "" if len(rep.accepted) == len(c.relays) else
                " (kept %s after validation)" % ", ".join(rep.labels)))
            break
        if chosen is not None:
            break
    prolonged = any(d.kind == PROLONGED_SEARCH for d in diagnoses)
    if chosen is None:
        plan.reasons.append("no usable relay chain%s; search for %s directly"
                            % (" avoiding " + ", ".join(sorted(exclude)) if exclude else "",
                               goal))
        chosen = []
    if prolonged or (not chosen and not chains):
        plan.search_radius = trace.search_radius * widen_factor
        plan.reasons.append("widen the search: radius %.2f -> %.2f m"
                            % (trace.search_radius, plan.search_radius))
    plan.chain = chosen
    log.info("rule repair: %s", " -> ".join(plan.anchors))
    return plan
