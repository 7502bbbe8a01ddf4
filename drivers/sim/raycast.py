"""Numba kernels over the scene's solid primitives (see geometry.py for the layout).

Primitives are vertical prisms: oriented boxes (walls, couches, table tops, legs are
circles) and vertical cylinders, each with a height range [zlo, zhi]. Everything here works
on preallocated float64 arrays so the Python around it stays thin:

- cast_rays: planar beams at one height (the LiDAR), nearest hit, incidence and material;
- segment_blocked: 3D line of sight through the prisms (camera occlusion);
- clearance / clearance_grid: signed distance to the nearest primitive (collisions, the
  ground-truth occupancy grid);
- sweep_motion: differential-drive motion integrated in small steps, stopping at the last
  pose with clearance >= the robot radius.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

# Box row: cx, cy, cos(yaw), sin(yaw), half-length (local x), half-width (local y),
# zlo, zhi, reflectivity. Circle row: cx, cy, r, zlo, zhi, reflectivity.
B_CX, B_CY, B_C, B_S, B_HX, B_HY, B_ZLO, B_ZHI, B_REF = range(9)
C_CX, C_CY, C_R, C_ZLO, C_ZHI, C_REF = range(6)
BOX_COLS = 9
CIRCLE_COLS = 6

_INF = np.inf


@njit(cache=True)
def _ray_box(ox, oy, dx, dy, b):
    """Entry/exit parameters of the 2D ray o + t d through box row b, and the entry axis."""
    c = b[B_C]
    s = b[B_S]
    rx = ox - b[B_CX]
    ry = oy - b[B_CY]
    lx = c * rx + s * ry
    ly = -s * rx + c * ry
    ldx = c * dx + s * dy
    ldy = -s * dx + c * dy
    t0 = -_INF
    t1 = _INF
    axis = 0
    if abs(ldx) < 1e-12:
        if abs(lx) > b[B_HX]:
            return _INF, -_INF, 0
    else:
        a = (-b[B_HX] - lx) / ldx
        bb = (b[B_HX] - lx) / ldx
        if a > bb:
            a, bb = bb, a
        t0 = a
        t1 = bb
        axis = 0
    if abs(ldy) < 1e-12:
        if abs(ly) > b[B_HY]:
            return _INF, -_INF, 0
    else:
        a = (-b[B_HY] - ly) / ldy
        bb = (b[B_HY] - ly) / ldy
        if a > bb:
            a, bb = bb, a
        if a > t0:
            t0 = a
            axis = 1
        if bb < t1:
            t1 = bb
    return t0, t1, axis


@njit(cache=True)
def _ray_circle(ox, oy, dx, dy, cx, cy, r):
    """Entry/exit parameters of the ray o + t d (|d| = 1) through a circle."""
    fx = ox - cx
    fy = oy - cy
    bq = fx * dx + fy * dy
    cq = fx * fx + fy * fy - r * r
    disc = bq * bq - cq
    if disc < 0.0:
        return _INF, -_INF
    sq = math.sqrt(disc)
    return -bq - sq, -bq + sq


@njit(cache=True)
def cast_rays(ox, oy, z, local, yaw0, boxes, circles, max_range, out_r, out_cos, out_ref):
    """Nearest hit along each beam from (ox, oy) at height z.

    local: beam angles sorted in [0, 2 pi) in the sensor frame; the world angle of beam i
    is yaw0 + local[i]. Each primitive is tested only against the beams inside the angular
    span of its bounding circle, so the cost grows with the beams that can hit it, not
    with beams x primitives.
    out_r: range in metres (inf beyond max_range); out_cos: |cos| of the incidence angle
    (1 = head on); out_ref: reflectivity of the surface hit (0 when nothing was hit).
    """
    n = local.shape[0]
    two_pi = 2.0 * math.pi
    dxs = np.empty(n)
    dys = np.empty(n)
    for i in range(n):
        dxs[i] = math.cos(local[i] + yaw0)
        dys[i] = math.sin(local[i] + yaw0)
        out_r[i] = max_range
        out_cos[i] = 0.0
        out_ref[i] = 0.0
    nb = boxes.shape[0]
    nc = circles.shape[0]
    for j in range(nb + nc):
        jc = 0
        if j < nb:
            if z < boxes[j, B_ZLO] or z > boxes[j, B_ZHI]:
                continue
            pcx = boxes[j, B_CX]
            pcy = boxes[j, B_CY]
            rad = math.sqrt(boxes[j, B_HX] ** 2 + boxes[j, B_HY] ** 2)
        else:
            jc = j - nb
            if z < circles[jc, C_ZLO] or z > circles[jc, C_ZHI]:
                continue
            pcx = circles[jc, C_CX]
            pcy = circles[jc, C_CY]
            rad = circles[jc, C_R]
        dist = math.sqrt((pcx - ox) ** 2 + (pcy - oy) ** 2)
        if dist - rad >= max_range:
            continue
        if dist <= rad * 1.0000001:
            k0 = 0
            count = n
            lo = 0.0
            hi = two_pi * 2.0
        else:
            half = math.asin(rad / dist)
            lo = (math.atan2(pcy - oy, pcx - ox) - half - yaw0) % two_pi
            hi = lo + 2.0 * half
            k0 = np.searchsorted(local, lo)
            count = n
        off = 0.0
        k = k0
        for _ in range(count):
            if k >= n:
                k = 0
                off = two_pi
            a = local[k] + off
            if a > hi:
                break
            dx = dxs[k]
            dy = dys[k]
            if j < nb:
                t0, t1, axis = _ray_box(ox, oy, dx, dy, boxes[j])
                if t1 >= t0 and t1 >= 0.0:
                    t = t0 if t0 > 0.0 else 0.0
                    if t < out_r[k]:
                        out_r[k] = t
                        if axis == 0:
                            out_cos[k] = abs(boxes[j, B_C] * dx + boxes[j, B_S] * dy)
                        else:
                            out_cos[k] = abs(-boxes[j, B_S] * dx + boxes[j, B_C] * dy)
                        out_ref[k] = boxes[j, B_REF]
            else:
                t0, t1 = _ray_circle(ox, oy, dx, dy, pcx, pcy, rad)
                if t1 >= t0 and t1 >= 0.0:
                    t = t0 if t0 > 0.0 else 0.0
                    if t < out_r[k]:
                        out_r[k] = t
                        hx = ox + t * dx - pcx
                        hy = oy + t * dy - pcy
                        hn = math.sqrt(hx * hx + hy * hy)
                        out_cos[k] = abs(hx * dx + hy * dy) / hn if hn > 0 else 1.0
                        out_ref[k] = circles[jc, C_REF]
            k += 1
    for i in range(n):
        if out_r[i] >= max_range:
            out_r[i] = _INF
            out_cos[i] = 0.0
            out_ref[i] = 0.0


@njit(cache=True)
def lidar_returns(r, cosi, ref, gauss, uni, sigma, dropout, range_min, range_max, quality):
    """RPLIDAR A1 measurement model over true ranges r (inf = nothing within range_max).

    In place: range noise sigma * r quantised to 0.25 mm; dropout with probability
    dropout + dark-surface and glancing-incidence terms; inf outside [range_min,
    range_max]; quality 0..63 (0 = no return). gauss/uni: standard normal / uniform draws
    (one per beam) or empty arrays for the noise-free model.
    """
    noisy = gauss.shape[0] == r.shape[0]
    for i in range(r.shape[0]):
        x = r[i]
        if math.isfinite(x) and noisy:
            x = x * (1.0 + sigma * gauss[i])
            x = math.floor(x * 4000.0 + 0.5) / 4000.0
            p = dropout + (1.0 - ref[i]) * min(x / 6.0, 1.0) * 0.8
            if cosi[i] < 0.2:
                p += 0.6 * (1.0 - cosi[i] / 0.2)
            if uni[i] < p:
                x = _INF
        if x < range_min or x > range_max:
            x = _INF
        r[i] = x
        if math.isfinite(x):
            q = 47.0 * ref[i] * (0.6 + 0.4 * cosi[i]) * min(max(1.2 - x / range_max, 0.2), 1.0)
            quality[i] = min(max(int(q + 0.5), 1), 63)
        else:
            quality[i] = 0


@njit(cache=True)
def imu_fill(omega, accel_x, v, theta, h0, z, sig, gbias, abias, hard, acc, gyro, mag):
    """Body-frame IMU channels for n samples of true motion (see SimWorld.imu_arrays).

    h0: world magnetic field (3,); z: (n, 9) standard normal draws or an empty array for
    the noise-free model; sig = (gyro, accel, vibration while moving, mag) sigmas.
    """
    noisy = z.shape[0] == omega.shape[0]
    for i in range(omega.shape[0]):
        c = math.cos(theta[i])
        s = math.sin(theta[i])
        gyro[i, 0] = 0.0
        gyro[i, 1] = 0.0
        gyro[i, 2] = omega[i]
        acc[i, 0] = accel_x[i]
        acc[i, 1] = v[i] * omega[i]
        acc[i, 2] = 9.80665
        mag[i, 0] = c * h0[0] + s * h0[1]
        mag[i, 1] = -s * h0[0] + c * h0[1]
        mag[i, 2] = h0[2]
        if noisy:
            sa = sig[1]
            if v[i] != 0.0 or omega[i] != 0.0:
                sa += sig[2]
            for k in range(3):
                gyro[i, k] += gbias[k] + sig[0] * z[i, k]
                acc[i, k] += abias[k] + sa * z[i, 3 + k]
                mag[i, k] += hard[k] + sig[3] * z[i, 6 + k]


@njit(cache=True)
def _span_meets_z(t0, t1, tend, oz, slope, zlo, zhi):
    """Does the part of a ray inside [t0, t1], clipped to [0, tend], pass between the
    heights zlo and zhi (the ray climbs `slope` metres per metre from height oz)?"""
    if t1 < t0:
        return False
    if t0 < 0.0:
        t0 = 0.0
    if t1 > tend:
        t1 = tend
    if t1 <= t0:
        return False
    za = oz + slope * t0
    zb = oz + slope * t1
    if za > zb:
        za, zb = zb, za
    return zb >= zlo and za <= zhi


@njit(cache=True)
def segment_blocked(ox, oy, oz, tx, ty, tz, boxes, box_owner, circles, circle_owner, skip):
    """True when a primitive (not owned by `skip`) cuts the 3D segment o -> t."""
    ddx = tx - ox
    ddy = ty - oy
    L = math.sqrt(ddx * ddx + ddy * ddy)
    if L < 1e-9:
        return False
    dx = ddx / L
    dy = ddy / L
    slope = (tz - oz) / L
    tend = L - 1e-6
    for j in range(boxes.shape[0]):
        if box_owner[j] == skip:
            continue
        b = boxes[j]
        t0, t1, axis = _ray_box(ox, oy, dx, dy, b)
        if _span_meets_z(t0, t1, tend, oz, slope, b[B_ZLO], b[B_ZHI]):
            return True
    for j in range(circles.shape[0]):
        if circle_owner[j] == skip:
            continue
        cc = circles[j]
        t0, t1 = _ray_circle(ox, oy, dx, dy, cc[C_CX], cc[C_CY], cc[C_R])
        if _span_meets_z(t0, t1, tend, oz, slope, cc[C_ZLO], cc[C_ZHI]):
            return True
    return False


@njit(cache=True)
def visible_fraction(ox, oy, oz, points, boxes, box_owner, circles, circle_owner, skip):
    """Fraction of the 3D sample points (n x 3) with a clear line of sight from o."""
    n = points.shape[0]
    if n == 0:
        return 0.0
    clear = 0
    for i in range(n):
        if not segment_blocked(ox, oy, oz, points[i, 0], points[i, 1], points[i, 2],
                               boxes, box_owner, circles, circle_owner, skip):
            clear += 1
    return clear / n


@njit(cache=True)
def clearance(px, py, boxes, circles):
    """Signed distance from (px, py) to the nearest primitive (negative inside one)."""
    best = _INF
    for j in range(boxes.shape[0]):
        b = boxes[j]
        rx = px - b[B_CX]
        ry = py - b[B_CY]
        lx = abs(b[B_C] * rx + b[B_S] * ry) - b[B_HX]
        ly = abs(-b[B_S] * rx + b[B_C] * ry) - b[B_HY]
        ox = lx if lx > 0.0 else 0.0
        oy = ly if ly > 0.0 else 0.0
        inside = lx if lx > ly else ly
        if inside > 0.0:
            inside = 0.0
        d = math.sqrt(ox * ox + oy * oy) + inside
        if d < best:
            best = d
    for j in range(circles.shape[0]):
        cc = circles[j]
        d = math.sqrt((px - cc[C_CX]) ** 2 + (py - cc[C_CY]) ** 2) - cc[C_R]
        if d < best:
            best = d
    return best


@njit(cache=True)
def clearance_grid(x0, y0, res, boxes, circles, out):
    """out[r, c] = clearance at the centre of cell (r, c) (row = y, col = x)."""
    rows, cols = out.shape
    for r in range(rows):
        y = y0 + (r + 0.5) * res
        for c in range(cols):
            out[r, c] = clearance(x0 + (c + 0.5) * res, y, boxes, circles)


@njit(cache=True)
def sweep_motion(x, y, th, d_left, d_right, base, radius, boxes, circles, step, out):
    """Move a differential-drive robot by wheel travel (d_left, d_right) along the arc.

    Integrates in sub-steps of at most `step` metres of wheel travel; stops at the last
    sub-step whose pose keeps clearance >= radius. A start pose already inside the
    clearance only accepts sub-steps that do not reduce its clearance (so a robot pushed
    into contact can back out but not go deeper). out = [x, y, theta, fraction, blocked].
    """
    m = max(abs(d_left), abs(d_right))
    n = int(math.ceil(m / step)) if m > 0 else 0
    if n < 1:
        n = 1
    sl = d_left / n
    sr = d_right / n
    ds = 0.5 * (sl + sr)
    dth = (sr - sl) / base
    cur = clearance(x, y, boxes, circles)
    blocked = 0.0
    done = 0
    for k in range(n):
        if abs(dth) < 1e-12:
            nx = x + ds * math.cos(th)
            ny = y + ds * math.sin(th)
        else:
            rr = ds / dth
            nx = x + rr * (math.sin(th + dth) - math.sin(th))
            ny = y - rr * (math.cos(th + dth) - math.cos(th))
        cl = clearance(nx, ny, boxes, circles)
        if cl < radius and cl < cur:
            blocked = 1.0
            break
        x = nx
        y = ny
        th = th + dth
        cur = cl
        done = k + 1
    out[0] = x
    out[1] = y
    out[2] = math.atan2(math.sin(th), math.cos(th))
    out[3] = done / n
    out[4] = blocked
