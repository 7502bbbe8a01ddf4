"""Planners over the inflated semantic grid and the symbolic relay layer.

Geometric planners (numba kernels): dstar_lite.DStarLite (incremental), astar.astar /
AStar (one-shot), grid_planner.GridPlanner (the one the navigation loop holds, chosen by
settings.planning.planner); graph_rules documents the grid graph and cost model they all
search; primitives turns a cell path into forward / rotate primitives. Import the
submodules directly: this package file stays free of heavy imports.
"""
