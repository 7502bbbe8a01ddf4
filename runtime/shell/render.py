"""Pictures of the map for the shell: ASCII for a terminal, PNG for a file.

Both show the occupancy (unknown, free, occupied), the robot's pose, the planned path (if
any), the frontiers and the scene graph's anchors (objects). The map is cropped to the
known area and, for ASCII, downsampled to fit the requested width.
"""
from __future__ import annotations

import math
from typing import Any, List, Optional, Sequence, Tuple

import numpy as np

UNKNOWN, FREE, OCCUPIED = 0, 1, 2
_ARROWS = ">^<v"   # heading east, north, west, south (map y up)


def _crop(state: np.ndarray, margin: int = 2) -> Tuple[int, int, int, int]:
    known = np.argwhere(state != UNKNOWN)
    if known.size == 0:
        h, w = state.shape
        return 0, h, 0, w
    r0, c0 = known.min(axis=0)
    r1, c1 = known.max(axis=0) + 1
    return (max(0, r0 - margin), min(state.shape[0], r1 + margin),
            max(0, c0 - margin), min(state.shape[1], c1 + margin))


def ascii_map(grid: Any, pose: Any, anchors: Sequence[Tuple[str, float, float]] = (),
              path: Sequence[Tuple[float, float]] = (), width: int = 78) -> str:
    """Rows from north (top) to south; '#' occupied, '.' free, ' ' unknown, '+' frontier,
    '*' path, a letter per anchor (legend below), the robot as an arrow."""
    state = grid.state()
    r0, r1, c0, c1 = _crop(state)
    sub = state[r0:r1, c0:c1]
    step = max(1, int(math.ceil(sub.shape[1] / float(max(10, width)))))
    rows = int(math.ceil(sub.shape[0] / float(step)))
    cols = int(math.ceil(sub.shape[1] / float(step)))
    canvas = [[" "] * cols for _ in range(rows)]
    for i in range(rows):
        for j in range(cols):
            block = sub[i * step:(i + 1) * step, j * step:(j + 1) * step]
            if (block == OCCUPIED).any():
                canvas[i][j] = "#"
            elif (block == FREE).any():
                canvas[i][j] = "."

    def put(x: float, y: float, ch: str) -> None:
        r, c = grid.world_to_cell(x, y)
        i, j = (r - r0) // step, (c - c0) // step
        if 0 <= i < rows and 0 <= j < cols:
            canvas[i][j] = ch

    try:
        for f in grid.frontiers():
            put(f.centroid[0], f.centroid[1], "+")
    except Exception:  # frontiers on a blank grid: nothing to mark
        pass
    for x, y in path:
        put(x, y, "*")
    legend: List[str] = []
    for k, (label, x, y) in enumerate(anchors[:26]):
        ch = chr(ord("a") + k)
        put(x, y, ch)
        legend.append("%s=%s" % (ch, label))
    q = int(round(pose.theta / (math.pi / 2))) % 4
    put(pose.x, pose.y, _ARROWS[q])
    lines = ["".join(row).rstrip() for row in reversed(canvas)]  # row 0 is south
    res = grid.resolution * step
    head = ("map %d x %d cells shown (%.2f m per character), robot %s at (%.2f, %.2f) "
            "%.0f deg" % (c1 - c0, r1 - r0, res, _ARROWS[q], pose.x, pose.y,
                          math.degrees(pose.theta)))
    foot = "'#' occupied  '.' free  '+' frontier  '*' path" + \
        ("  " + " ".join(legend) if legend else "")
    return "\n".join([head] + lines + [foot])


def png_map(grid: Any, pose: Any, anchors: Sequence[Tuple[str, float, float]] = (),
            path: Sequence[Tuple[float, float]] = (), scale: int = 4) -> bytes:
    """The map as PNG bytes (OpenCV), north up, `scale` pixels per cell."""
    import cv2
    state = grid.state()
    r0, r1, c0, c1 = _crop(state)
    sub = state[r0:r1, c0:c1]
    img = np.full(sub.shape + (3,), 128, np.uint8)
    img[sub == FREE] = (235, 235, 235)
    img[sub == OCCUPIED] = (30, 30, 30)
    img = np.ascontiguousarray(img[::-1])    # row 0 is south: flip to north up
    img = cv2.resize(img, (img.shape[1] * scale, img.shape[0] * scale),
                     interpolation=cv2.INTER_NEAREST)
    h = img.shape[0]

    def px(x: float, y: float) -> Tuple[int, int]:
        r, c = grid.world_to_cell(x, y)
        return (int((c - c0) * scale + scale // 2), int(h - (r - r0) * scale - scale // 2))

    try:
        for f in grid.frontiers():
            for r, c in f.cells:
                cv2.rectangle(img, ((c - c0) * scale, h - (r - r0 + 1) * scale),
                              ((c - c0 + 1) * scale - 1, h - (r - r0) * scale - 1),
                              (255, 160, 0), -1)
    except Exception:
        pass
    if len(path) > 1:
        pts = np.array([px(x, y) for x, y in path], np.int32)
        cv2.polylines(img, [pts], False, (0, 160, 0), max(1, scale // 2))
    for label, x, y in anchors:
        p = px(x, y)
        cv2.circle(img, p, max(3, scale), (0, 0, 220), -1)
        cv2.putText(img, label, (p[0] + 4, p[1] - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.35,
                    (0, 0, 160), 1, cv2.LINE_AA)
    p = px(pose.x, pose.y)
    tip = (int(p[0] + 3 * scale * math.cos(pose.theta)),
           int(p[1] - 3 * scale * math.sin(pose.theta)))
    cv2.circle(img, p, max(3, scale), (200, 0, 200), -1)
    cv2.arrowedLine(img, p, tip, (200, 0, 200), max(1, scale // 2))
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return bytes(buf)


def anchors_of(graph: Optional[Any], limit: int = 26) -> List[Tuple[str, float, float]]:
    if graph is None:
        return []
    nodes = sorted(graph.nodes.values(), key=lambda n: -graph.confidence(n))[:limit]
    return [(n.label, float(n.position[0]), float(n.position[1])) for n in nodes]
