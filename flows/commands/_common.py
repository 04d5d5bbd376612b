"""Options shared by the orchestration commands."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

SET_HELP = "Override one config field, stage.field=value (repeatable), e.g. --set prune.tau_contrib=5e-3."
CONFIG_HELP = "YAML run config (stage name -> fields); --set overrides apply after it."
WORKERS_HELP = "Local Dask workers (one single-threaded process each; default: one per core)."
ADDRESS_HELP = "Address of an existing Dask scheduler, e.g. tcp://host:8786 (instead of a local cluster)."
SLURM_HELP = "Start a dask-jobqueue SLURMCluster with --workers single-core jobs (RELAGS_SLURM_* settings)."
INPROC_HELP = "Run here, one scene after another, without Prefect or Dask."


def split_list(values: Optional[list[str]]) -> list[str] | None:
    """``--scenes a,b --scenes c`` -> ['a', 'b', 'c'] (None when not given)."""
    if not values:
        return None
    return [v.strip() for item in values for v in item.split(",") if v.strip()]


def check_workers(workers: Optional[int], address: Optional[str], slurm: bool) -> None:
    if address and (workers or slurm):
        raise typer.BadParameter("give --workers/--slurm or --address, not both")
    if workers is not None and workers < 1:
        raise typer.BadParameter("--workers must be at least 1")


def report_path(run_dir: Path) -> Path:
    return run_dir / "benchmark.html"


def resolve_config(config: Optional[Path], sets: Optional[list[str]]):
    """The run config from ``--config FILE`` and ``--set stage.field=value`` options.

    Defaults, then the YAML file, then the overrides in order. An unknown stage or field, or a
    value of the wrong type, raises :class:`relags.errors.ConfigError` (the CLI prints its one
    line and exits with code 2).
    """
    from relags.config import load_config

    return load_config(config, sets or ())
