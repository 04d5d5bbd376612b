"""Reruns that cost nothing: no Prefect, no Dask, no rewritten run folder, no redrawn report."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from flows.plan import build_plan
from flows.rerun import current_records
from procs import ROOT, base_env
from relags import artifacts as A
from relags import manifest as M
from relags.report.cache import KEY_FILE, report_key, write_report_cached
from tiny_synth import OVERRIDES, VARIANTS

# the CLI, then a check that it never imported the orchestration engines
RELAGS_NO_ENGINES = [sys.executable, "-c", "import sys; from flows.cli import main; rc = main(); "
                     "assert not {'prefect', 'distributed', 'dask'} & set(sys.modules), 'engine imported'; sys.exit(rc)"]  # fmt: skip


@pytest.fixture()
def computed_out(reference, tmp_path) -> Path:
    """A copy of the reference run's per-scene outputs: every stage of the plan is current."""
    out = tmp_path / "out"
    shutil.copytree(Path(reference.run_dir).parents[1], out, ignore=shutil.ignore_patterns("runs"))
    return out


def _cmd(tiny_root: Path, out: Path) -> list[str]:
    return RELAGS_NO_ENGINES + ["benchmark", "--dataset", "synthetic", "--root", str(tiny_root), "--out", str(out), "--run-id", "again",
                                "--variants", "default", "--variants", "rofa_off", "--no-progress", "--no-report", "--set", OVERRIDES[0]]  # fmt: skip


def test_a_rerun_with_nothing_to_compute_starts_no_engine_and_then_leaves_its_run_folder_alone(reference, computed_out, tiny_root):
    env = base_env()
    first = subprocess.run(_cmd(tiny_root, computed_out), cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr[-3000:]
    assert "nothing to compute: every stage of the 2 scene runs is current (no Prefect, no Dask)" in first.stdout
    run = computed_out / "runs" / "again"
    info = json.loads((run / "run.json").read_text())
    assert (info["executor"], info["stages_ran"], info["stages_cached"]) == ("cached", 0, 12)
    assert A.artifact_path(run, "metrics").read_bytes() == A.artifact_path(reference.run_dir, "metrics").read_bytes()
    before = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in run.iterdir()}
    manifests = {p: p.stat().st_mtime_ns for p in computed_out.rglob("manifest.json")}
    second = subprocess.run(_cmd(tiny_root, computed_out), cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert second.returncode == 0, second.stderr[-3000:]
    assert {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in run.iterdir()} == before  # not even rewritten
    assert {p: p.stat().st_mtime_ns for p in computed_out.rglob("manifest.json")} == manifests


def test_a_rerun_without_a_run_id_answers_with_the_run_folder_that_holds_its_results(reference, computed_out, tiny_root):
    # a scheduled job rerun with nothing to compute: no new run folder, no new report
    env = base_env()
    named = _cmd(tiny_root, computed_out)
    clock = named[: named.index("--run-id")] + named[named.index("--run-id") + 2 :]
    first = subprocess.run(named, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr[-3000:]
    before = {p.name: p.stat().st_mtime_ns for p in (computed_out / "runs" / "again").iterdir()}
    second = subprocess.run(clock, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert second.returncode == 0, second.stderr[-3000:]
    assert "run again holds these results" in second.stdout
    assert [d.name for d in (computed_out / "runs").iterdir()] == ["again"]
    assert {p.name: p.stat().st_mtime_ns for p in (computed_out / "runs" / "again").iterdir()} == before
    # other results (one variant fewer): a new folder
    fewer = clock[: clock.index("--variants")] + clock[clock.index("--variants") + 4 :]
    third = subprocess.run(fewer, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert third.returncode == 0, third.stderr[-3000:]
    assert "holds these results" not in third.stdout and len(list((computed_out / "runs").iterdir())) == 2


def test_one_missing_output_makes_the_plan_need_computing(computed_out, tiny_root):
    plan = build_plan("synthetic", tiny_root, computed_out, None, VARIANTS, overrides=OVERRIDES)
    records = current_records(plan)
    assert records is not None and [r.action for r in records] == ["cached"] * 12
    A.artifact_path(computed_out / "variants" / "rofa_off" / "synthetic" / "scene_000", "edges").unlink()
    assert current_records(plan) is None


def test_the_report_is_redrawn_only_when_what_it_shows_changed(reference, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(Path(reference.run_dir).parents[1], out)
    run = out / "runs" / Path(reference.run_dir).name
    info = json.loads((run / "run.json").read_text())
    (run / "run.json").write_text(json.dumps({**info, "out": str(out)}, indent=2))  # the copy's scenes
    html, redrawn = write_report_cached(run)
    assert redrawn and html.is_file() and (run / KEY_FILE).read_text().strip() == report_key(run)
    stamp = html.stat().st_mtime_ns
    assert write_report_cached(run) == (html, False) and html.stat().st_mtime_ns == stamp
    key, text = report_key(run), (run / "run.json").read_text()
    (run / "run.json").write_text(text.replace('"n_failed": 0', '"n_failed": 1'))
    assert report_key(run) != key  # the header shows it
    (run / "run.json").write_text(text)
    assert report_key(run) == key
    scene = out / "synthetic" / "scene_000"  # the gallery draws it: its stage keys are part of the key
    man = M.read_manifest(scene)
    M.write_manifest(scene, {**man, "stages": {**man["stages"], "graph": {**man["stages"]["graph"], "key": "0" * 16}}})
    assert report_key(run) != key
    M.write_manifest(scene, man)
    assert report_key(run) == key
