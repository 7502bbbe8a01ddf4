"""Test doubles for the symbolic-layer tests, each a real computation (no canned answers).

trigram_vocabulary(): the real runtime.perception.vocabulary.Vocabulary (its synonyms,
resolution and text similarity) over the COCO labels, with embeddings computed here as
hashed character-trigram bags (similar spellings -> similar vectors) instead of the shipped
MiniLM file, so the tests do not depend on that file being built.
GridOracle: a minimal honest occupancy grid with BFS connectivity implementing Reachable.
"""
import hashlib
import os
from collections import deque

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
COCO = [l.strip() for l in open(os.path.join(ROOT, "models", "coco.names")) if l.strip()]


def trigram_embedding(term, dim=256):
    v = np.zeros(dim)
    t = "  " + term.lower() + "  "
    for i in range(len(t) - 2):
        h = int(hashlib.md5(t[i:i + 3].encode()).hexdigest()[:8], 16)
        v[h % dim] += 1.0 if (h >> 20) & 1 else -1.0
    return v / np.linalg.norm(v)


def trigram_vocabulary():
    from runtime.perception.vocabulary import ROOM_TERMS, Vocabulary
    terms = COCO + list(ROOM_TERMS)
    return Vocabulary(COCO, vectors={t: trigram_embedding(t).astype(np.float32) for t in terms})


class GridOracle:
    """occupancy[r, c] True = blocked; cell (r, c) covers y in [r, r+1) * res, x likewise."""

    def __init__(self, occupied, resolution=0.1):
        self.occ = np.asarray(occupied, dtype=bool)
        self.res = resolution
        self.queries = []

    def cell(self, x, y):
        return int(y // self.res), int(x // self.res)

    def reachable(self, point_xy, epsilon, robot_xy):
        self.queries.append((tuple(point_xy), epsilon, tuple(robot_xy)))
        h, w = self.occ.shape
        start = self.cell(*robot_xy)
        if not (0 <= start[0] < h and 0 <= start[1] < w) or self.occ[start]:
            return False
        seen = np.zeros_like(self.occ)
        seen[start] = True
        todo = deque([start])
        px, py = point_xy
        while todo:
            r, c = todo.popleft()
            cx, cy = (c + 0.5) * self.res, (r + 0.5) * self.res
            if (cx - px) ** 2 + (cy - py) ** 2 <= epsilon ** 2:
                return True
            for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                n = (r + dr, c + dc)
                if 0 <= n[0] < h and 0 <= n[1] < w and not seen[n] and not self.occ[n]:
                    seen[n] = True
                    todo.append(n)
        return False
