"""A standing ``prefect server start``: with ``PREFECT_API_URL`` naming it, ``relags benchmark`` and
``relags serve`` report there instead of starting their own temporary server, so the batch shows
up in that server's UI."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from procs import ROOT, base_env, prefect_server, started, wait_for
from relags import artifacts as A
from tiny_synth import OVERRIDES

RELAGS = [sys.executable, "-c", "import sys; from flows.cli import main; sys.exit(main())"]


@pytest.fixture(scope="module")
def standing_server(tmp_path_factory):
    base = tmp_path_factory.mktemp("standing_prefect")
    with prefect_server(base / "home", base / "logs") as url:
        yield url


def _client(url: str):
    from prefect.client.orchestration import SyncPrefectClient

    return SyncPrefectClient(url)


def test_benchmark_reports_its_flow_run_and_task_runs_to_the_standing_server(reference, standing_server, tiny_root, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(Path(reference.run_dir).parents[1], out, ignore=shutil.ignore_patterns("runs", "variants"))
    A.artifact_path(out / "synthetic" / "scene_000", "metrics").unlink()  # the evaluate stage has work to do
    own_home = tmp_path / "client_home"  # a temporary server would put its database here
    cmd = RELAGS + ["benchmark", "--dataset", "synthetic", "--root", str(tiny_root), "--out", str(out), "--workers", "1",
                    "--run-id", "standing", "--no-progress", "--no-report", "--set", OVERRIDES[0]]  # fmt: skip
    env = base_env(PREFECT_API_URL=standing_server, PREFECT_HOME=str(own_home))
    p = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=400)
    assert p.returncode == 0, p.stderr[-3000:]
    info = json.loads((out / "runs" / "standing" / "run.json").read_text())
    assert info["prefect_api"] == standing_server and info["stages_ran"] == 1
    assert not list(own_home.rglob("*.db"))  # no server of its own
    with _client(standing_server) as c:
        runs = [r for r in c.read_flow_runs() if r.name == "synthetic-standing"]
        assert len(runs) == 1 and runs[0].state.is_completed()
        from prefect.client.schemas.filters import FlowRunFilter, FlowRunFilterId

        tasks = c.read_task_runs(flow_run_filter=FlowRunFilter(id=FlowRunFilterId(any_=[runs[0].id])))
    assert sorted(t.name for t in tasks) == ["synthetic/scene_000:load..evaluate"]
    assert all(t.state.is_completed() for t in tasks)
    assert A.read_artifact(out / "runs" / "standing", "metrics").equals(
        A.read_artifact(reference.run_dir, "metrics").query("variant == 'default'").reset_index(drop=True)
    )


def test_serve_registers_its_deployments_on_the_standing_server(standing_server, tmp_path):
    sched = tmp_path / "schedule.yaml"
    sched.write_text(f"deployments:\n  - {{name: nightly-standing, cron: '0 3 * * *', dataset: synthetic, root: {tmp_path}, out: {tmp_path / 'o'}}}\n")
    env = base_env(PREFECT_API_URL=standing_server, PREFECT_HOME=str(tmp_path / "client_home"), PYTHONUNBUFFERED="1")
    log = tmp_path / "serve.log"

    def registered() -> bool:
        with _client(standing_server) as c:
            return any(d.name == "nightly-standing" for d in c.read_deployments())

    with started(RELAGS + ["serve", str(sched)], env, log) as proc:
        wait_for(registered, "relags serve deployment", proc, log, timeout_s=120.0)
        time.sleep(0.5)
        assert f"Prefect API: {standing_server}" in log.read_text()
    assert not list((tmp_path / "client_home").rglob("*.db"))
