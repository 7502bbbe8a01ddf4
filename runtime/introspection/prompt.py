"""The structured prompt P_t and the strict JSON answer schema of LLM repair.

P_t encodes (GRIP paper) the visited anchors T_visited, the current scene graph G_t (labels,
relations, spatial state) and the diagnostic cues, plus what the symbolic layer already
proposes (ranked relay candidates with their co-occurrence weights), so the model repairs
the plan rather than inventing one from nothing. The answer must be one JSON object:

  {"diagnosis": str, "relay_anchor": str, "relay_chain": [str, ...],
   "candidates": [{"label": str, "score": number in [0, 1]}, ...], "widen_search": bool}

relay_anchor is o_r-hat, relay_chain the revised sequence T-hat (relays only, goal last
optional), candidates RelayCandidates(o_g) with LLMScore. parse_answer() accepts exactly
that (no missing or extra keys) and raises AnswerError naming the offending field.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass
from typing import Any, Dict, List, Sequence, Tuple

from runtime.introspection.diagnosis import Diagnosis, NavTrace

MAX_CHAIN = 8
MAX_CANDIDATES = 10
MAX_LABEL = 64
MAX_DIAGNOSIS = 1000

SYSTEM_PROMPT = (
    "You repair the symbolic plan of an indoor robot searching for an object. You receive "
    "JSON with the goal, the anchors visited so far and how each visit ended, the robot's "
    "scene graph (objects with positions in metres and their relations), diagnostic cues, "
    "and the relay candidates the co-occurrence knowledge graph suggests. Propose where to "
    "look next. Use only object labels from 'known_labels'. Answer with ONE JSON object and "
    "nothing else, exactly with these keys: "
    '{"diagnosis": "<one sentence>", "relay_anchor": "<label>", '
    '"relay_chain": ["<label>", ...], '
    '"candidates": [{"label": "<label>", "score": <0..1>}, ...], '
    '"widen_search": <true|false>}. '
    "relay_chain lists at most %d relay objects in visiting order; candidates lists at most "
    "%d alternative relay objects with your confidence that the goal is found near them."
    % (MAX_CHAIN, MAX_CANDIDATES))


class AnswerError(ValueError):
    """The LLM's answer does not follow the schema (the message names the field)."""


@dataclass(frozen=True)
class LlmAnswer:
    diagnosis: str
    relay_anchor: str
    relay_chain: Tuple[str, ...]
    candidates: Tuple[Tuple[str, float], ...]
    widen_search: bool


def build_messages(trace: NavTrace, diagnoses: Sequence[Diagnosis], graph_summary: Dict[str,
                   Any], relay_candidates: Sequence[Tuple[str, float]],
                   known_labels: Sequence[str]) -> List[Dict[str, str]]:
    payload = {
        "goal": trace.goal,
        "robot_position": [round(trace.robot_xy[0], 2), round(trace.robot_xy[1], 2)],
        "visited_anchors": [{"label": v.label, "outcome": v.outcome, "t": round(v.stamp, 1)}
                            for v in trace.visits],
        "current_chain": list(trace.chain),
        "steps": trace.steps,
        "steps_since_progress": trace.steps_since_progress,
        "diagnostic_cues": [d.to_dict() for d in diagnoses],
        "scene_graph": graph_summary,
        "kg_relay_candidates": [{"label": l, "w": round(w, 3)} for l, w in relay_candidates],
        "known_labels": list(known_labels),
    }
    return [{"role": "system", "content": SYSTEM_PROMPT},
            {"role": "user", "content": json.dumps(payload, sort_keys=False)}]


_FENCE = re.compile(r"^\s*```(?:json)?\s*(.*?)\s*```\s*$", re.S)


def _label(v: Any, where: str) -> str:
    if not isinstance(v, str) or not v.strip():
        raise AnswerError("%s: got %r, expected a non-empty label string" % (where, v))
    if len(v) > MAX_LABEL:
        raise AnswerError("%s: got a %d-character label, expected at most %d"
                          % (where, len(v), MAX_LABEL))
    return v.strip().lower()


def parse_answer(content: Any) -> LlmAnswer:
    """Validate the model's message content against the schema."""
    if not isinstance(content, str):
        raise AnswerError("message content: got %s, expected a JSON string"
                          % type(content).__name__)
    m = _FENCE.match(content)
    text = m.group(1) if m else content
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as exc:
        raise AnswerError("answer is not valid JSON (%s): %r" % (exc, text[:120])) from None
    if not isinstance(obj, dict):
        raise AnswerError("answer: got %s, expected a JSON object" % type(obj).__name__)
    keys = {"diagnosis", "relay_anchor", "relay_chain", "candidates", "widen_search"}
    missing, extra = keys - set(obj), set(obj) - keys
    if missing or extra:
        raise AnswerError("answer keys: missing %s, unexpected %s; expected exactly %s"
                          % (sorted(missing) or "none", sorted(extra) or "none", sorted(keys)))
    diag = obj["diagnosis"]
    if not isinstance(diag, str) or len(diag) > MAX_DIAGNOSIS:
        raise AnswerError("diagnosis: got %r, expected a string of at most %d characters"
                          % (type(diag).__name__ if not isinstance(diag, str) else
                             "%d characters" % len(diag), MAX_DIAGNOSIS))
    anchor = _label(obj["relay_anchor"], "relay_anchor")
    chain = obj["relay_chain"]
    if not isinstance(chain, list) or len(chain) > MAX_CHAIN:
        raise AnswerError("relay_chain: got %r, expected a list of at most %d labels"
                          % (chain if not isinstance(chain, list) else "%d items" % len(chain),
                             MAX_CHAIN))
    chain_l = tuple(_label(x, "relay_chain[%d]" % i) for i, x in enumerate(chain))
    cands = obj["candidates"]
    if not isinstance(cands, list) or len(cands) > MAX_CANDIDATES:
        raise AnswerError("candidates: got %r, expected a list of at most %d objects"
                          % (type(cands).__name__ if not isinstance(cands, list) else
                             "%d items" % len(cands), MAX_CANDIDATES))
    out_c: List[Tuple[str, float]] = []
    for i, c in enumerate(cands):
        where = "candidates[%d]" % i
        if not isinstance(c, dict) or set(c) != {"label", "score"}:
            raise AnswerError('%s: got %r, expected {"label": str, "score": number}'
                              % (where, c))
        s = c["score"]
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not 0.0 <= s <= 1.0:
            raise AnswerError("%s.score: got %r, expected a number in [0, 1]" % (where, s))
        out_c.append((_label(c["label"], where + ".label"), float(s)))
    widen = obj["widen_search"]
    if not isinstance(widen, bool):
        raise AnswerError("widen_search: got %r, expected true or false" % (widen,))
    return LlmAnswer(diag.strip(), anchor, chain_l, tuple(out_c), widen)


def answer_schema_example() -> str:
    """A valid answer, for documentation and tests."""
    return json.dumps({"diagnosis": "the bed is unreachable; backpacks also lie by desks",
                       "relay_anchor": "chair", "relay_chain": ["chair"],
                       "candidates": [{"label": "chair", "score": 0.7}],
                       "widen_search": False})
