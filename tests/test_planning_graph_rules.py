"""validate_cell: every malformed cell is the documented ValueError naming it."""
from __future__ import annotations

import math

import numpy as np
import pytest

from runtime.planning.astar import astar
from runtime.planning.graph_rules import validate_cell


@pytest.mark.parametrize("cell,match", [
    ((math.inf, 0), "integer cell indices"),
    ((0, -math.inf), "integer cell indices"),
    ((np.float64("inf"), 1), "integer cell indices"),
    ((math.nan, 0), "integer cell indices"),
    ((1.5, 0), "integer cell indices"),
    ((1, 2, 3), "a \\(row, col\\) pair"),
    (None, "a \\(row, col\\) pair"),
    (("a", 0), "integer cell indices"),
    ((10 ** 400, 0), "outside the 4 x 5 grid"),
])
def test_bad_cells_are_value_errors(cell, match):
    with pytest.raises(ValueError, match="start cell .*" + match):
        validate_cell(cell, (4, 5), "start cell")


def test_planners_report_an_infinite_cell_as_a_value_error():
    with pytest.raises(ValueError, match="goal cell must be integer cell indices"):
        astar(np.ones((4, 5)), (0, 0), (math.inf, 0))


def test_good_cells_come_back_as_ints():
    assert validate_cell((np.int32(3), 4.0), (4, 5), "cell") == (3, 4)
