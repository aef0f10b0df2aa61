"""Uniform cubic B-splines on sample times, and the banded Cholesky factor of their Gram matrices.

The tracker's (:mod:`~fieldlog.spectrum.track`) log-amplitude and phase are cubic B-splines on
uniform knots; their normal matrices are banded (half-bandwidth 3) and are solved here in O(K)
(numpy has no banded LAPACK call, and scipy.linalg costs a third of a second to import).
"""

from __future__ import annotations

import math

import numpy as np

__all__: list[str] = []


class _Basis:
    """Uniform cubic B-spline basis on ``[t0, t0 + J delta]`` evaluated at the sample times."""

    def __init__(self, t: np.ndarray, t0: float, delta: float, J: int) -> None:
        u = (t - t0) / delta
        i = np.clip(np.floor(u).astype(np.int64), 0, J - 1)
        u = u - i
        u2, u3 = u * u, u * u * u
        self.i = i
        self.K = J + 3
        self.delta = delta
        self.W = np.stack([(1 - u) ** 3 / 6, (3 * u3 - 6 * u2 + 4) / 6, (-3 * u3 + 3 * u2 + 3 * u + 1) / 6, u3 / 6], 1)
        self.dW = np.stack([-(1 - u) ** 2 / 2, (3 * u2 - 4 * u) / 2, (-3 * u2 + 2 * u + 1) / 2, u2 / 2], 1) / delta

    def eval(self, c: np.ndarray, deriv: bool = False) -> np.ndarray:
        W = self.dW if deriv else self.W
        return sum(W[:, p] * c[self.i + p] for p in range(4))

    def gram_banded(self, w: np.ndarray) -> np.ndarray:
        """``sum_m w_m B_k(t_m) B_l(t_m)`` in upper banded storage (``ab[3 - u, k + u] = G[k, k + u]``)."""
        K = self.K
        ab = np.zeros((4, K))
        for p in range(4):
            wp = w * self.W[:, p]
            for q in range(p, 4):
                v = np.bincount(self.i, weights=wp * self.W[:, q], minlength=K - 3)
                u = q - p
                ab[3 - u, p + u:p + u + K - 3] += v          # G[i + p, i + q] for i = 0 .. K - 4
        return ab

    def project(self, w: np.ndarray) -> np.ndarray:
        """``sum_m w_m B_k(t_m)`` for every k (w may be complex)."""
        out = np.zeros(self.K, dtype=np.result_type(w, np.float64))
        for p in range(4):
            if np.iscomplexobj(w):
                out[p:p + self.K - 3] += (np.bincount(self.i, weights=(w.real * self.W[:, p]), minlength=self.K - 3)
                                          + 1j * np.bincount(self.i, weights=(w.imag * self.W[:, p]),
                                                             minlength=self.K - 3))
            else:
                out[p:p + self.K - 3] += np.bincount(self.i, weights=w * self.W[:, p], minlength=self.K - 3)
        return out

    def row(self, m: int) -> np.ndarray:
        """The basis values at sample ``m`` as a dense K-vector."""
        r = np.zeros(self.K)
        r[self.i[m]:self.i[m] + 4] = self.W[m]
        return r



def _chol_banded(ab: np.ndarray) -> tuple[list[float], list[float], list[float], list[float]]:
    """Cholesky factor ``G = L L^T`` of a symmetric positive-definite matrix of half-bandwidth 3 in upper banded
    storage (``ab[3 - u, k + u] = G[k, k + u]``): the diagonal of ``L`` and its three sub-diagonals
    (``L[k + u, k]``), by the banded recurrence in O(K) (numpy has no banded LAPACK call, and scipy.linalg
    costs a third of a second to import).  Raises :class:`numpy.linalg.LinAlgError` if ``G`` is not positive
    definite."""
    K = ab.shape[1]
    g0, g1, g2, g3 = ab[3].tolist(), ab[2, 1:].tolist(), ab[1, 2:].tolist(), ab[0, 3:].tolist()
    l0, l1, l2, l3 = [0.0] * K, [0.0] * K, [0.0] * K, [0.0] * K
    for j in range(K):
        a1 = l1[j - 1] if j >= 1 else 0.0
        a2 = l2[j - 2] if j >= 2 else 0.0
        s = g0[j] - a1 * a1 - a2 * a2 - (l3[j - 3] ** 2 if j >= 3 else 0.0)
        if not s > 0.0:
            raise np.linalg.LinAlgError("banded matrix is not positive definite")
        d = math.sqrt(s)
        l0[j] = d
        if j + 1 < K:
            l1[j] = (g1[j] - (l2[j - 1] * a1 if j >= 1 else 0.0) - (l3[j - 2] * a2 if j >= 2 else 0.0)) / d
        if j + 2 < K:
            l2[j] = (g2[j] - (l3[j - 1] * a1 if j >= 1 else 0.0)) / d
        if j + 3 < K:
            l3[j] = g3[j] / d
    return l0, l1, l2, l3


def _chol_solve(L: tuple[list[float], list[float], list[float], list[float]], b: np.ndarray) -> np.ndarray:
    """``G^-1 b`` from :func:`_chol_banded`'s factor (``b``: K, or K x r)."""
    l0, l1, l2, l3 = L
    K = len(l0)
    y = np.array(b, dtype=np.float64, copy=True)
    for j in range(K):                      # L y = b
        v = y[j]
        if j >= 1:
            v = v - l1[j - 1] * y[j - 1]
        if j >= 2:
            v = v - l2[j - 2] * y[j - 2]
        if j >= 3:
            v = v - l3[j - 3] * y[j - 3]
        y[j] = v / l0[j]
    for j in range(K - 1, -1, -1):          # L^T x = y
        v = y[j]
        if j + 1 < K:
            v = v - l1[j] * y[j + 1]
        if j + 2 < K:
            v = v - l2[j] * y[j + 2]
        if j + 3 < K:
            v = v - l3[j] * y[j + 3]
        y[j] = v / l0[j]
    return y


def _ls_spline(b: _Basis, *ys: np.ndarray) -> list[np.ndarray]:
    """Least-squares spline coefficients of sampled curves (the basis keeps its Gram matrix's inverse)."""
    L = getattr(b, "_ls_chol", None)
    if L is None:
        ab = b.gram_banded(np.ones(b.i.size))
        ab[3] += 1e-12 * float(ab[3].sum()) / b.K
        L = b._ls_chol = _chol_banded(ab)
    sol = _chol_solve(L, np.stack([b.project(y) for y in ys], 1))
    return [sol[:, j] for j in range(len(ys))]
