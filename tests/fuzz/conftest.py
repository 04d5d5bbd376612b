"""Hypothesis profiles of the fuzz suite (applied per test through ``fuzz_settings()``, never
loaded globally, so other hypothesis tests keep their own settings).

- ``relags-fuzz`` (default, CI): a fixed number of examples per test, derandomized (the same
  cases on every run), no example database and hypothesis' caches in the temp folder (nothing is
  written into the repository), no hypothesis deadline (the harness bounds time itself with
  SIGALRM, which also catches hangs).
- ``RELAGS_FUZZ_EXAMPLES=5000``: the deep profile, that many examples per test (still
  derandomized); with ``RELAGS_FUZZ_RANDOM=1`` as well, hypothesis draws new random cases on
  every run instead (still no database).

At the end of a run the outcome counts per format (cases loaded / rejected, largest peak
allocation) are printed in a 'relags fuzz outcomes' section.
"""

from __future__ import annotations

import os

import tempfile
from pathlib import Path

from hypothesis import HealthCheck, settings
from hypothesis.configuration import set_hypothesis_home_dir

# Hypothesis keeps caches (not examples: database=None) in .hypothesis/ of the working directory;
# keep them out of the repository.
set_hypothesis_home_dir(Path(tempfile.gettempdir()) / "relags-fuzz-hypothesis")

_CI_EXAMPLES = 60
_deep = int(os.environ.get("RELAGS_FUZZ_EXAMPLES", "0") or 0)
_random = os.environ.get("RELAGS_FUZZ_RANDOM", "") not in ("", "0")

settings.register_profile(
    "relags-fuzz",
    max_examples=_deep or _CI_EXAMPLES,
    derandomize=not _random,
    database=None,
    deadline=None,
    print_blob=False,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much,
                           HealthCheck.function_scoped_fixture, HealthCheck.large_base_example],  # fmt: skip
)


def pytest_terminal_summary(terminalreporter):
    import sys

    h = sys.modules.get("_fuzz_harness")
    if h is None or not h.STATS:
        return
    terminalreporter.section("relags fuzz outcomes")
    for fmt in sorted(h.STATS):
        c = h.STATS[fmt]
        parts = ", ".join(f"{k}={v}" for k, v in sorted(c.items()))
        peak, size = h.PEAKS[fmt]
        terminalreporter.write_line(f"{fmt}: {sum(c.values())} cases ({parts}); max peak {peak} B ({size} B input)")
