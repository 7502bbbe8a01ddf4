"""The debug shell's commands: parse one line, run it against the service, answer.

`service` is the running App (runtime/app.py) seen through a few methods and attributes
(status, sensors, find, goto, stop_motion, teleop, resume_saved, save_now, trace, grid,
symbolic, pose, settings). Nothing here imports drivers, and the only commands that move
the robot are find, goto and teleop, each through the service's motion gate; a bad
command gets its usage, never an exception.
"""
from __future__ import annotations

import base64
import logging
import math
import shlex
from typing import Any, Awaitable, Callable, Dict, List, Tuple

from runtime.shell import protocol as P
from runtime.types import Primitive

log = logging.getLogger(__name__)

Handler = Callable[[Any, List[str]], Awaitable[Dict[str, Any]]]
COMMANDS: Dict[str, Tuple[str, str, Handler]] = {}   # name -> (usage, help, handler)


class UsageError(ValueError):
    pass


def command(name: str, usage: str, text: str) -> Callable[[Handler], Handler]:
    def deco(fn: Handler) -> Handler:
        COMMANDS[name] = (usage, text, fn)
        return fn
    return deco


async def dispatch(service: Any, line: str) -> Dict[str, Any]:
    try:
        words = shlex.split(line)
    except ValueError as exc:
        return P.error("cannot parse the line: %s" % exc, "quote words with ' or \"")
    if not words:
        return P.error("empty command", "type `help` for the commands")
    name, args = words[0].lower(), words[1:]
    if args and args[-1] == "--json":   # the client's output choice; harmless here
        args = args[:-1]
    entry = COMMANDS.get(name)
    if entry is None:
        near = [c for c in COMMANDS if c.startswith(name[:2])]
        return P.error("unknown command %r" % name[:40],
                       "commands: %s%s" % (", ".join(sorted(COMMANDS)),
                                           ("; did you mean %s?" % " or ".join(near))
                                           if near else ""))
    usage, _, fn = entry
    try:
        return await fn(service, args)
    except UsageError as exc:
        return P.error(str(exc), usage)
    except (ValueError, RuntimeError, KeyError) as exc:
        return P.error(str(exc), usage)


def _floats(args: List[str], n: int, what: str) -> List[float]:
    if len(args) != n:
        raise UsageError("%s needs %d number%s, got %d" % (what, n, "s" if n > 1 else "",
                                                          len(args)))
    try:
        vals = [float(a) for a in args]
    except ValueError:
        raise UsageError("%s: %r is not a number" % (what, " ".join(args)))
    if not all(math.isfinite(v) for v in vals):
        raise UsageError("%s: numbers must be finite" % what)
    return vals


def _no_args(args: List[str], name: str) -> None:
    if args:
        raise UsageError("%s takes no arguments, got %r" % (name, " ".join(args)[:60]))


@command("help", "help [COMMAND]", "list the commands, or one command's usage")
async def _help(service: Any, args: List[str]) -> Dict[str, Any]:
    if args:
        entry = COMMANDS.get(args[0].lower())
        if entry is None:
            raise UsageError("no command %r" % args[0][:40])
        return P.ok("%s\n  %s" % (entry[0], entry[1]), {"usage": entry[0], "help": entry[1]})
    width = max(len(u) for u, _, _ in COMMANDS.values())
    lines = ["%-*s  %s" % (width, u, h) for u, h, _ in
             (COMMANDS[k] for k in sorted(COMMANDS))]
    return P.ok("\n".join(lines), {"commands": sorted(COMMANDS)})


@command("status", "status", "state, goal, pose, health, watchdog, saved state")
async def _status(service: Any, args: List[str]) -> Dict[str, Any]:
    _no_args(args, "status")
    st = service.status()
    p = st["pose"]
    lines = ["state    %s%s" % (st["state"], "" if st["healthy"] else " (UNHEALTHY)"),
             "goal     %s" % (st["goal"] or "-"),
             "pose     x %.3f  y %.3f  theta %.1f deg  (%s)" % (p["x"], p["y"],
                                                             p["theta_deg"], p["source"]),
             "motion   %s%s" % (st["motion"], ", running " + st["primitive"]
                                if st["primitive"] else ""),
             "health   %s" % ("ok" if st["healthy"] else "; ".join(st["problems"]))]
    if st.get("last_result"):
        r = st["last_result"]
        lines.append("last     %s: %s, %s, %d primitives" % (
            r["goal"], r["end_reason"], "found" if r["declared_success"] else "not found",
            r["primitives"]))
    lines.append("state    %s (%d saves)%s" % (st["state_dir"], st["saves"],
                                              ", " + st["resumed"] if st["resumed"] else ""))
    return P.ok("\n".join(lines), st)


@command("sensors", "sensors", "rates, last values and device health of every sensor")
async def _sensors(service: Any, args: List[str]) -> Dict[str, Any]:
    _no_args(args, "sensors")
    rep = service.sensors()
    lines = []
    for name, s in rep["streams"].items():
        lines.append("%-7s %6.2f Hz  age %s  n=%d  %s" % (
            name, s["rate_hz"], "-" if s["age_s"] is None else "%.2f s" % s["age_s"],
            s["count"], " ".join("%s=%s" % kv for kv in s["last"].items())))
    for name, d in rep["devices"].items():
        if isinstance(d, dict):
            lines.append("%-7s %s%s" % (name, d.get("state", "-"),
                                        ("  " + str(d.get("last_error") or d.get("error")))
                                        if d.get("last_error") or d.get("error") else ""))
    return P.ok("\n".join(lines), rep)


@command("map", "map [--png] [--width N]",
         "the map as ASCII (or PNG bytes with --png; `grip shell map --png FILE` saves it) "
         "with pose, path, frontiers and anchors")
async def _map(service: Any, args: List[str]) -> Dict[str, Any]:
    from runtime.shell.render import anchors_of, ascii_map, png_map
    png, width = False, 78
    it = iter(args)
    for a in it:
        if a == "--png":
            png = True
        elif a == "--width":
            try:
                width = int(next(it))
            except (StopIteration, ValueError):
                raise UsageError("--width needs a whole number of characters")
            if not 10 <= width <= 400:
                raise UsageError("--width must be in 10 .. 400, got %d" % width)
        else:
            raise UsageError("unknown map option %r" % a[:40])
    grid = service.grid
    if grid is None:
        raise RuntimeError("no map yet (the service is still starting)")
    graph = service.symbolic.graph if service.symbolic is not None else None
    anchors = anchors_of(graph)
    path = getattr(service, "path", None) or ()
    if png:
        data = png_map(grid, service.pose, anchors, path)
        return P.ok("PNG %d bytes" % len(data), {"png_base64": base64.b64encode(data)
                                                 .decode("ascii")})
    text = ascii_map(grid, service.pose, anchors, path, width)
    return P.ok(text, {"shape": list(grid.shape), "origin": list(grid.origin),
                       "resolution": grid.resolution})


@command("graph", "graph", "the scene graph: nodes, relations, regions")
async def _graph(service: Any, args: List[str]) -> Dict[str, Any]:
    _no_args(args, "graph")
    if service.symbolic is None:
        raise RuntimeError("no scene graph yet (the service is still starting)")
    g = service.symbolic.graph
    return P.ok(g.explain(), g.summary(max_nodes=200))


@command("kg", "kg explain GOAL [--from ANCHOR]",
         "the knowledge graph's ranked relay chains to GOAL")
async def _kg(service: Any, args: List[str]) -> Dict[str, Any]:
    if not args or args[0] != "explain" or len(args) < 2:
        raise UsageError("kg needs `explain GOAL`")
    rest = args[1:]
    start = None
    if "--from" in rest:
        i = rest.index("--from")
        if i + 1 >= len(rest):
            raise UsageError("--from needs an anchor label")
        start = " ".join(rest[i + 1:])
        rest = rest[:i]
    goal = " ".join(rest)
    layer = service.symbolic
    if layer is None:
        raise RuntimeError("no knowledge graph yet (the service is still starting)")
    labels = set(layer.kg.labels)
    for what, lab in (("goal", goal), ("--from", start)):
        if lab is not None and lab not in labels:
            raise UsageError("%s %r is not a label of the knowledge graph (%d labels, e.g. "
                             "%s)" % (what, lab[:40], len(labels),
                                      ", ".join(sorted(labels)[:6])))
    text = layer.planner.explain(goal, start)
    return P.ok(text, {"goal": goal, "from": start, "kg": layer.kg.summary()})


@command("find", "find WORDS", "start an ObjectNav episode for the named object")
async def _find(service: Any, args: List[str]) -> Dict[str, Any]:
    if not args:
        raise UsageError("find needs the object's name")
    msg = await service.find(" ".join(args))
    return P.ok(msg, {"goal": " ".join(args)})


@command("goto", "goto X Y", "drive to map point (X, Y) in metres, planning on the map")
async def _goto(service: Any, args: List[str]) -> Dict[str, Any]:
    x, y = _floats(args, 2, "goto")
    return P.ok(await service.goto(x, y), {"x": x, "y": y})


@command("stop", "stop", "stop the motors and cancel the episode or goto")
async def _stop(service: Any, args: List[str]) -> Dict[str, Any]:
    _no_args(args, "stop")
    return P.ok(await service.stop_motion())


_TELEOP = {"forward": 1, "f": 1, "back": -1, "b": -1, "left": 1, "l": 1, "right": -1, "r": -1}


@command("teleop", "teleop forward|back [METRES] | left|right [DEGREES]",
         "one motion primitive (defaults: nav.forward_step, nav.rotate_step_deg); refused "
         "while navigating")
async def _teleop(service: Any, args: List[str]) -> Dict[str, Any]:
    if not args or args[0].lower() not in _TELEOP or len(args) > 2:
        raise UsageError("teleop needs one of forward, back, left, right and an optional "
                         "amount")
    word = args[0].lower()
    nav = service.settings.nav
    linear = word in ("forward", "f", "back", "b")
    if len(args) == 2:
        amount = _floats(args[1:], 1, "teleop amount")[0]
        if amount <= 0:
            raise UsageError("teleop amount must be > 0 (the direction says which way)")
    else:
        amount = nav.forward_step if linear else nav.rotate_step_deg
    sign = _TELEOP[word]
    prim = Primitive.forward(sign * amount) if linear else \
        Primitive.rotate(sign * math.radians(amount))
    res = await service.teleop(prim)
    return P.ok("%s: %s%s" % (res["primitive"], res["outcome"],
                              " (%s)" % res["detail"] if res["detail"] else ""), res)


@command("trace", "trace [N]", "the last N trace events (default 20)")
async def _trace(service: Any, args: List[str]) -> Dict[str, Any]:
    n = 20
    if args:
        if len(args) > 1 or not args[0].isdigit():
            raise UsageError("trace takes one whole number, got %r" % " ".join(args)[:40])
        n = min(int(args[0]), 10000)
    events = list(service.trace.events)[-n:] if n > 0 else []
    import json
    return P.ok("\n".join(json.dumps(e, default=str) for e in events) or "(no events)",
                {"events": events})


_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR")


@command("log-level", "log-level [LEVEL [LOGGER]]",
         "show or set the log level (of the root, or of one logger such as runtime.nav)")
async def _log_level(service: Any, args: List[str]) -> Dict[str, Any]:
    if len(args) > 2:
        raise UsageError("log-level takes a level and optionally a logger name")
    name = args[1] if len(args) == 2 else ""
    logger = logging.getLogger(name)
    if args:
        lvl = args[0].upper()
        if lvl not in _LEVELS:
            raise UsageError("level %r: expected one of %s" % (args[0][:20], ", ".join(_LEVELS)))
        logger.setLevel(lvl)
        log.info("log level of %s set to %s from the shell", name or "root", lvl)
    cur = logging.getLevelName(logger.getEffectiveLevel())
    return P.ok("%s: %s" % (name or "root", cur), {"logger": name or "root", "level": cur})


@command("resume", "resume", "bring back the saved map and scene graph a start did not "
         "resume (idle only)")
async def _resume(service: Any, args: List[str]) -> Dict[str, Any]:
    _no_args(args, "resume")
    return P.ok(await service.resume_saved())


@command("save", "save", "write the state snapshot now")
async def _save(service: Any, args: List[str]) -> Dict[str, Any]:
    _no_args(args, "save")
    ok = await service.save_now()
    if not ok:
        raise RuntimeError("saving failed: %s" % (service.store.last_error or "see the log"))
    return P.ok("saved to %s" % service.store.dir)
