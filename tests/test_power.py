"""compare.power and fieldlog plan: the power of the tests compare uses, against simulation and closed forms."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats as st

from compare.nested import nested_reduction
from compare.power import (min_detectable_reduction, nested_power, plan_draft, plan_penetration, replicates_needed,
                           tukey_power, welch_power)
from fieldlog.cli import main
from fieldlog.errors import FieldlogError


def test_welch_power_is_the_simulated_rejection_rate():
    rng = np.random.default_rng(0)
    R = 20000
    for n, red, cv in ((3, 16.68, 5.0), (3, 16.68, 10.0), (5, 10.0, 8.0), (2, 30.0, 10.0)):
        a = rng.normal(100 - red, cv, (R, n))
        b = rng.normal(100, cv, (R, n))
        sim = float((st.ttest_ind(a, b, axis=1, equal_var=False).pvalue < 0.05).mean())
        assert welch_power(red, cv, n) == pytest.approx(sim, abs=3.5 * math.sqrt(sim * (1 - sim) / R) + 1e-3)
    # Welch pays for its random degrees of freedom: below the pooled t's power at 3 a side
    from statsmodels.stats.power import TTestIndPower

    assert welch_power(16.68, 5.0, 3) < TTestIndPower().power(16.68 / 5.0, 3, 0.05) - 0.05
    # and meets it with many replicates
    assert welch_power(5.0, 8.0, 40) == pytest.approx(TTestIndPower().power(5 / 8, 40, 0.05), abs=0.005)


def test_tukey_power_is_the_noncentral_t_beyond_q_over_root_two():
    for n, k in ((3, 3), (4, 5), (2, 2)):
        df = k * (n - 1)
        c = st.studentized_range.ppf(0.95, k, df) / math.sqrt(2)
        ncp = (16.68 / 5) / math.sqrt(2 / n)
        exact = st.nct.sf(c, df, ncp) + st.nct.cdf(-c, df, ncp)
        assert tukey_power(16.68, 5.0, n, k) == pytest.approx(exact, abs=1e-4)
    assert tukey_power(90.0, 1.0, 3, 3) == pytest.approx(1.0)        # far in the tail: no NaN
    # two treatments: Tukey is the pooled two-sample t
    from statsmodels.stats.power import TTestIndPower

    assert tukey_power(10.0, 5.0, 4, 2) == pytest.approx(TTestIndPower().power(2.0, 4, 0.05), abs=1e-4)


def test_tukey_with_hundreds_of_runs_a_treatment():
    # 300 runs in each of 3 treatments: 897 degrees of freedom, where the chi-square quadrature's
    # weights overflow (compare crashed on a 900-run campaign); the normal limit holds there
    from statsmodels.stats.power import NormalIndPower

    df = 3 * 299
    c = st.studentized_range.ppf(0.95, 3, df) / math.sqrt(2)
    ncp = (3.0 / 10.0) / math.sqrt(2 / 300)
    exact = st.nct.sf(c, df, ncp) + st.nct.cdf(-c, df, ncp)
    assert tukey_power(3.0, 10.0, 300, 3) == pytest.approx(exact, abs=1e-4)
    m300 = min_detectable_reduction("tukey", 300, 10.0)
    assert math.isfinite(m300) and 0 < m300 < min_detectable_reduction("tukey", 100, 10.0)
    assert NormalIndPower().power(3.0 / 10.0, 300, 0.05) > tukey_power(3.0, 10.0, 300, 3)   # Tukey pays for 3 groups


def test_nested_power_is_the_simulated_rate_of_the_mixed_model_test():
    rng = np.random.default_rng(1)
    R = 1000
    for runs, m, sr, sp in ((3, 2, 10.0, 10.0), (4, 3, 5.0, 10.0)):
        hits = 0
        for _ in range(R):
            c = [100 + rng.normal(0, sr) + rng.normal(0, sp, m) for _ in range(runs)]
            t = [80 + rng.normal(0, sr) + rng.normal(0, sp, m) for _ in range(runs)]
            hits += nested_reduction(t, c).p_value < 0.05
        p = nested_power(20.0, sr, sp, runs, m)
        assert hits / R == pytest.approx(p, abs=3.5 * math.sqrt(p * (1 - p) / R))
    # one probe a run is Welch on the runs' means, with the two variances added
    assert nested_power(20.0, 6.0, 8.0, 4, 1) == pytest.approx(welch_power(20.0, 10.0, 4))


def test_replicates_and_detectable_reduction_invert_the_power():
    n = replicates_needed("welch", 16.68, 10.0)
    assert welch_power(16.68, 10.0, n) >= 0.8 > welch_power(16.68, 10.0, n - 1)
    mdr = min_detectable_reduction("welch", 3, 5.0)
    assert welch_power(mdr, 5.0, 3) == pytest.approx(0.8, abs=1e-6)
    mdr_t = min_detectable_reduction("tukey", 3, 5.0, treatments=3)
    assert tukey_power(mdr_t, 5.0, 3, 3) == pytest.approx(0.8, abs=1e-6)
    plan = plan_draft(16.68, 5.0, n_range=range(2, 5))
    assert plan.needed == {"welch": 4, "tukey": 3} and plan.curve[1]["n"] == 3
    pp = plan_penetration(20.0, 10.0, 10.0, bands=2, runs=3, probes_per_run=(1, 2, 4))
    # more probes per run: fewer runs, never below what the run variance alone needs
    needed = [r["runs_needed"] for r in pp.rows]
    assert needed == sorted(needed, reverse=True) and needed[0] > needed[-1]
    assert all(r["power"] < 0.3 for r in pp.rows)             # 3 runs a side cannot see 20 % here
    assert pp.rows[1]["power"] == pytest.approx(nested_power(20.0, 10.0, 10.0, 3, 2, alpha=0.025))
    with pytest.raises(FieldlogError):
        welch_power(10.0, 0.0, 3)
    with pytest.raises(FieldlogError):
        welch_power(10.0, 5.0, 1)


def test_fieldlog_plan_commands(capsys):
    assert main(["plan", "draft", "--reduction", "16.68", "--cv", "5", "--max-runs", "4", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["needed"] == {"welch": 4, "tukey": 3}
    assert main(["plan", "penetration", "--reduction", "20", "--run-cv", "10", "--probe-cv", "10", "--runs", "3",
                 "--probes", "1,2", "--json"]) == 0
    p = json.loads(capsys.readouterr().out)
    assert [r["probes_per_run"] for r in p["rows"]] == [1, 2] and "power" in p["rows"][0]
    assert main(["plan", "draft", "--reduction", "16.68", "--cv", "5", "--max-runs", "3"]) == 0
    out = capsys.readouterr().out
    assert "4 runs per treatment" in out and "Welch" in out
    assert main(["plan", "penetration", "--reduction", "20", "--run-cv", "10", "--probe-cv", "10",
                 "--probes", "two"]) == 2
