"""The versioned JSON scene format of the simulated apartment.

A scene is an apartment: an outline polygon, rooms (typed polygons), walls (thick segments,
already split around their doorways), doorways (which rooms they join), non-COCO
furniture (counters, desks, shelves... obstacles the detector never reports) and COCO
objects (what the camera can detect). World frame of docs/architecture.md: metres, x/y on
the floor, z up from the floor, yaw CCW.

Bodies (furniture and objects) share one geometry description: ``position`` is the centre
of the body's 3D box (x, y, z), ``size`` = (w, d, h) with w along the body's yaw, d across
it and h vertical, ``shape`` one of

- ``box``: a solid prism (a couch, a fridge, a backpack);
- ``cylinder``: a solid vertical cylinder of diameter w (a potted plant, a ball);
- ``legs``: four legs at the corners plus a 4 cm top slab (tables, chairs, desks): the
  LiDAR and the robot meet only the legs under the top.

``support`` is the id of the body it stands on (a laptop on a desk) or None (the floor,
or a wall for a clock). ``material`` ("matte", "dark", "glossy") drives LiDAR dropouts.

Version 1 document::

    {"format": "grip-r-scene", "version": 1, "name": ..., "seed": ...,
     "outline": [[x, y], ...],
     "rooms": [{"id", "type", "polygon"}],
     "walls": [{"id", "a": [x, y], "b": [x, y], "thickness", "height"}],
     "doorways": [{"id", "center": [x, y], "width", "rooms": [id, id]}],
     "furniture": [{"id", "kind", "room", "position", "yaw", "size", "shape", "support",
                    "material"}],
     "objects": [{"id", "label", "room", "position", "yaw", "size", "shape", "support",
                  "material"}]}

Loading validates everything and raises SceneError naming the JSON path of the first bad
value, e.g. ``objects[3].label: got 'sofa', expected a COCO class name (e.g. 'couch')``.
"""
from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence, Tuple

from drivers.sim.coco import COCO_ID
from runtime.atomicio import atomic_write_text

_NUM_LIST = re.compile(r"\[\s*((?:-?[0-9.eE+-]+,?\s*)+)\]")

FORMAT = "grip-r-scene"
VERSION = 1

ROOM_TYPES = ("kitchen", "living room", "bedroom", "bathroom", "office", "hallway")
SHAPES = ("box", "cylinder", "legs")
MATERIALS = ("matte", "dark", "glossy")
# Structural furniture the detector cannot see. None of these is a COCO name.
FURNITURE_KINDS = ("counter", "cabinet", "desk", "shelf", "wardrobe", "nightstand",
                   "tv stand", "coffee table", "vanity", "dresser", "radiator")

Point = Tuple[float, float]
Vec3 = Tuple[float, float, float]


class SceneError(ValueError):
    """A scene document is malformed; the message names the JSON path and expectation."""

    def __init__(self, path: str, value: Any, expected: str) -> None:
        self.path, self.value, self.expected = path, value, expected
        shown = repr(value)
        if len(shown) > 60:
            shown = shown[:57] + "..."
        super().__init__("%s: got %s, expected %s" % (path or "<scene>", shown, expected))


@dataclass(frozen=True)
class Room:
    id: str
    type: str
    polygon: Tuple[Point, ...]

    def contains(self, x: float, y: float, tol: float = 0.0) -> bool:
        return point_in_polygon(x, y, self.polygon) or (
            tol > 0 and polygon_distance(x, y, self.polygon) <= tol)

    @property
    def area(self) -> float:
        return abs(polygon_area(self.polygon))


@dataclass(frozen=True)
class Wall:
    id: str
    a: Point
    b: Point
    thickness: float = 0.1
    height: float = 2.5

    @property
    def length(self) -> float:
        return math.hypot(self.b[0] - self.a[0], self.b[1] - self.a[1])


@dataclass(frozen=True)
class Doorway:
    id: str
    center: Point
    width: float
    rooms: Tuple[str, str]


@dataclass(frozen=True)
class Body:
    """Geometry shared by furniture and objects (see the module doc)."""

    id: str
    room: str
    position: Vec3
    yaw: float
    size: Vec3
    shape: str = "box"
    support: Optional[str] = None
    material: str = "matte"

    @property
    def z_range(self) -> Tuple[float, float]:
        return (self.position[2] - 0.5 * self.size[2], self.position[2] + 0.5 * self.size[2])

    @property
    def top(self) -> float:
        return self.position[2] + 0.5 * self.size[2]

    def footprint(self) -> List[Point]:
        """The four corners of the footprint rectangle, CCW."""
        return box_corners(self.position[0], self.position[1], self.yaw,
                           self.size[0], self.size[1])


@dataclass(frozen=True)
class Furniture(Body):
    kind: str = "cabinet"


@dataclass(frozen=True)
class SceneObject(Body):
    label: str = ""

    @property
    def class_id(self) -> int:
        return COCO_ID[self.label]


@dataclass
class Scene:
    name: str
    seed: Optional[int]
    outline: Tuple[Point, ...]
    rooms: List[Room]
    walls: List[Wall]
    doorways: List[Doorway] = field(default_factory=list)
    furniture: List[Furniture] = field(default_factory=list)
    objects: List[SceneObject] = field(default_factory=list)
    version: int = VERSION

    # --- look-ups --------------------------------------------------------------------

    def room(self, room_id: str) -> Room:
        for r in self.rooms:
            if r.id == room_id:
                return r
        raise KeyError("no room %r in scene %s" % (room_id, self.name))

    def body(self, body_id: str) -> Body:
        for b in self.furniture:
            if b.id == body_id:
                return b
        for o in self.objects:
            if o.id == body_id:
                return o
        raise KeyError("no furniture or object %r in scene %s" % (body_id, self.name))

    def objects_with_label(self, label: str) -> List[SceneObject]:
        return [o for o in self.objects if o.label == label]

    @property
    def labels(self) -> List[str]:
        """The distinct COCO labels present, sorted."""
        return sorted({o.label for o in self.objects})

    def room_at(self, x: float, y: float) -> Optional[Room]:
        for r in self.rooms:
            if r.contains(x, y):
                return r
        return None

    def bounds(self) -> Tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the outline and walls."""
        xs = [p[0] for p in self.outline] + [w.a[0] for w in self.walls] + [w.b[0] for w in self.walls]
        ys = [p[1] for p in self.outline] + [w.a[1] for w in self.walls] + [w.b[1] for w in self.walls]
        return (min(xs), min(ys), max(xs), max(ys))

    # --- JSON ------------------------------------------------------------------------

    def to_dict(self) -> Dict[str, Any]:
        def body(b: Body) -> Dict[str, Any]:
            d: Dict[str, Any] = {"id": b.id}
            if isinstance(b, SceneObject):
                d["label"] = b.label
            else:
                d["kind"] = b.kind  # type: ignore[attr-defined]
            d.update({"room": b.room, "position": [_r(v) for v in b.position],
                      "yaw": _r(b.yaw), "size": [_r(v) for v in b.size], "shape": b.shape,
                      "support": b.support, "material": b.material})
            return d

        return {
            "format": FORMAT, "version": self.version, "name": self.name, "seed": self.seed,
            "outline": [[_r(x), _r(y)] for x, y in self.outline],
            "rooms": [{"id": r.id, "type": r.type,
                       "polygon": [[_r(x), _r(y)] for x, y in r.polygon]} for r in self.rooms],
            "walls": [{"id": w.id, "a": [_r(w.a[0]), _r(w.a[1])], "b": [_r(w.b[0]), _r(w.b[1])],
                       "thickness": _r(w.thickness), "height": _r(w.height)}
                      for w in self.walls],
            "doorways": [{"id": d.id, "center": [_r(d.center[0]), _r(d.center[1])],
                          "width": _r(d.width), "rooms": list(d.rooms)} for d in self.doorways],
            "furniture": [body(b) for b in self.furniture],
            "objects": [body(o) for o in self.objects],
        }

    def to_json(self) -> str:
        text = json.dumps(self.to_dict(), indent=1, sort_keys=False)
        # Keep number lists (points, sizes) on one line; deterministic and readable.
        return _NUM_LIST.sub(lambda m: "[" + ", ".join(m.group(1).split()).replace(",,", ",")
                             + "]", text) + "\n"

    @staticmethod
    def from_dict(d: Any) -> "Scene":
        return _parse_scene(d)


def _r(v: float) -> float:
    """Round to 0.1 mm so that JSON output is stable and compact."""
    out = round(float(v), 4)
    return 0.0 if out == 0 else out


def load_scene(path: str) -> Scene:
    """Read and validate a scene JSON file (SceneError on any problem)."""
    try:
        with open(path, "r", encoding="utf-8") as fh:
            data = json.load(fh)
    except FileNotFoundError:
        raise SceneError("", path, "an existing scene file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError("", path, "a readable UTF-8 file (%s)" % exc) from None
    except json.JSONDecodeError as exc:
        raise SceneError("", path, "valid JSON (%s at line %d column %d)"
                         % (exc.msg, exc.lineno, exc.colno)) from None
    return Scene.from_dict(data)


def save_scene(scene: Scene, path: str) -> None:
    """Write the scene as JSON atomically (temp file, fsync, rename)."""
    atomic_write_text(path, scene.to_json())


# --- geometry helpers (shared by the generator, ground truth and rendering) -----------

def box_corners(cx: float, cy: float, yaw: float, w: float, d: float) -> List[Point]:
    c, s = math.cos(yaw), math.sin(yaw)
    out = []
    for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
        px, py = 0.5 * w * sx, 0.5 * d * sy
        out.append((cx + c * px - s * py, cy + s * px + c * py))
    return out


def polygon_area(poly: Sequence[Point]) -> float:
    """Signed area (CCW positive)."""
    a = 0.0
    n = len(poly)
    for i in range(n):
        x1, y1 = poly[i]
        x2, y2 = poly[(i + 1) % n]
        a += x1 * y2 - x2 * y1
    return 0.5 * a


def point_in_polygon(x: float, y: float, poly: Sequence[Point]) -> bool:
    inside = False
    n = len(poly)
    for i in range(n):
        x1, y1 = poly[i]
        x2, y2 = poly[(i + 1) % n]
        if (y1 > y) != (y2 > y):
            xi = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
            if x < xi:
                inside = not inside
    return inside


def polygon_distance(x: float, y: float, poly: Sequence[Point]) -> float:
    """Distance from a point to the polygon's boundary."""
    best = math.inf
    n = len(poly)
    for i in range(n):
        best = min(best, segment_distance(x, y, poly[i], poly[(i + 1) % n]))
    return best


def segment_distance(x: float, y: float, a: Point, b: Point) -> float:
    dx, dy = b[0] - a[0], b[1] - a[1]
    L2 = dx * dx + dy * dy
    t = 0.0 if L2 == 0 else max(0.0, min(1.0, ((x - a[0]) * dx + (y - a[1]) * dy) / L2))
    return math.hypot(x - a[0] - t * dx, y - a[1] - t * dy)


# --- validation -----------------------------------------------------------------------

def _need(d: Any, key: str, path: str) -> Any:
    if key not in d:
        raise SceneError(path + "." + key if path else key, None, "a value (missing key)")
    return d[key]


def _table(v: Any, path: str, keys: Sequence[str]) -> Dict[str, Any]:
    if not isinstance(v, dict):
        raise SceneError(path, v, "an object with keys " + ", ".join(keys))
    extra = sorted(set(v) - set(keys))
    if extra:
        raise SceneError(path + "." + extra[0], v[extra[0]],
                         "no such key; known keys: " + ", ".join(keys))
    return v


def _num(v: Any, path: str, lo: Optional[float] = None, hi: Optional[float] = None,
         lo_open: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise SceneError(path, v, "a finite number")
    if lo is not None and (v < lo or (lo_open and v <= lo)):
        raise SceneError(path, v, "a number %s %g" % (">" if lo_open else ">=", lo))
    if hi is not None and v > hi:
        raise SceneError(path, v, "a number <= %g" % hi)
    return float(v)


def _str(v: Any, path: str) -> str:
    if not isinstance(v, str) or not v:
        raise SceneError(path, v, "a non-empty string")
    return v


def _vec(v: Any, n: int, path: str, lo: Optional[float] = None, lo_open: bool = False
         ) -> Tuple[float, ...]:
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise SceneError(path, v, "a list of %d numbers" % n)
    return tuple(_num(x, "%s[%d]" % (path, i), lo, lo_open=lo_open) for i, x in enumerate(v))


def _list(v: Any, path: str) -> list:
    if not isinstance(v, list):
        raise SceneError(path, v, "a list")
    return v


def _polygon(v: Any, path: str) -> Tuple[Point, ...]:
    pts = _list(v, path)
    if len(pts) < 3:
        raise SceneError(path, v, "a polygon of at least 3 [x, y] points")
    poly = tuple(_vec(p, 2, "%s[%d]" % (path, i)) for i, p in enumerate(pts))
    if abs(polygon_area(poly)) < 1e-6:  # type: ignore[arg-type]
        raise SceneError(path, v, "a polygon with non-zero area")
    return poly  # type: ignore[return-value]


def _close_name(label: str) -> str:
    import difflib
    hits = difflib.get_close_matches(label, list(COCO_ID), n=1, cutoff=0.5)
    return " (e.g. %r)" % hits[0] if hits else ""


_BODY_KEYS = ("id", "room", "position", "yaw", "size", "shape", "support", "material")


def _parse_body(v: Any, path: str, is_object: bool, rooms: Dict[str, Room]) -> Body:
    keys = _BODY_KEYS + (("label",) if is_object else ("kind",))
    t = _table(v, path, keys)
    bid = _str(_need(t, "id", path), path + ".id")
    room = _str(_need(t, "room", path), path + ".room")
    if room not in rooms:
        raise SceneError(path + ".room", room, "one of the room ids " + ", ".join(sorted(rooms)))
    pos = _vec(_need(t, "position", path), 3, path + ".position")
    yaw = _num(t.get("yaw", 0.0), path + ".yaw")
    size = _vec(_need(t, "size", path), 3, path + ".size", lo=0.0, lo_open=True)
    shape = t.get("shape", "box")
    if shape not in SHAPES:
        raise SceneError(path + ".shape", shape, "one of " + ", ".join(SHAPES))
    support = t.get("support")
    if support is not None and not isinstance(support, str):
        raise SceneError(path + ".support", support, "an id string or null")
    material = t.get("material", "matte")
    if material not in MATERIALS:
        raise SceneError(path + ".material", material, "one of " + ", ".join(MATERIALS))
    if pos[2] - 0.5 * size[2] < -1e-3:
        raise SceneError(path + ".position[2]", pos[2], "a centre height >= size[2]/2 = %g "
                         "(the body would go through the floor)" % (0.5 * size[2]))
    if not rooms[room].contains(pos[0], pos[1], tol=0.1):
        raise SceneError(path + ".position", list(pos), "a point inside room %r" % room)
    common = dict(id=bid, room=room, position=pos, yaw=yaw, size=size, shape=shape,
                  support=support, material=material)
    if is_object:
        label = _need(t, "label", path)
        if not isinstance(label, str) or label not in COCO_ID:
            raise SceneError(path + ".label", label, "a COCO class name"
                             + (_close_name(label) if isinstance(label, str) else ""))
        return SceneObject(label=label, **common)  # type: ignore[arg-type]
    kind = _need(t, "kind", path)
    if kind not in FURNITURE_KINDS:
        hint = " (COCO things belong in objects)" if kind in COCO_ID else ""
        raise SceneError(path + ".kind", kind, "a furniture kind: " + ", ".join(FURNITURE_KINDS)
                         + hint)
    return Furniture(kind=kind, **common)  # type: ignore[arg-type]


def _parse_scene(d: Any) -> Scene:
    top = _table(d, "", ("format", "version", "name", "seed", "outline", "rooms", "walls",
                         "doorways", "furniture", "objects"))
    if top.get("format") != FORMAT:
        raise SceneError("format", top.get("format"), repr(FORMAT))
    version = top.get("version")
    if version != VERSION:
        raise SceneError("version", version, "%d (the only version this build reads)" % VERSION)
    name = _str(top.get("name", "scene"), "name")
    seed = top.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
        raise SceneError("seed", seed, "an integer or null")
    outline = _polygon(_need(top, "outline", ""), "outline")

    rooms: Dict[str, Room] = {}
    for i, rv in enumerate(_list(_need(top, "rooms", ""), "rooms")):
        p = "rooms[%d]" % i
        t = _table(rv, p, ("id", "type", "polygon"))
        rid = _str(_need(t, "id", p), p + ".id")
        if rid in rooms:
            raise SceneError(p + ".id", rid, "a unique room id")
        rtype = _need(t, "type", p)
        if rtype not in ROOM_TYPES:
            raise SceneError(p + ".type", rtype, "one of " + ", ".join(ROOM_TYPES))
        rooms[rid] = Room(rid, rtype, _polygon(_need(t, "polygon", p), p + ".polygon"))
    if not rooms:
        raise SceneError("rooms", [], "at least one room")

    walls: List[Wall] = []
    for i, wv in enumerate(_list(top.get("walls", []), "walls")):
        p = "walls[%d]" % i
        t = _table(wv, p, ("id", "a", "b", "thickness", "height"))
        a = _vec(_need(t, "a", p), 2, p + ".a")
        b = _vec(_need(t, "b", p), 2, p + ".b")
        if math.hypot(b[0] - a[0], b[1] - a[1]) < 1e-3:
            raise SceneError(p + ".b", list(b), "an end point at least 1 mm from a")
        walls.append(Wall(_str(_need(t, "id", p), p + ".id"), a, b,  # type: ignore[arg-type]
                          _num(t.get("thickness", 0.1), p + ".thickness", 0.0, 1.0, True),
                          _num(t.get("height", 2.5), p + ".height", 0.0, 10.0, True)))

    doorways: List[Doorway] = []
    for i, dv in enumerate(_list(top.get("doorways", []), "doorways")):
        p = "doorways[%d]" % i
        t = _table(dv, p, ("id", "center", "width", "rooms"))
        rr = _need(t, "rooms", p)
        if not isinstance(rr, list) or len(rr) != 2:
            raise SceneError(p + ".rooms", rr, "a list of 2 room ids")
        for j, r in enumerate(rr):
            if r not in rooms:
                raise SceneError("%s.rooms[%d]" % (p, j), r, "one of the room ids "
                                 + ", ".join(sorted(rooms)))
        doorways.append(Doorway(_str(_need(t, "id", p), p + ".id"),
                                _vec(_need(t, "center", p), 2, p + ".center"),  # type: ignore
                                _num(_need(t, "width", p), p + ".width", 0.0, 5.0, True),
                                (rr[0], rr[1])))

    furniture = [_parse_body(v, "furniture[%d]" % i, False, rooms)
                 for i, v in enumerate(_list(top.get("furniture", []), "furniture"))]
    objects = [_parse_body(v, "objects[%d]" % i, True, rooms)
               for i, v in enumerate(_list(top.get("objects", []), "objects"))]

    # Ids are one namespace across walls, doorways and bodies; supports must resolve
    # without cycles.
    seen: Dict[str, str] = {}
    for kind, items in (("walls", walls), ("doorways", doorways), ("furniture", furniture),
                        ("objects", objects)):
        for i, it in enumerate(items):
            if it.id in seen:
                raise SceneError("%s[%d].id" % (kind, i), it.id,
                                 "an id unique in the scene (already used in %s)" % seen[it.id])
            seen[it.id] = kind
    bodies: Dict[str, Body] = {b.id: b for b in list(furniture) + list(objects)}
    for kind, items in (("furniture", furniture), ("objects", objects)):
        for i, b in enumerate(items):
            p = "%s[%d].support" % (kind, i)
            chain = [b.id]
            cur: Optional[Body] = b
            while cur is not None and cur.support is not None:
                if cur.support not in bodies:
                    raise SceneError(p, b.support, "null or the id of a furniture or object")
                if cur.support in chain:
                    raise SceneError(p, b.support, "a support chain without cycles (%s)"
                                     % " -> ".join(chain + [cur.support]))
                chain.append(cur.support)
                cur = bodies[cur.support]
    return Scene(name=name, seed=seed, outline=outline, rooms=list(rooms.values()),
                 walls=walls, doorways=doorways, furniture=furniture, objects=objects,
                 version=version)
