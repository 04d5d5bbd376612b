"""Synthetic dataset generation benchmark: ``relags synth`` of the small size, 4 scenes.

    .venv/bin/python benchmarks/synth.py [--scenes 4] [--size small] [--workdir /tmp/relags-bench-synth]

Runs the real CLI in fresh processes (as a user would) and prints, for the same machine in the
same run:

- a reference: ``relags synth`` of ONE tiny scene (process start, encoder load, numba cache load
  and one scene) — the fixed cost every run pays;
- the measured run (default: 4 small scenes, with --workers 1 and 2), its wall time, the time per
  scene beyond the fixed cost, and the ratio to the reference; target: under 60 s for 4 small
  scenes on 2 cores;
- peak resident memory of each run (the child's ru_maxrss) and the load average, since numbers
  on a shared machine are noisy.

numba's compiled kernels are warmed by a first tiny run that is not timed.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _cli(out: Path, scenes: int, size: str, seed: int, workers: int = 1) -> tuple[float, float]:
    """Wall seconds and the children's peak RSS so far (MiB) of one ``relags synth`` process."""
    shutil.rmtree(out, ignore_errors=True)
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    t0 = time.perf_counter()
    cmd = [sys.executable, "-m", "flows.cli", "synth", str(out), "--scenes", str(scenes), "--size", size, "--seed", str(seed),
           "--workers", str(workers)]
    subprocess.run(cmd, cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return wall, max(peak, before) / 1024.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=4)
    ap.add_argument("--size", default="small")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="worker counts to measure")
    ap.add_argument("--workdir", type=Path, default=Path("/tmp/relags-bench-synth"))
    a = ap.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
    _cli(a.workdir / "warm", 1, "tiny", a.seed)  # compile / cache the rasteriser kernels
    t_ref, m_ref = _cli(a.workdir / "ref", 1, "tiny", a.seed)
    load0 = os.getloadavg()
    print(f"reference  relags synth --scenes 1 --size tiny : {t_ref:7.1f} s   peak RSS {m_ref:7.0f} MiB")
    for w in a.workers:
        t_run, m_run = _cli(a.workdir / f"run{w}", a.scenes, a.size, a.seed, w)
        print(f"measured   relags synth --scenes {a.scenes} --size {a.size} --workers {w}: {t_run:7.1f} s   "
              f"peak RSS (largest process so far) {m_run:7.0f} MiB")
        print(f"  per {a.size} scene beyond the tiny run's fixed cost: {(t_run - t_ref) / a.scenes:6.1f} s; "
              f"ratio to the reference {t_run / t_ref:5.2f}x; target < 60 s: {'met' if t_run < 60 else 'NOT met'}")
    load = os.getloadavg()
    print(f"load average at the start of the measured runs: {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}")
    print(f"load average (1, 5, 15 min): {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
