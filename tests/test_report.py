"""compare.report and `fieldlog compare`: the report's files, escaping, headless Chromium, the command."""

from __future__ import annotations

import csv
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from fieldlog.commands.demo_campaign import synthetic_campaign
from compare.report import compare_campaign

NASTY_NAME = '<i>field</i> & "plot" <script>alert(1)</script>'
NASTY_OPERATOR = "<img src=x onerror=alert(2)> O'Brien & Co"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    from fieldlog.rig.physics import make_spec
    from fieldlog.ingest.synth import write_synthetic_run
    from fieldlog.rig.synth import SynthRun

    root = tmp_path_factory.mktemp("report") / "camp"
    synthetic_campaign(root, replicates=2, draft_N={"traditional": [3400.0, 3480.0], "x_vibration": [3200.0, 3240.0],
                                                    "y_vibration": [2850.0, 2880.0]},
                       sc900_probes=2, penetroviewer_probes=0)
    toml = root / "campaign.toml"
    toml.write_text(toml.read_text().replace('name = "camp"', 'name = ' + json.dumps(NASTY_NAME)))
    # one run recorded with metadata that must be escaped in the page
    spec = make_spec("y_vibration", replicate=2, draft_N=2880.0, speed_m_s=1.5, plot_length_m=20.0,
                     acceleration_m=4.0, stopping_m=4.0, accel_fs_Hz=3200.0)
    write_synthetic_run(root / "runs" / "y_vibration-2.mcap", SynthRun(spec, operator=NASTY_OPERATOR,
                        notes="<b>not bold</b>"), overwrite=True)
    os.environ.setdefault("XDG_CONFIG_HOME", str(tmp_path_factory.mktemp("xdg")))
    return compare_campaign(root)


@pytest.mark.smoke
def test_report_files(report):
    rd = report.report_dir
    assert report.index_html == rd / "index.html" and report.index_html.is_file()
    names = {p.name for p in (rd / "figures").iterdir()}
    runs = [r.name for r in report.analysis.runs]
    assert len(runs) == 6
    expected = {"draft_treatments.png", "model_vs_field.png", "penetration.png"} | \
        {f"draft_{r}.png" for r in runs} | {f"spectrum_{r}.png" for r in runs}
    assert names == expected
    for p in (rd / "figures").iterdir():
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000
    with open(rd / "summary.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["run"] for r in rows] == runs
    assert {r["zone_method"] for r in rows} == {"distance"}
    assert {r["tuning_pass"] for r in rows if r["treatment"] == "y_vibration"} == {"pass"}
    by_run = {r.name: r for r in report.analysis.runs}
    for r in rows:
        assert float(r["draft_N"]) == pytest.approx(by_run[r["run"]].draft.mean)


def test_fieldlog_plan_campaign_reads_the_report(report, capsys):
    from fieldlog.cli import main

    assert main(["plan", "campaign", str(report.report_dir.parent), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["source"].endswith("results.json")
    assert out["design"] == json.loads((report.report_dir / "results.json").read_text())["design"]
    assert out["design"]["draft"]["n_per_treatment"] == 2
    assert main(["plan", "campaign", str(report.report_dir.parent)]) == 0
    assert "minimum detectable reduction" in capsys.readouterr().out


def test_fieldlog_compare_pools_a_campaigns_toml(report, tmp_path, capsys):
    from fieldlog.cli import main

    src = report.report_dir.parent
    for n in ("season-1", "season-2"):
        shutil.copytree(src / "runs", tmp_path / n / "runs")
        shutil.copytree(src / "penetrometer", tmp_path / n / "penetrometer")
        # the same runs, so their cached summaries (keyed by content and settings, not by folder): none is analysed again
        shutil.copytree(src / ".fieldlog" / "cache", tmp_path / n / ".fieldlog" / "cache")
        text = (src / "campaign.toml").read_text()
        (tmp_path / n / "campaign.toml").write_text(re.sub(r'(?m)^name = .*$', f'name = "{n}"', text, count=1))
    (tmp_path / "campaigns.toml").write_text('[pool]\nname = "two seasons"\ncampaigns = ["season-1", "season-2"]\n')
    assert main(["compare", str(tmp_path / "campaigns.toml"), "--no-rrd", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["schema"] == "fieldlog.compare.pool/1" and d["name"] == "two seasons"
    assert [c["name"] for c in d["campaigns"]] == ["season-1", "season-2"]
    draft = [p for p in d["pooled"] if p["quantity"] == "draft_reduction_percent"]
    assert {p["treatment"] for p in draft} == {"x_vibration", "y_vibration"}
    y = next(p for p in draft if p["treatment"] == "y_vibration")
    field = report.analysis.draft.reductions["y_vibration"].percent
    assert y["pooled"]["estimate"] == pytest.approx(field) and y["pooled"]["tau2"] == 0.0   # the same runs twice
    assert y["verdict"] in ("consistent", "undetermined")                                   # the study states no u
    assert (tmp_path / "report" / "index.html").is_file() and (tmp_path / "season-1" / "report" / "index.html").is_file()
    assert (tmp_path / "report" / "figures" / "forest_draft.png").is_file()
    for n in ("season-1", "season-2"):
        man = pd.read_parquet(tmp_path / n / ".fieldlog" / "manifest.parquet")
        assert sorted(man["run"]) == sorted(r.name for r in report.analysis.runs)
    assert main(["compare", str(src), "--pool"]) == 2


@pytest.mark.smoke
def test_results_json_holds_the_contract(report):
    d = json.loads((report.report_dir / "results.json").read_text())
    a = report.analysis
    for t in ("traditional", "x_vibration", "y_vibration"):
        assert set(d["treatments"][t]["draft_N"]) >= {"mean", "ci95"}
        assert len(d["treatments"][t]["runs"]) == 2
        assert d["treatments"][t]["draft_N"]["mean"] == pytest.approx(np.mean([r.draft.mean for r in a.runs_of(t)]))
    for t in ("x_vibration", "y_vibration"):
        red = d["reductions"]["draft"][t]
        for k in ("field_percent", "ci95", "model_percent", "comparison_error_pp", "u_val_pp", "verdict"):
            assert k in red
        assert red["comparison_error_pp"] == pytest.approx(red["model_percent"] - red["field_percent"])
        for band in ("0-300mm", "300-400mm"):
            assert set(d["reductions"]["penetration"][t][band]) >= {"field_percent", "ci95", "p_value"}
    for r in a.runs:
        tu = d["tuning"][r.name]
        assert set(tu) >= {"axis", "frequency_Hz", "amplitude_mm", "pass"}
        assert d["runs"][r.name]["zone"]["method"] == "distance" == d["zones"][r.name]["method"]
    assert d["campaign"]["name"] == NASTY_NAME
    assert d["study_check"]["mismatches"]


def test_every_text_from_metadata_is_escaped(report):
    page = report.index_html.read_text(encoding="utf-8")
    for raw in (NASTY_NAME, NASTY_OPERATOR, "<b>not bold</b>", "<script>", "<img src=x"):
        assert raw not in page
    assert "&lt;i&gt;field&lt;/i&gt; &amp; &quot;plot&quot;" in page
    assert "O&#x27;Brien &amp; Co" in page
    assert "&lt;b&gt;not bold&lt;/b&gt;" in page
    # offline: nothing is fetched from a network
    assert not re.search(r'(src|href)="(https?:)?//', page)
    imgs = re.findall(r'<img src="([^"]+)"', page)
    assert len(imgs) == 3 + 2 * 6
    assert all(not Path(p).is_absolute() and (report.report_dir / p).is_file() for p in imgs)


@pytest.mark.smoke
def test_campaign_rrd_holds_every_run(report, tmp_path):
    from rerun.chunk import RrdReader

    assert report.rrd == report.report_dir / "campaign.rrd"
    recs = RrdReader(str(report.rrd)).recordings()
    assert len(recs) == len(report.analysis.runs)
    env = dict(os.environ, RERUN_ANALYTICS="off", XDG_CONFIG_HOME=str(tmp_path))
    done = subprocess.run([os.sys.executable, "-m", "rerun", "rrd", "verify", str(report.rrd)], capture_output=True,
                          text=True, env=env, timeout=120)
    assert done.returncode == 0, done.stderr


def _chromium(args: list[str], tmp_path: Path) -> subprocess.CompletedProcess:
    return subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                           "--disable-component-update", "--disable-sync", "--no-first-run",
                           f"--user-data-dir={tmp_path / 'chromium-profile'}", *args],
                          capture_output=True, text=True, timeout=120)


@pytest.mark.skipif(CHROMIUM is None, reason="no chromium on PATH: the rendering check needs a headless Chromium (CI installs Debian's, .ci/run)")
def test_page_renders_in_headless_chromium_with_its_figures(report, tmp_path):
    page = report.index_html.read_text(encoding="utf-8")
    # a copy of the page with a probe that lists every image's natural size once the page has loaded
    probe = ("<script>window.addEventListener('load',function(){var o=document.createElement('pre');o.id='imgcheck';"
             "o.textContent=JSON.stringify(Array.prototype.map.call(document.images,function(i){"
             "return [i.getAttribute('src'),i.naturalWidth,i.naturalHeight];}));document.body.appendChild(o);});"
             "</script></body>")
    check = report.report_dir / "check.html"
    check.write_text(page.replace("</body>", probe), encoding="utf-8")
    try:
        done = _chromium(["--virtual-time-budget=10000", "--dump-dom", check.as_uri()], tmp_path)
    finally:
        check.unlink()
    m = re.search(r'<pre id="imgcheck">(.*?)</pre>', done.stdout, re.S)
    assert m, done.stderr[-2000:]
    sizes = json.loads(m.group(1).replace("&quot;", '"'))
    assert len(sizes) == 15
    for src, w, h in sizes:
        assert w > 0 and h > 0, src
    assert "<h1>Campaign &lt;i&gt;field&lt;/i&gt;" in done.stdout       # escaped text, not markup
    # the fixed report as rendered: signed column names, the parts of u_val known, the design's reach
    dom = done.stdout
    assert "draft reduction, %: positive = less" in dom and "penetration 0-300mm reduction, %: positive = less" in dom
    assert '<span class="unknown">unknown</span>' in dom and "What this design can detect" in dom
    assert "probes, taken as independent" in dom and "A check of the study" in dom
    shot = tmp_path / "shot.png"
    done = _chromium(["--window-size=1200,2000", f"--screenshot={shot}", report.index_html.as_uri()], tmp_path)
    assert shot.is_file(), done.stderr[-2000:]
    import matplotlib.image as mpimg

    px = mpimg.imread(shot)
    assert px.shape[0] == 2000 and px.shape[1] == 1200
    assert float(px[..., :3].std()) > 0.05          # text, tables and figures, not a blank page


def test_fieldlog_compare_command(report, capsys, tmp_path):
    from fieldlog.cli import main

    root = report.analysis.campaign.root
    assert main(["compare", str(root), "--json", "--no-rrd"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["reductions"]["draft"]["y_vibration"]["field_percent"] == pytest.approx(
        report.analysis.draft.reductions["y_vibration"].percent)
    assert d["report"]["index_html"].endswith("index.html")
    # the key table as the command prints it
    from rich.console import Console

    from fieldlog.commands.compare import print_key_table

    con = Console(record=True, width=220)
    print_key_table(report, console=con)
    out = con.export_text()
    row = next(line for line in out.splitlines() if "y_vibration" in line)
    red = report.analysis.draft.reductions["y_vibration"]
    assert f"{red.percent:.2f}" in row and "19.15" in row
    assert "test zones by distance (6)" in out and str(report.index_html) in out
    # a campaign error is bad input: exit 2 with the file named
    bad = tmp_path / "bad"
    shutil.copytree(root, bad, ignore=shutil.ignore_patterns("report"))
    toml = bad / "campaign.toml"
    toml.write_text(toml.read_text().replace('control = "traditional"', 'control = "none_such"'))
    assert main(["compare", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "none_such" in err and "campaign.toml" in err


def test_a_report_folder_with_foreign_files_is_not_replaced(report, tmp_path):
    from compare.report import write_report
    from fieldlog.errors import CampaignError

    rd = tmp_path / "r"
    rd.mkdir()
    (rd / "thesis.docx").write_bytes(b"precious")
    with pytest.raises(CampaignError, match="did not write"):
        write_report(report.analysis, rd, rrd=False)
    assert (rd / "thesis.docx").read_bytes() == b"precious"
