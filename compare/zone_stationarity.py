"""The test zone from the draft itself: MSER truncation of the transients at both ends (White 1997).

The last of :func:`compare.zones.find_test_zone`'s methods, used when neither GNSS, markers nor a
speed plateau decide; re-exported by :mod:`compare.zones`.

References
----------
White, K. P. (1997). An effective truncation heuristic for bias reduction in simulation output.
Simulation 69(6), 323-334.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from compare.steady_zone import SteadyZone
from fieldlog import steady
from fieldlog.errors import SignalError

__all__ = ["zone_by_stationarity"]


def _mser_truncation(y: np.ndarray) -> tuple[int, bool]:
    """MSER truncation point of a series (index of the first kept value), searched over d <= n/2.

    Returns ``(d, at_bound)``; ``at_bound`` means the minimum lies at the search limit (White's
    rule: the series is then too short to be trusted).
    """
    dmax = y.size // 2
    d = steady.mser_truncation(y, max_d=dmax)
    return d, (d == dmax and y.size > 4)


def _mser_both_ends(ym: np.ndarray, passes: int = 10) -> tuple[int, int, bool, bool]:
    """MSER cuts at both ends, alternated until they settle.

    Each pass sees the series without the other end's transient, which would otherwise inflate
    the variance MSER weighs.  A slow transient can make the cuts alternate between two values;
    then the larger of each (the more cautious) is kept.
    """
    k = ym.size
    d0, d1, bound0, bound1 = 0, 0, False, False
    seen: list[tuple[int, int]] = []
    for _ in range(passes):
        d0, bound0 = _mser_truncation(ym[: k - d1])
        d1_new, bound1 = _mser_truncation(ym[d0:][::-1])
        if d1_new == d1 or (d0, d1_new) in seen:
            if (d0, d1_new) in seen and d1_new != d1:
                d0 = max(p[0] for p in seen + [(d0, d1_new)])
                d1_new = max(p[1] for p in seen + [(d0, d1_new)])
            d1 = d1_new
            break
        seen.append((d0, d1_new))
        d1 = d1_new
    return d0, d1, bound0, bound1


def _tail_fit(tb: np.ndarray, y: np.ndarray) -> dict[str, float] | None:
    """The transient at the start of ``y`` (batch means at times ``tb``): the better of two shapes.

    ``exponential``: ``y = L + A exp(-(t - t0) / tau)``, a first-order approach to the level;
    ``ramp``: ``y = L + B max(0, t_k - t)``, a straight ramp that ends in a kink at ``t_k``.  Each
    is fitted by least squares over a grid of its non-linear parameter (tau or t_k); the one with
    the smaller residual is kept, with the F statistic of its improvement over a constant
    (2 more parameters).  None with fewer than 8 batches.
    """
    n = y.size
    if n < 8:
        return None
    rss0 = float(((y - y.mean()) ** 2).sum())
    span = float(tb[-1] - tb[0])
    best: dict[str, float] | None = None

    def consider(shape: str, p: float, basis: np.ndarray) -> None:
        nonlocal best
        X = np.column_stack([np.ones(n), basis])
        coef, *_ = np.linalg.lstsq(X, y, rcond=None)
        rss = float(((y - X @ coef) ** 2).sum())
        if best is None or rss < best["rss"]:
            best = {"shape": shape, "rss": rss, "level": float(coef[0]), "coef": float(coef[1]), "p": float(p)}

    for tau in np.geomspace(max(0.05 * span / n, 1e-3), 2.0 * span, 60):
        consider("exponential", tau, np.exp(-(tb - tb[0]) / tau))
    for tk in tb[1: n // 2 + 1]:
        consider("ramp", tk, np.maximum(tk - tb, 0.0))
    best["F"] = ((rss0 - best["rss"]) / 2.0) / (best["rss"] / (n - 3)) if best["rss"] > 0 else math.inf
    return best


def _transient_tails(ym: np.ndarray, tb: np.ndarray, d0: int, d1: int, batch_s: float
                     ) -> tuple[int, int, dict[str, Any]]:
    """Move MSER's cuts past what is left of the start and stop transients.

    MSER stops cutting where the standard error of the remaining mean stops falling, which leaves
    the tail of a slow (seconds) transient inside: small in each batch, but a bias of the zone
    mean comparable to its interval.  At each end a first-order transient ``L + A exp(-t/tau)`` is
    fitted to the batch means from where the draft first reaches half its level to the middle of
    the zone; if it explains significantly more than a constant (F test, p < 0.001), the cut moves
    to where the tail left inside biases the zone mean by at most a tenth of its standard error:
    ``|A| tau exp(-(t - t_ref) / tau) / T <= 0.1 se``.
    """
    from scipy import stats

    k = ym.size
    fits: dict[str, Any] = {}
    for end in ("start", "stop"):
        y = ym if end == "start" else ym[::-1]
        t = tb if end == "start" else (tb[-1] - tb[::-1])
        c_near, c_far = (d0, d1) if end == "start" else (d1, d0)
        zone = y[c_near: k - c_far]
        if zone.size < 10:
            continue
        level = float(np.median(zone))
        sb = 1.4826 * float(np.median(np.abs(np.diff(zone) - np.median(np.diff(zone))))) / math.sqrt(2.0)
        if not (level > 0 and sb > 0):
            continue
        se = sb / math.sqrt(zone.size)
        up = np.flatnonzero(y[: c_near + zone.size // 2] >= 0.5 * level)
        if up.size == 0:
            continue
        i_lo, i_hi = int(up[0]), c_near + zone.size // 2
        fit = _tail_fit(t[i_lo:i_hi], y[i_lo:i_hi])
        if fit is None:
            continue
        n = i_hi - i_lo
        start_dev = y[i_lo] - level
        significant = fit["F"] > float(stats.f.ppf(0.999, 2, n - 3))
        rec: dict[str, Any] = {"shape": fit["shape"], "level_N": fit["level"], "F": fit["F"]}
        if fit["shape"] == "exponential":
            A, tau = fit["coef"], fit["p"]
            rec.update(amplitude_N=A, tau_s=tau)
            significant = significant and A * start_dev > 0
            T = zone.size * batch_s
            t_cut = t[i_lo] + tau * math.log(max(abs(A) * tau / (0.1 * se * T), 1.0))
        else:                                 # a straight ramp: nothing is left beyond its kink
            rec.update(slope_N_s=-fit["coef"], kink_s=fit["p"])
            significant = significant and -fit["coef"] * start_dev < 0
            t_cut = fit["p"]
        rec["significant"] = bool(significant)
        if significant:
            cut = int(np.searchsorted(t, t_cut - 0.5 * batch_s, side="left"))
            if cut > c_near and k - c_far - cut >= 10:
                rec["cut_batches"] = cut
                if end == "start":
                    d0 = cut
                else:
                    d1 = cut
        fits[end] = rec
    return d0, d1, fits


def zone_by_stationarity(time_s: np.ndarray, draft_N: np.ndarray, *, batch_s: float = 0.5,
                         min_duration_s: float = 5.0) -> SteadyZone:
    """The test zone as the steady part of the draft (MSER at both ends).

    The draft is averaged in batches of ``batch_s`` (which removes the vibration and makes
    MSER's variance estimate meaningful); the Marginal Standard Error Rule cuts the start-up
    transient (the truncation point that minimises the standard error of the remaining mean),
    then the same rule on the reversed remainder cuts the stopping transient; the two cuts are
    repeated, each on the series without the other's transient, until they settle.  MSER leaves
    the tail of a slow transient in the zone (a bias of the mean comparable to its interval): at
    each end a first-order transient fitted to the batch means moves the cut on until the tail left
    inside biases the mean by at most a tenth of its standard error (:func:`_transient_tails`).  The result
    reports the steady level and how far the 1 s rolling mean strays from it inside the zone.

    Parameters
    ----------
    time_s, draft_N : array_like
        The draft record (s, N).
    batch_s : float
        Batch length (s); MSER-5 uses batches of 5 samples, here a duration.
    min_duration_s : float
        Shortest acceptable zone (s).

    Raises
    ------
    SignalError
        Too short a record, or a transient longer than half of it.

    References
    ----------
    .. [1] K. P. White Jr., "An effective truncation heuristic for bias reduction in
       simulation output", Simulation 69(6), 323-334, 1997.
    .. [2] K. P. White Jr., M. J. Cobb, S. C. Spratt, "A comparison of five steady-state
       truncation heuristics for simulation", Proc. Winter Simulation Conf., 755-760, 2000.
    .. [3] K. Hoad, S. Robinson, R. Davies, "Automating warm-up length estimation",
       J. Operational Research Society 61, 1389-1403, 2010 (MSER-5 recommended).
    """
    t = np.asarray(time_s, dtype=float)
    x = np.asarray(draft_N, dtype=float)
    if t.shape != x.shape or t.ndim != 1:
        raise SignalError(f"time and draft differ in shape ({t.shape} vs {x.shape})", where="draft_N")
    if not np.all(np.isfinite(x)):
        raise SignalError("draft contains NaN or infinite values", where="draft_N")
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    b = max(1, int(round(batch_s / dt))) if dt > 0 else 1
    k = t.size // b
    if k < 10:
        raise SignalError(f"the draft record has only {k} batches of {batch_s} s; MSER needs 10",
                          where="draft_N")
    ym = steady.batch_means(x, b)
    d0, d1, bound0, bound1 = _mser_both_ends(ym)
    if bound0 or bound1:
        raise SignalError("the draft's transient spans half of the record: no steady part found",
                          where="draft_N")
    tb = t[: k * b].reshape(k, b).mean(axis=1)
    d0_m, d1_m = d0, d1
    d0, d1, fits = _transient_tails(ym, tb, d0, d1, b * dt)
    i0, i1 = d0 * b, (k - d1) * b           # samples [i0, i1)
    t0, t1 = float(t[i0]), float(t[i1 - 1])
    if t1 - t0 < min_duration_s:
        raise SignalError(f"the steady draft lasts {t1 - t0:.2f} s, less than {min_duration_s} s",
                          where="draft_N")
    seg = x[i0:i1]
    level = float(seg.mean())
    w = max(1, int(round(1.0 / dt)))
    roll = pd.Series(seg).rolling(w, center=True, min_periods=w).mean().to_numpy()
    dev = float(np.nanmax(np.abs(roll - level)) / abs(level)) if level != 0 and np.isfinite(roll).any() else math.nan
    return SteadyZone(
        t0_s=t0, t1_s=t1, method="stationarity",
        reason=("MSER truncation of the draft's start and stop transients "
                f"(1 s rolling mean within ±{dev:.1%} of {level:.0f} N)"),
        source=f"draft_N ({x.size} samples, {k} batches of {batch_s} s)",
        details={"level_N": level, "rolling_mean_max_rel_dev": dev, "batch_s": batch_s,
                 "truncated_start_batches": d0, "truncated_end_batches": d1,
                 "mser_start_batches": d0_m, "mser_end_batches": d1_m, "transient_fits": fits},
    )
