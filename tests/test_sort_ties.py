"""Ties sort the same on every machine.

numpy's default argsort is an unstable introsort whose order among equal keys depends on
the numpy release and the CPU's SIMD dispatch: the explorer's best of several equally
useful views, and so whole episodes, would differ between this desktop, CI and a Jetson's
numpy. runtime/ and the simulator therefore ask for kind="stable" everywhere.
"""
from __future__ import annotations

import ast
import pathlib

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _unstable_argsorts(path: pathlib.Path):
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                and node.func.attr == "argsort":
            kinds = [k for k in node.keywords if k.arg == "kind"]
            if not kinds or not (isinstance(kinds[0].value, ast.Constant)
                                 and kinds[0].value.value == "stable"):
                yield "%s:%d" % (path.relative_to(ROOT), node.lineno)


def test_every_argsort_in_the_runtime_and_the_simulator_is_stable():
    found = [hit for d in ("runtime", "drivers") for p in sorted((ROOT / d).rglob("*.py"))
             for hit in _unstable_argsorts(p)]
    assert found == [], "argsort without kind=\"stable\": " + ", ".join(found)


def test_a_stable_argsort_puts_the_first_of_equal_keys_first():
    # what the explorer relies on: its best view is order[0] of argsort(-utility)
    util = np.array([1.0, 3.0, 2.0, 3.0, 3.0, 0.5] * 50)
    order = np.argsort(-util, kind="stable")
    assert order[0] == 1 and list(order[:3]) == [1, 3, 4]
