"""One scene end to end: run the stages of :mod:`relags.stages`, in-process or one at a time.

:func:`run_stage` wraps any stage with the cache check (outputs whose file metadata carry this
stage's key are kept, :mod:`relags.manifest`), reuse from a donor folder, timing and peak-memory
measurement, the atomic Parquet writes and the manifest update. :func:`process_scene` runs every
stage in-process; the flows in ``flows/`` run the same :func:`run_stage` for each stage of a
(scene, variant) inside one Prefect task, so there is one copy of the stage code.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from relags import artifacts as A
from relags.config import RunConfig
from relags.context import SceneOutputs, StageContext
from relags.datasets.base import SceneInputs
from relags.errors import one_line
from relags.manifest import is_cached, read_manifest, scene_manifest, stage_keys, write_config, write_manifest
from relags.peak_memory import PeakMemory
from relags.stages import STAGE_NAMES, Stage, StageView, get_stage


@dataclass(frozen=True)
class StageRecord:
    """What a stage run reports (small: no arrays).

    Attributes:
        scene: scene name.
        stage: stage name.
        key: the stage's cache key.
        action: 'ran', 'cached' (outputs current) or 'reused' (copied from a donor folder).
        seconds: wall time of the work and of writing its artifacts (0 unless it ran).
        peak_rss_mb: peak resident memory during the stage, MiB (0 when cached).
        rows: rows written per artifact.
        paths: artifact paths written.
    """

    scene: str
    stage: str
    key: str
    action: str
    seconds: float
    peak_rss_mb: float
    rows: Mapping[str, int]
    paths: tuple[str, ...]


def _write_outputs(ctx: StageContext, st: Stage, key: str, frames: dict[str, pd.DataFrame]) -> list[str]:
    man = scene_manifest(ctx)
    paths = []
    for name, df in frames.items():
        prev_stages = {}
        if ctx.out is not None:
            old = A.read_meta(A.artifact_path(ctx.out, name)) or {}
            keys = stage_keys(ctx)
            # keep the keys of earlier stages whose columns this update carries forward
            prev_stages = {s: k for s, k in old.get("stages", {}).items() if keys.get(s) == k and s != st.name}
        meta = {"config_hash": man["config_hash"], "input_hashes": man["input_hashes"], "stages": {**prev_stages, st.name: key}}
        ctx.frames[name] = df
        if ctx.out is not None:
            paths.append(str(A.write_artifact(ctx.out, name, df, meta)))
    return paths


def run_stage(ctx: StageContext, name: str, force: bool = False) -> StageRecord:
    """Run one stage for one scene, or skip it when its outputs are current.

    Args:
        ctx: the scene's context (``ctx.out`` None: compute in memory only, write nothing).
        name: stage name (one of ``STAGE_NAMES``).
        force: recompute even when cached.

    Returns:
        A :class:`StageRecord`. The manifest and ``timings.parquet`` in ``ctx.out`` are updated.

    Raises:
        Whatever the stage raises (InputError for bad input); the manifest then records the
        stage as failed with a one-line reason.
    """
    st = get_stage(name)
    write_config(ctx)
    key = stage_keys(ctx, upto=name)[name]
    man = scene_manifest(ctx)
    if not force and is_cached(ctx, st, key):
        man["stages"][name] = {**man["stages"][name], "action": "cached"}
        _save_manifest(ctx)
        return StageRecord(ctx.scene_name, name, key, "cached", 0.0, 0.0, {}, ())
    if not force and ctx.out is not None:
        rec = _reuse_from_donor(ctx, st, key)
        if rec is not None:
            return rec
    t0 = time.perf_counter()
    try:
        with PeakMemory() as mem:
            frames = st.run(StageView(ctx, st))
    except Exception as e:
        man["stages"][name] = {"status": "failed", "key": key, "action": "failed", "error": type(e).__name__, "reason": one_line(e)}
        man["status"] = "failed"
        _save_manifest(ctx)
        raise
    paths = _write_outputs(ctx, st, key, frames)
    seconds = time.perf_counter() - t0  # the stage's work and the writing of its artifacts
    rows = {k: int(len(v)) for k, v in frames.items()}
    man["stages"][name] = {"status": "done", "key": key, "action": "ran", "seconds": seconds, "peak_rss_mb": mem.peak_mb, "rows": rows}
    if name == "load":
        man["n_gaussians"], man["n_views"] = ctx.scene().n, len(ctx.cameras())
    _write_timings(ctx)
    _save_manifest(ctx)
    return StageRecord(ctx.scene_name, name, key, "ran", seconds, mem.peak_mb, rows, tuple(paths))


def _reuse_from_donor(ctx: StageContext, st: Stage, key: str) -> StageRecord | None:
    """Copy a stage's outputs from a donor folder whose same stage finished with the same key."""
    man = scene_manifest(ctx)
    for donor in ctx.donors:
        dm = read_manifest(donor)
        entry = (dm or {}).get("stages", {}).get(st.name, {})
        if entry.get("key") != key or entry.get("status") != "done":
            continue
        if not all(A.artifact_has_stage(donor, n, st.name, key) for n in st.writes):
            continue
        keys = stage_keys(ctx)
        paths = []
        for n in st.writes:
            old = A.read_meta(A.artifact_path(donor, n)) or {}
            stages = {s: k for s, k in old.get("stages", {}).items() if keys.get(s) == k}
            meta = {"config_hash": man["config_hash"], "input_hashes": man["input_hashes"], "stages": stages}
            paths.append(str(A.copy_artifact(donor, ctx.out, n, meta)))
            ctx.frames.pop(n, None)
        man["stages"][st.name] = {"status": "done", "key": key, "action": "reused", "seconds": 0.0, "peak_rss_mb": 0.0,
                                  "rows": entry.get("rows", {}), "reused_from": str(donor)}  # fmt: skip
        if st.name == "load":
            man["n_gaussians"], man["n_views"] = dm.get("n_gaussians", 0), dm.get("n_views", 0)
        _write_timings(ctx)
        _save_manifest(ctx)
        return StageRecord(ctx.scene_name, st.name, key, "reused", 0.0, 0.0, dict(entry.get("rows", {})), tuple(paths))
    return None


def _timings_frame(ctx: StageContext) -> pd.DataFrame:
    man = scene_manifest(ctx)
    rows = [
        {"stage": s, "seconds": float(v["seconds"]), "peak_rss_mb": float(v["peak_rss_mb"])}
        for s, v in man["stages"].items()
        if v.get("status") == "done" and "seconds" in v
    ]
    df = pd.DataFrame(rows, columns=["stage", "seconds", "peak_rss_mb"])
    df["n_gaussians"] = np.int64(man.get("n_gaussians", 0))
    df["n_views"] = np.int32(man.get("n_views", 0))
    return df


def _write_timings(ctx: StageContext) -> None:
    df = _timings_frame(ctx)
    ctx.frames["timings"] = df
    if ctx.out is not None:
        man = scene_manifest(ctx)
        A.write_artifact(ctx.out, "timings", df, {"config_hash": man["config_hash"]})


def _save_manifest(ctx: StageContext) -> None:
    if ctx.out is None:
        return
    man = scene_manifest(ctx)
    statuses = [man["stages"].get(s, {}).get("status") for s in ctx.memo.get("planned", STAGE_NAMES)]
    if any(s == "failed" for s in statuses):
        man["status"] = "failed"
    elif all(s == "done" for s in statuses):
        man["status"] = "complete"
    else:
        man["status"] = "running"
    write_manifest(ctx.out, man)


def make_context(
    inputs: SceneInputs,
    cfg: RunConfig,
    out: str | Path | None = None,
    *,
    dataset: str | None = None,
    variant: str = "default",
    stages: Sequence[str] = STAGE_NAMES,
    donors: Sequence[str | Path] = (),
) -> StageContext:
    """A fresh :class:`StageContext` for one scene (``stages``: the stages this run plans;
    ``donors``: folders of the same scene under other configs whose matching stages are reused)."""
    from relags.encoder_fit import resolve_auto

    cfg = resolve_auto(cfg, inputs.language)  # encoder 'auto' -> the features' own, before any key is computed
    ctx = StageContext(inputs, cfg, None if out is None else Path(out), dataset or inputs.ref.dataset, variant)
    ctx.donors = tuple(Path(d) for d in donors)
    ctx.memo["planned"] = tuple(stages)
    return ctx


HIERARCHY_STAGES = ("load", "prune", "hierarchy", "lift")
"""The stages ``relags hierarchy`` runs: everything up to the scene graph."""


@dataclass(frozen=True)
class SceneResult:
    """The result of :func:`process_scene`.

    Attributes:
        records: one StageRecord per stage, in order.
        frames: artifact name -> frame (those this run produced or read).
        outputs: the in-memory objects (None for stages that were cached and not reloaded).
        manifest: the manifest dict (as written when ``out`` was given).
    """

    records: tuple[StageRecord, ...]
    frames: Mapping[str, pd.DataFrame]
    outputs: SceneOutputs
    manifest: Mapping[str, Any]


def process_scene(
    inputs: SceneInputs,
    cfg: RunConfig | None = None,
    out: str | Path | None = None,
    *,
    force: bool = False,
    dataset: str | None = None,
    variant: str = "default",
    evaluate: bool | None = None,
    stages: Sequence[str] | None = None,
) -> SceneResult:
    """Run one scene end to end in-process: load, prune, hierarchy, lift, graph (and evaluate).

    Args:
        inputs: the scene's input paths (``relags.datasets.<name>.load_inputs``).
        cfg: the run config (defaults: the paper's values).
        out: folder for the artifacts and ``manifest.json``; None keeps everything in memory.
        force: recompute stages whose outputs are current.
        dataset: dataset name for the metrics (default: ``inputs.ref.dataset``).
        variant: variant name recorded in the metrics.
        evaluate: run the evaluate stage (default: when the scene has ground truth).
        stages: run only these stages, in this order (default: all, evaluate as ``evaluate`` says);
            ``relags hierarchy`` runs ``HIERARCHY_STAGES``.

    Returns:
        A :class:`SceneResult`.
    """
    cfg = cfg or RunConfig()
    if evaluate is None:
        evaluate = bool(inputs.gt)
    names = tuple(stages) if stages is not None else STAGE_NAMES if evaluate else STAGE_NAMES[:-1]
    ctx = make_context(inputs, cfg, out, dataset=dataset, variant=variant, stages=names)
    records = tuple(run_stage(ctx, n, force=force) for n in names)
    return SceneResult(records, dict(ctx.frames), ctx.outputs(), dict(scene_manifest(ctx)))
