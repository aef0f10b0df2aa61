"""Neighbour search of the SPH loops: the cell-linked list (counting sort) and half Verlet lists.

Each soil particle ``i`` lists the candidates ``j > i`` within ``2h + skin`` (soil particles of
a higher number and every boundary particle, numbered after the soil): the pair loops evaluate
a soil-soil pair once and give its reaction to both particles (:mod:`model.sph.pass_rates`,
:mod:`model.sph.pass_forces`).
"""

from __future__ import annotations

import numba
import numpy as np
from numba import prange

from model.sph.loopconf import FAST


@numba.njit(cache=True)
def cell_sort(xa: np.ndarray, x0: float, y0: float, cell: float, ncx: int, ncy: int,
               cell_of: np.ndarray, start: np.ndarray, order: np.ndarray) -> None:
    """Counting sort of all particles by cell (clamped to the grid): cell_of, start (ncells + 1), order."""
    nc = ncx * ncy
    count = np.zeros(nc + 1, dtype=np.int64)
    for p in range(xa.shape[0]):
        ix = int((xa[p, 0] - x0) / cell)
        iy = int((xa[p, 1] - y0) / cell)
        ix = min(max(ix, 0), ncx - 1)
        iy = min(max(iy, 0), ncy - 1)
        c = iy * ncx + ix
        cell_of[p] = c
        count[c + 1] += 1
    for c in range(nc):
        count[c + 1] += count[c]
    for c in range(nc + 1):
        start[c] = count[c]
    for p in range(xa.shape[0]):
        c = cell_of[p]
        order[count[c]] = p
        count[c] += 1


@numba.njit(cache=True, fastmath=FAST, error_model="numpy")
def _build_verlet_block(lo: int, hi: int, xa: np.ndarray, radius: float, cell_of: np.ndarray, start: np.ndarray,
                        order: np.ndarray, ncx: int, ncy: int, vl: np.ndarray, vl_n: np.ndarray) -> None:
    """Particles lo..hi − 1 of :func:`build_verlet`."""
    for i in range(lo, hi):
        r2max = radius * radius
        cap = vl.shape[1]
        xi, yi = xa[i, 0], xa[i, 1]
        ci_cell = cell_of[i]
        cx, cy = ci_cell % ncx, ci_cell // ncx
        cnt = 0
        for iy in range(max(cy - 1, 0), min(cy + 2, ncy)):
            for ix in range(max(cx - 1, 0), min(cx + 2, ncx)):
                c = iy * ncx + ix
                for p in range(start[c], start[c + 1]):
                    j = order[p]
                    if j <= i:          # half lists: the pair (i, j) is listed once, at the lower number
                        continue
                    rx, ry = xi - xa[j, 0], yi - xa[j, 1]
                    if rx * rx + ry * ry < r2max:
                        if cnt < cap:
                            vl[i, cnt] = j
                        cnt += 1
        vl_n[i] = cnt


@numba.njit(parallel=True, cache=True, fastmath=FAST, error_model="numpy")
def build_verlet(n: int, xa: np.ndarray, radius: float, cell_of: np.ndarray, start: np.ndarray,
                  order: np.ndarray, ncx: int, ncy: int, vl: np.ndarray, vl_n: np.ndarray, nthreads: int) -> None:
    """Candidate neighbours ``j > i`` of each soil particle within ``radius`` (support + skin), from the cell list."""
    first = nthreads - nthreads    # 0 as a run-time integer: one compiled signature of the block, not two
    if nthreads == 1:     # one thread: a plain loop, no launch of the thread pool
        _build_verlet_block(first, n, xa, radius, cell_of, start, order, ncx, ncy, vl, vl_n)
    else:
        nt = nthreads
        for t in prange(nt):
            _build_verlet_block(t * n // nt, (t + 1) * n // nt, xa, radius, cell_of, start, order, ncx, ncy, vl,
                                vl_n)


@numba.njit(cache=True, fastmath=FAST, error_model="numpy")
def moved2(xa: np.ndarray, xref: np.ndarray) -> float:
    """Largest squared displacement since the neighbour lists were built (serial: a few µs, and one
    thread barrier less per step)."""
    m = 0.0
    for i in range(xa.shape[0]):
        dx, dy = xa[i, 0] - xref[i, 0], xa[i, 1] - xref[i, 1]
        m = max(m, dx * dx + dy * dy)
    return m


@numba.njit(cache=True)
def imax(a: np.ndarray, m: int) -> int:
    """The largest of the first ``m`` entries of an integer array (0 if none)."""
    out = 0
    for i in range(m):
        if a[i] > out:
            out = a[i]
    return out
