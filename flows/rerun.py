"""Reruns that cost nothing: a plan whose every stage is current runs without Prefect or Dask, and a
run folder that already holds exactly these results is left as it is.

- :func:`current_records`: every stage of every (scene, variant) would be skipped as cached
  (:func:`relags.pipeline.stage_is_current`); the run then only collects the run folder, instead
  of starting an API server, a cluster and its workers.
- :func:`results_key`: a hash of what a run folder is made of (the plan's identity, every scene's
  stage keys and the bytes of its ``metrics.parquet`` and ``timings.parquet``, the failures). It
  is stored in ``run.json``; a rerun that computed nothing and finds the same key there leaves the
  folder untouched, so its report stays current too (:func:`relags.report.cache.write_report_cached`).
- :func:`previous_run`: a plan with nothing to compute and a clock-made run id answers with the
  newest earlier run folder that holds exactly its results, instead of a new folder and a new report.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Sequence

from relags import artifacts as A
from relags import manifest as M
from relags import hashing as H
from relags.manifest import stage_is_current, stage_keys
from relags.pipeline import StageRecord


def current_records(plan) -> list[StageRecord] | None:
    """One 'cached' record per stage of ``plan`` (a :class:`flows.benchmark.BenchmarkPlan`) when
    every stage of every (scene, variant) is current; None as soon as one needs computing."""
    records = []
    for spec in plan.specs:
        ctx = spec.context()
        for name in spec.stages:
            if not stage_is_current(ctx, name):
                return None
            records.append(StageRecord(spec.scene, name, stage_keys(ctx, upto=name)[name], "cached", 0.0, 0.0, {}, ()))
    return records


def _file_hash(path: Path) -> str | None:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    except FileNotFoundError:
        return None


def _result_rows(plan) -> list:
    """Per (scene, variant): label, folder, done stage keys, metrics/timings file hashes."""
    rows = []
    for s in plan.specs:
        man = M.read_manifest(s.out) or {}
        keys = {k: v.get("key") for k, v in sorted(man.get("stages", {}).items()) if v.get("status") == "done"}
        files = {n: _file_hash(A.artifact_path(s.out, n)) for n in ("metrics", "timings")}
        rows.append([s.label, str(s.out), keys, files])
    return rows


def results_key(plan, failures: Sequence, rows: list | None = None) -> str:
    """Hash of the results a run folder of ``plan`` holds (see the module docstring; ``rows``:
    :func:`_result_rows` of ``plan`` when already read)."""
    rows = _result_rows(plan) if rows is None else rows
    ident = {"run_id": plan.run_id, "dataset": plan.dataset, "root": str(plan.root), "out": str(plan.out)}
    return H.hash_json({**ident, "variants": {k: list(v) for k, v in plan.variants.items()}, "rows": rows,
                        "failures": sorted([f.scene, f.variant, f.stage, f.error, f.reason] for f in failures)})  # fmt: skip


def unchanged_run(run_dir: Path, key: str) -> dict | None:
    """The ``run.json`` of ``run_dir`` when it is a finished run with results ``key`` (else None)."""
    try:
        info = json.loads((run_dir / "run.json").read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(info, dict) or info.get("results_key") != key:
        return None
    if not all(A.artifact_path(run_dir, n).exists() for n in ("metrics", "timings", "failures")):
        return None
    return info


def previous_run(plan, failures: Sequence) -> str | None:
    """The id of the newest finished run under ``<out>/runs`` whose folder holds exactly the
    results ``plan`` would collect now (its results key computed with that run's id), else None."""
    import dataclasses

    runs = plan.out / "runs"
    if not runs.is_dir():
        return None
    found = sorted(((d / "run.json").stat().st_mtime_ns, d) for d in runs.iterdir() if d.name != plan.run_id and (d / "run.json").is_file())
    rows = _result_rows(plan)  # the same for every candidate: only the run id differs
    for _, d in reversed(found):
        if unchanged_run(d, results_key(dataclasses.replace(plan, run_id=d.name), failures, rows)):
            return d.name
    return None
