"""Console and log-file set-up of the ``relags`` command.

By default the console shows only what this project says: our loggers (``relags.*``, ``flows.*``)
at WARNING and above, the progress bar and the lines the commands echo (dashboard link, failures,
report path). Other libraries' records (Prefect's temporary-server notice, Dask's ``INFO
distributed.*``) stay off the console, and their progress bars (transformers' "Loading weights")
are switched off through their environment variables, which the Dask worker processes inherit.
``relags -v`` (INFO, everyone) or ``relags --log-level LEVEL`` (that level, everyone) show them.

Whatever the console shows, :func:`run_log` writes every record at INFO and above (WARNING for
Prefect, whose level is set by its environment) to ``<run folder>/relags.log`` while a run lasts.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
from pathlib import Path
from typing import Iterator

OWN = ("relags", "flows", "__main__")
"""Logger name prefixes that are this project's."""

QUIET_ENV = {
    "HF_HUB_DISABLE_PROGRESS_BARS": "1",  # transformers' and huggingface_hub's tqdm bars ("Loading weights")
    "TRANSFORMERS_VERBOSITY": "error",
    "TOKENIZERS_PARALLELISM": "false",  # its fork warning
    # Prefect's own console handler (its logging.yml, overridable by PREFECT_LOGGING_<PATH>): off in
    # the Dask workers too, whose stderr is ours; task-run records still reach Prefect's API (the UI),
    # a failed scene is reported by us (one line and failures.parquet)
    "PREFECT_LOGGING_HANDLERS_CONSOLE_LEVEL": "CRITICAL",
}
"""Environment set when the console is quiet (before the libraries import; workers inherit it)."""

FORMAT = "%(levelname)s %(name)s: %(message)s"


class OwnRecords(logging.Filter):
    """Passes records of this project's loggers only."""

    def filter(self, record: logging.LogRecord) -> bool:
        return record.name.split(".", 1)[0] in OWN


def _is_console(h: logging.Handler) -> bool:
    """A handler writing to the terminal (not a file, not e.g. pytest's in-memory capture)."""
    std = (sys.stderr, sys.stdout, sys.__stderr__, sys.__stdout__)
    return isinstance(h, logging.StreamHandler) and not isinstance(h, logging.FileHandler) and h.stream in std


def setup_console(verbose: bool = False, level: str | None = None) -> bool:
    """Configure the root logger's console output; returns True when the console is quiet.

    Args:
        verbose: INFO from every library.
        level: a logging level name for every library (overrides ``verbose``).
    """
    root = logging.getLogger()
    if not any(_is_console(h) for h in root.handlers):
        h = logging.StreamHandler()
        h.setFormatter(logging.Formatter(FORMAT))
        root.addHandler(h)
    if level or verbose:
        lv = logging.getLevelName(level.upper()) if level else logging.INFO
        if not isinstance(lv, int):
            raise ValueError(f"unknown log level {level!r}")
        root.setLevel(lv)
        for h in root.handlers:  # the console keeps this level while run_log lowers the root's
            if _is_console(h):
                h.setLevel(lv)
        return False
    for k, v in QUIET_ENV.items():
        os.environ.setdefault(k, v)
    quiet_console()
    return True


def quiet_console() -> None:
    """Put the own-records filter (and WARNING) on every console handler of the root logger, e.g.
    the one Prefect installs when it sets up its logging. Idempotent."""
    for h in logging.getLogger().handlers:
        if _is_console(h) and not any(isinstance(f, OwnRecords) for f in h.filters):
            h.addFilter(OwnRecords())
            h.setLevel(max(h.level, logging.WARNING))


def is_quiet() -> bool:
    """Whether :func:`setup_console` made the console quiet."""
    return any(isinstance(f, OwnRecords) for h in logging.getLogger().handlers for f in h.filters)


@contextlib.contextmanager
def run_log(run_dir: str | Path, name: str = "relags.log") -> Iterator[Path]:
    """Append every record at INFO and above to ``run_dir/name`` while the block runs."""
    path = Path(run_dir) / name
    path.parent.mkdir(parents=True, exist_ok=True)
    h = logging.FileHandler(path, encoding="utf-8")
    h.setLevel(logging.INFO)
    h.setFormatter(logging.Formatter("%(asctime)s " + FORMAT))
    root = logging.getLogger()
    level = root.level
    root.setLevel(min(level, logging.INFO) if level else logging.INFO)  # INFO reaches the file; consoles filter
    root.addHandler(h)
    try:
        yield path
    finally:
        root.removeHandler(h)
        root.setLevel(level)
        h.close()
