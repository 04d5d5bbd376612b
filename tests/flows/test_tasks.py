"""Chain tasks: only transient faults are retried; bad input fails at once, naming the stage."""

from __future__ import annotations

import errno

import pytest

import flows.execute as E
import flows.retry as R
import flows.tasks as T
from relags.errors import PlyError


def test_only_network_timeouts_and_busy_resources_count_as_transient():
    assert R.is_transient(TimeoutError()) and R.is_transient(ConnectionResetError())
    assert R.is_transient(OSError(errno.EBUSY, "busy"))
    assert not R.is_transient(OSError(errno.ENOENT, "missing"))
    assert not R.is_transient(PlyError("a.ply", "truncated"))
    assert not R.is_transient(ValueError("bug"))


def test_rasterising_stages_ask_dask_for_a_gpu_only_when_the_device_is_cuda(tiny_root, tmp_path):
    import dask

    from flows.plan import build_plan
    from flows.scene_flow import gpu_annotation

    cpu = build_plan("synthetic", tiny_root, tmp_path).specs[0]
    cuda = build_plan("synthetic", tiny_root, tmp_path / "c", overrides=("render.device=cuda",)).specs[0]
    with gpu_annotation(cuda, "hierarchy"):
        assert dask.get_annotations() == {"resources": {"GPU": 1}}
    for spec, stage in ((cuda, "graph"), (cuda, "evaluate"), (cpu, "prune")):
        with gpu_annotation(spec, stage):
            assert "resources" not in dask.get_annotations()


@pytest.mark.parametrize(
    ("error", "calls", "completed"),
    [(TimeoutError("slow disk"), 4, True), (PlyError("scene.ply", "truncated"), 2, False)],
)
def test_a_chain_task_names_the_stage_that_failed_and_retries_only_transient_errors(prefect_api, monkeypatch, tiny_root, tmp_path, error, calls, completed):
    from prefect import flow

    from flows.plan import build_plan

    seen = []

    def flaky(ctx, name, force=False):
        seen.append(name)
        if name == "prune" and seen.count("prune") == 1:
            raise error
        return name

    monkeypatch.setattr(E, "run_stage", flaky)  # the one stage loop (flows/execute.py) calls it
    monkeypatch.setattr(T.chain_task, "retry_delay_seconds", 0)
    spec = build_plan("synthetic", tiny_root, tmp_path, stages=("load", "prune")).specs[0]

    @flow
    def one():
        fut = T.chain_task.submit(spec, ("load", "prune"))
        fut.wait()
        exc = None if fut.state.is_completed() else fut.result(raise_on_failure=False)
        return fut.state.is_completed(), exc

    done, exc = one()
    assert done == completed and len(seen) == calls
    if completed:
        assert seen == ["load", "prune", "load", "prune"]  # the retry reruns the chain (real stages would be cached)
    else:
        assert isinstance(exc, T.StageFailed) and (exc.stage, exc.error) == ("prune", "PlyError")
        assert "scene.ply" in exc.reason and "\n" not in exc.reason


def test_a_variant_chain_is_cut_only_where_another_variant_waits_for_it(tiny_root, tmp_path):
    from flows.plan import build_plan, plan_segments
    from tiny_synth import OVERRIDES, VARIANTS

    plan = build_plan("synthetic", tiny_root, tmp_path, None, VARIANTS, overrides=OVERRIDES)
    assert [s.variant for s in plan.specs] == ["default", "rofa_off"]
    parts, waits = plan_segments(plan)
    assert parts[0] == [("load", "prune", "hierarchy"), ("lift", "graph", "evaluate")]
    assert parts[1] == [("load", "prune", "hierarchy", "lift", "graph", "evaluate")]
    assert waits == {1: {0: [(0, 0)]}}  # rofa_off waits for default's load..hierarchy only
    alone = build_plan("synthetic", tiny_root, tmp_path / "a", stages=("load", "prune", "hierarchy"))
    parts, waits = plan_segments(alone, export=True)
    assert parts == {0: [("load", "prune", "hierarchy", "export")]} and waits == {}
