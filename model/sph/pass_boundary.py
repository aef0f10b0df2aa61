"""The boundary particles' state, extrapolated from the soil around them (Adami et al. 2012), and the
bodies' geometry (signed distance to their rectangles) that the pair loops use for contact.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import prange

from model.sph import kernels
from model.sph.constitutive import artificial_stress_2d
from model.sph.kernels import w_q
from model.sph.loopconf import FAST, P_AS_EPS, P_GX, P_GY, P_H, P_RHOB

@numba.njit(cache=True)
def rect_sdf(px: float, py: float, r: np.ndarray, ox: float, oy: float) -> tuple[float, float, float]:
    """Signed distance and outward unit normal of point p to rectangle r (cx, cy, hw, hh, angle, cos, sin) moved
    by (ox, oy)."""
    c, s = r[5], r[6]
    dx, dy = px - r[0] - ox, py - r[1] - oy
    lx, ly = c * dx + s * dy, -s * dx + c * dy
    qx, qy = abs(lx) - r[2], abs(ly) - r[3]
    sx = 1.0 if lx >= 0.0 else -1.0
    sy = 1.0 if ly >= 0.0 else -1.0
    if qx > 0.0 or qy > 0.0:
        ex, ey = max(qx, 0.0), max(qy, 0.0)
        d = math.sqrt(ex * ex + ey * ey)
        nlx, nly = sx * ex / d, sy * ey / d
    elif qx > qy:
        d, nlx, nly = qx, sx, 0.0
    else:
        d, nlx, nly = qy, 0.0, sy
    return d, c * nlx - s * nly, s * nlx + c * nly


@numba.njit(cache=True)
def body_sdf(px: float, py: float, b: int, rects: np.ndarray, rect_start: np.ndarray,
              disp: np.ndarray) -> tuple[float, float, float]:
    best, bnx, bny = 1e300, 0.0, 1.0
    for k in range(rect_start[b], rect_start[b + 1]):
        d, nx, ny = rect_sdf(px, py, rects[k], disp[b, 0], disp[b, 1])
        if d < best:
            best, bnx, bny = d, nx, ny
    return best, bnx, bny


@numba.njit(cache=True, fastmath=FAST, error_model="numpy")
def _boundary_pass_block(lo: int, hi: int, n: int, xa: np.ndarray, v: np.ndarray, rho: np.ndarray, s: np.ndarray,
                         body_of: np.ndarray, acc_body: np.ndarray, vel_body: np.ndarray, prm: np.ndarray, kind: int,
                         cell_of: np.ndarray, start: np.ndarray, order: np.ndarray, ncx: int, ncy: int,
                         sb: np.ndarray, vb: np.ndarray, rhob: np.ndarray, rb: np.ndarray, active: np.ndarray,
                         kinematic: bool) -> None:
    """Boundary particles lo..hi − 1 of :func:`boundary_pass`."""
    for jb in range(lo, hi):
        h = prm[P_H]
        sup2 = (2.0 * h) ** 2
        gx, gy = prm[P_GX], prm[P_GY]
        aw = kernels.norm(h, kind, 2)
        j = n + jb
        b = body_of[jb]
        axw, ayw = gx - acc_body[b, 0], gy - acc_body[b, 1]
        xj, yj = xa[j, 0], xa[j, 1]
        cj = cell_of[j]
        cx, cy = cj % ncx, cj // ncx
        sw = 0.0
        s0 = s1 = s2 = s3 = 0.0
        vx = vy = 0.0
        rw = 0.0
        corr = 0.0
        for iy in range(max(cy - 1, 0), min(cy + 2, ncy)):
            for ix in range(max(cx - 1, 0), min(cx + 2, ncx)):
                c = iy * ncx + ix
                for p in range(start[c], start[c + 1]):
                    i = order[p]
                    if i >= n:
                        continue
                    rx, ry = xj - xa[i, 0], yj - xa[i, 1]
                    r2 = rx * rx + ry * ry
                    if r2 >= sup2:
                        continue
                    wij = w_q(math.sqrt(r2) / h, aw, kind)
                    sw += wij
                    s0 += s[i, 0] * wij
                    s1 += s[i, 1] * wij
                    s2 += s[i, 2] * wij
                    s3 += s[i, 3] * wij
                    if kinematic:
                        vx += v[i, 0] * wij
                        vy += v[i, 1] * wij
                        rw += rho[i] * wij
                    corr += rho[i] * (axw * rx + ayw * ry) * wij
        if sw > 1e-12 * aw:
            iw = 1.0 / sw
            m = corr * iw
            if kinematic:
                vb[jb, 0] = vx * iw
                vb[jb, 1] = vy * iw
                rhob[jb] = rw * iw
                active[jb] = (s0 + s1 + s2) * iw - 3.0 * m < 0.0
            else:
                sb[jb, 0] = s0 * iw - m
                sb[jb, 1] = s1 * iw - m
                sb[jb, 2] = s2 * iw - m
                sb[jb, 3] = s3 * iw
                r0, r1, r2_ = artificial_stress_2d(sb[jb, 0], sb[jb, 1], sb[jb, 3], rhob[jb], prm[P_AS_EPS])
                rb[jb, 0], rb[jb, 1], rb[jb, 2] = r0, r1, r2_
        else:
            if kinematic:
                vb[jb, 0] = vel_body[b, 0]
                vb[jb, 1] = vel_body[b, 1]
                rhob[jb] = prm[P_RHOB]
                active[jb] = False
            else:
                for k in range(6):
                    sb[jb, k] = 0.0
                rb[jb, 0] = rb[jb, 1] = rb[jb, 2] = 0.0


@numba.njit(parallel=True, cache=True, fastmath=FAST, error_model="numpy")
def boundary_pass(n: int, xa: np.ndarray, v: np.ndarray, rho: np.ndarray, s: np.ndarray, body_of: np.ndarray,
                   acc_body: np.ndarray, vel_body: np.ndarray, prm: np.ndarray, kind: int,
                   cell_of: np.ndarray, start: np.ndarray, order: np.ndarray, ncx: int, ncy: int,
                   sb: np.ndarray, vb: np.ndarray, rhob: np.ndarray, rb: np.ndarray, active: np.ndarray,
                   kinematic: bool, nthreads: int) -> None:
    """Extrapolate the soil around every boundary particle onto it (Adami et al. 2012).

    ``kinematic``: velocity, density and the contact flag (mean stress compressive) — before the
    stress update; otherwise stress and artificial stress — after it.
    """
    nb = xa.shape[0] - n
    first = nthreads - nthreads    # 0 as a run-time integer: one compiled signature of the block, not two
    if nthreads == 1:     # one thread: a plain loop, no launch of the thread pool per pass
        _boundary_pass_block(first, nb, n, xa, v, rho, s, body_of, acc_body, vel_body, prm, kind, cell_of, start, order,
                             ncx, ncy, sb, vb, rhob, rb, active, kinematic)
    else:
        nt = nthreads
        for t in prange(nt):
            _boundary_pass_block(t * nb // nt, (t + 1) * nb // nt, n, xa, v, rho, s, body_of, acc_body, vel_body, prm,
                                 kind, cell_of, start, order, ncx, ncy, sb, vb, rhob, rb, active, kinematic)

