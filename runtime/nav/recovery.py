"""Recovery: turn an introspection RepairPlan into changes of the running episode.

When introspection is enabled (introspection.enabled, rules or LLM) and the loop sees a
failure pattern (no progress for introspection.prolonged_search_steps primitives, a relay
found unreachable, the same anchor visited again), it builds a NavTrace from what it knows
and asks runtime.introspection for a RepairPlan. Applying it never touches the map, the
scene graph or the pose, and never re-executes finished steps: dropped anchors are banned
from the relay policy, the revised chain becomes its preferred order, an empty chain means
re-explore (the current relay is abandoned), and a widened search radius widens the area
counted as "near" an anchor.
"""
from __future__ import annotations

import logging
from typing import Any, List, Optional

from runtime.introspection.diagnosis import NavTrace

log = logging.getLogger(__name__)

COOLDOWN_STEPS = 40     # primitives between two repairs


class Recovery:
    def __init__(self, settings: Any, symbolic: Any) -> None:
        self.cfg = settings.introspection
        self.symbolic = symbolic
        self.enabled = bool(self.cfg.enabled)
        self.last_step = -COOLDOWN_STEPS
        self.repairs: List[Any] = []
        self.search_radius = 2.0

    def due(self, step: int, steps_since_progress: int, new_failure: bool) -> bool:
        if not self.enabled or step - self.last_step < COOLDOWN_STEPS:
            return False
        return new_failure or steps_since_progress >= self.cfg.prolonged_search_steps

    def repair(self, trace: NavTrace, step: int) -> Optional[Any]:
        self.last_step = step
        trace.search_radius = self.search_radius
        plan = self.symbolic.introspector.repair(trace)
        self.repairs.append(plan)
        return plan

    def apply(self, plan: Any, relays: Any, navigator: Any) -> List[str]:
        """Apply a RepairPlan; returns what was done (for the trace)."""
        done: List[str] = []
        for a in plan.dropped:
            if a != relays.goal:
                relays.banned.add(a)
                done.append("drop anchor %s" % a)
        relays.preferred = [a for a in plan.chain if a != relays.goal]
        if relays.preferred:
            done.append("prefer chain %s" % " -> ".join(relays.preferred))
        cur = navigator.relay
        if cur is not None and (cur.label in relays.banned or
                                (relays.preferred and cur.label not in relays.preferred)):
            navigator.relay = None
            done.append("abandon relay %s" % cur.label)
        if not plan.chain:
            navigator.relay = None
            navigator.explore_goal = None
            done.append("re-explore")
        if plan.search_radius is not None:
            self.search_radius = float(plan.search_radius)
            done.append("search radius %.2f m" % self.search_radius)
        return done
