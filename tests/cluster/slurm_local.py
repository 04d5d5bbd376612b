"""A single-node SLURM on this machine, from Debian's packages (``make cluster-setup``).

:func:`local_slurm` makes a fresh munge key, starts ``munged``, writes a ``slurm.conf`` for this
host (its name, CPUs and memory as ``slurmd -C`` reports them; loopback address, free ports, every
state and log file under one folder), starts ``slurmctld`` and ``slurmd`` in the foreground and
yields the environment that points SLURM's commands at it (``SLURM_CONF``). Job accounting without
a database: ``JobCompType=jobcomp/filetxt``, read back with ``sacct --completion``. On exit it
cancels every job, waits (bounded) for them to end, and stops slurmd, slurmctld and munged by
their process ids.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Iterator

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "flows"))
from procs import free_port, started, wait_for  # noqa: E402

TOOLS = ("munged", "slurmctld", "slurmd", "sbatch", "squeue", "scancel", "sacct", "sinfo", "scontrol")


def missing_tools() -> list[str]:
    return [t for t in TOOLS if shutil.which(t) is None and not Path("/usr/sbin", t).exists()]


def _which(name: str) -> str:
    return shutil.which(name) or str(Path("/usr/sbin") / name)


def node_line() -> str:
    """``NodeName=... CPUs=... RealMemory=...`` of this host, from ``slurmd -C``."""
    out = subprocess.run([_which("slurmd"), "-C"], capture_output=True, text=True, timeout=30, check=True).stdout
    return next(ln for ln in out.splitlines() if ln.startswith("NodeName="))


def slurm_conf(base: Path, node: str, ports: tuple[int, int]) -> str:
    host = node.split()[0].split("=", 1)[1]
    return "\n".join([
        "ClusterName=relagstest",
        f"SlurmctldHost={host}(127.0.0.1)",
        f"SlurmctldPort={ports[0]}",
        f"SlurmdPort={ports[1]}",
        "AuthType=auth/munge",
        "CredType=cred/munge",
        f"AuthInfo=socket={base}/munge/munge.sock",
        "SlurmUser=root",
        "SlurmdUser=root",
        f"StateSaveLocation={base}/state",
        f"SlurmdSpoolDir={base}/spool",
        f"SlurmctldPidFile={base}/slurmctld.pid",
        f"SlurmdPidFile={base}/slurmd.pid",
        f"SlurmctldLogFile={base}/log/slurmctld.log",
        f"SlurmdLogFile={base}/log/slurmd.log",
        "ProctrackType=proctrack/linuxproc",
        "TaskPlugin=task/none",
        "JobAcctGatherType=jobacct_gather/none",
        "AccountingStorageType=accounting_storage/none",
        "JobCompType=jobcomp/filetxt",
        f"JobCompLoc={base}/jobcomp.txt",
        "SchedulerType=sched/backfill",
        "SelectType=select/cons_tres",
        "SelectTypeParameters=CR_CPU",
        "ReturnToService=2",
        "MpiDefault=none",
        "CommunicationParameters=NoInAddrAny",
        f"{node} NodeAddr=127.0.0.1 State=UNKNOWN",
        f"PartitionName=relags Nodes={host} Default=YES MaxTime=01:00:00 State=UP",
        "",
    ])  # fmt: skip


def _run(cmd: list[str], env: dict[str, str]) -> str:
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=30).stdout


@contextlib.contextmanager
def local_slurm(base: Path) -> Iterator[dict[str, str]]:
    """munged + slurmctld + slurmd under ``base``; yields the environment for SLURM's commands."""
    for d in ("munge", "state", "spool", "log"):
        (base / d).mkdir(parents=True, exist_ok=True)
    os.chmod(base / "munge", 0o700)
    key = base / "munge" / "munge.key"
    key.write_bytes(os.urandom(1024))
    os.chmod(key, 0o400)
    conf = base / "slurm.conf"
    conf.write_text(slurm_conf(base, node_line(), (free_port(), free_port())))
    env = {**os.environ, "SLURM_CONF": str(conf)}
    sock = base / "munge" / "munge.sock"
    munged = [_which("munged"), "-F", "-f", f"--key-file={key}", f"--socket={sock}", f"--pid-file={base}/munge/munged.pid",
              f"--log-file={base}/log/munged.log", f"--seed-file={base}/munge/seed"]  # fmt: skip
    with started(munged, env, base / "log" / "munged.out") as pm:
        wait_for(sock.exists, "munged", pm, base / "log" / "munged.out", timeout_s=30)
        with started([_which("slurmctld"), "-D", "-f", str(conf)], env, base / "log" / "slurmctld.out") as pc:
            wait_for(lambda: "UP" in _run([_which("scontrol"), "ping"], env), "slurmctld", pc, base / "log" / "slurmctld.out")
            with started([_which("slurmd"), "-D", "-f", str(conf)], env, base / "log" / "slurmd.out") as pd:
                wait_for(lambda: _run([_which("sinfo"), "-h", "-o", "%T"], env).strip() == "idle", "slurmd", pd, base / "log" / "slurmd.out")
                try:
                    yield env
                finally:
                    _cancel_all(env)


def _cancel_all(env: dict[str, str], timeout_s: float = 60.0) -> None:
    """Cancel every job of this private controller and wait (bounded) until none is left."""
    subprocess.run([_which("scancel"), "--full", "--user", "root"], env=env, capture_output=True, timeout=30)
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s and _run([_which("squeue"), "-h", "-o", "%i"], env).strip():
        time.sleep(0.5)


def sacct_jobs(env: dict[str, str]) -> list[dict[str, str]]:
    """Finished jobs from the job-completion log (``sacct --completion``)."""
    out = _run([_which("sacct"), "--completion", "-P", "-n", "--format=JobID,JobName,State,ExitCode"], env)
    return [dict(zip(("id", "name", "state", "exit"), ln.split("|"))) for ln in out.splitlines() if ln.strip()]
