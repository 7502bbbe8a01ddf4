"""The semantic occupancy grid M (H x W x C) of GRIP and the kernels that maintain it.

grid.SemanticGrid (log-odds occupancy, semantic layers, decay, inflation, frontiers,
Reachable(o), growth, save/load); raycast (scan integration kernel); distance (exact
Euclidean distance transform); frontiers; reachability; scan_match (correlative scan
matcher with fallback to the prior); frames (robot <-> LiDAR poses). Import the
submodules directly: this package file stays free of heavy imports.
"""
