"""Orchestration benchmark: the synthetic set on 1 and 2 Dask workers, and the flow overhead.

    .venv/bin/python benchmarks/orchestration.py [--scenes 4] [--size small] [--workdir /tmp/relags-bench-flows] [--root DATASET] [--set stage.field=value ...]

Measures, on the same machine in the same run:

- wall time of the benchmark flow with 1 worker and with 2 workers (fresh output folders, so
  every stage runs; numba caches are warmed first so no run pays compilation, and every worker
  imports the stages and loads the text encoder before the flow starts, timed apart);
- the speed-up 1 worker / 2 workers (target ≥ 1.8× on 2 cores);
- the orchestration overhead of the 1-worker run: flow wall time minus the sum of the stage times
  (a stage's time includes writing its artifacts; target < 5 % of the flow's wall time on the
  small scenes, the default), and for 2 workers wall − Σ stages / 2;
- the same plan run in-process (no Prefect, no Dask, the same stage loop) in a fresh folder, for
  the stage loop's own bookkeeping (wall − Σ stages); its stages use every core's threads, the
  workers' one, so its wall time is not a like-for-like baseline for the flow's;
- a rerun of the 1-worker plan, nothing to compute (``run_plan``: no Prefect, no Dask).

Peak RSS: the client process (flow, planning, in-process run), and per run the largest peak a
stage reported on the workers (``StageRecord.peak_rss_mb``). Cluster start and the Prefect API server start are timed separately (they are paid once per run).
Numbers on a shared or loaded machine are noisy; the script prints the load average beside them.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the project's packages (flows, relags)


def _run(root: Path, out: Path, workers: int, scenes: int, overrides: tuple[str, ...] = ()) -> dict:
    from flows.benchmark import run_benchmark_flow
    from flows.plan import build_plan
    from flows.runner import dask_cluster, task_runner, warm_workers

    shutil.rmtree(out, ignore_errors=True)
    plan = build_plan("synthetic", root, out, overrides=overrides, run_id=f"w{workers}")
    t0 = time.perf_counter()
    with dask_cluster(workers=workers) as info:
        t_cluster = time.perf_counter() - t0
        t1 = time.perf_counter()
        warm_workers(info)  # imports and the text encoder, in every worker at once (not a stage's cost)
        t_warm = time.perf_counter() - t1
        s = run_benchmark_flow(plan, task_runner(info))
    ran = [r for r in s.records if r.action == "ran"]
    stage_sum = sum(r.seconds for r in ran)
    return {
        "workers": workers,
        "cluster_start_s": t_cluster,
        "worker_warmup_s": t_warm,
        "wall_s": s.wall_s,
        "stage_sum_s": stage_sum,
        "overhead_s": s.wall_s - stage_sum / workers,
        "overhead_per_scene_s": (s.wall_s - stage_sum / workers) / scenes,
        "stage_peak_rss_mib": max((r.peak_rss_mb for r in ran), default=0.0),
        "failed": s.n_failed,
        "stages_ran": len(ran),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=4)
    ap.add_argument("--size", default="small")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workdir", type=Path, default=Path("/tmp/relags-bench-flows"))
    ap.add_argument("--set", dest="overrides", action="append", default=[], help="A stage.field=value config override (repeatable).")
    ap.add_argument("--root", type=Path, default=None, help="An existing synthetic dataset (default: generated under --workdir).")
    args = ap.parse_args()

    from flows.runner import ensure_api_server, prefect_environment

    prefect_environment(args.workdir / "prefect_home")
    root = args.root or args.workdir / f"data-{args.size}-{args.scenes}-{args.seed}"
    if not (root / "manifest.yaml").is_file():
        from relags.synth.synthetic import generate_dataset

        generate_dataset(root, n_scenes=args.scenes, size=args.size, seed=args.seed)
    t0 = time.perf_counter()
    ensure_api_server()
    t_api = time.perf_counter() - t0

    # warm the numba caches (cache=True: every worker process then loads instead of compiling)
    from flows.execute import run_in_process
    from flows.plan import build_plan

    warm = args.workdir / "warm"
    shutil.rmtree(warm, ignore_errors=True)
    scenes = [r.name for r in __import__("relags.synth.synthetic", fromlist=["x"]).list_scenes(root)]
    ov = tuple(args.overrides)
    run_in_process(build_plan("synthetic", root, warm, scenes[:1], overrides=ov))

    ip_out = args.workdir / "out-in-process"
    shutil.rmtree(ip_out, ignore_errors=True)
    t0 = time.perf_counter()
    ip = run_in_process(build_plan("synthetic", root, ip_out, overrides=ov, run_id="ip"))
    t_ip = time.perf_counter() - t0
    ip_stages = sum(r.seconds for r in ip.records if r.action == "ran")
    one = _run(root, args.workdir / "out-1", 1, len(scenes), ov)
    two = _run(root, args.workdir / "out-2", 2, len(scenes), ov)
    from flows.benchmark import run_plan

    t0 = time.perf_counter()  # the same plan again: nothing to compute, the run folder is current
    again = run_plan(build_plan("synthetic", root, args.workdir / "out-1", overrides=ov, run_id="w1"), show_progress=False)
    t_again = time.perf_counter() - t0
    speedup = one["wall_s"] / two["wall_s"]
    frac = one["overhead_s"] / one["wall_s"]
    result = {
        "scenes": len(scenes),
        "size": args.size,
        "overrides": list(ov),
        "cores": len(os.sched_getaffinity(0)),
        "loadavg_1min": os.getloadavg()[0],
        "prefect_api_start_s": t_api,
        "rerun_nothing_to_compute_s": t_again,
        "rerun_stages_cached": sum(r.action == "cached" for r in again.records),
        "one_worker": one,
        "two_workers": two,
        "in_process_all_threads": {"wall_s": t_ip, "stage_sum_s": ip_stages, "loop_overhead_s": t_ip - ip_stages},
        "speedup_2_over_1": speedup,
        "overhead_fraction_1_worker": frac,
        "peak_rss_mib_client": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,  # flow, planning, collection
        "targets": {
            "speedup>=1.8": speedup >= 1.8,
            "overhead<5%": frac < 0.05,
        },
    }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
