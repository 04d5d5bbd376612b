"""Benchmark reports: paper-like tables, ablations, plots and one self-contained HTML page."""

from __future__ import annotations

import base64
import json
import math
import re

import numpy as np
import pandas as pd

from relags import artifacts as A
from relags.report import write_report
from relags.report.ablation import ablation_deltas, ablation_summary, ablation_tables, direction
from relags.report.tables import markdown, paper_tables, scene_means, timing_table


def _metrics() -> pd.DataFrame:
    """Two scenes × three variants with planted values (scene s1 = s0 + 0.1 for recalls)."""
    planted = {"default": (0.6, 0.8), "mwp_off": (0.5, 0.7), "rofa_off": (0.4, 0.6)}
    rows = []
    for variant, (a, b) in planted.items():
        for scene, off in (("s0", 0.0), ("s1", 0.1)):
            for task, metric, k, v in (
                ("3dssg", "object_recall", 5.0, a + off),
                ("3dssg", "object_recall", 10.0, b + off),
                ("scannet_19", "miou", math.nan, a - off),
            ):
                rows.append(("3dssg", scene, task, metric, k, v, variant, "h"))
    return pd.DataFrame(rows, columns=["dataset", "scene", "task", "metric", "k", "value", "variant", "config_hash"])


def test_scene_means_average_over_scenes_per_variant():
    m = scene_means(_metrics())
    got = m.set_index(["variant", "task", "metric", "k"])["value"]
    assert math.isclose(got[("default", "3dssg", "object_recall", 5.0)], 0.65, abs_tol=1e-12)
    assert math.isclose(got[("mwp_off", "3dssg", "object_recall", 10.0)], 0.75, abs_tol=1e-12)
    assert math.isclose(got.loc[("rofa_off", "scannet_19", "miou")].iloc[0], 0.35, abs_tol=1e-12)


def test_paper_numbers_stand_beside_ours_only_for_paper_datasets():
    with_paper = dict(paper_tables(_metrics(), with_paper=True))
    t1 = with_paper["Tab. 1: 3D scene graph (3DSSG protocol)"]
    row = t1[t1["metric"] == "object_recall@5"].iloc[0]
    assert math.isclose(row["ours"], 0.65, abs_tol=1e-12) and row["paper"] == 0.68 and row["scenes"] == 2
    t2 = with_paper["Tab. 2: 3D semantic segmentation (ScanNet protocol)"]
    assert t2.iloc[0]["paper"] == 0.3235
    without = dict(paper_tables(_metrics(), with_paper=False))
    assert "paper" not in without["Tab. 1: 3D scene graph (3DSSG protocol)"].columns


def test_ablation_tables_put_variants_side_by_side_with_deltas_to_default():
    abl = dict(ablation_tables(_metrics()))
    mwp = abl["MWP on/off"].set_index("metric")
    assert list(abl["MWP on/off"].columns) == ["metric", "paper", "default", "mwp_off"]
    assert abl["MWP on/off"].columns.name is None  # no empty 'variant' header cell
    assert mwp.loc["3dssg object_recall@5", "default"] == "0.650"
    # planted: mwp_off = default - 0.1; the paper's mwp_off also lowers object recall@5 (0.65 -> 0.57)
    assert mwp.loc["3dssg object_recall@5", "mwp_off"] == "0.550 (-0.100 ✓)"
    assert mwp.loc["3dssg object_recall@5", "paper"] == "↓"
    assert mwp.loc["scannet_19 miou", "paper"] == "–" and mwp.loc["scannet_19 miou", "mwp_off"] == "0.450 (-0.100)"
    assert list(mwp.index[:2]) == ["3dssg object_recall@10", "3dssg object_recall@5"]  # paper-ablated rows first
    assert "τ_lang" not in abl  # no τ_lang variants in this run


def test_ablation_deltas_compare_signs_with_the_paper():
    m = _metrics()
    up = m["variant"].eq("rofa_off") & m["metric"].eq("object_recall") & m["k"].eq(10.0)
    m.loc[up, "value"] = 0.95  # planted: rofa_off raises object recall@10 where the paper lowers it (0.79 -> 0.75)
    d = ablation_deltas(m).set_index(["variant", "label"])
    r = d.loc[("rofa_off", "3dssg object_recall@10")]
    assert math.isclose(r["delta"], 0.95 - 0.85, abs_tol=1e-12) and r["ours"] == "up" and r["paper"] == "down"
    assert r["agrees"] is False or r["agrees"] == False  # noqa: E712
    assert d.loc[("rofa_off", "3dssg object_recall@5"), "agrees"] == True  # noqa: E712
    assert d.loc[("mwp_off", "scannet_19 miou"), "agrees"] is None  # the paper did not ablate it
    lines = ablation_summary(m)
    assert len(lines) == 2 and lines[1].startswith("ROFA on/off: partly as the paper's (1/2 metrics) — rofa_off 3dssg "
                                                   "object_recall@10 +0.100 vs paper -0.040 ✗")
    assert lines[0].startswith("MWP on/off: moves as the paper's (2/2 metrics)")
    assert direction(0.004) == "none" and direction(-0.006) == "down"


def test_markdown_tables_show_missing_values_as_dashes():
    md = markdown(pd.DataFrame({"m": ["a"], "v": [float("nan")]}))
    assert md.splitlines()[2] == "| a | – |"


def test_timing_table_orders_stages_and_sums_seconds():
    t = pd.DataFrame(
        {"stage": ["lift", "prune", "prune"], "seconds": [1.0, 2.0, 4.0], "peak_rss_mb": [10.0, 30.0, 20.0], "n_gaussians": [1, 1, 1], "n_views": [1, 1, 1]}
    )
    tt = timing_table(t)
    assert tt["stage"].tolist() == ["prune", "lift"]
    assert tt.iloc[0]["total_s"] == 6.0 and tt.iloc[0]["mean_s"] == 3.0 and tt.iloc[0]["max_peak_rss_mb"] == 30.0


def test_write_report_writes_markdown_csv_and_a_self_contained_html(tmp_path):
    m = _metrics()
    A.write_artifact(tmp_path, "metrics", m)
    t = pd.DataFrame(
        {
            "stage": ["prune", "hierarchy"] * 2,
            "seconds": [1.0, 2.0, 1.5, 2.5],
            "peak_rss_mb": [100.0, 200.0, 110.0, 210.0],
            "n_gaussians": np.array([10] * 4, np.int64),
            "n_views": np.array([2] * 4, np.int32),
            "dataset": ["3dssg"] * 4,
            "scene": ["s0", "s0", "s1", "s1"],
            "variant": ["default"] * 4,
        }
    )
    A.write_artifact(tmp_path, "timings", t)
    f = pd.DataFrame([["r", "3dssg", "s2", "default", "load", "PlyError", "s2.ply: truncated"]], columns=[c.name for c in A.SCHEMAS["failures"]])
    A.write_artifact(tmp_path, "failures", f)
    (tmp_path / "run.json").write_text(json.dumps({"run_id": "r", "dataset": "3dssg", "scenes": ["s0", "s1", "s2"], "variants": {"default": []}, "n_specs": 3, "n_failed": 1}))
    html_path = write_report(tmp_path)
    html = html_path.read_text()
    assert "0.680" in html and "s2.ply: truncated" in html  # paper number and the failure reason
    imgs = re.findall(r"src='data:image/png;base64,([A-Za-z0-9+/=]+)'", html)
    assert len(imgs) == 3 and all(base64.b64decode(i)[:8] == b"\x89PNG\r\n\x1a\n" for i in imgs)
    assert "src='http" not in html and "href='http" not in html  # nothing external
    assert "<h2>Ablations at a glance</h2>" in html and html.index("at a glance") < html.index("Tab. 1")
    abl = html[html.index("<h2>Ablation: MWP on/off</h2>") :]
    heads = re.findall(r"<th>([^<]*)</th>", abl[: abl.index("</thead>")])
    assert heads == ["metric", "paper", "default", "mwp_off"]  # no empty 'variant' cell first
    assert "<b class='ok'>✓</b>" in abl
    md = (tmp_path / "benchmark.md").read_text()
    assert "## Tab. 1: 3D scene graph (3DSSG protocol)" in md and "| 3dssg | object_recall@5 | 0.650 | 2 | 0.680 |" in md
    csvs = sorted(p.name for p in (tmp_path / "tables").glob("*.csv"))
    assert "ablation_mwp_on_off.csv" in csvs and "failures.csv" in csvs
    assert sorted(p.name for p in (tmp_path / "plots").glob("*.png")) == ["per_scene.png", "recall_curves.png", "timings.png"]
