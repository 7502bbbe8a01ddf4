"""Independent reference for the planner tests: the grid graph of runtime.planning.graph_rules
built with plain numpy and solved with scipy.sparse.csgraph.dijkstra."""
import math

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra


def grid_graph(cost):
    """Directed 8-connected graph: entering v costs step * cost[v]; a diagonal needs both
    orthogonal cells it passes between to be finite."""
    h, w = cost.shape
    ids = np.arange(h * w).reshape(h, w)
    finite = np.isfinite(cost)
    rows, cols, vals = [], [], []
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if dr == 0 and dc == 0:
                continue
            r0, r1 = max(0, -dr), h - max(0, dr)
            c0, c1 = max(0, -dc), w - max(0, dc)
            src = ids[r0:r1, c0:c1]
            dst = ids[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
            ok = finite[r0 + dr:r1 + dr, c0 + dc:c1 + dc].copy()
            if dr != 0 and dc != 0:
                ok &= finite[r0:r1, c0 + dc:c1 + dc] & finite[r0 + dr:r1 + dr, c0:c1]
            step = math.sqrt(2.0) if (dr and dc) else 1.0
            weight = step * cost[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
            rows.append(src[ok])
            cols.append(dst[ok])
            vals.append(weight[ok])
    return csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(h * w, h * w))


def optimal_cost(cost, start, goal):
    h, w = cost.shape
    if tuple(start) == tuple(goal):
        return 0.0
    d = dijkstra(grid_graph(cost), directed=True, indices=start[0] * w + start[1])
    return float(d[goal[0] * w + goal[1]])


def path_cost(cost, path):
    """Cost of a cell path under the same rules; raises AssertionError on an illegal move."""
    total = 0.0
    for (r0, c0), (r1, c1) in zip(path, path[1:]):
        dr, dc = r1 - r0, c1 - c0
        assert max(abs(dr), abs(dc)) == 1, "non-adjacent step %r -> %r" % ((r0, c0), (r1, c1))
        assert math.isfinite(cost[r1, c1]), "path enters impassable %r" % ((r1, c1),)
        if dr and dc:
            assert math.isfinite(cost[r0, c1]) and math.isfinite(cost[r1, c0]), \
                "diagonal %r -> %r cuts a corner" % ((r0, c0), (r1, c1))
            total += math.sqrt(2.0) * cost[r1, c1]
        else:
            total += cost[r1, c1]
    return total
