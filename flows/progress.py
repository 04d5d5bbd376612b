"""A rich progress bar over scenes × stages (a finished chain task ticks once per stage it ran)."""

from __future__ import annotations

import sys
import threading

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn


class StageProgress:
    """``with StageProgress(total, enabled) as p: p.tick(spec, stage, action, n)``.

    Shows the finished stages out of scenes × stages and the last scene that moved; written to
    stderr so that stdout stays machine-readable. Disabled (a no-op) when ``enabled`` is false.
    """

    def __init__(self, total: int, enabled: bool = True, label: str = "stages"):
        self.enabled = enabled
        self._lock = threading.Lock()
        self._progress = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[last]}"),
            TimeElapsedColumn(),
            console=Console(file=sys.stderr),
            transient=False,
        )
        self._task = None
        self._total = total
        self._label = label

    def __enter__(self) -> "StageProgress":
        if self.enabled:
            self._progress.start()
            self._task = self._progress.add_task(self._label, total=self._total, last="")
        return self

    def tick(self, spec, stage: str | None = None, action: str | None = None, n: int = 1) -> None:
        if not self.enabled:
            return
        with self._lock:
            what = spec.label + (f" {stage}" if stage else "") + (f" ({action})" if action else "")
            self._progress.update(self._task, advance=n, last=what)

    def __exit__(self, *exc: object) -> None:
        if self.enabled:
            self._progress.stop()
