"""Planners over the inflated semantic grid and the symbolic relay layer.

Geometric planners (numba kernels): dstar_lite.DStarLite (incremental), astar.astar
(one-shot); graph_rules documents the grid graph both search; primitives turns a cell
path into forward / rotate primitives. Import the submodules directly: this package file
stays free of heavy imports.
"""
