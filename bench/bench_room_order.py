"""In which order did the robot enter the rooms, and what did that cost?

    python bench/bench_room_order.py --records RUN_DIR [--variant full] [--detectable FILE]

For each episode of a `grip eval --out` directory, the recorded trajectory is placed in
the simulator's rooms (drivers/sim/generator.py rebuilds each scene from its seed; hallways
are left out, a stay of under MIN_STAY poses is a pass-through) and the episode is put in
one class: it starts in a room that holds the goal, enters such a room first, enters one,
two or three and more other rooms before one, or never enters one. SR and SPL are given per
class. --detectable takes bench_detectability.py's --json output of the same split, count
and seed, and keeps only the episodes whose goal the camera can box at all.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from collections import defaultdict
from typing import Dict, List, Optional

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from drivers.sim.generator import generate_scene  # noqa: E402

MIN_STAY = 5   # poses (primitives) in a room before it counts as entered


def room_visits(scene, trajectory) -> List[str]:
    """Room ids in the order entered (hallways left out, short stays dropped, repeats
    merged)."""
    runs: List[List] = []
    for x, y in trajectory:
        room = scene.room_at(x, y)
        if room is None or room.type == "hallway":
            continue
        if runs and runs[-1][0] == room.id:
            runs[-1][1] += 1
        else:
            runs.append([room.id, 1])
    out: List[str] = []
    for rid, n in runs:
        if n >= MIN_STAY and (not out or out[-1] != rid):
            out.append(rid)
    return out


def order_class(scene, rec: dict) -> str:
    goal_rooms = {o.room for o in scene.objects_with_label(rec["target"])}
    start = scene.room_at(rec["start"][0], rec["start"][1])
    if start is not None and start.id in goal_rooms:
        return "0 starts in the goal's room"
    visits = room_visits(scene, rec["trajectory"])
    first = next((i for i, rid in enumerate(visits) if rid in goal_rooms), None)
    if first is None:
        return "5 never enters the goal's room"
    if first == 0:
        return "1 the goal's room first"
    return ("2 one other room first", "3 two other rooms first",
            "4 three or more first")[min(first, 3) - 1]


def main(argv: Optional[List[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--records", required=True, help="a grip eval --out directory")
    ap.add_argument("--variant", default="full")
    ap.add_argument("--detectable", default="",
                    help="bench_detectability.py --json output: only detectable episodes")
    a = ap.parse_args(argv)
    keep = None
    if a.detectable:
        with open(a.detectable) as f:
            keep = {r["episode"] for r in json.load(f)["rows"] if r["best_quality"] > 0}
    scenes: Dict[int, object] = {}
    classes: Dict[str, List[dict]] = defaultdict(list)
    with open(os.path.join(a.records, "episodes.jsonl")) as f:
        for line in f:
            rec = json.loads(line)
            if rec["variant"] != a.variant or (keep is not None and rec["episode_id"] not in keep):
                continue
            if rec["seed"] not in scenes:
                scenes[rec["seed"]] = generate_scene(rec["seed"])
            classes[order_class(scenes[rec["seed"]], rec)].append(rec)
    if not classes:
        print("no %s episodes in %s" % (a.variant, a.records), file=sys.stderr)
        return 1
    print("| first room entered | episodes | SR | SPL |")
    print("|---|---|---|---|")
    for name in sorted(classes):
        recs = classes[name]
        n = len(recs)
        print("| %s | %d | %.1f | %.1f |" % (name[2:], n,
                                            100.0 * sum(r["success"] for r in recs) / n,
                                            100.0 * sum(r["spl"] for r in recs) / n))
    return 0


if __name__ == "__main__":
    sys.exit(main())
