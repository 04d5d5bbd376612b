"""The benchmark and annotate flows: a plan's (scene, variant) chains fanned out on Dask, then collected.

:func:`run_plan` runs a plan (:mod:`flows.plan`) in-process (:func:`flows.execute.run_in_process`)
or as a Prefect flow on a Dask cluster: ``relags-benchmark``, or ``relags-annotate`` when each chain
ends with the annotation export, two flows over one body. Every (scene, variant) runs its stages
in order in chain tasks (cut only where another variant reuses a stage,
:func:`flows.plan.plan_segments`); the flow isolates failures (one row per failed scene with the
stage and a one-line reason) and :func:`flows.collect.collect_run` writes ``<out>/runs/<run_id>/``.
A run holds ``<out>/.relags.lock`` (:func:`flows.execute.output_lock`).
"""

from __future__ import annotations

import dataclasses
import logging
import time
from typing import Mapping, Sequence

from flows.collect import RunSummary, collect_run
from flows.execute import output_lock, run_in_process
from flows.retry import StageFailed
from flows.plan import BenchmarkPlan, Failure, plan_segments
from flows.spec import SceneSpec
from relags import manifest as M
from relags.errors import one_line

log = logging.getLogger(__name__)

FLOW_NAMES = {False: "relags-benchmark", True: "relags-annotate"}
"""The Prefect flow of a run without / with the annotation export."""


def _failure_of(spec: SceneSpec, parts) -> Failure | None:
    """The failure of a (scene, variant) from its chain tasks' states (None when all completed)."""
    for names, fut in parts:
        state = fut.state
        if state.is_completed():
            continue
        exc = fut.result(raise_on_failure=False) if state.is_failed() or state.is_crashed() else None
        if isinstance(exc, StageFailed):
            return Failure(spec.dataset, spec.scene, spec.variant, exc.stage, exc.error, exc.reason)
        stage = _first_unfinished(spec, names)
        if isinstance(exc, BaseException):
            return Failure(spec.dataset, spec.scene, spec.variant, stage, type(exc).__name__, one_line(exc))
        return Failure(spec.dataset, spec.scene, spec.variant, stage, state.name, " ".join((state.message or state.name).split()))
    return None


def _first_unfinished(spec: SceneSpec, names: Sequence[str]) -> str:
    """The first of ``names`` that the scene's manifest does not record as done (a crashed or
    retried-out task does not say which of its stages it was running)."""
    man = M.read_manifest(spec.out) or {}
    for n in names:
        if n == "export" or man.get("stages", {}).get(n, {}).get("status") != "done":
            return n
    return names[0]


def _benchmark_body(plan: BenchmarkPlan, force: bool, progress, export: bool = False) -> tuple[list, list]:
    from prefect.futures import as_completed

    from flows.preprocess import preprocess_missing
    from flows.scene_flow import submit_scene

    plan = preprocess_missing(plan, submit=True)  # the preprocess stage: images fan out on the workers first
    parts, waits = plan_segments(plan, export)
    chains: dict[int, list] = {}
    for i, spec in enumerate(plan.specs):
        after = {k: [chains[j][kj][1] for j, kj in deps] for k, deps in waits.get(i, {}).items()}
        chains[i] = submit_scene(spec, force, parts[i], after)
    owner = {id(f): (i, names) for i, fs in chains.items() for names, f in fs}
    for fut in as_completed([f for fs in chains.values() for _, f in fs]):
        if progress:
            i, names = owner[id(fut)]
            progress(plan.specs[i], names[-1], None, len(names))
    records, failures = [], list(plan.failures)
    for i, parts_i in chains.items():
        for _, f in parts_i:  # as_completed may yield before the final state has been reported
            f.wait()
        fail = _failure_of(plan.specs[i], parts_i)
        if fail:
            failures.append(fail)
        records += [r for _, f in parts_i if f.state.is_completed() for r in f.result().records]
    return records, failures


_PROGRESS: dict[str, object] = {}
"""run id -> progress callback of the run in flight (kept out of the flow's parameters and closure:
Prefect ships the flow object and its parameters to the workers, and a callback holds locks)."""


def _progress_of(run_id: str):
    # a function, not the dict: Prefect pickles the flow function by value, with the globals it names
    return _PROGRESS.get(run_id)


_PLANS: dict[str, BenchmarkPlan] = {}
"""run id -> the plan of the run in flight. The flow takes the run id, not the plan: Prefect
stores, shows and serialises a flow's parameters with every task it submits, and builds a schema
from their types, which for a plan of many scenes costs seconds and shows the user a blob."""


def _plan_of(run_id: str) -> BenchmarkPlan:
    return _PLANS[run_id]


def _benchmark_flow_fn(run_id, dataset, scenes, force=False, export=False):
    """Fan the run's (scene, variant) chains out on the task runner; returns (records, failures).

    Parameters (what the Prefect UI shows): the run id, the dataset, the number of (scene,
    variant) runs, ``force`` and ``export``; the plan itself is looked up by run id."""
    return _benchmark_body(_plan_of(run_id), force, _progress_of(run_id), export)


def __getattr__(name: str):
    """``benchmark_flow`` and ``annotate_flow``, the Prefect flows ``relags-benchmark`` and
    ``relags-annotate``, made on first use: importing Prefect costs seconds that planning and a
    rerun with nothing to compute do not need."""
    export = {"benchmark_flow": False, "annotate_flow": True}.get(name)
    if export is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    from prefect import flow

    globals()[name] = f = flow(name=FLOW_NAMES[export], log_prints=False, validate_parameters=False)(_benchmark_flow_fn)
    return f


def run_benchmark_flow(
    plan: BenchmarkPlan, task_runner, force: bool = False, progress=None, info: Mapping | None = None, export: bool = False
) -> RunSummary:
    """Run the plan as the Prefect flow ``relags-benchmark`` (``relags-annotate`` with ``export``)
    on ``task_runner`` and collect it into the run folder."""
    from flows import benchmark as this

    base = this.annotate_flow if export else this.benchmark_flow
    f = base.with_options(task_runner=task_runner, flow_run_name=f"{plan.dataset}-{plan.run_id}")
    with output_lock(plan):
        _PROGRESS[plan.run_id], _PLANS[plan.run_id] = progress, plan
        t0 = time.perf_counter()
        try:
            records, failures = f(plan.run_id, plan.dataset, len(plan.specs), force, export)
        finally:
            _PROGRESS.pop(plan.run_id, None)
            _PLANS.pop(plan.run_id, None)
        return collect_run(plan, records, failures, time.perf_counter() - t0, {"executor": "prefect-dask", **dict(info or {})})


def _quiet() -> None:
    """Prefect's and Dask's INFO chatter off the console (the progress bar says what happens)."""
    if not log.isEnabledFor(logging.INFO):
        for name in ("prefect", "distributed", "prefect.flow_runs", "prefect.task_runs", "prefect.task_runner.dask"):
            logging.getLogger(name).setLevel(logging.WARNING)


def run_plan(
    plan: BenchmarkPlan,
    *,
    workers: int | None = None,
    address: str | None = None,
    slurm: bool = False,
    in_process: bool = False,
    force: bool = False,
    show_progress: bool = True,
    echo=None,
    export: bool = False,
) -> RunSummary:
    """Run a plan in-process or as the Prefect flow on a Dask cluster, with a progress bar.

    Args:
        plan: from :func:`flows.plan.build_plan`.
        workers: local workers (one per core when None).
        address: an existing Dask scheduler.
        slurm: a dask-jobqueue SLURM cluster.
        in_process: no Prefect, no Dask: one scene after another here.
        force: recompute cached stages.
        show_progress: draw the rich progress bar (stderr).
        echo: ``echo(line)`` for status lines (the Dask dashboard address); logging when None.
        export: also write each scene's annotations (the annotate flow).
    """
    from flows.logs import run_log
    from flows.rerun import current_records, previous_run

    t0 = time.perf_counter()
    cached = None if (in_process or force or export) else current_records(plan)
    prior = None if cached is None or plan.named else previous_run(plan, plan.failures)
    if prior:  # an earlier run folder holds these results: answer with it, touch nothing (not even a log)
        return _collect_cached(dataclasses.replace(plan, run_id=prior), cached, t0, echo, f"; run {prior} holds these results")
    with run_log(plan.run_dir):  # every record of the run lands in <run>/relags.log, whatever the console shows
        return _run_plan(plan, workers, address, slurm, in_process, force, show_progress, echo, export, cached, t0)


def _collect_cached(plan: BenchmarkPlan, cached, t0: float, echo, why: str) -> RunSummary:
    """Collect a plan with nothing to compute (``cached``: its records) into its run folder."""
    (echo or log.info)(f"nothing to compute: every stage of the {len(plan.specs)} scene runs is current{why}")
    with output_lock(plan):
        return collect_run(plan, cached, plan.failures, time.perf_counter() - t0, {"executor": "cached"})


def _run_plan(plan, workers, address, slurm, in_process, force, show_progress, echo, export, cached, t0) -> RunSummary:
    from flows.logs import is_quiet, quiet_console
    from flows.progress import StageProgress
    from flows.runner import dask_cluster, ensure_api_server, prefect_environment, task_runner, warm_workers

    say = echo or log.info
    total = sum(len(s.stages) + export for s in plan.specs)
    if cached is not None:
        return _collect_cached(plan, cached, t0, echo, " (no Prefect, no Dask)")
    if in_process:
        with StageProgress(total, show_progress) as bar:
            return run_in_process(plan, force, bar.tick, export)
    prefect_environment()
    api = ensure_api_server()
    gpu = any(s.cfg.render.device.startswith("cuda") for s in plan.specs)
    with dask_cluster(workers, address, slurm, gpu=gpu) as info:
        _quiet()
        if is_quiet():
            quiet_console()  # Prefect may have put its own console handler on the root logger
        say(f"Dask dashboard: {info.dashboard or 'n/a'} (scheduler {info.address}, {info.workers} workers)")
        if info.workers:
            cfgs = [s.cfg for s in plan.specs]
            warm_workers(info, tuple(sorted({c.encoder.text for c in cfgs} | {c.encoder.predicate for c in cfgs})))
        with StageProgress(total, show_progress) as bar:
            return run_benchmark_flow(
                plan,
                task_runner(info),
                force,
                bar.tick,
                {"cluster": info.kind, "workers": info.workers, "dashboard": info.dashboard, "prefect_api": api},
                export,
            )
