"""numba < 0.59: make IR inlining (inline="always") as cheap as numba 0.59 made it.

For every inline="always" call site numba copies the callee's IR with copy.deepcopy, and
before 0.59 deep-copying an ir.Var also deep-copied its source location and, through it,
far more of the IR than the callee: a cold compile of the planning kernels took ~10 min on
numba 0.58.1 (the newest numba for Python 3.8, the Jetson Nano's Python), 90 % of it in
inline_closurecall.copy_ir (cProfile of astar's first call: 424 of 466 s). numba 0.59
(numba PR 9245, issue 9204) gave ir.Var a __deepcopy__ that shares the location; install()

# numba >= 0.59 copies an inlined callee's IR block by block with one memo (linear); older
# numba statement by statement (quadratic in the callee's size, even with the fix above)
FAST_IR_INLINING = _numba_version() >= (0, 59)
gives older numba the same method. The IR is the same, so is the machine code: only the
copying is cheaper. Newer numba is left alone.
"""
from __future__ import annotations

import copy

import numba
from numba.core import ir


def _numba_version():
    parts = []
    for p in numba.__version__.split(".")[:2]:
        digits = "".join(ch for ch in p if ch.isdigit())
        parts.append(int(digits or 0))
    return tuple(parts)


def _var_deepcopy(self, memo):
    # numba 0.59's ir.Var.__deepcopy__: the scope is copied (memoised), the location shared
    out = ir.Var(copy.deepcopy(self.scope, memo), self.name, self.loc)
    memo[id(self)] = out
    return out


def install() -> bool:
    """Backport the fix on numba < 0.59; True if it was installed (idempotent)."""
    if _numba_version() >= (0, 59) or "__deepcopy__" in vars(ir.Var):
        return False
    ir.Var.__deepcopy__ = _var_deepcopy
    return True


install()

# numba >= 0.59 copies an inlined callee's IR block by block with one memo (linear); older
# numba statement by statement (quadratic in the callee's size, even with the fix above)
FAST_IR_INLINING = _numba_version() >= (0, 59)
