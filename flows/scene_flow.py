"""One scene as a chain of stage tasks, and the single-scene flow.

:func:`submit_scene` submits the stages of one (scene, variant) in order, each waiting for the one
before; the benchmark and annotate flows call it for every scene and variant so that scenes fan
out across the Dask workers while each scene's stages stay in order. Stages that rasterise ask
Dask for ``resources={"GPU": 1}`` when the scene runs with ``render.device=cuda``.
"""

from __future__ import annotations

import contextlib

from prefect import flow
from prefect.futures import PrefectFuture

from flows.tasks import SceneSpec, stage_task
from relags.pipeline import StageRecord, get_stage


def _gpu_annotation(spec: SceneSpec, stage: str):
    if get_stage(stage).gpu and spec.config_obj().render.device.startswith("cuda"):
        import dask

        return dask.annotate(resources={"GPU": 1})
    return contextlib.nullcontext()


def submit_scene(spec: SceneSpec, force: bool = False, after: dict[str, list] | None = None) -> list[PrefectFuture]:
    """Submit ``spec.stages`` as a chain of tasks; returns their futures in stage order.

    Args:
        spec: the scene and variant.
        force: recompute cached stages.
        after: stage -> further futures it waits for (the same stage of a donor variant with the
            same cache key, whose outputs it then reuses instead of recomputing them).
    """
    futures: list[PrefectFuture] = []
    for name in spec.stages:
        with _gpu_annotation(spec, name):
            fut = stage_task.submit(spec, name, force, wait_for=futures[-1:] + list((after or {}).get(name, ())))
        futures.append(fut)
    return futures


@flow(name="relags-scene", log_prints=False)
def scene_flow(spec: SceneSpec, force: bool = False) -> list[StageRecord]:
    """Run one scene's stages under Prefect (in order, in this process's task runner)."""
    return [f.result() for f in submit_scene(spec, force)]
