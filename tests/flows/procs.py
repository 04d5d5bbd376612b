"""Real services that orchestration tests start as a user would, on loopback only: a Dask scheduler
and workers (the ``dask`` command line), a Prefect API server (``prefect server start``).

Each runs in its own process group and is stopped through it (SIGTERM, then SIGKILL) when its
``with`` block ends, also when the test fails; every wait is bounded.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path
from typing import Iterator

ROOT = Path(__file__).resolve().parents[2]
SINGLE_THREAD_ENV = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def free_port() -> int:
    """A TCP port free on 127.0.0.1 right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def tool(name: str) -> str:
    """The console script ``name`` of this interpreter's environment (``.venv/bin/dask``)."""
    p = Path(sys.executable).with_name(name)
    if not p.exists():
        raise FileNotFoundError(f"{p} is missing: install the requirements into this environment")
    return str(p)


def stop(proc: subprocess.Popen, grace_s: float = 15.0) -> None:
    """SIGTERM to the process group, then SIGKILL to whatever of it is left after ``grace_s``."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGTERM)  # its children too (a nanny's worker, a server's workers)
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(grace_s)
    t0 = time.monotonic()
    while not _group_gone(proc.pid) and time.monotonic() - t0 < 5.0:  # children exit just after the leader
        time.sleep(0.1)
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(10)


def _group_gone(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return True
    return False


@contextlib.contextmanager
def started(cmd: list[str], env: dict[str, str], log: Path) -> Iterator[subprocess.Popen]:
    """``cmd`` running in its own session, output to ``log``; stopped when the block ends."""
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "wb") as fh:
        proc = subprocess.Popen(cmd, env=env, cwd=ROOT, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)
        try:
            yield proc
        finally:
            stop(proc)


def wait_for(check, what: str, proc: subprocess.Popen, log: Path, timeout_s: float = 90.0) -> None:
    """Poll ``check()`` until true; fail with the log's tail when ``proc`` died or time ran out."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if proc.poll() is not None:
            raise AssertionError(f"{what}: process exited with {proc.returncode}:\n{log.read_text()[-3000:]}")
        with contextlib.suppress(Exception):
            if check():
                return
        time.sleep(0.2)
    raise AssertionError(f"{what}: not ready after {timeout_s:.0f} s:\n{log.read_text()[-3000:]}")


def _port_open(port: int) -> bool:
    with socket.create_connection(("127.0.0.1", port), timeout=1):
        return True


def base_env(**extra: str) -> dict[str, str]:
    """This environment with the worktree first on PYTHONPATH and Prefect's analytics off."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PREFECT_")}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *[p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]])
    env["PREFECT_SERVER_ANALYTICS_ENABLED"] = "false"
    env.update(extra)
    return env


@contextlib.contextmanager
def dask_scheduler(logs: Path) -> Iterator[str]:
    """``dask scheduler`` on 127.0.0.1 (random free ports); yields its address."""
    port, dash = free_port(), free_port()
    cmd = [tool("dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port), "--dashboard-address", f"127.0.0.1:{dash}", "--no-show"]
    log = logs / f"scheduler-{port}.log"
    with started(cmd, base_env(), log) as proc:
        wait_for(lambda: _port_open(port), "dask scheduler", proc, log)
        yield f"tcp://127.0.0.1:{port}"


@contextlib.contextmanager
def dask_worker(address: str, name: str, logs: Path, pythonpath: str | None = None) -> Iterator[subprocess.Popen]:
    """One ``dask worker`` (a nanny and its single-threaded worker process) joined to ``address``."""
    env = base_env(**SINGLE_THREAD_ENV)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath + os.pathsep + env["PYTHONPATH"]
    cmd = [tool("dask"), "worker", address, "--nthreads", "1", "--nworkers", "1", "--host", "127.0.0.1", "--name", name, "--no-dashboard"]
    with started(cmd, env, logs / f"worker-{name}.log") as proc:
        yield proc


def wait_for_workers(address: str, n: int, timeout_s: float = 120.0) -> None:
    from distributed import Client

    with Client(address, timeout=30) as c:
        c.wait_for_workers(n, timeout=timeout_s)


@contextlib.contextmanager
def prefect_server(home: Path, logs: Path) -> Iterator[str]:
    """``prefect server start`` on 127.0.0.1 with its own PREFECT_HOME; yields PREFECT_API_URL."""
    port = free_port()
    env = base_env(PREFECT_HOME=str(home), PREFECT_UI_ENABLED="false", PREFECT_LOGGING_LEVEL="WARNING")
    cmd = [tool("prefect"), "server", "start", "--host", "127.0.0.1", "--port", str(port)]
    url = f"http://127.0.0.1:{port}/api"
    log = logs / f"prefect-{port}.log"

    def healthy() -> bool:
        with urllib.request.urlopen(f"{url}/health", timeout=2) as r:
            return r.status == 200

    with started(cmd, env, log) as proc:
        wait_for(healthy, "prefect server", proc, log, timeout_s=120.0)
        yield url
