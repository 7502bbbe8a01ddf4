"""grip kg build | explain | show: the co-occurrence knowledge graph.

  grip kg build --split train --out FILE        rooms of the simulator's train split
  grip kg build --seeds 0-74 --out FILE         rooms of generated scenes by seed
  grip kg build --scenes A.json B.json --out F  rooms of scene JSON files
  grip kg build --labels-file F.txt --out FILE  one scene per line, labels comma-separated
  grip kg explain GOAL [--from ANCHOR] [--kg FILE] [--top K]   ranked relay chains
  grip kg show [--kg FILE]                      summary, clusters and modularity Q
  grip kg scene [FILE] [--ground QUERY]         a saved scene graph, and grounding
"""
from __future__ import annotations

import argparse
import sys
from typing import Any, List, Optional, Tuple

from runtime.labels import coco_names


def register(sub: argparse._SubParsersAction) -> None:
    from runtime.cli.common import add_config_arg, config_number_arg
    p = sub.add_parser("kg", help="co-occurrence knowledge graph: build, explain",
                       description="Build, inspect and query the co-occurrence knowledge graph "
                       "that picks relay objects.")
    ksub = p.add_subparsers(dest="kg_command", metavar="ACTION")

    b = ksub.add_parser("build", help="count co-occurrences over scenes and write the graph")
    src = b.add_mutually_exclusive_group(required=True)
    src.add_argument("--split", help="simulator split (drivers/sim/splits.py), e.g. train")
    src.add_argument("--seeds", help="generated scenes by seed: A-B (inclusive) or A,B,C")
    src.add_argument("--scenes", nargs="+", metavar="FILE", help="scene JSON files")
    src.add_argument("--labels-file", metavar="FILE",
                     help="text file: one scene per line, labels comma-separated")
    b.add_argument("--out", required=True, metavar="FILE", help="graph file to write (JSON)")
    b.add_argument("--unit", default="room", choices=("room", "apartment"),
                   help="what counts as one scene for co_freq (default: room)")
    add_config_arg(b)
    b.set_defaults(func=_build)

    e = ksub.add_parser("explain", help="print the ranked relay chains to GOAL with weights")
    e.add_argument("goal", metavar="GOAL", help="object to find (a label or everyday word)")
    e.add_argument("--from", dest="start", metavar="ANCHOR", help="start anchor (an object)")
    e.add_argument("--kg", metavar="FILE", help="graph file (default: planning.kg_path)")
    e.add_argument("--top", type=config_number_arg("planning.relay_top_k"), metavar="K",
                   help="chains to list (planning.relay_top_k)")
    e.add_argument("--max-hops", type=config_number_arg("planning.relay_max_hops"),
                   metavar="H", help="most relays per chain (planning.relay_max_hops)")
    e.add_argument("--hop-penalty", type=config_number_arg("planning.relay_hop_penalty"),
                   metavar="P",
                   help="per-edge penalty (planning.relay_hop_penalty; 0 = the paper)")
    e.add_argument("--exclude", default="", metavar="A,B", help="labels never used as relays")
    add_config_arg(e)
    e.set_defaults(func=_explain)

    g = ksub.add_parser("scene", help="print a saved scene graph (DovSG) and ground queries")
    g.add_argument("file", nargs="?", help="scene-graph file (default: memory.path)")
    g.add_argument("--ground", action="append", default=[], metavar="QUERY",
                   help="a description to ground, e.g. 'the cup on the table' (repeatable)")
    g.add_argument("--min-confidence", type=config_number_arg("planning.anchor_min_confidence"),
                   default=None, metavar="C",
                   help="ignore nodes below this confidence (planning.anchor_min_confidence)")
    add_config_arg(g)
    g.set_defaults(func=_scene)

    s = ksub.add_parser("show", help="summary, clusters and modularity Q of a graph")
    s.add_argument("--kg", metavar="FILE", help="graph file (default: planning.kg_path)")
    add_config_arg(s)
    s.set_defaults(func=_show)
    p.set_defaults(func=lambda args: (p.print_help(sys.stderr), 2)[1])


def _err(msg: str) -> int:
    sys.stderr.write("grip kg: %s\n" % msg)
    return 1


def _parse_seeds(text: str) -> List[int]:
    try:
        if "-" in text and "," not in text:
            a, b = (int(x) for x in text.split("-", 1))
            if b < a:
                raise ValueError
            return list(range(a, b + 1))
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ValueError("--seeds: got %r, expected A-B (A <= B) or a comma-separated list of "
                         "integers" % text) from None


def _typed_sets_from_seeds(seeds: List[int], unit: str) -> List[Tuple[Optional[str], List[str]]]:
    from drivers.sim.generator import generate_scene
    from runtime.planning.cooccurrence import typed_label_sets
    out: List[Tuple[Optional[str], List[str]]] = []
    vocab = list(coco_names())
    for s in seeds:
        out += typed_label_sets(generate_scene(s), unit, vocab)
    return out


def _build(args: argparse.Namespace) -> int:
    from runtime.cli.common import settings_from_args
    from runtime.planning.cooccurrence import (CooccurrenceGraph, KnowledgeGraphError,
                                               parse_labels_file, typed_label_sets)
    settings = settings_from_args(args)
    prov: dict = {"unit": args.unit}
    try:
        if args.split:
            try:
                from drivers.sim.splits import split_seeds
            except ImportError:
                return _err("--split needs drivers/sim/splits.py (the simulator's splits), "
                            "which is not installed; use --seeds A-B instead")
            try:
                seeds = list(split_seeds(args.split))
            except (KeyError, ValueError) as exc:
                return _err("--split %s: %s" % (args.split, exc))
            typed = _typed_sets_from_seeds(seeds, args.unit)
            prov.update(source="simulator split", split=args.split, seeds=seeds)
        elif args.seeds:
            seeds = _parse_seeds(args.seeds)
            typed = _typed_sets_from_seeds(seeds, args.unit)
            prov.update(source="generated scenes", seeds=seeds)
        elif args.scenes:
            from drivers.sim.scene import SceneError, load_scene
            typed = []
            vocab = list(coco_names())
            for path in args.scenes:
                try:
                    sc = load_scene(path)
                except (SceneError, OSError, ValueError) as exc:
                    return _err("--scenes %s: %s" % (path, exc))
                typed += typed_label_sets(sc, args.unit, vocab)
            prov.update(source="scene files", files=list(args.scenes))
        else:
            typed = [(None, labels) for labels in parse_labels_file(args.labels_file)]
            prov.update(source="labels file", file=args.labels_file, unit="line")
        if not typed:
            return _err("no scenes with objects found in the given source")
        p = settings.planning
        g = CooccurrenceGraph.from_scenes([l for _, l in typed], prov,
                                          room_types=[t for t, _ in typed],
                                          cluster_seed=p.kg_cluster_seed,
                                          cluster_resolution=p.kg_cluster_resolution)
        g.save(args.out)
    except (KnowledgeGraphError, ValueError) as exc:
        return _err(str(exc))
    except OSError as exc:
        return _err("cannot write %s: %s" % (args.out, exc))
    sys.stdout.write("wrote %s: %s\n" % (args.out, g.summary()))
    sys.stdout.write(_clusters_text(g) + "\n")
    return 0


def _clusters_text(g: Any) -> str:
    c = g.clusters()
    lines = ["%d clusters, modularity Q = %.4f (Louvain, seed %d, resolution %g)"
             % (len(c.communities), c.modularity, c.seed, c.resolution)]
    for i, members in enumerate(c.communities):
        dom = g.dominant_room(members)
        tag = " [mostly %s, %.0f%%]" % (dom[0], 100 * dom[1]) if dom else ""
        lines.append("  C%d (%d)%s: %s" % (i, len(members), tag, ", ".join(members)))
    return "\n".join(lines)


def _load_kg(args: argparse.Namespace, settings: Any) -> Any:
    from runtime.paths import resolve
    from runtime.planning.cooccurrence import CooccurrenceGraph
    path = args.kg or resolve(settings.planning.kg_path)
    return CooccurrenceGraph.load(path), path


def _to_label(text: str, kg: Any) -> str:
    """A KG label for user text: exact, else through the vocabulary, else a clear error."""
    from runtime.planning.cooccurrence import UnknownLabelError
    t = text.strip().lower()
    if t in kg:
        return t
    sugg: List[str] = []
    try:
        from runtime.perception.vocabulary import Vocabulary
        vocab = Vocabulary.load(labels=None, embeddings_path=None)
        try:
            lab = vocab.resolve(t)
            if lab in kg:
                return lab
            sugg = [lab] if lab else []
        except ValueError as exc:
            sugg = [c for c in getattr(exc, "candidates", []) if c in kg]
    except (ImportError, OSError, ValueError):
        pass
    sugg = [s for s in sugg if s in kg] or kg.suggestions(t)
    raise UnknownLabelError(text, sugg, "object")


def _explain(args: argparse.Namespace) -> int:
    from runtime.cli.common import settings_from_args
    from runtime.planning.cooccurrence import KnowledgeGraphError
    from runtime.planning.relay import RelayPlanner
    settings = settings_from_args(args)
    p = settings.planning
    try:
        kg, path = _load_kg(args, settings)
        goal = _to_label(args.goal, kg)
        start = _to_label(args.start, kg) if args.start else None
        exclude = [_to_label(x, kg) for x in args.exclude.split(",") if x.strip()]
        hops = p.relay_max_hops if args.max_hops is None else args.max_hops
        top = p.relay_top_k if args.top is None else args.top
        pen = p.relay_hop_penalty if args.hop_penalty is None else args.hop_penalty
        planner = RelayPlanner(kg, hops, top, pen)
        text = planner.explain(goal, start, top, exclude)
    except (KnowledgeGraphError, ValueError) as exc:
        return _err(str(exc))
    sys.stdout.write("knowledge graph %s: %s\n" % (path, kg.summary()))
    sys.stdout.write(text + "\n")
    return 0


def _show(args: argparse.Namespace) -> int:
    from runtime.cli.common import settings_from_args
    from runtime.planning.cooccurrence import KnowledgeGraphError
    settings = settings_from_args(args)
    try:
        kg, path = _load_kg(args, settings)
    except KnowledgeGraphError as exc:
        return _err(str(exc))
    sys.stdout.write("%s: %s\n%s\n" % (path, kg.summary(), _clusters_text(kg)))
    return 0


def _scene(args: argparse.Namespace) -> int:
    from runtime.cli.common import settings_from_args
    from runtime.memory.layer import load_vocabulary
    from runtime.memory.store import SceneGraphFileError, SceneGraphStore
    from runtime.paths import resolve
    settings = settings_from_args(args)
    p = settings.planning
    mem_path = settings.memory.path
    path = args.file or (resolve(mem_path) if mem_path else "")
    if not path:
        return _err("no scene-graph file given and memory.path is empty")
    try:
        vocab = load_vocabulary(settings)
        graph = SceneGraphStore(path).load(vocab)
    except FileNotFoundError:
        return _err("%s: no such scene-graph file" % path)
    except (SceneGraphFileError, ValueError) as exc:
        return _err(str(exc))
    sys.stdout.write(graph.explain() + "\n")
    thr = p.anchor_min_confidence if args.min_confidence is None else args.min_confidence
    for q in args.ground:
        try:
            got = graph.ground(q, min_confidence=thr)
        except ValueError as exc:
            return _err(str(exc))
        sys.stdout.write("ground: %s\n" % (got.explain(graph.params.ground_alpha) if got else
                                           "%r: no node with confidence >= %.2f" % (q, thr)))
    return 0
