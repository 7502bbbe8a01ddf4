"""Hand-made worlds for the mapping tests: rooms as wall segments, scans by exact ray /
segment intersection (independent of the grid code under test)."""
import math

import numpy as np

from runtime.types import Scan


def box(x0, y0, x1, y1):
    return [((x0, y0), (x1, y0)), ((x1, y0), (x1, y1)), ((x1, y1), (x0, y1)),
            ((x0, y1), (x0, y0))]


def room_with_furniture():
    """A 6 x 4 m room with a cabinet and an L-shaped desk: enough structure to match.
    Coordinates avoid cell boundaries (multiples of 5 cm) so tests can name wall cells."""
    segs = box(-2.97, -1.98, 2.97, 1.98)
    segs += box(1.02, 0.82, 1.62, 1.42)
    segs += box(-2.22, -1.52, -1.52, -1.12) + box(-2.22, -1.12, -1.92, -0.22)
    return segs


def cast(segments, x, y, theta, n=1440, range_max=12.0, stamp=0.0):
    """A Scan (LiDAR frame) from pose (x, y, theta) against the segments."""
    angles = np.linspace(-math.pi, math.pi, n, endpoint=False)
    ranges = np.full(n, np.inf)
    a = theta + angles
    dx, dy = np.cos(a), np.sin(a)
    for (x0, y0), (x1, y1) in segments:
        ex, ey = x1 - x0, y1 - y0
        den = dx * ey - dy * ex
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((x0 - x) * ey - (y0 - y) * ex) / den
            u = ((x0 - x) * dy - (y0 - y) * dx) / den
        ok = (np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
        ranges = np.where(ok & (t < ranges), t, ranges)
    ranges = np.where(ranges > range_max, np.inf, ranges)
    quality = np.where(np.isfinite(ranges), 47, 0)
    return Scan(stamp, angles, ranges, quality, 0.15, range_max)
