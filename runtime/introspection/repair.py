"""Introspection: diagnose a failure, then repair the plan by rules or by an LLM.

mode "rules" (the default) uses rules.rule_repair. mode "llm" (only when introspection is
enabled and an endpoint and model are configured) sends the structured prompt to the
chat-completions endpoint, validates the answer against the strict schema, maps its labels
to detector labels, ranks its candidates by FinalScore = beta * LLMScore + (1 - beta) *
w(o, o_g), and filters the revised chain for spatial feasibility with the subgoal validator
before adopting it. ANY failure on that path (no answer, timeout, HTTP error, malformed or
off-schema JSON, unknown labels only, nothing feasible) falls back to the rules, and the
plan records why: navigation always gets a usable plan.
"""
from __future__ import annotations

import asyncio
import logging
from typing import Any, List, Optional, Sequence

from runtime.introspection.diagnosis import Diagnosis, NavTrace, diagnose, failed_anchors
from runtime.introspection.llm_client import ChatClient, LlmError
from runtime.introspection.plan import RepairPlan
from runtime.introspection.prompt import AnswerError, LlmAnswer, build_messages, parse_answer
from runtime.introspection.rules import rule_repair
from runtime.memory.dovsg import SceneGraph
from runtime.planning.relay import RelayPlanner
from runtime.planning.subgoals import SubgoalValidator

log = logging.getLogger(__name__)


class Introspector:
    def __init__(self, cfg: Any, planner: RelayPlanner, graph: Optional[SceneGraph] = None,
                 validator: Optional[SubgoalValidator] = None, client: Optional[Any] = None,
                 vocabulary: Any = None) -> None:
        self.cfg = cfg
        self.planner = planner
        self.graph = graph
        self.validator = validator
        self.vocab = vocabulary if vocabulary is not None else getattr(graph, "vocab", None)
        self.use_llm = bool(cfg.enabled and cfg.mode == "llm")
        self.llm_unavailable: Optional[str] = None
        if client is None and self.use_llm:
            try:
                client = ChatClient.from_config(cfg)
            except ValueError as exc:   # a bad endpoint must not stop the robot
                self.llm_unavailable = str(exc)
                log.error("LLM repair unavailable, using the rules: %s", exc)
        self.client = client
        self.last_messages: Optional[List[dict]] = None

    # --- diagnosis and prompt ---------------------------------------------------------

    def diagnose(self, trace: NavTrace) -> List[Diagnosis]:
        v = self.validator
        return diagnose(trace, self.graph, self.cfg, reach=v.reach if v else None,
                        epsilon=v.epsilon if v else 0.5,
                        min_confidence=v.min_confidence if v else 0.3)

    def messages(self, trace: NavTrace, diagnoses: Sequence[Diagnosis]) -> List[dict]:
        summary = self.graph.summary() if self.graph is not None else {}
        try:
            cands = self.planner.candidates(trace.goal, exclude=failed_anchors(
                diagnoses, trace.goal), top=10)
        except ValueError:
            cands = []
        msgs = build_messages(trace, diagnoses, summary, cands, self.planner.kg.labels)
        self.last_messages = msgs
        return msgs

    # --- repair -----------------------------------------------------------------------

    def repair(self, trace: NavTrace) -> RepairPlan:
        """Diagnose and repair, blocking (up to timeout_s when the LLM is used)."""
        diagnoses = self.diagnose(trace)
        if not (self.use_llm and self.client is not None):
            return self._rules(trace, diagnoses)
        try:
            msgs = self.messages(trace, diagnoses)
            return self._plan_from_answer(trace, diagnoses, self.client.complete(msgs))
        except Exception as exc:  # noqa: BLE001 - any failure falls back to the rules
            return self._fallback(trace, diagnoses, exc)

    async def repair_async(self, trace: NavTrace, executor: Any = None) -> RepairPlan:
        """repair() for the event loop: only the HTTP call runs in the executor; the scene
        graph and the grid are read on the loop's thread, so they need no locking."""
        diagnoses = self.diagnose(trace)
        if not (self.use_llm and self.client is not None):
            return self._rules(trace, diagnoses)
        loop = asyncio.get_running_loop()
        try:
            msgs = self.messages(trace, diagnoses)
            content = await loop.run_in_executor(executor, self.client.complete, msgs)
            return self._plan_from_answer(trace, diagnoses, content)
        except Exception as exc:  # noqa: BLE001 - any failure falls back to the rules
            return self._fallback(trace, diagnoses, exc)

    def _fallback(self, trace: NavTrace, diagnoses: Sequence[Diagnosis],
                  exc: BaseException) -> RepairPlan:
        if isinstance(exc, (LlmError, AnswerError)):
            why = str(exc)
        else:
            log.debug("LLM repair raised", exc_info=exc)
            why = "%s: %s" % (type(exc).__name__, exc)
        plan = self._rules(trace, diagnoses)
        plan.fallback = why
        log.warning("LLM repair failed, using the rules: %s", why)
        return plan

    def _rules(self, trace: NavTrace, diagnoses: Sequence[Diagnosis]) -> RepairPlan:
        plan = rule_repair(trace, diagnoses, self.planner, self.validator,
                           self.cfg.widen_factor)
        if self.use_llm and self.llm_unavailable:
            plan.fallback = "LLM client not configured: %s" % self.llm_unavailable
        return plan

    def _label(self, text: str) -> Optional[str]:
        kg = self.planner.kg
        if text in kg:
            return text
        if self.vocab is not None and hasattr(self.vocab, "resolve"):
            try:
                return str(self.vocab.resolve(text))
            except ValueError:
                return None
        return None

    def _plan_from_answer(self, trace: NavTrace, diagnoses: Sequence[Diagnosis],
                          content: str) -> RepairPlan:
        answer: LlmAnswer = parse_answer(content)
        goal = trace.goal
        failed = set(failed_anchors(diagnoses, goal))
        plan = RepairPlan("llm", goal, [], dropped=sorted(failed), diagnoses=list(diagnoses))
        plan.reasons.append("LLM diagnosis: %s" % answer.diagnosis)

        def usable(raw: str, what: str) -> Optional[str]:
            lab = self._label(raw)
            if lab is None:
                plan.reasons.append("ignored %s %r: not an object the robot knows" % (what, raw))
            elif lab in failed:
                plan.reasons.append("ignored %s %r: it just failed" % (what, raw))
                lab = None
            elif lab == goal:
                lab = None
            return lab

        chain: List[str] = []
        for raw in answer.relay_chain or (answer.relay_anchor,):
            lab = usable(raw, "chain anchor")
            if lab is not None and lab not in chain:
                chain.append(lab)
        scores = {}
        top = max([s for _, s in answer.candidates], default=1.0)
        for raw, s in list(answer.candidates) + [(answer.relay_anchor, top)]:
            lab = usable(raw, "candidate")
            if lab is not None:
                scores[lab] = max(scores.get(lab, 0.0), s)
        ranked = self.planner.final_scores(goal, scores, self.cfg.beta) if scores else []
        plan.reasons += ["FinalScore " + c.explain(self.cfg.beta) for c in ranked]
        if self.validator is not None:
            rep = self.validator.validate(chain, trace.robot_xy, goal=goal)
            accepted = rep.labels
            if not accepted:
                for c in ranked:
                    r2 = self.validator.validate([c.label], trace.robot_xy, goal=goal)
                    rep.decisions += r2.decisions
                    if r2.accepted:
                        accepted = r2.labels
                        plan.reasons.append("revised chain infeasible; best feasible "
                                            "candidate by FinalScore: %s" % c.label)
                        break
            plan.validation = rep
            plan.dropped += [d.anchor for d in rep.rejected if d.anchor not in plan.dropped]
            chain = accepted
        elif not chain and ranked:
            chain = [ranked[0].label]
        if not chain:
            raise AnswerError("no LLM suggestion is usable and feasible (%s)"
                              % "; ".join(plan.reasons[1:]) if len(plan.reasons) > 1 else
                              "no LLM suggestion is usable")
        plan.chain = chain
        if answer.widen_search:
            plan.search_radius = trace.search_radius * self.cfg.widen_factor
            plan.reasons.append("LLM asked to widen the search: radius %.2f -> %.2f m"
                                % (trace.search_radius, plan.search_radius))
        log.info("LLM repair: %s", " -> ".join(plan.anchors))
        return plan
