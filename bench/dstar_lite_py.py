"""Plain Python D* Lite (Koenig and Likhachev 2002, optimised version), the benchmark's
reference: same graph and cost model as runtime.planning (see graph_rules), a heapq open
list with lazy deletion, dicts for g and rhs. Not used by the runtime."""
from __future__ import annotations

import heapq
import math

INF = math.inf
SQRT2 = math.sqrt(2.0)
NBRS = [(-1, 0, 1.0), (1, 0, 1.0), (0, -1, 1.0), (0, 1, 1.0),
        (-1, -1, SQRT2), (-1, 1, SQRT2), (1, -1, SQRT2), (1, 1, SQRT2)]


class PyDStarLite:
    def __init__(self, cost, start, goal):
        self.cost = [list(map(float, row)) for row in cost]
        self.h, self.w = len(self.cost), len(self.cost[0])
        self.start, self.goal, self.last = start, goal, start
        self.km = 0.0
        self.g = {}
        self.rhs = {goal: 0.0}
        self.open = []
        self.key_of = {}
        self._push(goal, self._key(goal))
        self.expansions = 0

    def _h(self, a, b):
        dr, dc = abs(a[0] - b[0]), abs(a[1] - b[1])
        return max(dr, dc) - min(dr, dc) + SQRT2 * min(dr, dc)

    def _key(self, u):
        m = min(self.g.get(u, INF), self.rhs.get(u, INF))
        return (m + self._h(self.start, u) + self.km, m)

    def _push(self, u, k):
        self.key_of[u] = k
        heapq.heappush(self.open, (k, u))

    def _top(self):
        while self.open:
            k, u = self.open[0]
            if self.key_of.get(u) == k:
                return k, u
            heapq.heappop(self.open)
        return (INF, INF), None

    def _passable(self, r, c):
        return 0 <= r < self.h and 0 <= c < self.w and self.cost[r][c] < INF

    def _move(self, a, b, step):
        """Cost of a -> b (adjacent), or inf."""
        if not self._passable(*b):
            return INF
        if step != 1.0 and not (self._passable(a[0], b[1]) and self._passable(b[0], a[1])):
            return INF
        return step * self.cost[b[0]][b[1]]

    def _neighbours(self, u):
        for dr, dc, step in NBRS:
            v = (u[0] + dr, u[1] + dc)
            if 0 <= v[0] < self.h and 0 <= v[1] < self.w:
                yield v, step

    def _update_vertex(self, u):
        if self.g.get(u, INF) != self.rhs.get(u, INF):
            self._push(u, self._key(u))
        else:
            self.key_of.pop(u, None)

    def _best(self, u):
        return min((self._move(u, v, s) + self.g.get(v, INF) for v, s in self._neighbours(u)),
                   default=INF)

    def compute(self):
        s = self.start
        while True:
            k_old, u = self._top()
            if u is None:
                break
            ks = self._key(s)
            if not (k_old < ks or self.rhs.get(s, INF) > self.g.get(s, INF)
                    or (u == s and self.g.get(s, INF) != self.rhs.get(s, INF))):
                break
            k_new = self._key(u)
            if k_old < k_new:
                self._push(u, k_new)
                continue
            self.expansions += 1
            gu, ru = self.g.get(u, INF), self.rhs.get(u, INF)
            if gu > ru:
                self.g[u] = ru
                self.key_of.pop(u, None)
                for p, step in self._neighbours(u):
                    c = self._move(p, u, step)
                    if p != self.goal and c + ru < self.rhs.get(p, INF):
                        self.rhs[p] = c + ru
                        self._update_vertex(p)
            else:
                self.g[u] = INF
                for p, step in self._neighbours(u):
                    c = self._move(p, u, step)
                    if c == INF:
                        continue
                    if p != self.goal and self.rhs.get(p, INF) >= (c + gu) * (1 - 1e-12):
                        self.rhs[p] = self._best(p)
                    self._update_vertex(p)
                if u != self.goal:
                    self.rhs[u] = self._best(u)
                self._update_vertex(u)

    def move_start(self, s):
        self.km += self._h(self.last, s)
        self.last = self.start = s

    def set_cost(self, cell, value):
        r, c = cell
        if self.cost[r][c] == value:
            return
        self.cost[r][c] = value
        for p, _ in self._neighbours(cell):
            if p != self.goal:
                self.rhs[p] = self._best(p)
            self._update_vertex(p)

    def path(self):
        u, out, total = self.start, [self.start], 0.0
        while u != self.goal and len(out) <= self.h * self.w:
            best, bv, bc = INF, None, 0.0
            for v, step in self._neighbours(u):
                c = self._move(u, v, step)
                if c + self.g.get(v, INF) < best:
                    best, bv, bc = c + self.g.get(v, INF), v, c
            if bv is None:
                return [], INF
            out.append(bv)
            total += bc
            u = bv
        return out, total
