"""Hand-made scenes with exactly known geometry (tests, benchmarks, demos).

``room_scene`` is one rectangular room [0, depth] x [0, width] (x forward, y left) with
walls centred on its edges; ``two_rooms_scene`` splits it at x = split with an optional
doorway. Bodies are given as short tuples and validated through Scene.from_dict.
"""
from __future__ import annotations

from typing import Any, Dict, List, Optional, Sequence, Tuple

from drivers.sim.scene import Scene

Obj = Tuple[str, Tuple[float, float, float], Tuple[float, float, float]]


def _body(i: int, name: str, pos: Sequence[float], size: Sequence[float], room: str,
          is_object: bool, shape: str = "box", support: Optional[str] = None,
          yaw: float = 0.0, material: str = "matte") -> Dict[str, Any]:
    z = pos[2] if len(pos) > 2 else 0.5 * size[2]
    d: Dict[str, Any] = {"id": ("o%d" if is_object else "f%d") % i,
                         ("label" if is_object else "kind"): name, "room": room,
                         "position": [pos[0], pos[1], z], "yaw": yaw, "size": list(size),
                         "shape": shape, "support": support, "material": material}
    return d


def room_scene(depth: float = 4.0, width: float = 3.0, thickness: float = 0.1,
               objects: Sequence[Dict[str, Any]] = (), furniture: Sequence[Dict[str, Any]] = (),
               extra_walls: Sequence[Tuple[Tuple[float, float], Tuple[float, float]]] = (),
               room_type: str = "living room") -> Scene:
    """A single room; objects/furniture are dicts of _body's keyword arguments."""
    walls = [((0.0, 0.0), (depth, 0.0)), ((depth, 0.0), (depth, width)),
             ((depth, width), (0.0, width)), ((0.0, width), (0.0, 0.0))] + list(extra_walls)
    doc = {
        "format": "grip-r-scene", "version": 1, "name": "room", "seed": None,
        "outline": [[0, 0], [depth, 0], [depth, width], [0, width]],
        "rooms": [{"id": "r0", "type": room_type,
                   "polygon": [[0, 0], [depth, 0], [depth, width], [0, width]]}],
        "walls": [{"id": "w%d" % i, "a": list(a), "b": list(b), "thickness": thickness,
                   "height": 2.5} for i, (a, b) in enumerate(walls)],
        "doorways": [],
        "furniture": [_body(i, is_object=False, room="r0", **f) for i, f in enumerate(furniture)],
        "objects": [_body(i, is_object=True, room="r0", **o) for i, o in enumerate(objects)],
    }
    return Scene.from_dict(doc)


def two_rooms_scene(depth: float = 6.0, width: float = 3.0, split: float = 3.0,
                    door: Optional[Tuple[float, float]] = (1.5, 0.9),
                    objects: Sequence[Dict[str, Any]] = (),
                    thickness: float = 0.1) -> Scene:
    """Rooms r0 = [0, split] and r1 = [split, depth] along x; door = (y centre, width) in
    the dividing wall, or None for a closed wall. Objects get their room from x."""
    walls: List[Tuple[Tuple[float, float], Tuple[float, float]]] = [
        ((0.0, 0.0), (depth, 0.0)), ((depth, 0.0), (depth, width)),
        ((depth, width), (0.0, width)), ((0.0, width), (0.0, 0.0))]
    doorways = []
    if door is None:
        walls.append(((split, 0.0), (split, width)))
    else:
        yc, w = door
        walls.append(((split, 0.0), (split, yc - 0.5 * w)))
        walls.append(((split, yc + 0.5 * w), (split, width)))
        doorways.append({"id": "d0", "center": [split, yc], "width": w, "rooms": ["r0", "r1"]})
    objs = []
    for i, o in enumerate(objects):
        o = dict(o)
        room = "r0" if o["pos"][0] < split else "r1"
        objs.append(_body(i, is_object=True, room=room, **o))
    doc = {
        "format": "grip-r-scene", "version": 1, "name": "two-rooms", "seed": None,
        "outline": [[0, 0], [depth, 0], [depth, width], [0, width]],
        "rooms": [{"id": "r0", "type": "living room",
                   "polygon": [[0, 0], [split, 0], [split, width], [0, width]]},
                  {"id": "r1", "type": "bedroom",
                   "polygon": [[split, 0], [depth, 0], [depth, width], [split, width]]}],
        "walls": [{"id": "w%d" % i, "a": list(a), "b": list(b), "thickness": thickness,
                   "height": 2.5} for i, (a, b) in enumerate(walls)],
        "doorways": doorways, "furniture": [], "objects": objs,
    }
    return Scene.from_dict(doc)
