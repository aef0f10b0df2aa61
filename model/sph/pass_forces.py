"""The second pair pass of a step: dv/dt from the updated stresses (contact, friction), then v, x and ρ.

As in :mod:`model.sph.pass_rates`, a soil-soil pair is evaluated once and its force given to
both particles (``m_j T_ij ∇_i W_ij`` to i, ``−m_i T_ij ∇_i W_ij`` to j, with the symmetric
``T_ij = σ_i/ρ_i² + σ_j/ρ_j² − Π_ij I + (R_i + R_j) f_ij^n``: linear momentum is conserved to
round-off), each block of particles adding into its own accumulator; :func:`finish_forces` sums them,
applies the walls' contact and Coulomb friction and moves the particle (symplectic Euler).
Nothing here reads another particle's density (the first pass packed σ/ρ² into ``pk``), so ρ
is advanced here too.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import prange

from model.sph.loopconf import FAST, P_DAMP, P_DT, P_GX, P_GY, P_VOLB
from model.sph.pass_boundary import body_sdf


@numba.njit(cache=True, fastmath=FAST, error_model="numpy")
def _forces_pairs_block(lo: int, hi: int, n: int, body_of: np.ndarray, sb: np.ndarray, rhob: np.ndarray,
                        rb: np.ndarray, prm: np.ndarray, nbr: np.ndarray, nbr_n: np.ndarray, nbr_d: np.ndarray,
                        nrm: np.ndarray, react: np.ndarray, touch: np.ndarray, pk: np.ndarray,
                        acc: np.ndarray) -> None:
    """The pairs of soil particles lo..hi − 1: soil forces into their block's accumulator, walls' into ``react``."""
    for i in range(lo, hi):
        volb = prm[P_VOLB]
        nbody = react.shape[1]
        cap_n = nbr.shape[1]
        sxi, syi, sxyi = pk[i, 0], pk[i, 1], pk[i, 2]
        rxi, ryi, rxyi = pk[i, 3], pk[i, 4], pk[i, 5]
        mi = pk[i, 6]
        ax = ay = 0.0
        tch = False
        for k in range(nbody):
            react[i, k, 0] = 0.0
            react[i, k, 1] = 0.0
            react[i, k, 2] = 0.0
        for kk in range(min(nbr_n[i], cap_n)):
            j = nbr[i, kk]
            gx, gy = nbr_d[i, kk, 0], nbr_d[i, kk, 1]
            soil = j < n
            if soil:
                tsx, tsy, tsxy = pk[j, 0], pk[j, 1], pk[j, 2]
                trx, try_, trxy = pk[j, 3], pk[j, 4], pk[j, 5]
                mj = pk[j, 6]
            else:
                jb = j - n
                b = body_of[jb]
                rhoj = rhob[jb]
                mj = rhoj * volb
                irj2 = 1.0 / (rhoj * rhoj)
                nx, ny = nrm[i, b, 0], nrm[i, b, 1]
                # the wall carries no shear traction of its own (friction is added below, Coulomb)
                bxx, byy, bxy = sb[jb, 0], sb[jb, 1], sb[jb, 3]
                snt = (byy - bxx) * nx * ny + bxy * (nx * nx - ny * ny)
                bxx += 2.0 * snt * nx * ny
                byy -= 2.0 * snt * ny * nx
                bxy -= snt * (nx * nx - ny * ny)
                tsx, tsy, tsxy = bxx * irj2, byy * irj2, bxy * irj2
                trx, try_, trxy = rb[jb, 0], rb[jb, 1], rb[jb, 2]
            fn = nbr_d[i, kk, 2]
            pi_ij = nbr_d[i, kk, 3]
            txx = sxi + tsx - pi_ij + (rxi + trx) * fn
            tyy = syi + tsy - pi_ij + (ryi + try_) * fn
            txy = sxyi + tsxy + (rxyi + trxy) * fn
            fx = txx * gx + txy * gy
            fy = txy * gx + tyy * gy
            if soil:
                ax += mj * fx
                ay += mj * fy
                acc[j, 0] -= mi * fx
                acc[j, 1] -= mi * fy
            else:
                react[i, b, 0] += mj * fx
                react[i, b, 1] += mj * fy
                tch = True
        acc[i, 0] += ax
        acc[i, 1] += ay
        touch[i] = tch


@numba.njit(parallel=True, cache=True, fastmath=FAST, error_model="numpy")
def pass_forces(n: int, body_of: np.ndarray, sb: np.ndarray, rhob: np.ndarray, rb: np.ndarray, prm: np.ndarray,
                 nbr: np.ndarray, nbr_n: np.ndarray, nbr_d: np.ndarray, nrm: np.ndarray, react: np.ndarray,
                 touch: np.ndarray, pk: np.ndarray, acc: np.ndarray) -> None:
    """The pair loop of the second pass over ``acc.shape[0]`` blocks of particles (shared among the threads)."""
    nt = acc.shape[0]
    for t in prange(nt):
        _forces_pairs_block(t * n // nt, (t + 1) * n // nt, n, body_of, sb, rhob, rb, prm, nbr, nbr_n, nbr_d, nrm,
                            react, touch, pk, acc[t])


@numba.njit(cache=True, fastmath=FAST, error_model="numpy")
def _finish_forces_block(lo: int, hi: int, xa: np.ndarray, v: np.ndarray, rho: np.ndarray, mass: np.ndarray,
                         layer: np.ndarray, lp: np.ndarray, body_mu: np.ndarray, vel_body: np.ndarray,
                         disp: np.ndarray, rects: np.ndarray, rect_start: np.ndarray, prm: np.ndarray,
                         nrm: np.ndarray, react: np.ndarray, capb: np.ndarray, touch: np.ndarray, drho: np.ndarray,
                         pa: np.ndarray, acc: np.ndarray) -> None:
    """Particles lo..hi − 1 of :func:`finish_forces`."""
    for i in range(lo, hi):
        dt = prm[P_DT]
        gxa, gya = prm[P_GX], prm[P_GY]
        keep = 1.0 - prm[P_DAMP]
        nbody = vel_body.shape[0]
        ax = ay = 0.0
        for t in range(acc.shape[0]):
            ax += acc[t, i, 0]
            ay += acc[t, i, 1]
            acc[t, i, 0] = 0.0
            acc[t, i, 1] = 0.0
        touch_ = touch[i]
        for k in range(nbody):
            capb[i, k] = 0.0
        vix, viy = v[i, 0], v[i, 1]
        if touch_:
            # per body: a wall pushes and never pulls; its push is the normal force of Coulomb friction
            mu_soil = lp[layer[i], 6]
            cap = 0.0
            cvx = cvy = cvz = 0.0
            cnx = cny = 0.0
            for b in range(nbody):
                fbx, fby = react[i, b, 0], react[i, b, 1]
                if fbx == 0.0 and fby == 0.0:
                    continue
                nx, ny = nrm[i, b, 0], nrm[i, b, 1]
                fnrm = fbx * nx + fby * ny
                if fnrm <= 0.0:
                    react[i, b, 0] = 0.0
                    react[i, b, 1] = 0.0
                    continue
                ax += fbx
                ay += fby
                react[i, b, 0] = -mass[i] * fbx
                react[i, b, 1] = -mass[i] * fby
                mub = body_mu[b] if body_mu[b] >= 0.0 else mu_soil
                cc = mub * fnrm
                capb[i, b] = cc
                cap += cc
                cvx += cc * vel_body[b, 0]
                cvy += cc * vel_body[b, 1]
                cvz += cc * vel_body[b, 2]
                cnx += fnrm * nx
                cny += fnrm * ny
            if cap > 0.0:
                # Coulomb friction against the slip velocity (3D: the soil has no lateral velocity);
                # the slip the other forces of this step would leave, so sticking is exact
                icap = 1.0 / cap
                px, py = vix + dt * (ax + gxa), viy + dt * (ay + gya)
                ux, uy, uz = px - cvx * icap, py - cvy * icap, -cvz * icap
                nn = math.sqrt(cnx * cnx + cny * cny)
                if nn > 0.0:
                    mx, my = cnx / nn, cny / nn
                    un = ux * mx + uy * my
                    ux -= un * mx
                    uy -= un * my
                us = math.sqrt(ux * ux + uy * uy + uz * uz)
                if us > 0.0:
                    # stick: stop the slip within the step; slide: |f| = μ f_n
                    fmag = min(cap, us / dt)
                    fxf, fyf, fzf = -fmag * ux / us, -fmag * uy / us, -fmag * uz / us
                    ax += fxf
                    ay += fyf
                    # the reaction is shared among the bodies in contact in proportion to their capacity
                    for k in range(nbody):
                        sh = capb[i, k] * icap * mass[i]
                        react[i, k, 0] -= sh * fxf
                        react[i, k, 1] -= sh * fyf
                        react[i, k, 2] -= sh * fzf
        vx = (vix + dt * (ax + gxa)) * keep
        vy = (viy + dt * (ay + gya)) * keep
        xn, yn = xa[i, 0] + dt * vx, xa[i, 1] + dt * vy
        if touch_:
            # a particle that would end inside a body is put back on its surface, moving with it normally
            for b in range(nbody):
                d, nx, ny = body_sdf(xn, yn, b, rects, rect_start, disp)
                if d < 0.0:
                    xn -= d * nx
                    yn -= d * ny
                    un = (vx - vel_body[b, 0]) * nx + (vy - vel_body[b, 1]) * ny
                    if un < 0.0:
                        vx -= un * nx
                        vy -= un * ny
        v[i, 0], v[i, 1] = vx, vy
        xa[i, 0], xa[i, 1] = xn, yn
        rn = rho[i] + dt * drho[i]
        rho[i] = rn
        pa[i, 0], pa[i, 1], pa[i, 2], pa[i, 3] = xn, yn, vx, vy
        pa[i, 5] = mass[i] / rn
        pa[i, 7] = rn


@numba.njit(parallel=True, cache=True, fastmath=FAST, error_model="numpy")
def finish_forces(n: int, xa: np.ndarray, v: np.ndarray, rho: np.ndarray, mass: np.ndarray, layer: np.ndarray,
                  lp: np.ndarray, body_mu: np.ndarray, vel_body: np.ndarray, disp: np.ndarray, rects: np.ndarray,
                  rect_start: np.ndarray, prm: np.ndarray, nrm: np.ndarray, react: np.ndarray, capb: np.ndarray,
                  touch: np.ndarray, drho: np.ndarray, pa: np.ndarray, acc: np.ndarray) -> None:
    """Per soil particle: the blocks' sums (then reset), a wall pushes and never pulls, Coulomb friction,
    then v, x and ρ (symplectic Euler); the reaction on each body into ``react``."""
    nt = acc.shape[0]
    for t in prange(nt):
        _finish_forces_block(t * n // nt, (t + 1) * n // nt, xa, v, rho, mass, layer, lp, body_mu, vel_body, disp,
                             rects, rect_start, prm, nrm,
                               react, capb, touch, drho, pa, acc)
