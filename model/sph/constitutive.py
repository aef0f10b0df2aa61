"""Elastic-perfectly-plastic Drucker-Prager soil: Jaumann stress rate and the return to the yield surface.

Stress is a symmetric 3 × 3 tensor stored as six components ``(xx, yy, zz, xy, yz, zx)``, tension
positive (Bui et al. 2008). Plane strain fills ``zz`` (not zero) and leaves ``yz = zx = 0``; the
same routines serve a 3D model.

One step of :func:`stress_update`, for the velocity gradient ``L = ∂v/∂x`` of a particle:

1. strain rate ``D = ½ (L + Lᵀ)`` and spin ``W = ½ (L − Lᵀ)``;
2. elastic trial ``σ* = σ + Δt [W σ − σ W + 2G (D − ⅓ tr D I) + K tr D I]`` (the Jaumann rate
   keeps the stress objective under rigid rotation; Bui et al. eq. (36));
3. :func:`dp_return`: if ``f(σ*) = α_φ I1 + √J2 − k_c > 0`` the stress goes back to the cone along
   the plastic potential ``g = α_ψ I1 + √J2`` (backward Euler, closed form for a perfectly-plastic
   cone): ``Δλ = f / (G + 9 K α_φ α_ψ)``, ``s = s* (1 − G Δλ / √J2*)``,
   ``I1 = I1* − 9 K α_ψ Δλ``. If the deviator would change sign the state lies beyond the apex and
   goes to it, ``I1 = k_c / α_φ``, ``s = 0`` — Bui et al.'s tension-cracking treatment. For ψ = 0
   the return is exactly Bui et al.'s stress scaling ``s ← s (k_c − α_φ I1) / √J2`` (their §3.3).

The equivalent plastic (deviatoric) strain grows by ``Δλ / √3`` (√(⅔ Δeᵖ : Δeᵖ)).

References
----------
.. [1] Bui, H. H., Fukagawa, R., Sako, K. and Ohno, S. (2008). Lagrangian meshfree particles
       method (SPH) for large deformation and failure flows of geomaterial using elastic-plastic
       soil constitutive model. Int. J. Numer. Anal. Meth. Geomech. 32, 1537-1570.
.. [2] Simo, J. C. and Hughes, T. J. R. (1998). Computational Inelasticity. Springer (closest-point
       return, §3.3); de Souza Neto, Perić and Owen (2008), Computational Methods for Plasticity,
       §8.3.1 (Drucker-Prager return to the cone and to the apex).
.. [3] Gray, J. P., Monaghan, J. J. and Swift, R. P. (2001). SPH elastic dynamics. Computer Methods
       in Applied Mechanics and Engineering 190, 6641-6662 (artificial stress, used by
       :func:`artificial_stress_2d`).

Example
-------
>>> import numpy as np
>>> s = np.array([-1e4, -1e4, -1e4, 5e4, 0, 0.0])      # far outside the cone
>>> out, dlam = return_map(s, K=5e6, G=2e6, alpha=0.1667, alpha_psi=0.0, kc=0.0)
>>> bool(abs(0.1667 * out[:3].sum() + np.sqrt(out[3] ** 2)) < 1e-6)   # back on f = 0
True
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True)
def dp_return(s: np.ndarray, K: float, G: float, alpha: float, alpha_psi: float, kc: float) -> float:
    """Return the stress ``s`` (6 components, in place) to the Drucker-Prager cone; the Δλ used (0 if elastic)."""
    i1 = s[0] + s[1] + s[2]
    m = i1 / 3.0
    d0, d1, d2 = s[0] - m, s[1] - m, s[2] - m
    j2 = 0.5 * (d0 * d0 + d1 * d1 + d2 * d2) + s[3] * s[3] + s[4] * s[4] + s[5] * s[5]
    rj2 = math.sqrt(j2)
    f = alpha * i1 + rj2 - kc
    if f <= 0.0:
        return 0.0
    dlam = f / (G + 9.0 * K * alpha * alpha_psi)
    rj2_new = rj2 - G * dlam
    if rj2_new <= 0.0 or rj2 == 0.0:
        # beyond the apex: tension cracking (Bui et al. 2008) - hydrostatic state at the apex
        i1_apex = kc / alpha if alpha > 0.0 else i1
        ma = i1_apex / 3.0
        s[0] = ma
        s[1] = ma
        s[2] = ma
        s[3] = 0.0
        s[4] = 0.0
        s[5] = 0.0
        return rj2 / G
    r = rj2_new / rj2
    m_new = (i1 - 9.0 * K * alpha_psi * dlam) / 3.0
    s[0] = d0 * r + m_new
    s[1] = d1 * r + m_new
    s[2] = d2 * r + m_new
    s[3] *= r
    s[4] *= r
    s[5] *= r
    return dlam


@numba.njit(cache=True)
def jaumann_trial(s: np.ndarray, l00: float, l01: float, l02: float, l10: float, l11: float, l12: float,
                  l20: float, l21: float, l22: float, dt: float, K: float, G: float) -> None:
    """σ ← σ + Δt (W σ − σ W + 2G dev D + K tr D I) for the velocity gradient ``l_ab = ∂v_a/∂x_b``."""
    dxx, dyy, dzz = l00, l11, l22
    dxy = 0.5 * (l01 + l10)
    dyz = 0.5 * (l12 + l21)
    dzx = 0.5 * (l20 + l02)
    wxy = 0.5 * (l01 - l10)
    wyz = 0.5 * (l12 - l21)
    wzx = 0.5 * (l20 - l02)
    sxx, syy, szz, sxy, syz, szx = s[0], s[1], s[2], s[3], s[4], s[5]
    # W sigma - sigma W with W = [[0, wxy, -wzx], [-wxy, 0, wyz], [wzx, -wyz, 0]]
    rxx = 2.0 * (wxy * sxy - wzx * szx)
    ryy = 2.0 * (wyz * syz - wxy * sxy)
    rzz = 2.0 * (wzx * szx - wyz * syz)
    rxy = wxy * (syy - sxx) - wzx * syz + wyz * szx
    ryz = wyz * (szz - syy) - wxy * szx + wzx * sxy
    rzx = wzx * (sxx - szz) - wyz * sxy + wxy * syz
    tr = dxx + dyy + dzz
    lam = K * tr - 2.0 * G * tr / 3.0
    s[0] = sxx + dt * (rxx + 2.0 * G * dxx + lam)
    s[1] = syy + dt * (ryy + 2.0 * G * dyy + lam)
    s[2] = szz + dt * (rzz + 2.0 * G * dzz + lam)
    s[3] = sxy + dt * (rxy + 2.0 * G * dxy)
    s[4] = syz + dt * (ryz + 2.0 * G * dyz)
    s[5] = szx + dt * (rzx + 2.0 * G * dzx)


@numba.njit(cache=True)
def jaumann_elastic_trial(s: np.ndarray, L: np.ndarray, dt: float, K: float, G: float) -> None:
    """:func:`jaumann_trial` for a 3 × 3 velocity gradient ``L[a, b] = ∂v_a/∂x_b``."""
    jaumann_trial(s, L[0, 0], L[0, 1], L[0, 2], L[1, 0], L[1, 1], L[1, 2], L[2, 0], L[2, 1], L[2, 2], dt, K, G)


@numba.njit(cache=True)
def stress_update_2d(s: np.ndarray, lxx: float, lxy: float, lyx: float, lyy: float, dt: float, K: float,
                     G: float, alpha: float, alpha_psi: float, kc: float) -> float:
    """Plane strain :func:`stress_update` (no out-of-plane velocity gradient); returns Δλ."""
    jaumann_trial(s, lxx, lxy, 0.0, lyx, lyy, 0.0, 0.0, 0.0, 0.0, dt, K, G)
    return dp_return(s, K, G, alpha, alpha_psi, kc)


@numba.njit(cache=True)
def stress_update(s: np.ndarray, L: np.ndarray, dt: float, K: float, G: float, alpha: float,
                  alpha_psi: float, kc: float) -> float:
    """Jaumann elastic trial then :func:`dp_return`; returns Δλ."""
    jaumann_elastic_trial(s, L, dt, K, G)
    return dp_return(s, K, G, alpha, alpha_psi, kc)


@numba.njit(cache=True)
def artificial_stress_2d(sxx: float, syy: float, sxy: float, rho: float, eps: float) -> tuple[float, float, float]:
    """Monaghan (2000) / Gray et al. (2001) artificial stress R of the in-plane stress (tension positive).

    In principal axes ``R'_a = −ε σ'_a / ρ²`` where ``σ'_a > 0`` (tension) and 0 otherwise, then
    rotated back; it enters the momentum equation as ``(R_i + R_j) f_ij^n`` with
    ``f_ij = W(r_ij) / W(Δp)``.
    """
    c = 0.5 * (sxx + syy)
    rd = math.sqrt(0.25 * (sxx - syy) * (sxx - syy) + sxy * sxy)
    s1, s2 = c + rd, c - rd
    r1 = -eps * s1 / (rho * rho) if s1 > 0.0 else 0.0
    r2 = -eps * s2 / (rho * rho) if s2 > 0.0 else 0.0
    if r1 == 0.0 and r2 == 0.0:
        return 0.0, 0.0, 0.0
    # the principal direction θ from cos 2θ and sin 2θ, without trigonometric calls:
    # cos²θ = (1 + cos 2θ)/2, sin²θ = (1 − cos 2θ)/2, sin θ cos θ = sin 2θ / 2
    if rd > 0.0:
        c2 = 0.5 * (sxx - syy) / rd
        s2 = sxy / rd
    else:
        c2, s2 = 1.0, 0.0
    cc, ss, sc = 0.5 * (1.0 + c2), 0.5 * (1.0 - c2), 0.5 * s2
    return (r1 * cc + r2 * ss, r1 * ss + r2 * cc, (r1 - r2) * sc)


@numba.njit(cache=True)
def _return_many(s: np.ndarray, K: float, G: float, alpha: float, alpha_psi: float, kc: float) -> np.ndarray:
    out = np.empty(s.shape[0])
    for i in range(s.shape[0]):
        out[i] = dp_return(s[i], K, G, alpha, alpha_psi, kc)
    return out


@numba.njit(cache=True)
def _update_many(s: np.ndarray, L: np.ndarray, dt: float, K: float, G: float, alpha: float, alpha_psi: float,
                 kc: float) -> np.ndarray:
    out = np.empty(s.shape[0])
    for i in range(s.shape[0]):
        out[i] = stress_update(s[i], L[i], dt, K, G, alpha, alpha_psi, kc)
    return out


def return_map(stress: np.ndarray, *, K: float, G: float, alpha: float, alpha_psi: float,
               kc: float) -> tuple[np.ndarray, np.ndarray | float]:
    """Return trial stress(es) ``(..., 6)`` in Pa to the cone; (stress, Δλ) — copies, not in place."""
    s = np.array(stress, dtype=float, copy=True)
    one = s.ndim == 1
    s2 = s.reshape(-1, 6)
    dl = _return_many(s2, float(K), float(G), float(alpha), float(alpha_psi), float(kc))
    return (s2[0], float(dl[0])) if one else (s2.reshape(s.shape), dl.reshape(s.shape[:-1]))


def update_stress(stress: np.ndarray, velocity_gradient: np.ndarray, dt: float, *, K: float, G: float,
                  alpha: float, alpha_psi: float, kc: float) -> tuple[np.ndarray, np.ndarray | float]:
    """One :func:`stress_update` step for stress(es) ``(..., 6)`` and ∂v/∂x ``(..., 3, 3)``; (stress, Δλ)."""
    s = np.array(stress, dtype=float, copy=True)
    one = s.ndim == 1
    s2 = s.reshape(-1, 6)
    L = np.ascontiguousarray(np.broadcast_to(np.asarray(velocity_gradient, dtype=float), s2.shape[:1] + (3, 3)))
    dl = _update_many(s2, L, float(dt), float(K), float(G), float(alpha), float(alpha_psi), float(kc))
    return (s2[0], float(dl[0])) if one else (s2.reshape(s.shape), dl.reshape(s.shape[:-1]))


def invariants(stress: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(I1, √J2) of stress(es) ``(..., 6)``."""
    s = np.asarray(stress, dtype=float)
    i1 = s[..., 0] + s[..., 1] + s[..., 2]
    m = i1 / 3.0
    j2 = 0.5 * ((s[..., 0] - m) ** 2 + (s[..., 1] - m) ** 2 + (s[..., 2] - m) ** 2) + \
        s[..., 3] ** 2 + s[..., 4] ** 2 + s[..., 5] ** 2
    return i1, np.sqrt(j2)


__all__ = ["dp_return", "jaumann_trial", "jaumann_elastic_trial", "stress_update_2d", "stress_update", "artificial_stress_2d", "return_map",
           "update_stress", "invariants"]
