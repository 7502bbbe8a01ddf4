"""The DovSG matching score as a numba kernel.

    sim(v_i, v_j) = lambda <f_i, f_j> + (1 - lambda) 1[||p_i - p_j|| < eps]

One pass over (nodes x detections), single-threaded on purpose: a BLAS matmul of this size
wakes worker threads that contend with the sensor tasks on the Jetson's cores for no gain.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, fastmath=True)  # fastmath: lets the dot product vectorise (SIMD)
def similarity_kernel(f_nodes, p_nodes, f_obs, p_obs, lam, eps, out, dist):
    """Fill out[i, j] = sim and dist[i, j] = ||p_i - p_j|| for nodes i and detections j."""
    n, d = f_nodes.shape
    m = f_obs.shape[0]
    eps2 = eps * eps
    for i in range(n):
        for j in range(m):
            dot = 0.0
            for k in range(d):
                dot += f_nodes[i, k] * f_obs[j, k]
            dx = p_nodes[i, 0] - p_obs[j, 0]
            dy = p_nodes[i, 1] - p_obs[j, 1]
            dz = p_nodes[i, 2] - p_obs[j, 2]
            d2 = dx * dx + dy * dy + dz * dz
            dist[i, j] = np.sqrt(d2)
            out[i, j] = lam * dot + ((1.0 - lam) if d2 < eps2 else 0.0)


def similarity(f_nodes: np.ndarray, p_nodes: np.ndarray, f_obs: np.ndarray,
               p_obs: np.ndarray, lam: float, eps: float):
    """(sim, dist) matrices, nodes x detections."""
    n, m = f_nodes.shape[0], f_obs.shape[0]
    out = np.zeros((n, m))
    dist = np.zeros((n, m))
    if n and m:
        similarity_kernel(np.ascontiguousarray(f_nodes, np.float64),
                          np.ascontiguousarray(p_nodes, np.float64),
                          np.ascontiguousarray(f_obs, np.float64),
                          np.ascontiguousarray(p_obs, np.float64), float(lam), float(eps),
                          out, dist)
    return out, dist


def warmup() -> None:
    """Compile (or load from the numba cache) the kernel; run at startup."""
    f = np.eye(2)
    similarity(f, np.zeros((2, 3)), f, np.zeros((2, 3)), 0.5, 0.5)
