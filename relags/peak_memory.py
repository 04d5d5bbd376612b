"""Peak resident memory of this process over a block (the ``peak_rss_mb`` of ``timings.parquet``)."""

from __future__ import annotations

import re
import threading
from pathlib import Path


def status_kb(field_name: str) -> float | None:
    try:
        text = Path("/proc/self/status").read_text()
    except OSError:
        return None
    m = re.search(rf"^{field_name}:\s+(\d+)\s+kB", text, re.M)
    return None if m is None else float(m.group(1))


class PeakMemory:
    """Peak resident memory of this process over a block, in MiB.

    On Linux the kernel's high-water mark (``VmHWM``) is reset on entry through
    ``/proc/self/clear_refs`` so the figure belongs to the block alone; where that is refused a
    sampling thread (every 20 ms) stands in.
    """

    def __enter__(self) -> "PeakMemory":
        self.peak_mb = 0.0
        self._stop = threading.Event()
        self._thread = None
        try:
            Path("/proc/self/clear_refs").write_text("5")
            self._hwm = status_kb("VmHWM") is not None
        except OSError:
            self._hwm = False
        if not self._hwm:
            self._thread = threading.Thread(target=self._sample, daemon=True)
            self._thread.start()
        return self

    def _sample(self) -> None:
        while not self._stop.is_set():
            self.peak_mb = max(self.peak_mb, (status_kb("VmRSS") or 0.0) / 1024.0)
            self._stop.wait(0.02)

    def __exit__(self, *exc: object) -> None:
        if self._hwm:
            self.peak_mb = (status_kb("VmHWM") or 0.0) / 1024.0
        else:
            self._stop.set()
            self._thread.join()
            self.peak_mb = max(self.peak_mb, (status_kb("VmRSS") or 0.0) / 1024.0)
