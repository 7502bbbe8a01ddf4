"""Seeded procedural apartments: same seed, same scene, byte for byte.

Layout: a rectangular apartment of 2 to 5 rooms, either split recursively (BSP) or, for
4-5 rooms, as a hallway strip with rooms sliced off along it. Adjacent rooms that share at
least 1.2 m of wall may get a doorway; doorways form a spanning tree plus a few loops
(bathrooms keep one door). Walls are the merged room edges with the doorway gaps cut out.

Furniture per room type goes against walls (counters, beds, wardrobes, desks...) or in the
middle (dining and coffee tables), kept out of doorway zones. Small COCO objects are then
placed on or near plausible supports with probabilities that give the scenes a real
co-occurrence structure the knowledge graph can learn: keyboards and mice next to
laptops, backpacks by beds and desks, suitcases by wardrobes, bowls and cups in kitchens,
toothbrushes by bathroom sinks; plus a little clutter anywhere.

A candidate scene is accepted only if the ground truth says every room is reachable and
every object has a reachable cell within the success radius; otherwise the next attempt
(a new stream derived from the same seed) is tried, so the output stays deterministic.
"""
from __future__ import annotations

import math
import random
from typing import Callable, Dict, List, Optional, Tuple

from drivers.sim.scene import Scene
from runtime.perception.object_sizes import SIZES

Rect = Tuple[float, float, float, float]  # x0, y0, x1, y1

WALL_T = 0.10
WALL_H = 2.5
DOOR_W = (0.80, 0.95)
MIN_ROOM = 2.3
MAX_ATTEMPTS = 40
ACCEPT_RADIUS = 1.0   # success radius the acceptance check uses (NavConfig default)
ACCEPT_ROBOT_R = 0.10

# Sizes (w along the body's yaw, d across, h) and shapes of the COCO things we place: the
# one table the localiser's priors read too (runtime/perception/object_sizes.py). On
# furniture an object takes the small end of its range, on the floor the large end.
_SMALL_LABELS = ("cup", "bowl", "bottle", "wine glass", "fork", "knife", "spoon", "banana",
                 "apple", "orange", "book", "cell phone", "remote", "laptop", "keyboard",
                 "mouse", "vase", "scissors", "toothbrush", "hair drier", "teddy bear",
                 "handbag", "clock", "microwave", "toaster", "sink", "potted plant")
_FLOOR_LABELS = ("backpack", "suitcase", "sports ball", "umbrella", "handbag", "teddy bear")
SMALL = {k: (SIZES[k].lo, SIZES[k].shape) for k in _SMALL_LABELS}
FLOOR = {k: (SIZES[k].hi, SIZES[k].shape) for k in _FLOOR_LABELS}
_CLOCK = SIZES["clock"]   # a standing clock is small and deep, a wall clock large and flat
SMALL["clock"] = ((_CLOCK.lo[0], _CLOCK.hi[1], _CLOCK.lo[2]), "box")
CLUTTER = ("cup", "bottle", "book", "cell phone", "remote", "vase", "scissors", "bowl",
           "teddy bear", "handbag", "sports ball", "umbrella", "backpack")


def _aabb(x: float, y: float, yaw: float, w: float, d: float) -> Rect:
    c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
    hx = 0.5 * (c * w + s * d)
    hy = 0.5 * (s * w + c * d)
    return (x - hx, y - hy, x + hx, y + hy)


def _overlap(a: Rect, b: Rect, margin: float = 0.0) -> bool:
    return not (a[2] + margin <= b[0] or b[2] + margin <= a[0] or
                a[3] + margin <= b[1] or b[3] + margin <= a[1])


def _inside(a: Rect, b: Rect) -> bool:
    return a[0] >= b[0] - 1e-9 and a[1] >= b[1] - 1e-9 and a[2] <= b[2] + 1e-9 \
        and a[3] <= b[3] + 1e-9


class _Builder:
    """Accumulates one candidate scene as plain dicts (the JSON document)."""

    def __init__(self, rng: random.Random) -> None:
        self.rng = rng
        self.furniture: List[dict] = []
        self.objects: List[dict] = []
        self.n_body = 0

    def add(self, room: "_Room", is_object: bool, name: str, x: float, y: float, z0: float,
            yaw: float, size: Tuple[float, float, float], shape: str,
            support: Optional[dict] = None, material: str = "matte") -> dict:
        d = {"id": ("o%d" if is_object else "f%d") % len(self.objects if is_object
                                                          else self.furniture),
             ("label" if is_object else "kind"): name, "room": room.id,
             "position": [x, y, z0 + 0.5 * size[2]], "yaw": math.atan2(math.sin(yaw),
                                                                      math.cos(yaw)),
             "size": list(size), "shape": shape,
             "support": support["id"] if support else None, "material": material}
        (self.objects if is_object else self.furniture).append(d)
        d["_aabb"] = _aabb(x, y, yaw, size[0], size[1])
        d["_top"] = z0 + size[2]
        d["_items"] = []
        if support is not None:
            support["_items"].append(d["_aabb"])
        elif z0 < 0.3:
            room.floor.append(d["_aabb"])
        if z0 < 0.3 and support is None:
            room.bodies.append(d)
        return d


class _Room:
    def __init__(self, rid: str, rtype: str, rect: Rect) -> None:
        self.id, self.type, self.rect = rid, rtype, rect
        m = 0.5 * WALL_T + 0.01
        self.inner: Rect = (rect[0] + m, rect[1] + m, rect[2] - m, rect[3] - m)
        self.keepout: List[Rect] = []
        self.floor: List[Rect] = []     # footprints of solid things standing on the floor
        self.bodies: List[dict] = []    # floor-standing furniture and objects

    @property
    def area(self) -> float:
        return (self.rect[2] - self.rect[0]) * (self.rect[3] - self.rect[1])

    def free(self, box: Rect, margin: float, solid: bool = True) -> bool:
        if not _inside(box, self.inner):
            return False
        if any(_overlap(box, k) for k in self.keepout):
            return False
        if solid and any(_overlap(box, f, margin) for f in self.floor):
            return False
        return True

    def against_wall(self, rng: random.Random, w: float, d: float, margin: float = 0.3,
                     side: Optional[int] = None, tries: int = 40
                     ) -> Optional[Tuple[float, float, float, int]]:
        """(x, y, yaw, side): back against a wall, facing into the room."""
        x0, y0, x1, y1 = self.inner
        for _ in range(tries):
            s = rng.randrange(4) if side is None else side
            along = (x1 - x0) if s in (0, 2) else (y1 - y0)
            if along < w:
                continue
            t = rng.uniform(0.5 * w, along - 0.5 * w)
            if s == 0:
                x, y, yaw = x0 + t, y0 + 0.5 * d, 0.0
            elif s == 1:
                x, y, yaw = x1 - 0.5 * d, y0 + t, 0.5 * math.pi
            elif s == 2:
                x, y, yaw = x0 + t, y1 - 0.5 * d, math.pi
            else:
                x, y, yaw = x0 + 0.5 * d, y0 + t, -0.5 * math.pi
            if self.free(_aabb(x, y, yaw, w, d), margin):
                return x, y, yaw, s
        return None

    def middle(self, rng: random.Random, w: float, d: float, clear: float = 0.65,
               tries: int = 30) -> Optional[Tuple[float, float, float]]:
        x0, y0, x1, y1 = self.inner
        for _ in range(tries):
            yaw = 0.0 if (x1 - x0) >= (y1 - y0) else 0.5 * math.pi
            if rng.random() < 0.25:
                yaw += 0.5 * math.pi
            bx = _aabb(0, 0, yaw, w, d)
            hx, hy = bx[2], bx[3]
            lo_x, hi_x = x0 + hx + clear, x1 - hx - clear
            lo_y, hi_y = y0 + hy + clear, y1 - hy - clear
            if lo_x > hi_x or lo_y > hi_y:
                return None
            x, y = rng.uniform(lo_x, hi_x), rng.uniform(lo_y, hi_y)
            if self.free(_aabb(x, y, yaw, w, d), 0.45):
                return x, y, yaw
        return None

    def near(self, rng: random.Random, anchor: dict, w: float, d: float,
             gap: Tuple[float, float] = (0.03, 0.35), tries: int = 30
             ) -> Optional[Tuple[float, float, float]]:
        a = anchor["_aabb"]
        ax, ay = 0.5 * (a[0] + a[2]), 0.5 * (a[1] + a[3])
        ra = 0.5 * math.hypot(a[2] - a[0], a[3] - a[1])
        for _ in range(tries):
            ang = rng.uniform(-math.pi, math.pi)
            dist = ra + 0.5 * max(w, d) + rng.uniform(*gap)
            x, y = ax + dist * math.cos(ang), ay + dist * math.sin(ang)
            yaw = rng.uniform(-math.pi, math.pi)
            if self.free(_aabb(x, y, yaw, w, d), 0.02):
                return x, y, yaw
        return None

    def anywhere(self, rng: random.Random, w: float, d: float, tries: int = 30
                 ) -> Optional[Tuple[float, float, float]]:
        x0, y0, x1, y1 = self.inner
        for _ in range(tries):
            x = rng.uniform(x0 + 0.3, x1 - 0.3)
            y = rng.uniform(y0 + 0.3, y1 - 0.3)
            yaw = rng.uniform(-math.pi, math.pi)
            if self.free(_aabb(x, y, yaw, w, d), 0.25):
                return x, y, yaw
        return None


# --- layout ---------------------------------------------------------------------------

def _bsp(rect: Rect, n: int, rng: random.Random) -> Optional[List[Rect]]:
    if n == 1:
        return [rect]
    x0, y0, x1, y1 = rect
    W, H = x1 - x0, y1 - y0
    vertical = W > H if abs(W - H) > 0.8 else rng.random() < 0.5
    n1 = rng.randint(1, n - 1) if n > 2 else 1
    frac = n1 / n + rng.uniform(-0.08, 0.08)
    if vertical:
        cut = round(x0 + W * frac, 2)
        if cut - x0 < MIN_ROOM * math.sqrt(n1) * 0.9 or x1 - cut < MIN_ROOM * math.sqrt(n - n1) * 0.9:
            return None
        a, b = (x0, y0, cut, y1), (cut, y0, x1, y1)
    else:
        cut = round(y0 + H * frac, 2)
        if cut - y0 < MIN_ROOM * math.sqrt(n1) * 0.9 or y1 - cut < MIN_ROOM * math.sqrt(n - n1) * 0.9:
            return None
        a, b = (x0, y0, x1, cut), (x0, cut, x1, y1)
    left, right = _bsp(a, n1, rng), _bsp(b, n - n1, rng)
    if left is None or right is None:
        return None
    if any(min(r[2] - r[0], r[3] - r[1]) < MIN_ROOM for r in left + right):
        return None
    return left + right


def _layout(rng: random.Random, n: int) -> Optional[Tuple[List[Rect], int]]:
    """Room rectangles and the index of the hallway (-1 if none)."""
    if n >= 4 and rng.random() < 0.5:
        hall_w = round(rng.uniform(1.3, 1.6), 2)
        depth = round(rng.uniform(3.2, 4.2), 2)
        widths = [round(rng.uniform(2.6, 3.8), 2) for _ in range(n - 1)]
        rects: List[Rect] = [(0.0, 0.0, round(sum(widths), 2), hall_w)]
        x = 0.0
        for w in widths:
            rects.append((round(x, 2), hall_w, round(x + w, 2), round(hall_w + depth, 2)))
            x += w
        return rects, 0
    area = sum(rng.uniform(9.0, 17.0) for _ in range(n))
    aspect = rng.uniform(1.0, 1.7)
    W = round(math.sqrt(area * aspect), 2)
    H = round(area / W, 2)
    rects2 = _bsp((0.0, 0.0, W, H), n, rng)
    if rects2 is None:
        return None
    return rects2, -1


def _shared(a: Rect, b: Rect) -> Optional[Tuple[str, float, float, float]]:
    """('v', x, y0, y1) or ('h', y, x0, x1): the wall interval two rooms share."""
    eps = 1e-6
    for (p, q) in ((a, b), (b, a)):
        if abs(p[2] - q[0]) < eps:
            lo, hi = max(p[1], q[1]), min(p[3], q[3])
            if hi - lo > 0:
                return ("v", p[2], lo, hi)
        if abs(p[3] - q[1]) < eps:
            lo, hi = max(p[0], q[0]), min(p[2], q[2])
            if hi - lo > 0:
                return ("h", p[3], lo, hi)
    return None


def _assign_types(rects: List[Rect], hall: int, rng: random.Random) -> List[str]:
    idx = [i for i in range(len(rects)) if i != hall]
    idx.sort(key=lambda i: -(rects[i][2] - rects[i][0]) * (rects[i][3] - rects[i][1]))
    k = len(idx)
    pool = {1: ["living room"], 2: ["living room", rng.choice(["kitchen", "bedroom"])],
            3: ["living room", "kitchen", rng.choice(["bedroom", "bedroom", "office"])],
            4: ["living room", "kitchen", rng.choice(["bedroom", "bedroom", "office"]),
                "bathroom"],
            5: ["living room", "kitchen", "bedroom", rng.choice(["office", "bedroom"]),
                "bathroom"]}[k]
    types = ["hallway"] * len(rects)
    # Largest room is the living room; the bathroom (if any) the smallest; the rest shuffle.
    middle = pool[1:-1] if pool[-1] == "bathroom" else pool[1:]
    rng.shuffle(middle)
    order = [pool[0]] + middle + (["bathroom"] if pool[-1] == "bathroom" else [])
    for i, t in zip(idx, order):
        types[i] = t
    return types


# --- furnishing -----------------------------------------------------------------------

def _on(b: _Builder, room: _Room, support: dict, label: str, near_item: Optional[dict] = None,
        tries: int = 60, geom: Optional[Tuple[Tuple[float, float, float], str]] = None,
        material: str = "matte") -> Optional[dict]:
    """Place a small COCO object on the support's top surface (geom overrides its size)."""
    rng = b.rng
    size, shape = geom or SMALL[label]
    top = support["_aabb"]
    top = (top[0] + 0.03, top[1] + 0.03, top[2] - 0.03, top[3] - 0.03)
    for _ in range(tries):
        yaw = support["yaw"] + rng.uniform(-0.35, 0.35)
        if near_item is not None:
            # Just beside the item: the gap between the two footprints is 1-15 cm.
            na = near_item["_aabb"]
            cx, cy = 0.5 * (na[0] + na[2]), 0.5 * (na[1] + na[3])
            ang = rng.uniform(-math.pi, math.pi)
            ext_a = 0.5 * abs(math.cos(ang)) * (na[2] - na[0]) + \
                0.5 * abs(math.sin(ang)) * (na[3] - na[1])
            ext_b = 0.5 * abs(math.cos(ang)) * size[0] + 0.5 * abs(math.sin(ang)) * size[1]
            dist = ext_a + ext_b + rng.uniform(0.01, 0.15)
            x, y = cx + dist * math.cos(ang), cy + dist * math.sin(ang)
        else:
            x, y = rng.uniform(top[0], top[2]), rng.uniform(top[1], top[3])
        box = _aabb(x, y, yaw, size[0], size[1])
        if _inside(box, top) and not any(_overlap(box, o, 0.02) for o in support["_items"]):
            return b.add(room, True, label, x, y, support["_top"], yaw, size, shape, support,
                         material)
    return None


def _floor_near(b: _Builder, room: _Room, anchor: dict, label: str) -> Optional[dict]:
    size, shape = FLOOR[label]
    p = room.near(b.rng, anchor, size[0], size[1])
    if p is None:
        return None
    mat = "dark" if label in ("backpack", "suitcase") and b.rng.random() < 0.5 else "matte"
    return b.add(room, True, label, p[0], p[1], 0.0, p[2], size, shape, material=mat)


def _floor_anywhere(b: _Builder, room: _Room, label: str) -> Optional[dict]:
    size, shape = FLOOR[label]
    p = room.anywhere(b.rng, size[0], size[1])
    if p is None:
        return None
    return b.add(room, True, label, p[0], p[1], 0.0, p[2], size, shape)


def _wall_piece(b: _Builder, room: _Room, is_object: bool, name: str,
                w: float, d: float, h: float, shape: str = "box", margin: float = 0.3,
                side: Optional[int] = None, material: str = "matte") -> Optional[dict]:
    p = room.against_wall(b.rng, w, d, margin, side)
    if p is None:
        return None
    x, y, yaw, s = p
    out = b.add(room, is_object, name, x, y, 0.0, yaw, (w, d, h), shape, material=material)
    out["_side"] = s
    return out


def _wall_clock(b: _Builder, room: _Room) -> None:
    rng = b.rng
    x0, y0, x1, y1 = room.inner
    s = rng.randrange(4)
    if s in (0, 2):
        x, y = rng.uniform(x0 + 0.3, x1 - 0.3), (y0 + 0.035 if s == 0 else y1 - 0.035)
        yaw = 0.0 if s == 0 else math.pi
    else:
        x, y = (x1 - 0.035 if s == 1 else x0 + 0.035), rng.uniform(y0 + 0.3, y1 - 0.3)
        yaw = 0.5 * math.pi if s == 1 else -0.5 * math.pi
    b.add(room, True, "clock", x, y, rng.uniform(1.55, 1.85), yaw,
          (_CLOCK.hi[0], _CLOCK.lo[1], _CLOCK.hi[2]), "box")


def _chair_at(b: _Builder, room: _Room, table: dict, side: int) -> Optional[dict]:
    a = table["_aabb"]
    cx, cy = 0.5 * (a[0] + a[2]), 0.5 * (a[1] + a[3])
    off = 0.12
    if side == 0:
        x, y, yaw = cx, a[1] - off, 0.5 * math.pi
    elif side == 1:
        x, y, yaw = a[2] + off, cy, math.pi
    elif side == 2:
        x, y, yaw = cx, a[3] + off, -0.5 * math.pi
    else:
        x, y, yaw = a[0] - off, cy, 0.0
    box = _aabb(x, y, yaw, 0.45, 0.45)
    if not _inside(box, room.inner) or any(_overlap(box, k) for k in room.keepout):
        return None
    return b.add(room, True, "chair", x, y, 0.0, yaw, (0.45, 0.45, 0.88), "legs")


def _laptop_set(b: _Builder, room: _Room, support: dict, p_kb: float, p_mouse: float) -> None:
    lap = _on(b, room, support, "laptop")
    if lap is None:
        return
    if b.rng.random() < p_kb:
        _on(b, room, support, "keyboard", near_item=lap)
    if b.rng.random() < p_mouse:
        _on(b, room, support, "mouse", near_item=lap)


def _kitchen(b: _Builder, room: _Room, has_dining: bool) -> None:
    rng = b.rng
    counter = _wall_piece(b, room, False, "counter", rng.uniform(1.6, 2.6), 0.6, 0.9,
                          margin=0.0)
    _wall_piece(b, room, True, "refrigerator", *SIZES["refrigerator"].lo, margin=0.0,
                material="glossy")
    _wall_piece(b, room, True, "oven", *SIZES["oven"].lo, margin=0.0,
                material="dark" if rng.random() < 0.5 else "glossy")
    supports = []
    if counter is not None:
        supports.append(counter)
        _on(b, room, counter, "sink")
        if rng.random() < 0.8:
            _on(b, room, counter, "microwave")
        if rng.random() < 0.3:
            _on(b, room, counter, "toaster")
    if not has_dining or rng.random() < 0.4:
        t = room.middle(rng, rng.uniform(1.1, 1.5), rng.uniform(0.75, 0.9))
        if t is not None:
            table = b.add(room, True, "dining table", t[0], t[1], 0.0, t[2],
                          (rng.uniform(1.1, 1.5), 0.85, 0.75), "legs")
            supports.append(table)
            for side in range(4):
                if rng.random() < 0.6:
                    _chair_at(b, room, table, side)
    if supports:
        for _ in range(1 + (rng.random() < 0.5)):
            if rng.random() < 0.85:
                _on(b, room, rng.choice(supports), "bowl")
        for label, p in (("cup", 0.6), ("bottle", 0.5), ("wine glass", 0.2), ("knife", 0.25),
                         ("spoon", 0.25), ("fork", 0.2), ("banana", 0.3), ("apple", 0.3),
                         ("orange", 0.25), ("vase", 0.15)):
            if rng.random() < p:
                _on(b, room, rng.choice(supports), label)


def _living(b: _Builder, room: _Room) -> bool:
    """Returns True when a dining table was placed here."""
    rng = b.rng
    cs = SIZES["couch"]
    couch = _wall_piece(b, room, True, "couch", rng.uniform(cs.lo[0], cs.hi[0]), cs.lo[1],
                        cs.lo[2],
                        material="dark" if rng.random() < 0.4 else "matte")
    supports = []
    if couch is not None:
        stand = _wall_piece(b, room, False, "tv stand", rng.uniform(1.2, 1.6), 0.42, 0.5,
                            side=(couch["_side"] + 2) % 4)
        if stand is None:
            stand = _wall_piece(b, room, False, "tv stand", 1.2, 0.42, 0.5)
        if stand is not None:
            b.add(room, True, "tv", stand["position"][0], stand["position"][1], stand["_top"],
                  stand["yaw"], (rng.uniform(0.9, 1.2), 0.08, 0.6), "box", stand,
                  material="dark")
        # Coffee table in front of the couch (legs: the robot fits under it).
        ca = couch["_aabb"]
        s = couch["_side"]
        gap = 0.45 + 0.25
        cx, cy = 0.5 * (ca[0] + ca[2]), 0.5 * (ca[1] + ca[3])
        dx, dy = ((0, 1), (-1, 0), (0, -1), (1, 0))[s]
        x, y = cx + dx * (0.45 + gap), cy + dy * (0.45 + gap)
        box = _aabb(x, y, couch["yaw"], 1.0, 0.5)
        if room.free(box, 0.0, solid=False):
            supports.append(b.add(room, False, "coffee table", x, y, 0.0, couch["yaw"],
                                  (1.0, 0.5, 0.42), "legs"))
    if rng.random() < 0.6:
        shelf = _wall_piece(b, room, False, "shelf", 0.8, 0.35, rng.uniform(0.9, 1.2))
        if shelf is not None:
            supports.append(shelf)
            for _ in range(rng.randint(1, 3)):
                _on(b, room, shelf, "book")
    if rng.random() < 0.7:
        size = (rng.uniform(0.3, 0.45),) * 2 + (rng.uniform(0.6, 1.1),)
        p = room.against_wall(rng, size[0], size[1], 0.1)
        if p is not None:
            b.add(room, True, "potted plant", p[0], p[1], 0.0, 0.0, size, "cylinder")
    if rng.random() < 0.5:
        p = room.against_wall(rng, 0.7, 0.7, 0.3)
        if p is not None:
            b.add(room, True, "chair", p[0], p[1], 0.0, p[2], (0.7, 0.7, 0.9), "legs")
    dining = False
    if room.area > 16 and rng.random() < 0.5:
        t = room.middle(rng, 1.2, 0.8)
        if t is not None:
            table = b.add(room, True, "dining table", t[0], t[1], 0.0, t[2], (1.2, 0.8, 0.75),
                          "legs")
            supports.append(table)
            dining = True
            for side in range(4):
                if rng.random() < 0.5:
                    _chair_at(b, room, table, side)
    if rng.random() < 0.4:
        _wall_clock(b, room)
    if supports:
        for label, p in (("remote", 0.6), ("book", 0.5), ("vase", 0.4), ("cup", 0.3),
                         ("cell phone", 0.25)):
            if rng.random() < p:
                _on(b, room, rng.choice(supports), label)
        if rng.random() < 0.3:
            _laptop_set(b, room, rng.choice(supports), 0.3, 0.4)
    if rng.random() < 0.25:
        _floor_anywhere(b, room, "sports ball")
    return dining


def _bedroom(b: _Builder, room: _Room) -> None:
    rng = b.rng
    bw = rng.choice([0.9, 1.4, 1.6, 1.8])
    bed = _wall_piece(b, room, True, "bed", bw, 2.0, 0.5, margin=0.35)
    if bed is not None:
        for sgn in (-1, 1):
            if rng.random() < 0.65:
                # Nightstand beside the head of the bed, against the same wall.
                yaw = bed["yaw"]
                c, s = math.cos(yaw), math.sin(yaw)
                along = sgn * (0.5 * bw + 0.28)
                back = -1.0 + 0.2
                x = bed["position"][0] + c * along - s * back
                y = bed["position"][1] + s * along + c * back
                box = _aabb(x, y, yaw, 0.45, 0.4)
                if room.free(box, 0.0):
                    ns = b.add(room, False, "nightstand", x, y, 0.0, yaw, (0.45, 0.4, 0.55),
                               "box")
                    for label, p in (("clock", 0.45), ("book", 0.4), ("cell phone", 0.3),
                                     ("cup", 0.2)):
                        if rng.random() < p:
                            _on(b, room, ns, label)
        if rng.random() < 0.55:
            _floor_near(b, room, bed, "backpack")
        if rng.random() < 0.25:
            _on(b, room, bed, "teddy bear")
    wardrobe = _wall_piece(b, room, False, "wardrobe", rng.uniform(1.0, 1.6), 0.6, 2.0)
    if rng.random() < 0.35:
        anchor = wardrobe if wardrobe is not None and rng.random() < 0.6 else bed
        if anchor is not None:
            _floor_near(b, room, anchor, "suitcase")
    if rng.random() < 0.45:
        _desk(b, room, office=False)
    if rng.random() < 0.35:
        dresser = _wall_piece(b, room, False, "dresser", 1.0, 0.45, 0.8)
        if dresser is not None and rng.random() < 0.4:
            b.add(room, True, "tv", dresser["position"][0], dresser["position"][1],
                  dresser["_top"], dresser["yaw"], (0.8, 0.07, 0.5), "box", dresser,
                  material="dark")
    if rng.random() < 0.2:
        size = (0.3, 0.3, rng.uniform(0.5, 0.9))
        p = room.against_wall(rng, 0.3, 0.3, 0.1)
        if p is not None:
            b.add(room, True, "potted plant", p[0], p[1], 0.0, 0.0, size, "cylinder")


def _desk(b: _Builder, room: _Room, office: bool) -> None:
    rng = b.rng
    w = rng.uniform(1.1, 1.6)
    desk = _wall_piece(b, room, False, "desk", w, 0.65, 0.75, shape="legs", margin=0.4)
    if desk is None:
        return
    # The chair stands in front of the desk, facing it.
    yaw = desk["yaw"]
    c, s = math.cos(yaw), math.sin(yaw)
    fx, fy = desk["position"][0] - s * 0.5, desk["position"][1] + c * 0.5
    box = _aabb(fx, fy, yaw, 0.5, 0.5)
    if rng.random() < 0.9 and _inside(box, room.inner) and not any(
            _overlap(box, k) for k in room.keepout):
        b.add(room, True, "chair", fx, fy, 0.0, yaw + math.pi, (0.5, 0.5, 0.9), "legs")
    if rng.random() < (0.7 if office else 0.5):
        _laptop_set(b, room, desk, 0.7, 0.75)
    elif rng.random() < 0.6:
        # A desktop: the monitor is a COCO "tv", with keyboard and mouse in front.
        kb = _on(b, room, desk, "keyboard")
        if kb is not None:
            _on(b, room, desk, "tv", geom=((0.55, 0.16, 0.40), "box"), material="dark")
            if rng.random() < 0.8:
                _on(b, room, desk, "mouse", near_item=kb)
    for label, p in (("book", 0.5), ("cup", 0.4), ("cell phone", 0.3), ("scissors", 0.15),
                     ("bottle", 0.25)):
        if rng.random() < p:
            _on(b, room, desk, label)
    if rng.random() < (0.4 if office else 0.3):
        _floor_near(b, room, desk, "backpack")


def _office(b: _Builder, room: _Room) -> None:
    rng = b.rng
    _desk(b, room, office=True)
    if rng.random() < 0.7:
        shelf = _wall_piece(b, room, False, "shelf", 0.8, 0.35, rng.uniform(0.9, 1.3))
        if shelf is not None:
            for _ in range(rng.randint(1, 3)):
                _on(b, room, shelf, "book")
            if rng.random() < 0.3:
                _on(b, room, shelf, "vase")
    if rng.random() < 0.4:
        size = (0.3, 0.3, rng.uniform(0.5, 1.0))
        p = room.against_wall(rng, 0.3, 0.3, 0.1)
        if p is not None:
            b.add(room, True, "potted plant", p[0], p[1], 0.0, 0.0, size, "cylinder")
    if rng.random() < 0.3:
        _wall_clock(b, room)


def _bathroom(b: _Builder, room: _Room) -> None:
    rng = b.rng
    _wall_piece(b, room, True, "toilet", *SIZES["toilet"].lo, margin=0.25, material="glossy")
    vanity = _wall_piece(b, room, False, "vanity", rng.uniform(0.6, 1.0), 0.5, 0.85,
                         margin=0.25)
    if vanity is not None:
        _on(b, room, vanity, "sink")
        for label, p in (("toothbrush", 0.6), ("hair drier", 0.3), ("bottle", 0.5),
                         ("cup", 0.3)):
            if rng.random() < p:
                _on(b, room, vanity, label)


def _hallway(b: _Builder, room: _Room) -> None:
    rng = b.rng
    if rng.random() < 0.5:
        cab = _wall_piece(b, room, False, "cabinet", 0.8, 0.35, 0.9)
        if cab is not None:
            for label, p in (("vase", 0.3), ("bowl", 0.2), ("book", 0.2), ("handbag", 0.3)):
                if rng.random() < p:
                    _on(b, room, cab, label)
            if rng.random() < 0.4:
                _floor_near(b, room, cab, "umbrella")
    if rng.random() < 0.4:
        size = (0.3, 0.3, rng.uniform(0.6, 1.0))
        p = room.against_wall(rng, 0.3, 0.3, 0.1)
        if p is not None:
            b.add(room, True, "potted plant", p[0], p[1], 0.0, 0.0, size, "cylinder")
    for label, p in (("backpack", 0.35), ("suitcase", 0.25)):
        if rng.random() < p:
            _floor_anywhere(b, room, label)
    if rng.random() < 0.3:
        _wall_clock(b, room)


def _clutter(b: _Builder, rooms: List[_Room]) -> None:
    rng = b.rng
    for room in rooms:
        for _ in range(rng.randint(0, 2)):
            label = rng.choice(CLUTTER)
            # Clutter lands on furniture, tables and beds, never on appliances.
            supports = [f for f in b.furniture + b.objects
                        if f["room"] == room.id and 0.3 < f["_top"] < 1.3
                        and f["support"] is None
                        and f.get("label", "dining table") in ("dining table", "bed")
                        and f.get("kind") != "radiator"
                        and (f["size"][0] > 0.35 and f["size"][1] > 0.3)]
            if label in FLOOR and (label not in SMALL or not supports or rng.random() < 0.5):
                _floor_anywhere(b, room, label)
            elif supports and label in SMALL:
                _on(b, room, rng.choice(supports), label)


# --- assembly -------------------------------------------------------------------------

def _walls(rects: List[Rect], doors: List[Tuple[str, float, float, float, float]]
           ) -> List[dict]:
    """Merged room edges with doorway gaps; doors are (axis, line, centre, width, _)."""
    lines: Dict[Tuple[str, float], List[Tuple[float, float]]] = {}
    for x0, y0, x1, y1 in rects:
        for key, iv in ((("h", y0), (x0, x1)), (("h", y1), (x0, x1)),
                        (("v", x0), (y0, y1)), (("v", x1), (y0, y1))):
            lines.setdefault((key[0], round(key[1], 4)), []).append(iv)
    walls = []
    for (axis, c), ivs in sorted(lines.items()):
        ivs.sort()
        merged: List[List[float]] = []
        for lo, hi in ivs:
            if merged and lo <= merged[-1][1] + 1e-6:
                merged[-1][1] = max(merged[-1][1], hi)
            else:
                merged.append([lo, hi])
        gaps = sorted((dc - 0.5 * dw, dc + 0.5 * dw) for (da, dl, dc, dw, _) in doors
                      if da == axis and abs(dl - c) < 1e-6)
        for lo, hi in merged:
            pieces = [(lo, hi)]
            for g0, g1 in gaps:
                nxt = []
                for a, bb in pieces:
                    if g1 <= a or g0 >= bb:
                        nxt.append((a, bb))
                        continue
                    if g0 - a > 0.02:
                        nxt.append((a, g0))
                    if bb - g1 > 0.02:
                        nxt.append((g1, bb))
                pieces = nxt
            for a, bb in pieces:
                if axis == "h":
                    walls.append({"a": [a, c], "b": [bb, c]})
                else:
                    walls.append({"a": [c, a], "b": [c, bb]})
    return [{"id": "w%d" % i, "a": w["a"], "b": w["b"], "thickness": WALL_T, "height": WALL_H}
            for i, w in enumerate(walls)]


def _candidate(seed: int, n: int, rng: random.Random) -> Optional[Scene]:
    lay = _layout(rng, n)
    if lay is None:
        return None
    rects, hall = lay
    types = _assign_types(rects, hall, rng)
    rooms = [_Room("r%d" % i, t, r) for i, (t, r) in enumerate(zip(types, rects))]

    # Candidate doorways between rooms sharing >= 1.2 m of wall.
    cand = []
    for i in range(len(rects)):
        for j in range(i + 1, len(rects)):
            sh = _shared(rects[i], rects[j])
            if sh is not None and sh[3] - sh[2] >= 1.2:
                cand.append((i, j, sh))
    rng.shuffle(cand)
    if hall >= 0:
        cand.sort(key=lambda e: 0 if hall in (e[0], e[1]) else 1)
    parent = list(range(len(rects)))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    chosen = []
    degree = [0] * len(rects)
    for i, j, sh in cand:
        bath = "bathroom" in (types[i], types[j])
        if find(i) != find(j):
            if bath and (degree[i] if types[i] == "bathroom" else degree[j]) > 0:
                continue
            parent[find(i)] = find(j)
            chosen.append((i, j, sh))
            degree[i] += 1
            degree[j] += 1
        elif not bath and rng.random() < 0.25:
            chosen.append((i, j, sh))
            degree[i] += 1
            degree[j] += 1
    if len({find(i) for i in range(len(rects))}) != 1:
        return None

    doors = []
    doorways = []
    for k, (i, j, (axis, line, lo, hi)) in enumerate(chosen):
        w = round(rng.uniform(*DOOR_W), 2)
        c = round(rng.uniform(lo + 0.5 * w + 0.15, hi - 0.5 * w - 0.15), 2)
        doors.append((axis, line, c, w, (i, j)))
        center = [line, c] if axis == "v" else [c, line]
        doorways.append({"id": "d%d" % k, "center": center, "width": w,
                         "rooms": ["r%d" % i, "r%d" % j]})
        for idx in (i, j):
            # Keep a 0.9 m deep zone clear of furniture on both sides of every door.
            r = rects[idx]
            if axis == "v":
                x_in = line < 0.5 * (r[0] + r[2])
                zone = (line, c - 0.5 * w - 0.2, line + 0.9, c + 0.5 * w + 0.2) if x_in \
                    else (line - 0.9, c - 0.5 * w - 0.2, line, c + 0.5 * w + 0.2)
            else:
                y_in = line < 0.5 * (r[1] + r[3])
                zone = (c - 0.5 * w - 0.2, line, c + 0.5 * w + 0.2, line + 0.9) if y_in \
                    else (c - 0.5 * w - 0.2, line - 0.9, c + 0.5 * w + 0.2, line)
            rooms[idx].keepout.append(zone)

    b = _Builder(rng)
    has_dining = False
    order = sorted(range(len(rooms)), key=lambda i: ["living room", "kitchen", "bedroom",
                                                     "office", "bathroom", "hallway"]
                   .index(rooms[i].type))
    for i in order:
        room = rooms[i]
        if room.type == "living room":
            has_dining = _living(b, room) or has_dining
        elif room.type == "kitchen":
            _kitchen(b, room, has_dining)
        elif room.type == "bedroom":
            _bedroom(b, room)
        elif room.type == "office":
            _office(b, room)
        elif room.type == "bathroom":
            _bathroom(b, room)
        else:
            _hallway(b, room)
    _clutter(b, rooms)

    W = max(r[2] for r in rects)
    H = max(r[3] for r in rects)
    doc = {
        "format": "grip-r-scene", "version": 1, "name": "apt-%05d" % seed, "seed": seed,
        "outline": [[0.0, 0.0], [W, 0.0], [W, H], [0.0, H]],
        "rooms": [{"id": r.id, "type": r.type,
                   "polygon": [[r.rect[0], r.rect[1]], [r.rect[2], r.rect[1]],
                               [r.rect[2], r.rect[3]], [r.rect[0], r.rect[3]]]}
                  for r in rooms],
        "walls": _walls(rects, doors),
        "doorways": doorways,
        "furniture": [{k: v for k, v in f.items() if not k.startswith("_")}
                      for f in b.furniture],
        "objects": [{k: v for k, v in o.items() if not k.startswith("_")} for o in b.objects],
    }
    # Round-trip through the JSON form: validates, and the in-memory scene is exactly
    # what a reader of the saved file gets.
    return Scene.from_dict(Scene.from_dict(doc).to_dict())


def _acceptable(scene: Scene) -> bool:
    from drivers.sim.groundtruth import GroundTruth
    gt = GroundTruth(scene, resolution=0.05, robot_radius=ACCEPT_ROBOT_R)
    if not gt.rooms_connected():
        return False
    return all(gt.object_reachable(o, ACCEPT_RADIUS) for o in scene.objects)


def generate_scene(seed: int, accept: Optional[Callable[[Scene], bool]] = None) -> Scene:
    """The apartment for `seed` (an int >= 0); identical for identical seeds."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError("scene seed must be an integer >= 0, got %r" % (seed,))
    check = accept or _acceptable
    # The room count is fixed by the seed, so retries do not bias towards small flats.
    n_rooms = random.Random(seed).randint(2, 5)
    for attempt in range(MAX_ATTEMPTS):
        rng = random.Random(seed * 1009 + attempt)
        scene = _candidate(seed, n_rooms, rng)
        if scene is not None and check(scene):
            return scene
    raise RuntimeError("no valid apartment for seed %d after %d attempts" % (seed, MAX_ATTEMPTS))
