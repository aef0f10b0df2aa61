"""compare.analysis on a campaign of synthetic runs with known truth (fieldlog.rig.synth, no transports)."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from compare.analysis import analyse_campaign, analyse_penetration, analyse_run
from compare.campaign import load_campaign
from fieldlog.commands.demo_campaign import synthetic_campaign, write_survey
from fieldlog.errors import CampaignError
from synthetic_recording import Signal, write_recording

PLOT = (20.0, 4.0, 4.0)           # short plot: 12 m test zone, runs of ~25 s
SPEED = 1.5
# the replicate means (N) the run physics makes exact in each run's test zone
DRAFT = {"traditional": [3380.0, 3440.0, 3500.0],
         "x_vibration": [3150.0, 3210.0, 3270.0],
         "y_vibration": [2810.0, 2865.0, 2920.0]}
PEN = {"traditional": {}, "x_vibration": {(0.0, 300.0): 7.46}, "y_vibration": {(0.0, 300.0): 26.80}}
# x deliberately mistuned in campaign.toml (the rig runs at 94 Hz): every x run must fail its tuning
TARGETS = {"traditional": {"axis": None, "penetration_reduction_percent": PEN["traditional"]},
           "x_vibration": {"axis": "x", "frequency_Hz": 110.0, "amplitude_mm": 2.49,
                           "penetration_reduction_percent": PEN["x_vibration"]},
           "y_vibration": {"axis": "y", "frequency_Hz": 45.05, "amplitude_mm": 3.79,
                           "penetration_reduction_percent": PEN["y_vibration"]}}


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    root = tmp_path_factory.mktemp("synthetic") / "camp"
    info = synthetic_campaign(root, replicates=3, draft_N=DRAFT, plot=PLOT, speed_m_s=SPEED, penetration=PEN,
                              targets=TARGETS, sc900_probes=2, penetroviewer_probes=1)
    return info


@pytest.fixture(scope="module")
def analysis(campaign):
    return analyse_campaign(load_campaign(campaign["root"]))


def true_reduction(t: str, c: str = "traditional") -> float:
    return 100.0 * (1.0 - np.mean(DRAFT[t]) / np.mean(DRAFT[c]))


def test_each_run_finds_its_zone_and_draft(analysis, campaign):
    assert len(analysis.runs) == 9
    for r in analysis.runs:
        truth = campaign["truth"][r.name]
        assert r.zone.method == "distance"
        # GNSS noise moves the zone boundaries by a few decimetres at most (1.5 m/s)
        assert abs(r.zone.t0_s - truth.zone_start_s) < 0.5 and abs(r.zone.t1_s - truth.zone_end_s) < 0.5
        assert abs(r.zone_m[0] - PLOT[1]) < 0.5 and abs(r.zone_m[1] - (PLOT[0] - PLOT[2])) < 0.5
        assert abs(r.speed_m_s - SPEED) < 0.05
        assert r.draft.mean == pytest.approx(truth.spec.draft_N, rel=0.015)
        assert r.forces.cutoff_Hz == 10.0


def test_treatment_means_and_reductions_cover_the_truth(analysis):
    for t, vals in DRAFT.items():
        m = analysis.draft.summaries[t]
        assert m.n == 3
        assert m.ci95[0] < np.mean(vals) < m.ci95[1]
        assert m.mean == pytest.approx(np.mean(vals), rel=0.01)
    for t in ("x_vibration", "y_vibration"):
        r = analysis.draft.reductions[t]
        truth = true_reduction(t)
        assert r.bounded and r.ci95[0] < truth < r.ci95[1]
        assert abs(r.percent - truth) < 1.0
    res = analysis.results()
    assert res["treatments"]["y_vibration"]["runs"] == ["y_vibration-1", "y_vibration-2", "y_vibration-3"]
    red = res["reductions"]["draft"]["y_vibration"]
    assert set(red) >= {"field_percent", "ci95", "model_percent", "comparison_error_pp", "u_val_pp", "verdict"}


def test_tuning_verdicts_against_the_targets(analysis, campaign):
    res = analysis.results()["tuning"]
    for r in analysis.runs:
        t = res[r.name]
        truth = campaign["truth"][r.name]
        if r.treatment == "traditional":
            assert t["axis"] is None and t["pass"] is None
        elif r.treatment == "y_vibration":
            assert t["axis"] == "y" and t["pass"] is True
            assert t["frequency_Hz"] == pytest.approx(truth.vibration_frequency_Hz_zone_mean, rel=0.005)
            assert t["amplitude_mm"] == pytest.approx(3.79, rel=0.01)
        else:   # the rig runs x at 94 Hz, the campaign asks for 110 Hz +-5 %
            assert t["axis"] == "x" and t["pass"] is False
            assert t["frequency_Hz"] == pytest.approx(94.0, rel=0.01)
            assert "frequency" in t["reason"] and "off target" in t["reason"]
    # every axis is analysed; the leak of the y vibration into x is 5 % of its acceleration
    y1 = next(r for r in analysis.runs if r.name == "y_vibration-1")
    assert set(y1.vibration) == {"x", "y", "z"}
    assert y1.vibration["x"].displacement_amplitude_mm == pytest.approx(0.05 * 3.79, rel=0.05)


def test_spectrum_verify_and_compare_agree_on_a_run(analysis, campaign, capsys):
    # one acceleration path (fieldlog.accel.recording.from_recording): the same samples, gaps and rate
    import json

    from fieldlog.cli import main

    res = analysis.results()["tuning"]
    for name in ("y_vibration-1", "x_vibration-2"):
        run = next(r for r in analysis.runs if r.name == name)
        t = res[name]
        assert main(["spectrum", str(run.path), "--axis", t["axis"], "--json"]) == 0
        spec = json.loads(capsys.readouterr().out)["axes"][t["axis"]]
        code = main(["verify", str(run.path), "--axis", t["axis"], "--frequency", str(t["target"]["frequency_Hz"]),
                     "--amplitude", str(t["target"]["amplitude_mm"]), "--json"])
        ver = json.loads(capsys.readouterr().out)["axes"][t["axis"]]
        assert code == (0 if t["pass"] else 1)
        for doc in (spec, ver):
            assert doc["frequency_Hz"] == t["frequency_Hz"], name
            assert doc["displacement_amplitude_mm"] == t["amplitude_mm"], name
            assert doc["frequency_u95_Hz"] == t["frequency_u95_Hz"], name
            assert doc["displacement_u95_mm"] == t["amplitude_u95_mm"], name

def test_penetration_reductions_per_band_recover_the_design(analysis):
    groups = analysis.penetration
    assert [g.cone for g in groups] == ["3.23 cm² 30°", "2 cm² 60°"]       # SC 900 first (most probes)
    sc900 = groups[0]
    assert sc900.n_probes == {"traditional": 6, "x_vibration": 6, "y_vibration": 6}
    tab = sc900.comparison.table.set_index(["treatment", "band"])
    for t in ("x_vibration", "y_vibration"):
        row = tab.loc[(t, "0-300mm")]
        truth = PEN[t][(0.0, 300.0)]
        assert row.ci_low < truth < row.ci_high
        assert abs(row.field_percent - truth) < 1.5        # exact treatment means; reading noise and PSI steps
        low = tab.loc[(t, "300-400mm")]
        assert low.ci_low < 0.0 < low.ci_high               # unchanged below the worked depth
        assert low.p_holm > 0.05
    assert tab.loc[("y_vibration", "0-300mm")].p_holm < 0.05      # 6 vs 6 probes can reach it
    # three probes of the second cone: the Mann-Whitney floor is noted
    pv = groups[1]
    assert pv.n_probes == {"traditional": 3, "x_vibration": 3, "y_vibration": 3}
    assert any("cannot give p below 0.1" in n for n in pv.comparison.notes)
    pen = analysis.results()["reductions"]["penetration"]
    assert pen["y_vibration"]["0-300mm"]["field_percent"] == pytest.approx(tab.loc[("y_vibration", "0-300mm")].field_percent)
    assert set(pen["x_vibration"]["0-300mm"]) >= {"field_percent", "ci95", "p_value"}


def test_validation_against_the_study_set_and_its_check(analysis):
    v = analysis.validation_of("draft_reduction_percent", "y_vibration")
    assert v is not None and v.comparison.S == 19.15          # the study's model value (Table 6)
    r = analysis.draft.reductions["y_vibration"]
    c = v.comparison
    assert c.D == pytest.approx(r.percent) and c.E == pytest.approx(19.15 - r.percent)
    # the study states no model uncertainty: u_num and u_input are unknown, not zero
    assert c.u_D == pytest.approx(r.u_percent) and c.u_input is None and c.u_num is None and c.u_surrogate == 0.0
    assert c.unknown == ("u_num", "u_input")
    assert v.verdict == ("consistent" if abs(c.E) <= c.half_width_any else "undetermined")
    assert v.verdict != "inconsistent"
    assert any("states no u_num or u_input" in n for n in v.notes)
    assert "unknown" in v.parts["u_num"] and "unknown" in v.parts["u_input"]
    names = {m.name for m in analysis.study_check.mismatches}
    assert names == {"field_test.measured_vibration.y_deviation_percent.frequency",
                     "model.validation.cutting_displacement_error_percent.L4"}
    # the study's own field reductions stand beside ours
    assert analysis.results()["reductions"]["draft"]["y_vibration"]["study_field_percent"] == 16.68


def test_the_campaign_says_what_its_design_can_detect(analysis):
    from compare.power import min_detectable_reduction, tukey_power, welch_power

    d = analysis.results()["design"]["draft"]
    sums = analysis.draft.summaries
    sd = math.sqrt(np.mean([sums[t].sd ** 2 for t in DRAFT]))             # 3 replicates each: pooled = mean
    cv = 100 * sd / sums["traditional"].mean
    assert d["n_per_treatment"] == 3 and d["treatments"] == 3 and d["cv_percent"] == pytest.approx(cv)
    assert d["mdr_percent"]["welch"] == pytest.approx(min_detectable_reduction("welch", 3, cv), rel=1e-6)
    assert d["mdr_percent"]["tukey"] == pytest.approx(min_detectable_reduction("tukey", 3, cv, treatments=3), rel=1e-6)
    # the power at the model's reductions (the study's 19.15 % for y), not at the observed one
    p = d["power_at_model"]["y_vibration"]
    assert p["reduction_percent"] == 19.15 and p["welch"] == pytest.approx(welch_power(19.15, cv, 3))
    assert p["tukey"] == pytest.approx(tukey_power(19.15, cv, 3, 3))
    # probes mapped to treatments: no design figure without the run variance
    pen = analysis.results()["design"]["penetration"]
    assert all(r["unit"] == "probe" and "assign them to runs" in r["note"] for r in pen["rows"])
    # the draft note speaks of Welch's test, the one used
    assert any("Welch's t test" in n and "detects with power" in n for n in analysis.draft.notes)


def test_no_model_section_means_no_model_comparison(campaign, analysis, tmp_path):
    import dataclasses
    import re as _re

    from compare.analysis import _against_the_model
    from compare.page import render_html
    from compare.treatments import compare_treatments

    toml = _re.sub(r'(?ms)^\[model\]\npredictions = "study"\n', "", (campaign["root"] / "campaign.toml").read_text())
    c = load_campaign(_copy_campaign(campaign["root"], tmp_path / "nomodel", toml))
    assert c.predictions == ""
    notes: list = []
    pset, val, study = _against_the_model(c, analysis.draft, analysis.runs, analysis.penetration, 0.95, notes)
    assert pset is None and val == [] and study is None
    assert any("no model comparison" in n for n in notes)
    page = render_html(dataclasses.replace(analysis, campaign=c, validation=[], study_check=None, predictions=None),
                       {}, tmp_path)
    assert "no model comparison" in page and "A check of the study" not in page
    # the study's predictions for treatments it does not know: no comparison, and no study check either
    other = dataclasses.replace(analysis.campaign, treatments={f"t{i}": t for i, t in
                                                                 enumerate(analysis.campaign.treatments.values())},
                                control="t0")
    draft = compare_treatments({f"t{i}": [r.draft.mean for r in analysis.runs_of(t)] for i, t in
                                enumerate(analysis.campaign.treatments)}, "t0")
    notes = []
    pset, val, study = _against_the_model(other, draft, [], [], 0.95, notes)
    assert pset.name == "study" and val == [] and study is None
    assert any("predicts nothing for this campaign's treatments" in n for n in notes)


def test_analytical_band_is_asabe_d497_at_the_measured_speed(analysis):
    an = analysis.analytical
    v = an["speed_m_s"]
    assert v == pytest.approx(SPEED, abs=0.05)
    S = 3.6 * v                                                   # km/h
    nominal = 0.70 * (294.0 + 2.4 * S ** 2) * 1 * 25.0            # D497 winged subsoiler, medium soil, 25 cm
    assert an["asabe_d497"]["nominal_N"] == pytest.approx(nominal, rel=1e-9)
    assert an["asabe_d497"]["low_N"] == pytest.approx(0.5 * nominal) and an["asabe_d497"]["high_N"] == pytest.approx(1.5 * nominal)
    assert "mckyes_ali" in an and an["mckyes_ali"]["low_N"] < an["mckyes_ali"]["high_N"]


def _copy_campaign(src: Path, dst: Path, toml: str) -> Path:
    shutil.copytree(src / "runs", dst / "runs")
    shutil.copytree(src / "penetrometer", dst / "penetrometer")
    if (src / ".fieldlog").is_dir():     # the runs' summaries travel with them: their keys are content and settings
        shutil.copytree(src / ".fieldlog" / "cache", dst / ".fieldlog" / "cache")
    (dst / "campaign.toml").write_text(toml, encoding="utf-8")
    return dst


def test_response_surface_is_evaluated_at_the_measured_vibration(campaign, analysis, tmp_path):
    from model.rsm import Factor, box_behnken, fit_response_surface

    facs = [Factor("speed_m_s", 0.5, 2.0), Factor("frequency_Hz", 40.0, 70.0), Factor("amplitude_mm", 3.6, 5.0)]
    design = box_behnken(facs, center=5)

    def draft(v, f, a):                  # the "simulation": a known quadratic in the actual factors
        return 2600.0 + 500.0 * (v - 1.25) + 0.4 * (f - 50.0) ** 2 - 120.0 * (a - 4.3)

    noise = np.random.default_rng(3).normal(0, 15.0, len(design))
    design["draft_N"] = draft(design.speed_m_s, design.frequency_Hz, design.amplitude_mm) + noise
    baseline = 3300.0
    surf = fit_response_surface(design, ["draft_N"], facs,
                                meta={"treatment": "y_vibration", "axis": "y", "baseline": {"draft_N": baseline}})
    root = tmp_path / "rsm"
    root.mkdir()
    (root / "model").mkdir()
    surf.save(root / "model" / "y_fit.json")
    toml = (campaign["root"] / "campaign.toml").read_text().replace('predictions = "study"',
                                                                     'predictions = "model/y_fit.json"')
    a = analyse_campaign(load_campaign(_copy_campaign(campaign["root"], root, toml)))
    v = a.validation_of("draft_reduction_percent", "y_vibration")
    assert v is not None and v.model_basis == "response_surface"
    at = v.at
    ys = [r for r in a.runs if r.treatment == "y_vibration"]
    assert at["frequency_Hz"] == pytest.approx(np.mean([r.vibration["y"].frequency_Hz for r in ys]))
    assert at["speed_m_s"] == pytest.approx(SPEED, abs=0.05)
    expected = 100.0 * (1.0 - draft(at["speed_m_s"], at["frequency_Hz"], at["amplitude_mm"]) / baseline)
    c = v.comparison
    # the prediction interval is the surrogate's own part, apart from u_input
    assert c.u_surrogate > 0 and c.dof_surrogate == 17 - 10
    assert abs(c.S - expected) < 3 * c.u_surrogate
    # u_input: the measured conditions' uncertainties through the surface, against the true gradient
    from compare.model_validation import measured_uncertainties

    u_at = measured_uncertainties(a.runs, a.campaign, "y_vibration")
    grad = {"speed_m_s": -100 * 500.0 / baseline,
            "frequency_Hz": -100 * 0.8 * (at["frequency_Hz"] - 50.0) / baseline,
            "amplitude_mm": 100 * 120.0 / baseline}
    u_true = np.sqrt(sum((grad[k] * u_at[k][0]) ** 2 for k in grad))
    assert c.u_input == pytest.approx(u_true, rel=0.25) and c.u_input > 0
    assert c.u_num is None and c.unknown == ("u_num",)             # the surface's metadata gives none
    assert "prediction interval" in v.parts["u_surrogate"] and "through the surface" in v.parts["u_input"]
    assert c.E == pytest.approx(c.S - a.draft.reductions["y_vibration"].percent)
    assert a.validation_of("draft_reduction_percent", "x_vibration") is None     # the surface is y's only
    assert a.study_check is None                                                  # not the study set


def test_area_metric_against_simulated_profiles(campaign, tmp_path):
    import fieldlog.penetrometer as pen
    from fieldlog.penetrometer.stats import probe_band_means

    root = tmp_path / "area"
    (root / "model").mkdir(parents=True)
    depth = np.arange(0.0, 410.0, 10.0)
    sim = 1000.0 + 4.0 * depth                                   # one deterministic simulated profile
    pd.DataFrame({"depth_mm": depth, "Y-sim.1 (kPa)": sim}).to_csv(root / "model" / "sim_y.csv", index=False)
    toml = (campaign["root"] / "campaign.toml").read_text() + \
        '\n[model.simulated_penetration]\ny_vibration = "model/sim_y.csv"\n'
    a = analyse_campaign(load_campaign(_copy_campaign(campaign["root"], root, toml)))
    rows = {m["band"]: m for m in a.area_metrics if m["treatment"] == "y_vibration"}
    assert set(rows) == {"0-300mm", "300-400mm"}
    ps = pen.read(campaign["root"] / "penetrometer" / "FILE0001.TXT")
    bm = probe_band_means(ps, [(0.0, 300.0), (300.0, 400.0)])
    y = bm[bm["probe_id"].str.startswith("Y-")]
    for (lo, hi), band in (((0.0, 300.0), "0-300mm"), ((300.0, 400.0), "300-400mm")):
        s = sim[(depth >= lo) & (depth < hi)].mean()
        m = y[y["top_mm"] == lo]["mean_kPa"].to_numpy()
        # a one-value simulation: the area between the CDFs is the mean absolute deviation from it
        assert rows[band]["value"] == pytest.approx(np.mean(np.abs(m - s)), rel=1e-9)
        assert rows[band]["n_measured"] == 6


def _write_run(path: Path, spec, *, gnss: bool, gnss_positions: bool = True, markers: bool) -> None:
    from fieldlog.rig.physics import RunPhysics
    from fieldlog.rig.synth import run_metadata

    run = RunPhysics(spec).generate()
    tr = run.truth
    g = run.gnss
    track = {"t_ns": spec.start_ns + np.arange(len(g)) * 100_000_000, "speed_m_s": g[:, 3], "course_deg": g[:, 4]}
    if gnss_positions:
        track.update(latitude=g[:, 0], longitude=g[:, 1], altitude_m=g[:, 2])
    marks = [(spec.start_ns + int(tr.zone_start_s * 1e9), "zone_start", "10 m", "test"),
             (spec.start_ns + int(tr.zone_end_s * 1e9), "zone_end", "40 m", "test")]
    write_recording(path, run=run_metadata(spec), signals={
        "force": Signal(["draft_N", "side_force_N", "vertical_force_N"], "N", spec.force_fs_Hz,
                        run.force.astype(np.float32), spec.start_ns)},
        gnss=track if gnss else None, markers=marks if markers else ())


def test_a_zone_chosen_by_each_method_in_a_campaign(tmp_path):
    from fieldlog.commands.demo_campaign import campaign_toml, study_targets
    from fieldlog.rig.physics import RunPhysics, make_spec

    root = tmp_path / "zones"
    (root / "runs").mkdir(parents=True)
    (root / "campaign.toml").write_text(campaign_toml("zones", study_targets(), plot=PLOT, tool=False))
    kinds = {"distance": dict(gnss=True, markers=True), "markers": dict(gnss=False, markers=True),
             "speed": dict(gnss=True, gnss_positions=False, markers=False),
             "stationarity": dict(gnss=False, markers=False)}
    specs = {}
    for rep, (method, how) in enumerate(kinds.items(), start=1):
        spec = make_spec("traditional", replicate=rep, draft_N=3400.0, speed_m_s=SPEED, plot_length_m=PLOT[0],
                         acceleration_m=PLOT[1], stopping_m=PLOT[2])
        specs[method] = spec
        _write_run(root / "runs" / f"{method}.mcap", spec, **how)
    c = load_campaign(root)
    for entry in c.runs:
        r = analyse_run(entry, c)
        tr = RunPhysics(specs[entry.name]).truth
        assert r.zone.method == entry.name
        if entry.name in ("distance", "markers"):
            assert abs(r.zone.t0_s - tr.zone_start_s) < 0.5 and abs(r.zone.t1_s - tr.zone_end_s) < 0.5
        else:   # the steady part of the run: after the ramp up, before the stop
            assert tr.motion_start_s + 2.0 < r.zone.t0_s < tr.zone_start_s + 2.0
            assert tr.zone_end_s - 3.0 < r.zone.t1_s < tr.stop_s
        assert r.draft.mean == pytest.approx(3400.0, rel=0.03)
        if entry.name != "distance":
            assert "distance" in r.zone.refusals          # the reason keeps why distance was refused
        assert r.vibration_errors == {"all": "the recording has no acceleration channels (accel_x_m_s2 ...)"}


def test_probe_without_treatment_names_its_file(campaign, tmp_path):
    root = _copy_campaign(campaign["root"], tmp_path / "probes",
                          (campaign["root"] / "campaign.toml").read_text())
    write_survey(root / "extra", {"traditional": {}}, sc900_probes=1, penetroviewer_probes=0, furrows=1)
    target = root / "penetrometer" / "FILE0002.TXT"
    (root / "extra" / "FILE0001.TXT").rename(target)
    text = target.read_text().replace("T-1.1", "Q-1.1")
    target.write_text(text)
    with pytest.raises(CampaignError, match="Q-1.1") as e:
        analyse_penetration(load_campaign(root))
    assert "FILE0002.TXT" in str(e.value)


def test_a_run_without_draft_or_zone_is_a_campaign_error(tmp_path):
    from fieldlog.commands.demo_campaign import campaign_toml, study_targets

    root = tmp_path / "bad"
    (root / "runs").mkdir(parents=True)
    (root / "campaign.toml").write_text(campaign_toml("bad", study_targets(), tool=False))
    write_recording(root / "runs" / "t1.mcap", run={"treatment": "traditional", "replicate": "1"},
                    signals={"force": Signal(["side_force_N"], "N", 1000.0, np.zeros((100, 1), np.float32))})
    c = load_campaign(root)
    with pytest.raises(CampaignError, match="draft_N") as e:
        analyse_run(c.runs[0], c)
    assert "t1.mcap" in str(e.value)
    write_recording(root / "runs" / "t2.mcap", run={"treatment": "traditional", "replicate": "2"},   # 3 s, no zone
                    signals={"force": Signal(["draft_N"], "N", 1000.0, np.full((3000, 1), 3400.0, np.float32),
                                             block=3000)})
    c = load_campaign(root)
    with pytest.raises(CampaignError, match="no test zone") as e:
        analyse_run(c.runs[1], c)
    assert "t2.mcap" in str(e.value)


def test_probes_nested_in_runs_by_pattern(campaign, analysis, tmp_path):
    base = (campaign["root"] / "campaign.toml").read_text()
    runs = "\n[penetrometer.runs]\n" + "".join(f'"{p}-{f}.*" = "{t}-{f}"\n' for t, p in
                                               (("traditional", "T"), ("x_vibration", "X"), ("y_vibration", "Y"))
                                               for f in (1, 2, 3))
    c = load_campaign(_copy_campaign(campaign["root"], tmp_path / "nested", base + runs))
    assert c.probes_in_runs and c.run_of_probe("Y-2.1", "penetrometer/FILE0001.TXT") == "y_vibration-2"
    groups = analyse_penetration(c)
    sc900, pv = groups
    tab = sc900.comparison.table.set_index(["treatment", "band"])
    row = tab.loc[("y_vibration", "0-300mm")]
    # two probes in each of three runs: the mixed model, run variance and probe variance reported
    assert row.unit == "run" and row.runs_treatment == 3 and row.n_treatment == 6 and row.dof == 4.0
    assert row.method.startswith("mixed model") and row.var_probe_kPa2 > 0 and np.isfinite(row.var_run_kPa2)
    truth = PEN["y_vibration"][(0.0, 300.0)]
    assert row.ci_low < truth < row.ci_high
    # the same probe means as the flat analysis (same probes): only the unit changed
    flat = analysis.penetration[0].comparison.table.set_index(["treatment", "band"]).loc[("y_vibration", "0-300mm")]
    assert row.field_percent == pytest.approx(flat.field_percent, abs=1e-9)
    # the second cone has one probe per run: the runs' means
    prow = pv.comparison.table.set_index(["treatment", "band"]).loc[("y_vibration", "0-300mm")]
    assert prow.method == "run means" and prow.runs_treatment == 3
    assert all(r["run"] == r["probe_id"][0].replace("T", "traditional").replace("X", "x_vibration")
               .replace("Y", "y_vibration") + "-" + r["probe_id"][2] for r in sc900.assignment.rows)
    # without runs the report says the probes were taken as independent
    assert any("independent replicate" in n for n in analysis.penetration[0].comparison.notes)
    assert not any("independent replicate" in n for n in sc900.comparison.notes)
    # the design figure of a nested band: the mixed model's MDR with the campaign's own components
    from compare.design import campaign_design
    from compare.power import min_detectable_reduction

    rows = {(r["treatment"], r["band"]): r for r in campaign_design(analysis.draft, groups, [])["penetration"]["rows"]}
    rec = rows[("y_vibration", "0-300mm")]
    cm = row.control_mean_kPa
    assert rec["runs"] == 3 and rec["probes_per_run"] == 2
    assert rec["run_cv_percent"] == pytest.approx(100 * math.sqrt(row.var_run_kPa2) / cm)
    assert rec["mdr_percent"] == pytest.approx(min_detectable_reduction(
        "nested", 3, run_cv_percent=rec["run_cv_percent"], probe_cv_percent=rec["probe_cv_percent"],
        probes_per_run=2, alpha=0.025), rel=1e-6)
    bad = base + runs.replace('"y_vibration-3"', '"y_vibration-9"')
    with pytest.raises(CampaignError, match="y_vibration-9"):
        load_campaign(_copy_campaign(campaign["root"], tmp_path / "badrun", bad))


def _edited(text: str, table: str, key: str, value) -> str:
    """campaign.toml with one key of one table changed (read and written as TOML, as the demo writes it)."""
    import tomllib

    import tomli_w

    doc = tomllib.loads(text)
    doc[table][key] = value
    return tomli_w.dumps(doc)


def test_campaign_toml_errors_of_the_added_keys(campaign, tmp_path):
    base = (campaign["root"] / "campaign.toml").read_text()
    cases = {
        "bands": (_edited(base, "penetrometer", "bands_mm", [[300.0, 0.0]]), "depth band"),
        "sim": (base + '\n[model.simulated_penetration]\nz_vibration = "model/none.csv"\n', "unknown treatment"),
        "simfile": (base + '\n[model.simulated_penetration]\ny_vibration = "model/none.csv"\n', "no file matches"),
        "tool": (_edited(base, "tool", "width_mm", "wide"), "width_mm must be a number"),
        "soil": (_edited(base, "soil", "cohesion_kPa", [30.0, 10.0]), "cohesion_kPa"),
        "runs": (base + '\n[penetrometer.runs]\n"T-1.*" = 3\n', "'T-1.\\*' must be a string"),
        "offset": (_edited(base, "penetrometer", "max_offset_m", -1.0), "max_offset_m"),
        "bypos": (_edited(base, "penetrometer", "runs_by_position", "yes"), "true or false"),
    }
    for name, (toml, msg) in cases.items():
        root = tmp_path / name
        (root / "runs").mkdir(parents=True)
        (root / "campaign.toml").write_text(toml)
        with pytest.raises(CampaignError, match=msg) as e:
            load_campaign(root, check_runs=False)
        assert "campaign.toml" in str(e.value)
