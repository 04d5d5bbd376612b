"""``relags benchmark --address``: a scheduler and two workers started with the real ``dask`` command
line on loopback, as a user starts them by hand."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from procs import ROOT, base_env, dask_scheduler, dask_worker, wait_for_workers
import relags
from relags import artifacts as A
from tiny_synth import OVERRIDES

RELAGS = [sys.executable, "-c", "import sys; from flows.cli import main; sys.exit(main())"]


def _cmd(tiny_root: Path, out: Path, address: str, run_id: str) -> list[str]:
    return RELAGS + ["benchmark", "--dataset", "synthetic", "--root", str(tiny_root), "--out", str(out), "--address", address,
                     "--variants", "default", "--variants", "rofa_off", "--run-id", run_id, "--no-progress", "--no-report",
                     "--set", OVERRIDES[0]]  # fmt: skip


def _env(prefect_api: str) -> dict[str, str]:
    return base_env(PREFECT_API_URL=prefect_api, PYTHONUNBUFFERED="1")


def _same_as_reference(reference, out: Path, run_id: str) -> None:
    ref_out = Path(reference.run_dir).parents[1]
    run = out / "runs" / run_id
    assert A.artifact_path(run, "metrics").read_bytes() == A.artifact_path(reference.run_dir, "metrics").read_bytes()
    for man in sorted(ref_out.rglob("manifest.json")):
        rel = man.parent.relative_to(ref_out)
        for name in ("gaussians", "clusters", "edges", "metrics"):
            assert A.artifact_path(out / rel, name).read_bytes() == A.artifact_path(ref_out / rel, name).read_bytes(), (rel, name)


@pytest.fixture(scope="module")
def two_workers(prefect_api, tmp_path_factory):
    """A ``dask scheduler`` and two ``dask worker`` processes (1 thread each); yields (address, workers)."""
    logs = tmp_path_factory.mktemp("dask_logs")
    with dask_scheduler(logs) as address, dask_worker(address, "w1", logs) as w1, dask_worker(address, "w2", logs) as w2:
        wait_for_workers(address, 2)
        yield address, [w1, w2]


def test_an_external_scheduler_gives_the_in_process_bytes_and_reports_its_two_workers(reference, prefect_api, two_workers, tiny_root, tmp_path):
    address, _ = two_workers
    p = subprocess.run(_cmd(tiny_root, tmp_path, address, "ext"), cwd=ROOT, env=_env(prefect_api), capture_output=True, text=True, timeout=400)
    assert p.returncode == 0, p.stderr[-3000:]
    assert f"(scheduler {address}, 2 workers)" in p.stdout
    _same_as_reference(reference, tmp_path, "ext")
    info = json.loads((tmp_path / "runs" / "ext" / "run.json").read_text())
    assert (info["cluster"], info["workers"], info["stages_ran"]) == ("address", 2, 9)


def _pgid_running_a_task(address: str, timeout_s: float = 120.0) -> int:
    """Process group of the ``dask worker`` whose worker process is executing a chain task now."""
    from distributed import Client

    with Client(address, timeout=30) as c:
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s:
            busy = [w for w, ts in c.processing().items() if ts]
            if busy:
                return c.run(os.getpgid, 0, workers=busy[:1])[busy[0]]
            time.sleep(0.05)
    raise AssertionError("no worker ever ran a task")


def test_killing_one_worker_mid_run_still_ends_with_the_in_process_bytes(reference, prefect_api, two_workers, tiny_root, tmp_path):
    """Dask gives the killed worker's task to the other one; should the run still report the scene
    as failed, a rerun resumes it. Either way the final artifacts equal the in-process run's."""
    address, workers = two_workers
    proc = subprocess.Popen(_cmd(tiny_root, tmp_path, address, "killed"), cwd=ROOT, env=_env(prefect_api), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)  # fmt: skip
    try:
        man = tmp_path / "synthetic" / "scene_000" / "manifest.json"
        t0 = time.monotonic()  # wait until the scene's first stages are written: the chain is mid-way
        while time.monotonic() - t0 < 180 and not (man.exists() and "prune" in json.loads(man.read_text() or "{}").get("stages", {})):
            assert proc.poll() is None, proc.communicate()[1][-3000:]
            time.sleep(0.1)
        pgid = _pgid_running_a_task(address)
        assert pgid in {w.pid for w in workers}
        os.killpg(pgid, signal.SIGKILL)  # the nanny and its worker: that worker is gone for good
        out, err = proc.communicate(timeout=400)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)
    if proc.returncode == 0:
        _same_as_reference(reference, tmp_path, "killed")
        return
    assert proc.returncode == 1 and "scene runs failed" in err, err[-3000:]
    failed = A.read_artifact(tmp_path / "runs" / "killed", "failures")
    assert set(failed["scene"]) == {"scene_000"}
    again = subprocess.run(_cmd(tiny_root, tmp_path, address, "rerun"), cwd=ROOT, env=_env(prefect_api), capture_output=True, text=True, timeout=400)
    assert again.returncode == 0, again.stderr[-3000:]
    _same_as_reference(reference, tmp_path, "rerun")


def _guard_on(address: str, worker: str):
    from distributed import Client

    from flows.cluster import guard_line

    with Client(address, timeout=30) as c:
        return c.submit(guard_line, workers=[worker], pure=False).result(timeout=60)


def test_a_worker_with_another_relags_version_is_refused_in_one_line(prefect_api, tiny_root, tmp_path):
    """A worker whose PYTHONPATH puts another checkout of relags (version 0.0.1.dev0) first: refused
    at connect time, and, having joined after a run connected, its tasks fail with the same line."""
    from distributed import Client

    from flows.cluster import connect

    shadow = tmp_path / "shadow"
    shutil.copytree(ROOT / "relags", shadow / "relags", ignore=shutil.ignore_patterns("__pycache__"))
    init = shadow / "relags" / "__init__.py"
    init.write_text(init.read_text().replace('__version__ = "', '__version__ = "0.0.1.dev0"  # was "', 1))
    logs = tmp_path / "logs"
    with dask_scheduler(logs) as address, dask_worker(address, "same", logs):
        assert connect(address, 60)[0] == 1  # the matching worker passes; the guard now waits for later ones
        with dask_worker(address, "old", logs, pythonpath=str(shadow)):
            wait_for_workers(address, 2)
            with Client(address, timeout=30) as c:
                names = {info["name"]: w for w, info in c.scheduler_info(n_workers=-1)["workers"].items()}
            assert _guard_on(address, names["same"]) is None
            late = _guard_on(address, names["old"])
            assert late.startswith(f"worker {names['old']} has relags 0.0.1.dev0 but this client has relags {relags.__version__}")
            p = subprocess.run(_cmd(tiny_root, tmp_path / "out", address, "mismatch"), cwd=ROOT, env=_env(prefect_api),
                               capture_output=True, text=True, timeout=300)  # fmt: skip
    assert p.returncode == 2, p.stderr[-3000:]
    lines = [ln for ln in p.stderr.splitlines() if ln.startswith("relags: error:")]
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr[-3000:]
    assert f"{names['old']} has relags 0.0.1.dev0 but this client has relags {relags.__version__}" in lines[0] and address in lines[0]
    assert not (tmp_path / "out" / "runs" / "mismatch" / "run.json").exists()
