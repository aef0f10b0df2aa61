"""Power and planning: how many runs (and probes per run) a campaign needs, and what one can detect.

The tests are the ones :mod:`compare` actually uses, with the power each really has:

* draft, one treatment against the control: Welch's t (:func:`welch_power`, exact for normal
  replicates: the t statistic's variance estimate and its Welch-Satterthwaite degrees of
  freedom are integrated over by Gauss-Laguerre quadrature, not replaced by their expectations);
* draft across treatments: Tukey's HSD for the treatment-control pair (:func:`tukey_power`,
  exact: the pair's studentized difference is non-central t, rejected beyond q / sqrt 2);
* penetration with probes nested in runs: the mixed model's t test (:func:`nested_power`,
  exact for a balanced design; one probe per run is the runs' means compared by Welch).

Effects are reductions in percent of the control's mean, scatter a coefficient of variation
(percent of the control's mean, the same standard deviation in every treatment), so only their
ratio matters.  :func:`replicates_needed` and :func:`min_detectable_reduction` invert the power.

Example
-------
>>> round(welch_power(16.68, 5.0, 3), 2), round(welch_power(16.68, 10.0, 3), 2)   # the study's y, 3 runs a side
(0.76, 0.27)
>>> round(tukey_power(16.68, 5.0, 3, treatments=3), 2)     # the pooled variance of 3 treatments: 6 df
0.81
>>> replicates_needed("welch", 16.68, 10.0)
7

(A pooled two-sample t would claim 0.86 and 0.35 for the first two: Welch's degrees of freedom
are random and few with three replicates, and it pays for that.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Sequence

import numpy as np

from fieldlog.errors import FieldlogError

__all__ = ["TESTS", "welch_power", "tukey_power", "nested_power", "power", "replicates_needed",
           "min_detectable_reduction", "PenetrationPlan", "plan_penetration", "DraftPlan", "plan_draft"]

#: The tests :func:`power` knows.
TESTS = ("welch", "tukey", "nested")


@lru_cache(maxsize=256)
def _chi2_nodes(k: int, n: int = 40) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights of E[g(W)], W ~ chi-square(k), by generalised Gauss-Laguerre quadrature."""
    from scipy.special import gammaln, roots_genlaguerre

    with np.errstate(over="ignore", invalid="ignore"):
        x, w = roots_genlaguerre(n, k / 2.0 - 1.0)
        w = w * np.exp(-gammaln(k / 2.0))
    if np.all(np.isfinite(w)):
        return 2.0 * x, w
    # the weights overflow (Gamma(k/2) beyond the float range: k > ~340, e.g. 300 runs a treatment);
    # there chi-square(k) is as near normal in its cube root as the quadrature needs (Wilson-Hilferty:
    # (W/k)^(1/3) ~ N(1 - 2/(9k), 2/(9k))), integrated by Gauss-Hermite
    from numpy.polynomial.hermite_e import hermegauss

    z, h = hermegauss(n)
    v = 2.0 / (9.0 * k)
    return k * (1.0 - v + math.sqrt(v) * z) ** 3, h / h.sum()


def _check(reduction: float, cv: float, *counts: int) -> None:
    if not (math.isfinite(reduction) and math.isfinite(cv) and cv > 0):
        raise FieldlogError(f"a reduction and a positive CV are needed (got {reduction}, {cv})", where="plan")
    if any(int(c) < 2 for c in counts):
        raise FieldlogError(f"at least 2 replicates per group are needed (got {list(counts)})", where="plan")


def _reject(delta: float, sd_d: float, se: np.ndarray, df: np.ndarray, alpha: float) -> np.ndarray:
    """P(|mean difference| > t(1 - alpha/2, df) se) for a difference ~ N(delta, sd_d^2), given se and df."""
    from scipy import stats

    c = stats.t.ppf(1.0 - alpha / 2.0, df) * se
    return stats.norm.cdf((delta - c) / sd_d) + stats.norm.cdf((-delta - c) / sd_d)


def welch_power(reduction_percent: float, cv_percent: float, n_treatment: int, n_control: int | None = None, *,
                alpha: float = 0.05) -> float:
    """Power of Welch's two-sided t test to detect a reduction (normal replicates, common SD).

    Parameters
    ----------
    reduction_percent : float
        True reduction, percent of the control's mean.
    cv_percent : float
        Replicate standard deviation, percent of the control's mean.
    n_treatment, n_control : int
        Replicates per group (``n_control`` defaults to ``n_treatment``).
    alpha : float

    References
    ----------
    .. [1] B. L. Welch, Biometrika 34, 28-35, 1947.
    .. [2] D. W. Zimmerman, "A note on preliminary tests of equality of variances", British J.
       Math. Stat. Psychology 57, 173-181, 2004 (Welch's actual power for small samples).
    """
    n1 = int(n_treatment)
    n2 = int(n1 if n_control is None else n_control)
    _check(reduction_percent, cv_percent, n1, n2)
    x1, w1 = _chi2_nodes(n1 - 1)
    x2, w2 = _chi2_nodes(n2 - 1)
    v1 = (x1 / (n1 - 1))[:, None] / n1          # s1^2 / n1 in units of sigma^2
    v2 = (x2 / (n2 - 1))[None, :] / n2
    se = np.sqrt(v1 + v2)
    df = (v1 + v2) ** 2 / (v1 ** 2 / (n1 - 1) + v2 ** 2 / (n2 - 1))
    p = _reject(reduction_percent / cv_percent, math.sqrt(1.0 / n1 + 1.0 / n2), se, df, alpha)
    return float(np.clip((w1[:, None] * w2[None, :] * p).sum(), 0.0, 1.0))


@lru_cache(maxsize=256)
def _q_crit(alpha: float, k: int, df: int) -> float:
    from scipy import stats

    return float(stats.studentized_range.ppf(1.0 - alpha, k, df))


def tukey_power(reduction_percent: float, cv_percent: float, n: int, treatments: int, *, alpha: float = 0.05) -> float:
    """Power of Tukey's HSD to find one treatment-control difference among ``treatments`` groups of ``n``.

    The pair's ``(mean_i - mean_j) / sqrt(MSE 2 / n)`` is non-central t with ``k (n - 1)``
    degrees of freedom; Tukey rejects it beyond ``q(1 - alpha; k, k (n - 1)) / sqrt 2``.  The
    non-central t's tails are integrated over the chi-square of the MSE (Gauss-Laguerre).

    References
    ----------
    .. [1] J. W. Tukey, Biometrics 5(2), 99-114, 1949.
    """
    from scipy import stats

    _check(reduction_percent, cv_percent, n)
    k = int(treatments)
    if k < 2:
        raise FieldlogError("Tukey's HSD needs at least 2 treatments", where="plan")
    df = k * (n - 1)
    c = _q_crit(float(alpha), k, df) / math.sqrt(2.0)
    ncp = (reduction_percent / cv_percent) / math.sqrt(2.0 / n)
    # non-central t as an integral over the chi-square of MSE (scipy's nct is NaN far in the tail)
    x, w = _chi2_nodes(df)
    sc = c * np.sqrt(x / df)
    return float(np.clip((w * (stats.norm.cdf(ncp - sc) + stats.norm.cdf(-ncp - sc))).sum(), 0.0, 1.0))


def nested_power(reduction_percent: float, run_cv_percent: float, probe_cv_percent: float, runs: int,
                 probes_per_run: int, *, alpha: float = 0.05, runs_control: int | None = None) -> float:
    """Power of the penetration test with probes nested in runs (:func:`compare.nested.nested_reduction`).

    Balanced: ``probes_per_run`` probes in each of ``runs`` runs per treatment.  With two or more
    probes a run the mixed model's t test (runs - 2 degrees of freedom, the between-run mean
    square: non-central t); with one, the runs' means by Welch.  Both exact, by Gauss-Laguerre
    quadrature over the variance estimates.

    Parameters
    ----------
    reduction_percent : float
    run_cv_percent, probe_cv_percent : float
        Standard deviations between runs of a treatment and between probes of a run, percent of
        the control's mean.
    runs, probes_per_run : int
    alpha : float
    runs_control : int, optional
        Runs of the control (default ``runs``).
    """
    rt, rc = int(runs), int(runs if runs_control is None else runs_control)
    m = int(probes_per_run)
    if m < 1 or not (run_cv_percent >= 0 and probe_cv_percent >= 0) or run_cv_percent + probe_cv_percent <= 0:
        raise FieldlogError("probes per run >= 1 and non-negative CVs, not both zero, are needed", where="plan")
    if m == 1:
        return welch_power(reduction_percent, math.hypot(run_cv_percent, probe_cv_percent), rt, rc, alpha=alpha)
    _check(reduction_percent, 1.0, rt, rc)
    from scipy import stats

    # balanced: the run means' pooled variance (MSB / m) with runs - 2 df, so the statistic is
    # non-central t; integrated over the chi-square of MSB like Tukey's
    v_mean = (run_cv_percent / 100.0) ** 2 + (probe_cv_percent / 100.0) ** 2 / m
    sd_d = math.sqrt(v_mean * (1.0 / rt + 1.0 / rc))
    df = rt + rc - 2
    x, w = _chi2_nodes(df)
    c = stats.t.ppf(1.0 - alpha / 2.0, df) * np.sqrt(x / df)
    ncp = (reduction_percent / 100.0) / sd_d
    return float(np.clip((w * (stats.norm.cdf(ncp - c) + stats.norm.cdf(-ncp - c))).sum(), 0.0, 1.0))


def power(test: str, reduction_percent: float, *, n: int, cv_percent: float | None = None,
          treatments: int = 2, run_cv_percent: float | None = None, probe_cv_percent: float | None = None,
          probes_per_run: int = 1, alpha: float = 0.05) -> float:
    """Power of one of :data:`TESTS` with ``n`` replicates (runs) per treatment."""
    if test == "welch":
        return welch_power(reduction_percent, _need(cv_percent, "cv"), n, alpha=alpha)
    if test == "tukey":
        return tukey_power(reduction_percent, _need(cv_percent, "cv"), n, treatments, alpha=alpha)
    if test == "nested":
        return nested_power(reduction_percent, _need(run_cv_percent, "run CV"), _need(probe_cv_percent, "probe CV"),
                            n, probes_per_run, alpha=alpha)
    raise FieldlogError(f"unknown test {test!r} ({', '.join(TESTS)})", where="plan")


def _need(v: float | None, what: str) -> float:
    if v is None:
        raise FieldlogError(f"the {what} is needed", where="plan")
    return float(v)


def replicates_needed(test: str, reduction_percent: float, cv_percent: float | None = None, *,
                      power_target: float = 0.8, max_n: int = 200, **kw: Any) -> int | None:
    """Smallest number of replicates (runs) per treatment with at least ``power_target``; None beyond ``max_n``."""
    for n in range(2, max_n + 1):
        if power(test, reduction_percent, n=n, cv_percent=cv_percent, **kw) >= power_target:
            return n
    return None


def min_detectable_reduction(test: str, n: int, cv_percent: float | None = None, *, power_target: float = 0.8,
                             **kw: Any) -> float:
    """The reduction (percent) detected with ``power_target`` by ``n`` replicates per treatment."""
    from scipy import optimize

    def f(r: float) -> float:
        return power(test, r, n=n, cv_percent=cv_percent, **kw) - power_target

    hi = 1.0
    while f(hi) < 0:
        hi *= 2.0
        if hi > 1e6:
            return math.inf
    return float(optimize.brentq(f, 0.0, hi, xtol=1e-6))


@dataclass
class DraftPlan:
    """Replicates a draft comparison needs (:func:`plan_draft`)."""

    reduction_percent: float
    cv_percent: float
    power_target: float
    alpha: float
    treatments: int
    needed: dict
    curve: list = field(default_factory=list)
    notes: list = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def plan_draft(reduction_percent: float, cv_percent: float, *, power_target: float = 0.8, alpha: float = 0.05,
               treatments: int = 3, n_range: Sequence[int] = range(2, 11)) -> DraftPlan:
    """Runs per treatment for a draft reduction: Welch against the control and Tukey across ``treatments``.

    ``curve`` gives each test's power at each n of ``n_range`` and the minimum detectable
    reduction there.
    """
    needed = {"welch": replicates_needed("welch", reduction_percent, cv_percent, power_target=power_target,
                                         alpha=alpha),
              "tukey": replicates_needed("tukey", reduction_percent, cv_percent, power_target=power_target,
                                         alpha=alpha, treatments=treatments)}
    curve = []
    for n in n_range:
        curve.append({"n": int(n), "welch_power": welch_power(reduction_percent, cv_percent, n, alpha=alpha),
                      "tukey_power": tukey_power(reduction_percent, cv_percent, n, treatments, alpha=alpha),
                      "welch_mdr_percent": min_detectable_reduction("welch", n, cv_percent, power_target=power_target,
                                                                    alpha=alpha),
                      "tukey_mdr_percent": min_detectable_reduction("tukey", n, cv_percent, power_target=power_target,
                                                                    alpha=alpha, treatments=treatments)})
    notes = [f"draft replicates with a CV of {cv_percent:g} % of the control's mean in every treatment; Welch's t "
             f"against the control, Tukey's HSD across {treatments} treatments; power {power_target:g}, alpha {alpha:g}"]
    return DraftPlan(reduction_percent, cv_percent, power_target, alpha, treatments, needed, curve, notes)


@dataclass
class PenetrationPlan:
    """Runs (per treatment) and probes per run a penetration comparison needs (:func:`plan_penetration`)."""

    reduction_percent: float
    run_cv_percent: float
    probe_cv_percent: float
    power_target: float
    alpha: float
    bands: int
    rows: list
    notes: list = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def plan_penetration(reduction_percent: float, run_cv_percent: float, probe_cv_percent: float, *,
                     power_target: float = 0.8, alpha: float = 0.05, bands: int = 1,
                     probes_per_run: Sequence[int] = (1, 2, 3, 4, 6), runs: int | None = None) -> PenetrationPlan:
    """For each number of probes per run, the runs per treatment the nested test needs.

    Holm's correction across ``bands`` depth bands starts from alpha / bands: each band is
    planned at that level.  With ``runs`` given, the power and minimum detectable reduction at
    that many runs are added to each row.
    """
    a = alpha / max(int(bands), 1)
    rows = []
    for m in probes_per_run:
        kw = {"run_cv_percent": run_cv_percent, "probe_cv_percent": probe_cv_percent, "probes_per_run": int(m),
              "alpha": a}
        row: dict[str, Any] = {"probes_per_run": int(m),
                               "runs_needed": replicates_needed("nested", reduction_percent, power_target=power_target,
                                                                **kw)}
        row["probes_needed"] = None if row["runs_needed"] is None else row["runs_needed"] * int(m)
        if runs is not None:
            row["power"] = nested_power(reduction_percent, run_cv_percent, probe_cv_percent, runs, int(m), alpha=a)
            row["mdr_percent"] = min_detectable_reduction("nested", runs, power_target=power_target, **kw)
        rows.append(row)
    notes = [f"run CV {run_cv_percent:g} %, probe CV {probe_cv_percent:g} % of the control's mean; the mixed model's "
             f"t test (runs - 2 df), one probe a run: Welch on the runs' means; alpha {alpha:g}"
             + (f" / {bands} bands (Holm)" if bands > 1 else "") + f", power {power_target:g}"]
    if run_cv_percent > 0:
        limit = nested_power(reduction_percent, run_cv_percent, 1e-9 * run_cv_percent, 3, 2, alpha=a)
        notes.append(f"more probes per run cannot make up for few runs: with 3 runs a side and no probe scatter at "
                     f"all the power would be {limit:.2f}")
    return PenetrationPlan(reduction_percent, run_cv_percent, probe_cv_percent, power_target, alpha, int(bands), rows,
                           notes)
