"""Indexed binary min-heap for numba kernels, over preallocated arrays.

Items are cell ids 0..N-1; each is in the heap at most once (pos[id] is its slot or -1),
so a key can be raised, lowered or the item removed in O(log n), which D* Lite needs.
Keys (k1, k2), ordered lexicographically, are stored in the heap slots next to the item
rather than per item: sifting then walks contiguous memory instead of chasing item ids,
which measured ~4x faster on a 400 x 400 grid. The size is size[0] (a 1-element array so
kernels can change it in place). All functions inline into the calling kernel (numba IR
inlining: LLVM does not inline across separately compiled numba functions, and the heap
operations are the planners' innermost calls; measured 16 % faster).
"""
from __future__ import annotations

import numpy as np
from numba import njit


def allocate(n: int):
    """(items, pos, k1, k2, size) for up to n items; pos is all -1 (empty)."""
    return (np.empty(n, np.int32), np.full(n, -1, np.int32), np.empty(n), np.empty(n),
            np.zeros(1, np.int64))


@njit(cache=True, _nrt=False, inline="always")
def _sift_up(items, pos, k1, k2, i, item, a, b):
    while i > 0:
        parent = (i - 1) >> 1
        pa = k1[parent]
        if a < pa or (a == pa and b < k2[parent]):
            p = items[parent]
            items[i] = p
            k1[i] = pa
            k2[i] = k2[parent]
            pos[p] = i
            i = parent
        else:
            break
    items[i] = item
    k1[i] = a
    k2[i] = b
    pos[item] = i


@njit(cache=True, _nrt=False, inline="always")
def _sift_down(items, pos, k1, k2, i, n, item, a, b):
    while True:
        child = 2 * i + 1
        if child >= n:
            break
        right = child + 1
        if right < n and (k1[right] < k1[child] or
                          (k1[right] == k1[child] and k2[right] < k2[child])):
            child = right
        ca = k1[child]
        if ca < a or (ca == a and k2[child] < b):
            cv = items[child]
            items[i] = cv
            k1[i] = ca
            k2[i] = k2[child]
            pos[cv] = i
            i = child
        else:
            break
    items[i] = item
    k1[i] = a
    k2[i] = b
    pos[item] = i


@njit(cache=True, _nrt=False, inline="always")
def push(items, pos, k1, k2, size, item, a, b):
    """Insert item with key (a, b), or move it to that key if already queued."""
    i = pos[item]
    if i < 0:
        n = size[0]
        size[0] = n + 1
        _sift_up(items, pos, k1, k2, n, item, a, b)
        return
    if a < k1[i] or (a == k1[i] and b < k2[i]):
        _sift_up(items, pos, k1, k2, i, item, a, b)
    else:
        _sift_down(items, pos, k1, k2, i, size[0], item, a, b)


@njit(cache=True, _nrt=False, inline="always")
def remove(items, pos, k1, k2, size, item):
    """Take item out of the heap if it is queued."""
    i = pos[item]
    if i < 0:
        return
    pos[item] = -1
    n = size[0] - 1
    size[0] = n
    if i == n:
        return
    last = items[n]
    a = k1[n]
    b = k2[n]
    if i > 0 and (a < k1[(i - 1) >> 1] or (a == k1[(i - 1) >> 1] and b < k2[(i - 1) >> 1])):
        _sift_up(items, pos, k1, k2, i, last, a, b)
    else:
        _sift_down(items, pos, k1, k2, i, n, last, a, b)


@njit(cache=True, _nrt=False, inline="always")
def pop(items, pos, k1, k2, size):
    """Remove and return the item with the smallest key (size must be > 0)."""
    top = items[0]
    remove(items, pos, k1, k2, size, top)
    return top


@njit(cache=True, _nrt=False, inline="always")
def clear(items, pos, size):
    for i in range(size[0]):
        pos[items[i]] = -1
    size[0] = 0
