"""Indexed binary min-heap for numba kernels, over preallocated arrays.

Items are cell ids 0..N-1; each is in the heap at most once (pos[id] is its slot or -1),
so a key can be raised, lowered or the item removed in O(log n), which D* Lite needs.
Keys (k1, k2), ordered lexicographically, are stored in the heap slots next to the item
rather than per item: sifting then walks contiguous memory instead of chasing item ids,
which measured ~4x faster on a 400 x 400 grid. The size is size[0] (a 1-element array so
kernels can change it in place). All functions inline into the calling kernel (numba IR
inlining: LLVM does not inline across separately compiled numba functions, and the heap
operations are the planners' innermost calls; measured 16 % faster) -- except, on numba
older than 0.59, the two sift loops: its IR inliner copies a callee statement by
statement, each copy dragging the whole variable scope along (quadratic in the callee's
size; fixed in 0.59), and with the sifts inlined at a dozen sites D* Lite alone took ~10
min to compile on numba 0.58 (the Jetson's Python 3.8). There they are ordinary calls:
18 s instead of 59 s of CPU for both planners' first compile on numba 0.58 (BENCHMARKS.md).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from runtime.planning.numba_compat import FAST_IR_INLINING

# the sift loops: IR-inlined where numba's inliner is fast, an ordinary call elsewhere
_SIFT_INLINE = "always" if FAST_IR_INLINING else "never"


def allocate(n: int):
    """(items, pos, k1, k2, size) for up to n items; pos is all -1 (empty)."""
    return (np.empty(n, np.int32), np.full(n, -1, np.int32), np.empty(n), np.empty(n),
            np.zeros(1, np.int64))


@njit(cache=True, _nrt=False, inline=_SIFT_INLINE)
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


@njit(cache=True, _nrt=False, inline=_SIFT_INLINE)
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
def _place(items, pos, k1, k2, i, n, item, a, b):
    """Put item with key (a, b) into slot i of a heap of n slots, sifting up if it beats
    its parent, else down. The one place push and remove sift from: every inline="always"
    call site is another copy of the callee's IR to compile, so each heap operation
    inlines one sift site, not two or three."""
    if i > 0:
        parent = (i - 1) >> 1
        pa = k1[parent]
        if a < pa or (a == pa and b < k2[parent]):
            _sift_up(items, pos, k1, k2, i, item, a, b)
            return
    _sift_down(items, pos, k1, k2, i, n, item, a, b)


@njit(cache=True, _nrt=False, inline="always")
def push(items, pos, k1, k2, size, item, a, b):
    """Insert item with key (a, b), or move it to that key if already queued."""
    i = pos[item]
    n = size[0]
    if i < 0:
        # a new last slot (it has no children, so "down" just places it there)
        i = n
        n += 1
        size[0] = n
    # A queued item's new key can only beat its parent's when it is lower than its old
    # key (parent <= old key), and then none of its children's (old key <= children):
    # up, down or stay is decided by the parent alone, as remove does.
    _place(items, pos, k1, k2, i, n, item, a, b)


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
    _place(items, pos, k1, k2, i, n, items[n], k1[n], k2[n])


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
