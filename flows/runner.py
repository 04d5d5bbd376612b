"""Where flows run: the Prefect API server and the Dask cluster.

Prefect: one API server for the whole run, started here in the parent process (or the one that
``PREFECT_API_URL`` names) BEFORE the Dask workers start, and exported as ``PREFECT_API_URL`` so the
workers report to it instead of each starting its own temporary server on the same SQLite file
(DEPENDENCIES.md). Analytics are off; ``PREFECT_HOME`` defaults to ``~/.relags/prefect``.

Dask, three ways:

- default: a ``LocalCluster`` with one single-threaded worker process per core (``--workers N``);
  numba and BLAS use one thread inside each worker so N workers do not oversubscribe N cores;
- ``--address tcp://host:8786``: an existing scheduler (workers started by ``dask worker``); the
  run waits up to ``RELAGS_WORKER_TIMEOUT`` seconds (default 60) for a worker and refuses workers
  whose relags, numba, torch or onnxruntime versions differ from this process's
  (:mod:`flows.cluster`);
- ``--slurm``: a ``dask_jobqueue.SLURMCluster`` with one single-core job per worker; queue,
  account, memory, walltime and the job script's prologue come from ``RELAGS_SLURM_*`` variables
  or the settings file (:func:`flows.cluster.slurm_settings`).

When ``render.device`` is ``cuda`` every local worker advertises ``resources={"GPU": 1}`` and the
rasterising stages ask for it, so at most one GPU stage runs per worker.
"""

from __future__ import annotations

import contextlib
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from relags.errors import one_line

log = logging.getLogger(__name__)

SINGLE_THREAD_ENV = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def prefect_environment(home: str | Path | None = None) -> None:
    """Set the Prefect environment (before Prefect is imported where possible).

    Args:
        home: PREFECT_HOME; default ``$PREFECT_HOME`` or ``~/.relags/prefect``.
    """
    os.environ["PREFECT_SERVER_ANALYTICS_ENABLED"] = "false"
    os.environ.setdefault("PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS", "60")
    os.environ.setdefault("PREFECT_LOGGING_LEVEL", "WARNING")
    os.environ.setdefault("PREFECT_LOGGING_TO_API_WHEN_MISSING_FLOW", "ignore")
    if home is not None:
        os.environ["PREFECT_HOME"] = str(home)
    else:
        os.environ.setdefault("PREFECT_HOME", str(Path.home() / ".relags" / "prefect"))
    Path(os.environ["PREFECT_HOME"]).mkdir(parents=True, exist_ok=True)


_SERVER = None


def ensure_api_server() -> str:
    """The API URL every process of this run reports to; starts one server when none is set.

    The server is started once per parent process and left running until the process exits
    (stopping it by hand makes the process hang at exit, DEPENDENCIES.md).
    """
    global _SERVER
    from prefect.settings import get_current_settings

    url = os.environ.get("PREFECT_API_URL") or get_current_settings().api.url
    if not url:
        from prefect.server.api.server import SubprocessASGIServer

        _SERVER = SubprocessASGIServer()
        _SERVER.start(timeout=60)
        url = _SERVER.api_url
        _first_request()
    os.environ["PREFECT_API_URL"] = url  # inherited by every worker process started after this
    return url


def _first_request() -> None:
    """One request to the server just started: its first answer takes about 1 s on 2 cores (the
    server's lazy set-up), part of starting it rather than of the first flow run."""
    from prefect.client.orchestration import get_client

    with get_client(sync_client=True) as client:
        client.api_version()


@dataclass(frozen=True)
class ClusterInfo:
    """A running Dask cluster.

    Attributes:
        address: scheduler address (what ``DaskTaskRunner(address=...)`` takes).
        dashboard: dashboard URL (empty when unknown).
        workers: number of workers at start.
        kind: 'local', 'address' or 'slurm'.
        cluster: the cluster object (None for an external scheduler).
    """

    address: str
    dashboard: str
    workers: int
    kind: str
    cluster: object = None


def default_workers() -> int:
    """One worker per available core."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


@contextlib.contextmanager
def dask_cluster(
    workers: int | None = None,
    address: str | None = None,
    slurm: bool = False,
    gpu: bool = False,
    memory_limit: str | None = None,
) -> Iterator[ClusterInfo]:
    """Start (or connect to) the Dask cluster of one run and close it afterwards.

    Args:
        workers: local (or SLURM) worker count; default one per core.
        address: an existing scheduler's address; no cluster is started.
        slurm: start a dask-jobqueue SLURMCluster instead of a local one.
        gpu: workers advertise ``resources={"GPU": 1}`` (local clusters).
        memory_limit: per-worker memory limit of a local cluster (Dask's default when None).
    """
    logging.getLogger("distributed").setLevel(logging.WARNING)  # scheduler chatter is not the user's business
    from flows.cluster import connect, slurm_cluster

    if address:
        n, dashboard = connect(address, _seconds("RELAGS_WORKER_TIMEOUT", 60.0))
        yield ClusterInfo(address, dashboard, n, "address")
        return
    n = workers or default_workers()
    if slurm:
        env = {**SINGLE_THREAD_ENV, "PREFECT_API_URL": os.environ.get("PREFECT_API_URL", "")}
        cluster, settings = slurm_cluster(n, env)
        try:
            n, _ = connect(cluster.scheduler_address, settings.start_timeout_s)
        except BaseException:
            cluster.close()
            raise
        kind = "slurm"
    else:
        from distributed import LocalCluster

        kwargs = dict(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",
            env=dict(SINGLE_THREAD_ENV),
            silence_logs=logging.ERROR,
        )
        if gpu:
            kwargs["resources"] = {"GPU": 1}
        if memory_limit:
            kwargs["memory_limit"] = memory_limit
        cluster = LocalCluster(**kwargs)
        kind = "local"
    try:
        yield ClusterInfo(cluster.scheduler_address, cluster.dashboard_link or "", n, kind, cluster)
    finally:
        cluster.close()


def _seconds(var: str, default: float) -> float:
    try:
        return float(os.environ.get(var) or default)
    except ValueError:
        from relags.errors import ConfigError

        raise ConfigError(var, f"not a number of seconds: {os.environ[var]!r}") from None


def task_runner(info: ClusterInfo):
    """The ``DaskTaskRunner`` that submits to ``info``'s scheduler."""
    from prefect_dask import DaskTaskRunner

    return DaskTaskRunner(address=info.address)


def _warm(encoders: list[str]) -> None:
    import relags.eval  # noqa: F401  (imports torch-free stage modules, numba caches load on first call)
    import relags.graph  # noqa: F401
    import relags.hierarchy  # noqa: F401
    import relags.lift  # noqa: F401
    import relags.pipeline  # noqa: F401
    import relags.prune  # noqa: F401
    from relags.encoders import get_encoder

    for name in encoders:
        get_encoder(name)
    _warm_prefect()


def _warm_prefect() -> None:
    """Import Prefect's task engine and open its API client once: the first chain task on a
    worker otherwise pays both (about 1.5 s on 2 cores) before its first stage starts."""
    import prefect.task_engine  # noqa: F401  (flows.tasks itself, which imports this module, loads fast after it)
    import prefect.tasks  # noqa: F401
    from prefect.client.orchestration import get_client

    try:
        with get_client(sync_client=True) as client:
            client.api_healthcheck()
    except Exception as e:  # noqa: BLE001 - a worker that cannot reach the API fails its first task, with that error
        log.debug("Prefect API not reachable from the worker: %s", one_line(e))


def warm_workers(info: ClusterInfo, encoders: tuple[str, ...] = ("minilm",)) -> None:
    """Import the stage modules and load the text encoders once in every worker, in parallel, so
    that the first stage a worker runs does not pay for them."""
    from distributed import Client

    with Client(info.address, timeout=30) as c:
        c.run(_warm, list(encoders))
