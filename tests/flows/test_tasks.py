"""Stage tasks: only transient faults are retried; bad input fails at once."""

from __future__ import annotations

import errno

import pytest

import flows.tasks as T
from relags.errors import PlyError


def test_only_network_timeouts_and_busy_resources_count_as_transient():
    assert T.is_transient(TimeoutError()) and T.is_transient(ConnectionResetError())
    assert T.is_transient(OSError(errno.EBUSY, "busy"))
    assert not T.is_transient(OSError(errno.ENOENT, "missing"))
    assert not T.is_transient(PlyError("a.ply", "truncated"))
    assert not T.is_transient(ValueError("bug"))


@pytest.mark.parametrize(
    ("error", "calls", "completed"),
    [(TimeoutError("slow disk"), 2, True), (PlyError("scene.ply", "truncated"), 1, False)],
)
def test_a_stage_task_retries_a_transient_error_but_not_bad_input(prefect_api, monkeypatch, tiny_root, tmp_path, error, calls, completed):
    from prefect import flow

    from flows.benchmark import build_plan

    seen = []

    def flaky(ctx, name, force=False):
        seen.append(name)
        if len(seen) == 1:
            raise error
        return "done"

    monkeypatch.setattr(T, "run_stage", flaky)
    monkeypatch.setattr(T.stage_task, "retry_delay_seconds", 0)
    spec = build_plan("synthetic", tiny_root, tmp_path, stages=("load",)).specs[0]

    @flow
    def one():
        fut = T.stage_task.submit(spec, "load")
        fut.wait()
        return fut.state.is_completed()  # a plain bool: returning a Failed state would fail the flow

    assert one() == completed and len(seen) == calls


def test_rasterising_stages_ask_dask_for_a_gpu_only_when_the_device_is_cuda(tiny_root, tmp_path):
    import dask

    from flows.benchmark import build_plan
    from flows.scene_flow import _gpu_annotation

    cpu = build_plan("synthetic", tiny_root, tmp_path).specs[0]
    cuda = build_plan("synthetic", tiny_root, tmp_path / "c", overrides=("render.device=cuda",)).specs[0]
    with _gpu_annotation(cuda, "hierarchy"):
        assert dask.get_annotations() == {"resources": {"GPU": 1}}
    for spec, stage in ((cuda, "graph"), (cuda, "evaluate"), (cpu, "prune")):
        with _gpu_annotation(spec, stage):
            assert "resources" not in dask.get_annotations()
