"""Peak memory per stage of one scene, and per Dask worker over a batch of 1, 2 and 4 scenes.

    NUMBA_NUM_THREADS=2 .venv/bin/python benchmarks/memory.py                       # medium scene, generated
    NUMBA_NUM_THREADS=2 .venv/bin/python benchmarks/memory.py --size small
    NUMBA_NUM_THREADS=2 .venv/bin/python benchmarks/memory.py --root /tmp/syn_medium  # its first scene
    .venv/bin/python benchmarks/memory.py --batch --batch-size tiny --workers 2       # the batch flow

Stages (``--size`` / ``--root``): the real pipeline (:func:`relags.pipeline.run_stage`, what
``relags process`` runs) on one scene, with its hierarchy stage split into the steps it calls (6-D
KNN, the traced pass, cut-pursuit superpoints, level merging) and its evaluate stage split per
benchmark, each wrapped in :class:`relags.peak_memory.PeakMemory`: prune, knn, trace, superpoints,
merge, lift, graph, eval (3DSSG, ScanNet, LERF, ScanNet++).
Every row gives the process's RSS when the step starts and its peak during the step (the kernel's
high-water mark, reset per step), so ``peak - start`` is what the step itself added. Numba kernels
and the text encoder are warmed up on a tiny planted scene first, outside the figures.

Batch (``--batch``): the real batch flow (``relags benchmark``: Prefect on a local Dask cluster of
``--workers`` single-threaded worker processes) on a dataset of ``--batch-size`` scenes, run as
batches of 1, 2 and 4 scenes (fresh output folders, so nothing is cached) on ONE cluster, then 4
more single-scene batches. A thread samples every worker's RSS (``/proc/<pid>/status``) every
20 ms: per batch, each worker's RSS before, its peak during and its RSS after (after the flow
returned and Dask's own memory manager had 2 s), and the peak of the workers' summed RSS. If the
workers free what a scene held, the peak does not grow with the number of scenes and the RSS after
a batch stays flat from one batch to the next.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import subprocess
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _rss_mb(pid: int | str = "self") -> float:
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return 0.0
    for line in text.splitlines():
        if line.startswith("VmRSS:"):
            return float(line.split()[1]) / 1024.0
    return 0.0


def _uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, check=False).stdout.strip()
    except OSError:
        return "uptime unavailable"


def _dataset(size: str, n_scenes: int, where: Path) -> Path:
    from relags.synth.synthetic import generate_dataset

    root = where / f"synth_{size}_{n_scenes}"
    if not (root / "manifest.yaml").is_file():
        t = time.perf_counter()
        generate_dataset(root, n_scenes=n_scenes, size=size, seed=0, workers=min(2, n_scenes))
        logging.info("generated %d %s scene(s) in %.0f s", n_scenes, size, time.perf_counter() - t)
    return root


# --------------------------------------------------------------------------- one scene, per stage


class _Steps:
    """Rows of (step, seconds, RSS at start, peak during); nested steps reset the kernel's mark, so a
    stage that contains steps reports the larger of its own figure and theirs."""

    def __init__(self) -> None:
        self.rows: list[dict] = []

    def wrap(self, name: str, fn):
        from relags.peak_memory import PeakMemory

        def run(*a, **kw):
            start = _rss_mb()
            t = time.perf_counter()
            with PeakMemory() as mem:
                out = fn(*a, **kw)
            dt = time.perf_counter() - t
            self.rows.append({"step": name, "seconds": dt, "start_mb": start, "peak_mb": mem.peak_mb})
            return out

        return run


def _warm_up(tmp: Path) -> None:
    """Run the whole pipeline once on a tiny planted scene (numba kernels, the encoder)."""
    from relags.config import load_config
    from relags.pipeline import process_scene
    from relags.references.pipeline_scene import planted, write_scene

    d = Path(tempfile.mkdtemp(prefix="warm_", dir=tmp))
    inputs = write_scene(d / "scene", *planted())
    process_scene(inputs, load_config(None, ["hierarchy.cp_threads=1"]), d / "out")


def bench_stages(inputs, tmp: Path, sets: tuple[str, ...] = (), warm: bool = True) -> dict:
    """Per-step peak RSS of the real pipeline on one scene (``inputs``: its SceneInputs)."""
    import relags.eval.benchmarks as EB
    import relags.hierarchy.build as H
    from relags import pipeline as P
    from relags.config import load_config

    if warm:
        _warm_up(tmp)
    cfg = load_config(None, sets)
    steps = _Steps()
    patched = {"knn_inputs": "knn", "trace_views": "trace", "compute_superpoints": "superpoints",
               "merge_levels": "merge"}  # fmt: skip
    saved = {name: getattr(H, name) for name in patched}
    evals = {f"eval_{b}": f"eval {b}" for b in ("3dssg", "scannet", "lerf", "scannetpp")}  # evaluate, per benchmark
    saved_eval = {name: getattr(EB, name) for name in evals}
    ctx = P.make_context(inputs, cfg, Path(tempfile.mkdtemp(prefix="stages_", dir=tmp)), dataset="synthetic")
    stage_rows = []
    try:
        for name, step in patched.items():
            setattr(H, name, steps.wrap(step, saved[name]))
        for name, step in evals.items():
            setattr(EB, name, steps.wrap(step, saved_eval[name]))
        for stage in P.STAGE_NAMES:
            start = _rss_mb()
            n_before = len(steps.rows)
            rec = P.run_stage(ctx, stage, force=True)
            inner = steps.rows[n_before:]
            peak = max([rec.peak_rss_mb, *(r["peak_mb"] for r in inner)])
            name = "eval" if stage == "evaluate" else stage
            row = {"step": name, "seconds": rec.seconds, "start_mb": start, "peak_mb": peak}
            stage_rows.append({**row, "inner": inner})
    finally:
        for name, fn in saved.items():
            setattr(H, name, fn)
        for name, fn in saved_eval.items():
            setattr(EB, name, fn)
    rows = []
    for r in stage_rows:
        if r["step"] == "load":
            continue
        if r["inner"]:
            rows += [{**x, "of": r["step"]} for x in r["inner"]]
        rows.append({k: v for k, v in r.items() if k != "inner"})
    man = ctx.memo["manifest"]
    return {
        "scene": str(inputs.ref.root / inputs.ref.name),
        "n_gaussians": man.get("n_gaussians"),
        "n_views": man.get("n_views"),
        "n_kept": int(np.asarray(ctx.memo["prune"].kept).size),
        "rows": rows,
        "max_peak_mb": max(r["peak_mb"] for r in rows),
    }


def print_stages(res: dict) -> None:
    print(f"\nscene {res['scene']}: {res['n_gaussians']} Gaussians ({res['n_kept']} kept), {res['n_views']} views")
    print(f"{'step':<14}{'s':>9}{'RSS start MiB':>15}{'peak MiB':>10}{'added MiB':>11}")
    for r in res["rows"]:
        name = ("  " + r["step"]) if "of" in r else r["step"]
        added = r["peak_mb"] - r["start_mb"]
        print(f"{name:<14}{r['seconds']:>9.2f}{r['start_mb']:>15.0f}{r['peak_mb']:>10.0f}{added:>11.0f}")
    print(f"max peak {res['max_peak_mb']:.0f} MiB")


# --------------------------------------------------------------------------- batches on Dask


class _Sampler:
    """Samples the RSS of a set of processes every ``dt`` seconds in a thread."""

    def __init__(self, pids: dict[str, int], dt: float = 0.02) -> None:
        self.pids, self.dt = pids, dt
        self.peak = {w: 0.0 for w in pids}
        self.total_peak = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)

    def _loop(self) -> None:
        while not self._stop.is_set():
            now = {w: _rss_mb(p) for w, p in self.pids.items()}
            for w, v in now.items():
                self.peak[w] = max(self.peak[w], v)
            self.total_peak = max(self.total_peak, sum(now.values()))
            self._stop.wait(self.dt)

    def __enter__(self) -> "_Sampler":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()


def bench_batches(root: Path, out: Path, workers: int, sizes=(1, 2, 4), sequential: int = 4) -> list[dict]:
    """Per-worker RSS around batches of ``sizes`` scenes, then ``sequential`` one-scene batches."""
    from distributed import Client

    from flows.benchmark import run_plan
    from flows.plan import build_plan
    from flows.runner import dask_cluster, ensure_api_server, prefect_environment, warm_workers
    from relags.synth import synthetic

    names = [r.name for r in synthetic.list_scenes(root)]
    rows = []
    # The API server first, as `relags benchmark` does: workers started after it inherit its URL
    # (started before, each worker would start a Prefect server of its own inside its memory).
    prefect_environment(out / "prefect_home")
    ensure_api_server()
    with dask_cluster(workers) as info, Client(info.address, timeout=30) as client:
        warm_workers(info)
        pids = {w.split(":")[-1]: pid for w, pid in client.run(os.getpid).items()}
        runs = [(f"batch of {n}", names[:n]) for n in sizes]
        runs += [(f"scene {i + 1} alone", [names[i % len(names)]]) for i in range(sequential)]
        for i, (label, scenes) in enumerate(runs):
            before = {w: _rss_mb(p) for w, p in pids.items()}
            sets = ("hierarchy.cp_threads=1",)
            plan = build_plan("synthetic", root, out / f"run_{i}", scenes, overrides=sets, run_id=f"mem{i}")
            t = time.perf_counter()
            with _Sampler(pids) as s:
                summary = run_plan(plan, address=info.address, show_progress=False)
                time.sleep(2.0)
            after = {w: _rss_mb(p) for w, p in pids.items()}
            rows.append({"run": label, "scenes": len(scenes), "failed": summary.n_failed,
                         "seconds": time.perf_counter() - t, "before": before, "peak": dict(s.peak), "after": after,
                         "total_peak": s.total_peak})  # fmt: skip
            logging.info("%s: peak per worker %s MiB", label, {w: round(v) for w, v in s.peak.items()})
    return rows


def print_batches(rows: list[dict]) -> None:
    workers = sorted(rows[0]["peak"])
    head = "".join(f"{'w' + w + ' before/peak/after':>26}" for w in workers)
    print(f"\n{'run':<18}{'scenes':>7}{'failed':>7}{'s':>7}{head}{'sum peak':>10}")
    for r in rows:
        cells = "".join(f"{r['before'][w]:>10.0f}{r['peak'][w]:>8.0f}{r['after'][w]:>8.0f}" for w in workers)
        print(f"{r['run']:<18}{r['scenes']:>7}{r['failed']:>7}{r['seconds']:>7.0f}{cells}{r['total_peak']:>10.0f}")
    by = {r["run"]: r for r in rows}
    one = by.get("batch of 1")
    if one:
        for r in rows[1:]:
            ratio = max(r["peak"].values()) / max(one["peak"].values())
            tot = r["total_peak"] / one["total_peak"]
            grow = max(r["after"].values()) / max(one["after"].values())
            print(f"{r['run']:<18} max worker peak / batch of 1 = {ratio:.2f}, summed peak = {tot:.2f}, "
                  f"max RSS after / after batch of 1 = {grow:.2f}")  # fmt: skip


# --------------------------------------------------------------------------- main


def main(argv=None) -> int:
    import sys

    sys.path.insert(0, str(ROOT))  # the project's packages (flows, relags)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="medium", choices=["tiny", "small", "medium", "large"])
    ap.add_argument("--root", type=Path, help="an existing synthetic dataset (its first scene)")
    ap.add_argument("--batch", action="store_true", help="the batch mode instead of the per-stage one")
    ap.add_argument("--batch-size", default="tiny", choices=["tiny", "small"], help="scene size of the batch dataset")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--work", type=Path, help="folder for generated data and outputs (default: a temporary one)")
    ap.add_argument("--json", type=Path, help="also write the figures as JSON here")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    for name in ("prefect", "distributed", "httpx", "numba", "relags"):
        logging.getLogger(name).setLevel(logging.WARNING)
    with tempfile.TemporaryDirectory() as td:
        work = args.work or Path(td)
        work.mkdir(parents=True, exist_ok=True)
        load0 = _uptime()
        if args.batch:
            root = args.root or _dataset(args.batch_size, 4, work)
            res = {"batches": bench_batches(root, work / "batch_out", args.workers)}
            print_batches(res["batches"])
        else:
            from relags.synth import synthetic

            root = args.root or _dataset(args.size, 1, work)
            res = {"stages": bench_stages(synthetic.load_inputs(synthetic.list_scenes(root)[0]), work)}
            print_stages(res["stages"])
        res["uptime_before"], res["uptime_after"] = load0, _uptime()
        print(f"load before: {load0}\nload after:  {res['uptime_after']}")
        if args.json:
            args.json.write_text(json.dumps(res, indent=2, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
