"""One scene as a chain of tasks, and the single-scene flow.

:func:`submit_scene` submits the stages of one (scene, variant) as one :func:`~flows.tasks.chain_task`
per segment (consecutive stages; the whole chain unless another variant waits for one of its
stages, see :func:`flows.plan.segments`), each segment waiting for the one before; the benchmark and
annotate flows call it for every scene and variant so that scenes fan out across the Dask workers
while each scene's stages stay in order. A segment holding a stage that rasterises asks Dask for
``resources={"GPU": 1}`` when the scene runs with ``render.device=cuda``.
"""

from __future__ import annotations

import contextlib
from typing import Sequence

from prefect import flow
from prefect.futures import PrefectFuture

from flows.tasks import SceneSpec, chain_task
from relags.pipeline import StageRecord
from relags.stages import get_stage


def gpu_annotation(spec: SceneSpec, stages: str | Sequence[str]):
    """``dask.annotate(resources={"GPU": 1})`` when any of ``stages`` rasterises on cuda."""
    names = (stages,) if isinstance(stages, str) else tuple(stages)
    if any(n != "export" and get_stage(n).gpu for n in names) and spec.cfg.render.device.startswith("cuda"):
        import dask

        return dask.annotate(resources={"GPU": 1})
    return contextlib.nullcontext()


def submit_scene(
    spec: SceneSpec,
    force: bool = False,
    parts: Sequence[tuple[str, ...]] | None = None,
    after: dict[int, list] | None = None,
) -> list[tuple[tuple[str, ...], PrefectFuture]]:
    """Submit ``spec``'s stages as chain tasks, one per segment; returns (stages, future) in order.

    Args:
        spec: the scene and variant.
        force: recompute cached stages.
        parts: the segments (default: one segment of ``spec.stages``).
        after: segment index -> further futures it waits for (the segments of donor variants
            holding stages with the same cache key, whose outputs it then reuses).
    """
    out: list[tuple[tuple[str, ...], PrefectFuture]] = []
    for k, names in enumerate(parts or [tuple(spec.stages)]):
        with gpu_annotation(spec, names):
            fut = chain_task.submit(spec, tuple(names), force, wait_for=[f for _, f in out[-1:]] + list((after or {}).get(k, ())))
        out.append((tuple(names), fut))
    return out


@flow(name="relags-scene", log_prints=False)
def scene_flow(spec: SceneSpec, force: bool = False) -> list[StageRecord]:
    """Run one scene's stages under Prefect (one chain task in this process's task runner)."""
    return [r for _, f in submit_scene(spec, force) for r in f.result().records]
