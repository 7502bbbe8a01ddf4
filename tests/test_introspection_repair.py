"""Failure diagnosis, rule-based repair, and LLM repair against a real local HTTP server."""
import asyncio
import json
import logging
import math
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np
import pytest

from runtime.config import IntrospectionConfig
from runtime.introspection.diagnosis import AnchorVisit, NavTrace, diagnose
from runtime.introspection.llm_client import ChatClient, LlmError
from runtime.introspection.prompt import AnswerError, answer_schema_example, parse_answer
from runtime.introspection.repair import Introspector
from runtime.memory.dovsg import SceneGraph, SceneGraphParams
from runtime.memory.evidence import ViewCone
from runtime.planning.cooccurrence import CooccurrenceGraph
from runtime.planning.relay import RelayPlanner
from runtime.planning.subgoals import SubgoalValidator
from runtime.types import ObjectObservation
from symbolic_fixtures import GridOracle, trigram_vocabulary

VOCAB = trigram_vocabulary()
KEY = "sk-test-SECRET-1234567890"

SCENES = ([["bed", "backpack", "book", "clock"]] * 4 + [["chair", "laptop", "backpack",
                                                        "keyboard"]] * 3 +
          [["couch", "tv", "remote", "book"]] * 3 + [["bed", "book"]] * 2 +
          [["chair", "dining table", "cup"]] * 2)


def cfg(**kw):
    base = dict(enabled=True, mode="rules", prolonged_search_steps=30, loop_revisits=2,
                unseen_views=3, widen_factor=1.5, beta=0.5)
    base.update(kw)
    return IntrospectionConfig(**base)


def world():
    """Bed in a sealed pocket (unreachable); chair and couch reachable; robot at (1, 2)."""
    occ = np.zeros((40, 60), bool)
    occ[5:16, 5] = occ[5:16, 15] = True
    occ[5, 5:16] = occ[15, 5:16] = True
    g = SceneGraph(VOCAB, SceneGraphParams(half_life_s=0.0))
    g.update([ObjectObservation("bed", 0.9, (1.0, 1.0, 0.3), 0.1, 0.0),
              ObjectObservation("chair", 0.9, (4.0, 3.0, 0.45), 0.1, 0.0),
              ObjectObservation("couch", 0.9, (2.5, 3.5, 0.4), 0.1, 0.0)], 0.0)
    kg = CooccurrenceGraph.from_scenes(SCENES)
    planner = RelayPlanner(kg, max_relays=2, top_k=5)
    grid = GridOracle(occ, 0.1)
    validator = SubgoalValidator(g, grid, VOCAB, min_confidence=0.3, epsilon=0.3)
    return g, kg, planner, validator


def trace(**kw):
    t = NavTrace(goal="backpack", robot_xy=(1.0, 2.0), chain=["bed"],
                 visits=[AnchorVisit("bed", 5.0, "unreachable")], steps=40,
                 steps_since_progress=10, search_radius=2.0, stamp=6.0)
    for k, v in kw.items():
        setattr(t, k, v)
    return t


# --- diagnosis ----------------------------------------------------------------------------

def test_diagnoses_every_failure_kind():
    g, kg, planner, val = world()
    view = ViewCone(1.0, 2.0, -math.pi / 2, math.radians(90), 3.0)
    for t in (1.0, 2.0, 3.0):
        # looked at the bed 3 times (seeing it), never a backpack there
        g.update([ObjectObservation("bed", 0.9, (1.0, 1.0, 0.3), 0.1, t)], t, view)
    tr = trace(steps_since_progress=35, chain=[],
               visits=[AnchorVisit("bed", 1.0, "reached"), AnchorVisit("chair", 2.0, "reached"),
                       AnchorVisit("bed", 3.0, "reached"), AnchorVisit("chair", 4.0, "reached"),
                       AnchorVisit("bed", 5.0, "reached")])
    kinds = {(d.kind, d.anchor) for d in diagnose(tr, g, cfg(), val.reach, 0.3)}
    assert ("prolonged_search", None) in kinds
    assert ("anchor_loop", "bed") in kinds and ("anchor_loop", "chair") not in kinds
    assert ("expected_not_found", "backpack") in kinds        # expected by the bed: looked 3x
    tr.chain = ["couch"]                                      # now expected by the couch,
    kinds = {(d.kind, d.anchor) for d in diagnose(tr, g, cfg(), val.reach, 0.3)}
    assert ("expected_not_found", "backpack") not in kinds    # whose place was never seen
    tr2 = trace(chain=["bed"], visits=[AnchorVisit("couch", 1.0, "not_found")])
    d2 = {(d.kind, d.anchor) for d in diagnose(tr2, g, cfg(), val.reach, 0.3)}
    assert ("unreachable_anchor", "bed") in d2                # from the grid, not reported
    assert ("expected_not_found", "couch") in d2
    assert not diagnose(trace(visits=[], chain=[]), g, cfg(), val.reach, 0.3)
    with pytest.raises(ValueError, match="outcome"):
        AnchorVisit("bed", 0.0, "lost")


# --- rules ----------------------------------------------------------------------------------

def test_rule_repair_drops_failed_anchor_and_takes_next_best_chain():
    g, kg, planner, val = world()
    plan = Introspector(cfg(), planner, g, val).repair(trace())
    assert plan.source == "rules" and plan.goal == "backpack"
    assert "bed" in plan.dropped and "bed" not in plan.chain
    assert plan.chain and plan.anchors[-1] == "backpack"
    # among the ranked chains the one starting at an object already seen and reachable wins
    assert plan.chain[0] in ("couch", "chair") and "first relay already seen" in plan.explain()
    rep = val.validate(plan.chain, (1.0, 2.0))
    assert all(d.ok for d in rep.decisions)
    text = plan.explain()
    assert "unreachable_anchor (bed)" in text and "next-best chain" in text


def test_rule_repair_widens_search_when_prolonged_or_nothing_left():
    g, kg, planner, val = world()
    plan = Introspector(cfg(), planner, g, val).repair(trace(steps_since_progress=99))
    assert plan.search_radius == pytest.approx(3.0)
    lonely = RelayPlanner(CooccurrenceGraph.from_scenes([["backpack", "bed"]]), 2)
    plan = Introspector(cfg(), lonely, g, val).repair(trace())
    assert plan.chain == [] and plan.search_radius == pytest.approx(3.0)
    assert "search for backpack directly" in plan.explain()


# --- the LLM client against a local server ----------------------------------------------

class _Server:
    def __init__(self):
        self.mode = "good"
        self.answer = answer_schema_example()
        self.requests = []
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *a):
                pass

            def do_POST(self):
                n = int(self.headers.get("Content-Length", 0))
                body = json.loads(self.rfile.read(n))
                outer.requests.append((self.path, dict(self.headers), body))
                mode = outer.mode
                if mode == "slow":
                    time.sleep(1.0)
                if mode == "http500":
                    data = b'{"error": "overloaded, key was ' + KEY.encode() + b'"}'
                    self.send_response(500)
                else:
                    content = {"good": outer.answer, "slow": outer.answer,
                               "malformed": "{relay_anchor: chair,,",
                               "schema": json.dumps({"relay": "chair"})}.get(mode)
                    doc = {"id": "x", "object": "chat.completion", "choices": [
                        {"index": 0, "message": {"role": "assistant", "content": content},
                         "finish_reason": "stop"}]}
                    data = (b"<html>not json" if mode == "not_completion"
                            else json.dumps(doc).encode())
                    self.send_response(200)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                try:
                    self.end_headers()
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):
                    pass    # the client timed out and hung up, as it should

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.httpd.daemon_threads = True
        self.url = "http://127.0.0.1:%d/v1" % self.httpd.server_address[1]
        self.thread = threading.Thread(target=self.httpd.serve_forever, args=(0.02,),
                                       daemon=True)
        self.thread.start()

    def close(self):
        self.httpd.shutdown()
        self.httpd.server_close()


@pytest.fixture
def server(monkeypatch):
    monkeypatch.setenv("GRIP_TEST_KEY", KEY)
    s = _Server()
    yield s
    s.close()


def llm_cfg(server, **kw):
    return cfg(mode="llm", endpoint=server.url, model="test-model", api_key_env="GRIP_TEST_KEY",
               timeout_s=0.3, **kw)


def test_client_sends_an_openai_chat_request(server):
    c = ChatClient(server.url, "test-model", "GRIP_TEST_KEY", timeout_s=2.0)
    out = c.complete([{"role": "user", "content": "hi"}])
    assert parse_answer(out).relay_anchor == "chair"
    path, headers, body = server.requests[0]
    assert path == "/v1/chat/completions"
    assert headers["Authorization"] == "Bearer " + KEY
    assert body["model"] == "test-model" and body["messages"][0]["content"] == "hi"
    assert body["response_format"] == {"type": "json_object"}


def test_llm_good_answer_is_used_after_feasibility_filtering(server, caplog):
    caplog.set_level(logging.DEBUG)
    g, kg, planner, val = world()
    server.answer = json.dumps({
        "diagnosis": "the bed is walled off; backpacks also lie by chairs and desks",
        "relay_anchor": "chair", "relay_chain": ["bed", "sofa", "chair"],
        "candidates": [{"label": "chair", "score": 0.8}, {"label": "laptop", "score": 0.4}],
        "widen_search": True})
    intro = Introspector(llm_cfg(server), planner, g, val)
    plan = intro.repair(trace())
    assert plan.source == "llm" and plan.fallback is None
    # bed: it just failed; sofa -> couch (vocabulary) is reachable; chair reachable
    assert plan.chain == ["couch", "chair"]
    assert plan.search_radius == pytest.approx(3.0)
    text = plan.explain()
    assert "ignored chain anchor 'bed': it just failed" in text
    w = kg.weight("chair", "backpack")
    assert "chair: FinalScore %.3f" % (0.5 * 0.8 + 0.5 * w) in text
    # the prompt carried the structured context
    user = json.loads(intro.last_messages[1]["content"])
    assert user["goal"] == "backpack" and user["visited_anchors"][0]["label"] == "bed"
    assert user["diagnostic_cues"][0]["kind"] == "unreachable_anchor"
    assert {n["label"] for n in user["scene_graph"]["nodes"]} == {"bed", "chair", "couch"}
    assert "backpack" in user["known_labels"]
    assert KEY not in caplog.text


def test_llm_infeasible_chain_falls_to_best_feasible_candidate(server):
    g, kg, planner, val = world()
    server.answer = json.dumps({"diagnosis": "try the bed again", "relay_anchor": "bed",
                                "relay_chain": ["refrigerator"],
                                "candidates": [{"label": "couch", "score": 0.3},
                                               {"label": "chair", "score": 0.9}],
                                "widen_search": False})
    plan = Introspector(llm_cfg(server), planner, g, val).repair(
        trace(visits=[AnchorVisit("bed", 1.0, "unreachable")],
              chain=["bed"]))
    # refrigerator is unseen (accepted as expected) -> it is the chain
    assert plan.source == "llm" and plan.chain == ["refrigerator"]
    server.answer = json.dumps({"diagnosis": "x", "relay_anchor": "bed",
                                "relay_chain": ["bed"],
                                "candidates": [{"label": "couch", "score": 0.3},
                                               {"label": "chair", "score": 0.9}],
                                "widen_search": False})
    plan = Introspector(llm_cfg(server), planner, g, val).repair(
        trace(visits=[], chain=[], steps_since_progress=0))
    # nothing failed: bed is proposed but unreachable -> best feasible by FinalScore: chair
    assert plan.source == "llm" and plan.chain == ["chair"]
    assert "best feasible candidate by FinalScore: chair" in plan.explain()


@pytest.mark.parametrize("mode,why", [
    ("malformed", "not valid JSON"),
    ("schema", "answer keys: missing"),
    ("slow", "no answer from http://127.0.0.1"),
    ("http500", "HTTP 500"),
    ("not_completion", "did not return JSON"),
])
def test_llm_failures_fall_back_to_rules_with_a_usable_plan(server, caplog, mode, why):
    caplog.set_level(logging.DEBUG)
    server.mode = mode
    g, kg, planner, val = world()
    plan = Introspector(llm_cfg(server), planner, g, val).repair(trace())
    assert plan.source == "rules" and why in plan.fallback
    assert plan.chain and "bed" not in plan.chain          # still a usable repaired plan
    assert all(d.ok for d in val.validate(plan.chain, (1.0, 2.0)).decisions)
    assert KEY not in plan.fallback and KEY not in caplog.text


def test_bad_endpoint_in_config_degrades_to_rules():
    g, kg, planner, val = world()
    intro = Introspector(cfg(mode="llm", endpoint="localhost:8000", model="m"), planner, g, val)
    plan = intro.repair(trace())
    assert plan.source == "rules" and "http:// or https://" in plan.fallback


def test_json_mode_can_be_turned_off(server):
    c = ChatClient(server.url, "m", "GRIP_TEST_KEY", timeout_s=2.0, json_mode=False)
    c.complete([{"role": "user", "content": "x"}])
    assert "response_format" not in server.requests[-1][2]


def test_unreachable_endpoint_and_bad_config():
    with pytest.raises(ValueError, match="http:// or https://"):
        ChatClient("localhost:8000", "m")
    c = ChatClient("http://127.0.0.1:9/v1", "m", timeout_s=0.5)   # discard port: refused
    with pytest.raises(LlmError, match="cannot reach|no answer"):
        c.complete([{"role": "user", "content": "x"}])


async def test_repair_async_runs_off_the_loop(server):
    server.mode = "slow"
    g, kg, planner, val = world()
    intro = Introspector(llm_cfg(server), planner, g, val)
    ticks = 0

    async def ticker():
        nonlocal ticks
        while True:
            await asyncio.sleep(0.01)
            ticks += 1

    t = asyncio.ensure_future(ticker())
    plan = await intro.repair_async(trace())
    t.cancel()
    assert plan.source == "rules" and ticks >= 5     # the loop kept running meanwhile


@pytest.mark.parametrize("content,match", [
    ("```json\n" + answer_schema_example() + "\n```", None),
    (json.dumps({"diagnosis": "", "relay_anchor": "", "relay_chain": [], "candidates": [],
                 "widen_search": False}), "relay_anchor"),
    (answer_schema_example().replace("0.7", "1.7"), r"candidates\[0\]\.score"),
    (answer_schema_example().replace("false", '"no"'), "widen_search"),
    (json.dumps(["chair"]), "expected a JSON object"),
    (answer_schema_example()[:-1] + ', "extra": 1}', "unexpected \\['extra'\\]"),
])
def test_answer_schema_is_strict(content, match):
    if match is None:
        assert parse_answer(content).relay_chain == ("chair",)
    else:
        with pytest.raises(AnswerError, match=match):
            parse_answer(content)
