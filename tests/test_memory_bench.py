"""benchmarks/memory.py: the per-step wrappers hook the real pipeline (smoke test on a planted scene)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

from relags.references.pipeline_scene import planted, write_scene

ROOT = Path(__file__).resolve().parents[1]


def _bench():
    spec = importlib.util.spec_from_file_location("_memory_bench", ROOT / "benchmarks" / "memory.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_memory_benchmark_reports_every_step_of_the_real_pipeline(tmp_path, capsys):
    import relags.hierarchy.build as H

    before = {n: getattr(H, n) for n in ("knn_inputs", "trace_views", "compute_superpoints", "merge_levels")}
    mem = _bench()
    inputs = write_scene(tmp_path / "scene", *planted(n_boxes=2, n_views=4))
    res = mem.bench_stages(inputs, tmp_path, ("hierarchy.cp_threads=1",), warm=False)
    steps = [r["step"] for r in res["rows"]]
    assert steps == ["prune", "knn", "trace", "superpoints", "merge", "hierarchy", "lift", "graph",
                     "eval 3dssg", "eval scannet", "eval"]  # fmt: skip  (the planted scene has no LERF/ScanNet++ GT)
    for r in res["rows"]:
        assert 0 < r["start_mb"] and r["start_mb"] - 1 <= r["peak_mb"] and r["seconds"] >= 0
    assert res["n_views"] == 4 and 0 < res["n_kept"] <= res["n_gaussians"]
    assert {n: getattr(H, n) for n in before} == before  # the wrappers are removed again
    mem.print_stages(res)
    assert "superpoints" in capsys.readouterr().out


def test_the_sampler_sees_a_child_process_grow():
    import subprocess
    import sys
    import time

    mem = _bench()
    code = "import time, numpy as np; a = np.ones(200 * 2**20 // 8); time.sleep(1.0)"
    p = subprocess.Popen([sys.executable, "-c", code])
    try:
        with mem._Sampler({"child": p.pid}) as s:
            time.sleep(0.2)
            p.wait(timeout=60)
    finally:
        p.kill()
    assert s.peak["child"] >= 200 and s.total_peak >= s.peak["child"]
