"""The quiet console (flows/logs.py): our lines only unless -v / --log-level; the run log keeps all.

Each case runs in a fresh interpreter, so logging and environment state cannot leak between tests.
"""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

SCRIPT = """
import logging, os, sys
from flows.logs import run_log, setup_console
setup_console({verbose!r}, {level!r})
with run_log(sys.argv[1]):
    logging.getLogger("distributed.scheduler").info("scheduler chatter")
    logging.getLogger("prefect").warning("prefect notice")
    logging.getLogger("relags.viz.gallery").warning("our warning")
    logging.getLogger("flows.benchmark").info("our info")
print("HF_HUB_DISABLE_PROGRESS_BARS=" + os.environ.get("HF_HUB_DISABLE_PROGRESS_BARS", ""))
"""


def _run(tmp_path, verbose=False, level=None):
    env = {k: v for k, v in os.environ.items() if k not in ("HF_HUB_DISABLE_PROGRESS_BARS",)}
    env["PYTHONPATH"] = str(ROOT)
    code = SCRIPT.format(verbose=verbose, level=level)
    p = subprocess.run([sys.executable, "-c", code, str(tmp_path)], env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    return p, (tmp_path / "relags.log").read_text()


def test_the_quiet_console_shows_only_our_warnings_and_the_run_log_keeps_everything(tmp_path):
    p, log = _run(tmp_path)
    assert p.stderr.splitlines() == ["WARNING relags.viz.gallery: our warning"]
    assert p.stdout.strip() == "HF_HUB_DISABLE_PROGRESS_BARS=1"  # transformers' bars off, inherited by workers
    for text in ("scheduler chatter", "prefect notice", "our warning", "our info"):
        assert text in log


def test_verbose_and_log_level_let_other_libraries_through(tmp_path):
    p, _ = _run(tmp_path, verbose=True)
    assert "INFO distributed.scheduler: scheduler chatter" in p.stderr and "WARNING prefect: prefect notice" in p.stderr
    assert p.stdout.strip() == "HF_HUB_DISABLE_PROGRESS_BARS="
    p, _ = _run(tmp_path, level="warning")
    assert "scheduler chatter" not in p.stderr and "WARNING prefect: prefect notice" in p.stderr


def test_the_cli_takes_verbose_and_log_level_before_the_command():
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-c", "import sys; from flows.cli import main; sys.exit(main())"]
    p = subprocess.run(cmd + ["--log-level", "LOUD", "info"], env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "unknown log level 'LOUD'" in p.stderr + p.stdout
    p = subprocess.run(cmd + ["--help"], env=env, capture_output=True, text=True, timeout=120)
    assert "--verbose" in p.stdout and "--log-level" in p.stdout
