"""Clusters the run does not start itself: an existing Dask scheduler, or SLURM jobs.

Every worker must run the same code as the client: the same relags and the same numba, torch
and onnxruntime (their kernels and models decide the numbers). :func:`connect` waits for the
scheduler's workers, asks each one for its versions (:func:`package_versions`, run in the worker)
and refuses a mismatch in one line naming the worker and the package (:class:`ClusterError`, exit
code 2). :class:`VersionGuard` checks the workers that join later (SLURM jobs that start late):
a chain task on such a worker fails with that line instead of computing with other code.

SLURM settings (:func:`slurm_settings`) come from the environment, else from the ``slurm:``
section of the user's settings file (:func:`relags.config.read_settings`), else defaults.
"""

from __future__ import annotations

import importlib.metadata as importlib_metadata
import os
import shlex
from dataclasses import dataclass

from distributed import WorkerPlugin

from relags.errors import ConfigError

CHECKED_PACKAGES = ("relags", "numba", "torch", "onnxruntime")
"""Packages whose versions must be equal on the client and every worker."""

GUARD_NAME = "relags-version-guard"


class ClusterError(ConfigError):
    """A cluster this run cannot use: no workers, or workers with other package versions."""


def package_versions() -> dict[str, str]:
    """This process's versions of :data:`CHECKED_PACKAGES` (runs on the client and on workers).

    relags: the imported module's ``__version__`` (a checkout on ``PYTHONPATH`` shadows the
    installed distribution); the others: the distribution found first on ``sys.path``.
    """
    out = {}
    for name in CHECKED_PACKAGES:
        if name == "relags":
            import relags

            out[name] = str(getattr(relags, "__version__", "unknown"))
            continue
        try:
            out[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def version_mismatch(expected: dict[str, str], found: dict[str, str], worker: str) -> str | None:
    """One line naming the first package whose version differs, or None.

    >>> version_mismatch({"torch": "2.1"}, {"torch": "2.0"}, "tcp://w:1")
    'worker tcp://w:1 has torch 2.0 but this client has torch 2.1: install the same versions on every worker'
    """
    for name, want in expected.items():
        have = found.get(name, "not installed")
        if have != want:
            return f"worker {worker} has {name} {have} but this client has {name} {want}: install the same versions on every worker"
    return None


def check_workers(client, address: str) -> int:
    """Compare every connected worker's versions with this process's; returns the worker count.

    Raises:
        ClusterError: a worker cannot import this package, or has another version of one of
            :data:`CHECKED_PACKAGES`.
    """
    expected = package_versions()
    try:
        found = client.run(package_versions)
    except (ImportError, AttributeError) as e:  # the worker lacks flows/relags or has an older flows
        raise ClusterError(address, f"a worker cannot run relags ({type(e).__name__}: {e}): install the same relags on every worker") from None
    for worker, versions in sorted(found.items()):
        line = version_mismatch(expected, versions, worker)
        if line:
            raise ClusterError(address, line)
    return len(found)


class VersionGuard(WorkerPlugin):
    """A Dask worker plugin that records, on each worker that joins, whether its versions differ
    from the client's; :func:`guard_line` reads it inside a task."""

    name = GUARD_NAME

    def __init__(self, expected: dict[str, str]):
        self.expected = dict(expected)
        self.mismatch: str | None = None

    def setup(self, worker) -> None:
        self.mismatch = version_mismatch(self.expected, package_versions(), str(worker.address))


def guard_line() -> str | None:
    """The version mismatch of the Dask worker running this code (None when equal, or not on a
    worker that a guarded run registered)."""
    try:
        from distributed import get_worker

        guard = get_worker().plugins.get(GUARD_NAME)
    except (ImportError, ValueError):
        return None
    return getattr(guard, "mismatch", None)


def connect(address: str, timeout_s: float, min_workers: int = 1) -> tuple[int, str]:
    """Wait for ``min_workers`` workers of the scheduler at ``address``, check their versions and
    guard later ones; returns (connected workers, dashboard link).

    Raises:
        ClusterError: the scheduler is unreachable, no worker joined within ``timeout_s``, or a
            worker's versions differ.
    """
    from distributed import Client

    try:
        client = Client(address, timeout=min(timeout_s, 30.0))
    except (OSError, TimeoutError) as e:
        raise ClusterError(address, f"cannot reach the Dask scheduler ({type(e).__name__}: {' '.join(str(e).split())[:200]})") from None
    with client:
        try:
            client.wait_for_workers(min_workers, timeout=timeout_s)
        except TimeoutError:
            n = len(client.nthreads())
            raise ClusterError(address, f"{n} worker(s) connected after {timeout_s:.0f} s, need {min_workers}") from None
        n = check_workers(client, address)
        client.register_plugin(VersionGuard(package_versions()), name=GUARD_NAME)
        return n, client.dashboard_link or ""


# --------------------------------------------------------------------------- SLURM settings


@dataclass(frozen=True)
class SlurmSettings:
    """How ``--slurm`` asks SLURM for workers (one single-core job per worker).

    Attributes:
        queue: partition (``RELAGS_SLURM_QUEUE`` / settings ``slurm.queue``; SLURM's default when empty).
        account: account to charge (``RELAGS_SLURM_ACCOUNT`` / ``slurm.account``).
        memory: memory per job, e.g. ``8GB`` (``RELAGS_SLURM_MEMORY`` / ``slurm.memory``).
        walltime: time limit per job, ``HH:MM:SS`` (``RELAGS_SLURM_WALLTIME`` / ``slurm.walltime``).
        prologue: shell lines run in each job before the worker starts, ``;``-separated, e.g.
            ``source /opt/relags/.venv/bin/activate`` (``RELAGS_SLURM_PROLOGUE`` / ``slurm.prologue``).
        interface: the network interface the Dask scheduler (in this process) and the workers
            listen on, one the compute nodes reach each other by, e.g. ``ib0``
            (``RELAGS_SLURM_INTERFACE`` / ``slurm.interface``; empty: Dask's default).
        start_timeout_s: how long to wait for the first job's worker (``RELAGS_SLURM_START_TIMEOUT``
            / ``slurm.start_timeout``).
        log_directory: where the jobs' stdout/stderr go (``RELAGS_SLURM_LOG_DIR`` / ``slurm.log_dir``).
    """

    queue: str = ""
    account: str = ""
    memory: str = "8GB"
    walltime: str = "04:00:00"
    prologue: tuple[str, ...] = ()
    interface: str = ""
    start_timeout_s: float = 600.0
    log_directory: str = ""


SLURM_KEYS = {
    "queue": "RELAGS_SLURM_QUEUE",
    "account": "RELAGS_SLURM_ACCOUNT",
    "memory": "RELAGS_SLURM_MEMORY",
    "walltime": "RELAGS_SLURM_WALLTIME",
    "prologue": "RELAGS_SLURM_PROLOGUE",
    "interface": "RELAGS_SLURM_INTERFACE",
    "start_timeout": "RELAGS_SLURM_START_TIMEOUT",
    "log_dir": "RELAGS_SLURM_LOG_DIR",
}
"""settings-file key (section ``slurm``) -> environment variable; the environment wins."""


def slurm_settings(file_settings: dict | None = None) -> SlurmSettings:
    """The SLURM settings from the environment, then the settings file, then the defaults."""
    if file_settings is None:
        from relags.config import read_settings

        file_settings = read_settings().get("slurm", {})
    raw = {k: os.environ.get(env) or file_settings.get(k) for k, env in SLURM_KEYS.items()}
    d = SlurmSettings()
    try:
        timeout = float(raw["start_timeout"]) if raw["start_timeout"] else d.start_timeout_s
    except ValueError:
        raise ConfigError(SLURM_KEYS["start_timeout"], f"not a number of seconds: {raw['start_timeout']!r}") from None
    return SlurmSettings(
        queue=raw["queue"] or "",
        account=raw["account"] or "",
        memory=raw["memory"] or d.memory,
        walltime=raw["walltime"] or d.walltime,
        prologue=tuple(s.strip() for s in (raw["prologue"] or "").split(";") if s.strip()),
        interface=raw["interface"] or "",
        start_timeout_s=timeout,
        log_directory=raw["log_dir"] or "",
    )


def slurm_cluster(n: int, env: dict[str, str]):
    """A ``dask_jobqueue.SLURMCluster`` of ``n`` single-core jobs, each exporting ``env`` before the
    settings' prologue; the worker runs this process's Python (``sys.executable``)."""
    try:
        from dask_jobqueue import SLURMCluster
    except ImportError:
        raise ConfigError(None, "--slurm needs dask-jobqueue: pip install dask-jobqueue==0.9.0") from None
    s = slurm_settings()
    kwargs = dict(
        cores=1,
        processes=1,
        memory=s.memory,
        walltime=s.walltime,
        queue=s.queue or None,
        account=s.account or None,
        job_script_prologue=[f"export {k}={shlex.quote(v)}" for k, v in env.items()] + list(s.prologue),
        job_name="relags-worker",
    )
    if s.interface:
        from distributed.utils import get_ip_interface

        kwargs["interface"] = s.interface  # the dashboard too, on a free port of that address
        kwargs["scheduler_options"] = {"dashboard_address": f"{get_ip_interface(s.interface)}:0"}
    if s.log_directory:
        kwargs["log_directory"] = s.log_directory
    cluster = SLURMCluster(**kwargs)
    cluster.scale(jobs=n)
    return cluster, s
