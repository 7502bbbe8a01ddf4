"""Which relay anchor to head for next (nav.relay_policy).

scored (default): every anchor the scene graph holds (not the goal, not visited) is scored
    in the exploration's units (information per primitive):
        view gain near it x (1 + W_RELAY x P(goal near anchor) x confidence)
        / (path / forward_step + COST_OFFSET)
    so the navigator can weigh it against the best frontier; P is the conditional
    co-occurrence
    co_freq(anchor, goal) / scenes(anchor) of the knowledge graph (the last hop of a
    chain). Anchors with no reachable free cell within epsilon, or whose surroundings the
    camera has already looked at (nothing left to see there), are dropped with the reason.
paper-chain: the paper's chain objective (sum of w along the chain, runtime/planning/
    relay.py); the first validated, grounded relay of the best chain not yet visited.
random: a grounded reachable anchor, uniformly.
none: no relays (frontier exploration only).
"""
from __future__ import annotations

import logging
import math
import random
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence, Set, Tuple

import numpy as np

log = logging.getLogger(__name__)

POLICIES = ("scored", "paper-chain", "random", "none")
W_RELAY = 4.0            # weight of the goal likelihood (exploration's prior uses 3)
MIN_LIKELIHOOD = 0.15    # P(goal | anchor) below this is not worth a detour
MIN_VIEW_GAIN = 0.6      # m^2 of unlooked free floor near the anchor, else "unseeable"
NEAR_ANCHOR = 1.5        # m: "near" the anchor


def goal_likelihood(kg: Any, anchor: str, goal: str) -> float:
    """P(goal in the same room | anchor there) from the knowledge graph's counts."""
    try:
        n = kg.scene_count(anchor)
        return kg.co_freq(anchor, goal) / float(n) if n > 0 else 0.0
    except (KeyError, ValueError):
        return 0.0


@dataclass
class RelayChoice:
    label: str
    node_id: int
    xy: Tuple[float, float]
    cell: Tuple[int, int]
    score: float
    reason: str
    alternatives: List[Dict[str, Any]] = field(default_factory=list)


class RelayPolicy:
    def __init__(self, policy: str, goal: str, symbolic: Any, settings: Any,
                 rng: Optional[random.Random] = None) -> None:
        if policy not in POLICIES:
            raise ValueError("nav.relay_policy: got %r, expected one of %s"
                             % (policy, ", ".join(POLICIES)))
        self.policy = policy
        self.goal = goal
        self.symbolic = symbolic
        self.settings = settings
        self.rng = rng or random.Random(0)
        self.visited: Set[int] = set()          # node ids reached
        self.visited_labels: List[str] = []
        self.banned: Set[str] = set()           # labels dropped by a repair
        self.failed: Set[int] = set()           # node ids found unreachable en route
        self.fixed_chain: Optional[List[str]] = None   # dynamic_replan off: chosen once
        self.preferred: List[str] = []           # a repair's chain, in order

    def _nodes(self) -> List[Any]:
        g = self.symbolic.graph
        thr = self.settings.planning.anchor_min_confidence
        return [n for n in g.nodes.values() if n.label != self.goal and
                g.confidence(n) >= thr and n.id not in self.visited and
                n.id not in self.failed and n.label not in self.banned]

    def _reach(self, grid: Any, node: Any, robot_xy: Tuple[float, float],
               dist: np.ndarray) -> Tuple[Optional[Tuple[int, int]], float]:
        eps = max(self.settings.planning.reachable_epsilon, 0.6)
        cell = grid.reachable_cell((float(node.position[0]), float(node.position[1])), eps,
                                   robot_xy)
        if cell is None:
            return None, math.inf
        return cell, float(dist[cell])

    def choose(self, grid: Any, robot_xy: Tuple[float, float], dist: np.ndarray,
               view_gain: Any) -> Optional[RelayChoice]:
        """The anchor to go to now, or None. view_gain(xy, radius) -> m^2 unlooked."""
        if self.policy == "none" or not self.settings.nav.use_kg:
            return None
        if self.policy == "scored":
            return self._scored(grid, robot_xy, dist, view_gain)
        if self.policy == "paper-chain":
            return self._paper(grid, robot_xy, dist)
        return self._random(grid, robot_xy, dist)

    def _scored(self, grid, robot_xy, dist, view_gain) -> Optional[RelayChoice]:
        kg = self.symbolic.kg
        g = self.symbolic.graph
        alts: List[Dict[str, Any]] = []
        best: Optional[RelayChoice] = None
        pref = {lab: i for i, lab in enumerate(self.preferred)}
        for n in self._nodes():
            if n.label not in kg:
                continue
            p = goal_likelihood(kg, n.label, self.goal)
            xy = (float(n.position[0]), float(n.position[1]))
            entry: Dict[str, Any] = {"label": n.label, "node": n.id, "p_goal": round(p, 3)}
            alts.append(entry)
            if p < MIN_LIKELIHOOD and n.label not in pref:
                entry["dropped"] = "P(goal|anchor) %.2f < %.2f" % (p, MIN_LIKELIHOOD)
                continue
            gain = float(view_gain(xy, NEAR_ANCHOR))
            entry["view_gain_m2"] = round(gain, 2)
            if gain < MIN_VIEW_GAIN:
                entry["dropped"] = "unseeable: its surroundings were already looked at"
                continue
            cell, d = self._reach(grid, n, robot_xy, dist)
            if cell is None or not math.isfinite(d):
                entry["dropped"] = "unreachable: no reachable free cell near it"
                continue
            conf = g.confidence(n)
            from runtime.nav.exploration import COST_OFFSET
            score = gain * (1.0 + W_RELAY * p * conf) / (
                d / self.settings.nav.forward_step + COST_OFFSET)
            if n.label in pref:
                score *= 1.5 + 0.5 / (1 + pref[n.label])
            entry.update(score=round(score, 4), path_m=round(d, 2), conf=round(conf, 2))
            if best is None or score > best.score:
                best = RelayChoice(n.label, n.id, xy, cell, score,
                                   "P(%s|%s)=%.2f conf %.2f view %.1f m2 path %.1f m"
                                   % (self.goal, n.label, p, conf, gain, d))
        if best is not None:
            alts.sort(key=lambda e: -e.get("score", -1.0))
            best.alternatives = alts[:8]
        return best

    def _grounded(self, label: str, grid, robot_xy, dist) -> Optional[RelayChoice]:
        for n in self.symbolic.graph.find(label, self.settings.planning.anchor_min_confidence):
            if n.id in self.visited or n.id in self.failed:
                continue
            cell, d = self._reach(grid, n, robot_xy, dist)
            if cell is not None and math.isfinite(d):
                return RelayChoice(n.label, n.id, (float(n.position[0]), float(n.position[1])),
                                   cell, 1.0 / (1.0 + d), "")
        return None

    def _paper(self, grid, robot_xy, dist) -> Optional[RelayChoice]:
        dyn = self.settings.nav.dynamic_replan
        if dyn or self.fixed_chain is None:
            chains = self.symbolic.chains(self.goal, exclude=set(self.visited_labels)
                                          | self.banned)
            if not dyn:
                self.fixed_chain = list(chains[0].relays) if chains else []
                chain_list = [self.fixed_chain]
            else:
                chain_list = [list(c.relays) for c in chains]
        else:
            chain_list = [self.fixed_chain]
        if self.preferred:
            chain_list = [list(self.preferred)] + chain_list
        for relays in chain_list:
            for label in relays:
                if label in self.visited_labels or label in self.banned:
                    continue
                c = self._grounded(label, grid, robot_xy, dist)
                if c is not None:
                    c.reason = "paper chain %s: first grounded relay %s" % (
                        " -> ".join(list(relays) + [self.goal]), label)
                    c.alternatives = [{"chain": list(r)} for r in chain_list[:5]]
                    return c
        return None

    def _random(self, grid, robot_xy, dist) -> Optional[RelayChoice]:
        nodes = self._nodes()
        self.rng.shuffle(nodes)
        for n in nodes:
            cell, d = self._reach(grid, n, robot_xy, dist)
            if cell is not None and math.isfinite(d):
                return RelayChoice(n.label, n.id, (float(n.position[0]), float(n.position[1])),
                                   cell, 0.0, "random grounded anchor")
        return None

    def reached(self, choice: RelayChoice) -> None:
        self.visited.add(choice.node_id)
        self.visited_labels.append(choice.label)

    def unreachable(self, choice: RelayChoice) -> None:
        self.failed.add(choice.node_id)
