"""The compiled time loop of the SPH solver (numba, parallel over particles with ``prange``).

One time step (:func:`advance` runs many of them without returning to Python):

1. the boundary particles follow their bodies; when any particle moved half the Verlet skin
   since the lists were built, the soil particles are renumbered in cell order (memory
   locality), the cell-linked list is rebuilt (counting sort, cells of 2h + skin) and so are the
   half candidate lists (:mod:`model.sph.neighbours`);
2. :func:`~model.sph.pass_boundary.boundary_pass` (kinematic): velocity, density and contact flag
   of every boundary particle, extrapolated from the soil around it;
3. :func:`~model.sph.pass_rates.pass_rates` and ``finish_rates``: the step's pair list with kernel
   gradients and artificial viscosity, dρ/dt, ∂v/∂x and — per particle — the Jaumann /
   Drucker-Prager stress update;
4. ``boundary_pass`` (stress) from the updated soil stresses;
5. :func:`~model.sph.pass_forces.pass_forces` and ``finish_forces``: dv/dt from the updated stresses
   (contact, friction), then v, x and ρ (symplectic Euler: the stress update uses the old
   velocities, the velocity update the new stresses — a scheme that is stable for the elastic
   wave equation, unlike updating both from the same state);
6. :func:`reduce_react`: the force on each body.

Each soil-soil pair is evaluated once per pass (half lists) and given to both particles; the
threads work on contiguous blocks of particles and add into their own accumulators.
See :mod:`model.sph.solver` for the equations and references.
"""

from __future__ import annotations

import numba
import numpy as np

from model.sph.loopconf import (DET_MIN, FAST, N_PARAMS, P_AS_EPS, P_AS_N, P_AV_A, P_AV_B, P_CELL,  # noqa: F401
                                P_DAMP, P_DT, P_DX, P_GX, P_GY, P_H, P_RHOB, P_SKIN, P_VOLB, P_WDP, P_X0, P_Y0,
                                SQRT3)
from model.sph.neighbours import build_verlet, cell_sort, imax, moved2
from model.sph.pass_boundary import body_sdf, boundary_pass, rect_sdf  # noqa: F401
from model.sph.pass_forces import finish_forces, pass_forces
from model.sph.pass_rates import N_ACC, finish_rates, pass_rates  # noqa: F401


@numba.njit(cache=True, fastmath=FAST, error_model="numpy")
def reduce_react(react: np.ndarray, out: np.ndarray) -> None:
    """out[b, :] = Σ_i react[i, b, :] (serial: tens of µs, and no thread barrier)."""
    n, nb = react.shape[0], react.shape[1]
    for b in range(nb):
        out[b, 0] = out[b, 1] = out[b, 2] = 0.0
    for i in range(n):
        for b in range(nb):
            out[b, 0] += react[i, b, 0]
            out[b, 1] += react[i, b, 1]
            out[b, 2] += react[i, b, 2]


@numba.njit(cache=True)
def pack(n: int, xa: np.ndarray, v: np.ndarray, rho: np.ndarray, mass: np.ndarray, layer: np.ndarray,
         lp: np.ndarray, pa: np.ndarray) -> None:
    """The soil state the rates pass reads of a neighbour, one cache line per particle:
    x, y, vx, vy, m, m/ρ, wave speed, ρ (the force pass keeps it current)."""
    for i in range(n):
        pa[i, 0], pa[i, 1] = xa[i, 0], xa[i, 1]
        pa[i, 2], pa[i, 3] = v[i, 0], v[i, 1]
        pa[i, 4] = mass[i]
        pa[i, 5] = mass[i] / rho[i]
        pa[i, 6] = lp[layer[i], 5]
        pa[i, 7] = rho[i]


@numba.njit(cache=True)
def _permute_rows(a: np.ndarray, perm: np.ndarray, tmp: np.ndarray) -> None:
    """a[:len(perm)] ← a[perm] row by row through ``tmp`` (explicit loops: fancy indexing cost a minute
    of compilation on a cold cache)."""
    m, w = perm.shape[0], a.shape[1]
    for i in range(m):
        for c in range(w):
            tmp[i, c] = a[perm[i], c]
    for i in range(m):
        for c in range(w):
            a[i, c] = tmp[i, c]


@numba.njit(cache=True)
def _permute(a: np.ndarray, perm: np.ndarray, tmp: np.ndarray) -> None:
    for i in range(perm.shape[0]):
        tmp[i] = a[perm[i]]
    for i in range(perm.shape[0]):
        a[i] = tmp[i]


@numba.njit(cache=True)
def _copy_rows(dst: np.ndarray, src: np.ndarray) -> None:
    for i in range(dst.shape[0]):
        for c in range(dst.shape[1]):
            dst[i, c] = src[i, c]


@numba.njit(cache=True)
def _fill_inf(dst: np.ndarray) -> None:
    for i in range(dst.shape[0]):
        for c in range(dst.shape[1]):
            dst[i, c] = np.inf


@numba.njit(cache=True)
def reorder(n: int, xa: np.ndarray, v: np.ndarray, rho: np.ndarray, mass: np.ndarray, s: np.ndarray,
            eps_p: np.ndarray, layer: np.ndarray, ids: np.ndarray, rs: np.ndarray, order: np.ndarray) -> None:
    """Renumber the soil particles in cell order (``order`` from a fresh :func:`cell_sort`, whose
    counting sort is stable: the soil particles of one cell keep their relative order)."""
    perm = np.empty(n, dtype=np.int64)
    k = 0
    for p in range(order.shape[0]):
        if order[p] < n:
            perm[k] = order[p]
            k += 1
    tmp = np.empty((n, 6))
    _permute_rows(xa, perm, tmp)
    _permute_rows(v, perm, tmp)
    _permute_rows(s, perm, tmp)
    _permute_rows(rs, perm, tmp)
    tmp1 = np.empty(n)
    _permute(rho, perm, tmp1)
    _permute(mass, perm, tmp1)
    _permute(eps_p, perm, tmp1)
    _permute(layer, perm, np.empty(n, dtype=layer.dtype))
    _permute(ids, perm, np.empty(n, dtype=ids.dtype))


@numba.njit(cache=True)
def advance(k0: int, k1: int, n: int, xa: np.ndarray, xb0: np.ndarray, body_of: np.ndarray, v: np.ndarray,
            rho: np.ndarray, mass: np.ndarray, s: np.ndarray, eps_p: np.ndarray, rs: np.ndarray, layer: np.ndarray,
            lp: np.ndarray, ids: np.ndarray, disp_all: np.ndarray, vel_all: np.ndarray, acc_all: np.ndarray,
            prm: np.ndarray, kind: int, rects: np.ndarray, rect_start: np.ndarray, body_mu: np.ndarray,
            cell_of: np.ndarray, start: np.ndarray, order: np.ndarray, ncx: int, ncy: int,
            vl: np.ndarray, vl_n: np.ndarray, xref: np.ndarray, nbr: np.ndarray, nbr_n: np.ndarray,
            nbr_d: np.ndarray, nrm: np.ndarray,
            drho: np.ndarray, sb: np.ndarray, vb: np.ndarray, rhob: np.ndarray, rb: np.ndarray, active: np.ndarray,
            react: np.ndarray, capb: np.ndarray, touch: np.ndarray, pk: np.ndarray, pa: np.ndarray,
            acc_r: np.ndarray, acc_f: np.ndarray, fstep: np.ndarray, fout: np.ndarray, out_every: int,
            stats: np.ndarray, nthreads: int) -> int:
    """Steps ``k0`` to ``k1`` (indices into the bodies' kinematics ``disp_all``/``vel_all``/``acc_all``).

    ``acc_r`` (blocks, n, 8) and ``acc_f`` (blocks, n, 2) are the pair passes' accumulators, zero
    between passes: the particles are split into that many contiguous blocks, which the threads
    share out (``nthreads``: how many numba threads run, passed in so that the function can be
    cached; one thread runs plain loops).
    Forces on the bodies are averaged into ``fout[k // out_every]``. Returns the next step to run:
    ``k1``, or earlier when a neighbour list ran out of room (``stats[1]`` = 1: the candidate list,
    before the step; ``stats[2]`` counts steps whose pair list overflowed, ``stats[3]`` the most
    neighbours seen) so the caller can enlarge it. ``stats[0]`` counts list rebuilds.
    """
    nb = xb0.shape[0]
    lim = (0.5 * prm[P_SKIN]) ** 2
    radius = 2.0 * prm[P_H] + prm[P_SKIN]
    x0, y0, cell = prm[P_X0], prm[P_Y0], prm[P_CELL]
    nout = fout.shape[0]
    inv = 1.0 / out_every
    pack(n, xa, v, rho, mass, layer, lp, pa)
    kinematic = k1 >= k0            # True, as a run-time value: boundary_pass compiles once, not per literal
    for k in range(k0, k1):
        disp = disp_all[k]
        vel = vel_all[k]
        acc = acc_all[k]
        for jb in range(nb):
            b = body_of[jb]
            xa[n + jb, 0] = xb0[jb, 0] + disp[b, 0]
            xa[n + jb, 1] = xb0[jb, 1] + disp[b, 1]
        if moved2(xa, xref) > lim:
            cell_sort(xa, x0, y0, cell, ncx, ncy, cell_of, start, order)
            reorder(n, xa, v, rho, mass, s, eps_p, layer, ids, rs, order)
            pack(n, xa, v, rho, mass, layer, lp, pa)
            cell_sort(xa, x0, y0, cell, ncx, ncy, cell_of, start, order)
            build_verlet(n, xa, radius, cell_of, start, order, ncx, ncy, vl, vl_n, nthreads)
            if imax(vl_n, n) > vl.shape[1]:
                stats[1] = 1
                _fill_inf(xref)
                return k
            _copy_rows(xref, xa)
            stats[0] += 1
        boundary_pass(n, xa, v, rho, s, body_of, acc, vel, prm, kind, cell_of, start, order, ncx, ncy,
                      sb, vb, rhob, rb, active, kinematic, nthreads)
        pass_rates(n, xa, body_of, vel, disp, rects, rect_start, vb, rhob, active, prm, kind, vl, vl_n,
                   nbr, nbr_n, nbr_d, nrm, pa, acc_r)
        finish_rates(n, s, eps_p, rs, layer, lp, mass, prm, drho, pk, pa, acc_r)
        worst = imax(nbr_n, n)
        boundary_pass(n, xa, v, rho, s, body_of, acc, vel, prm, kind, cell_of, start, order, ncx, ncy,
                      sb, vb, rhob, rb, active, not kinematic, nthreads)
        pass_forces(n, body_of, sb, rhob, rb, prm, nbr, nbr_n, nbr_d, nrm, react, touch, pk, acc_f)
        finish_forces(n, xa, v, rho, mass, layer, lp, body_mu, vel, disp, rects, rect_start, prm, nrm, react, capb,
                      touch, drho, pa, acc_f)
        reduce_react(react, fstep)
        o = k // out_every
        if o < nout:
            for b in range(fstep.shape[0]):
                for c in range(3):
                    fout[o, b, c] += fstep[b, c] * inv
        if worst > nbr.shape[1]:
            stats[2] += 1
            stats[3] = max(stats[3], worst)
            return k + 1
    return k1
