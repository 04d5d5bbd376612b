"""Shared fixtures: the ``../shared`` folder beside the project, and fresh caches for the session.

Before anything else is imported, every cache that the code or its libraries write outside the
clone (ours, Prefect's, Hugging Face's, matplotlib's, numba's, torch's, and whatever lives under
HOME or XDG_*) points into one new temporary folder. No test can then pass or fail because of
what an earlier run, or another project, left on the machine; child processes (Dask workers, CLI
runs) inherit the same folder, so one session shares its own caches and nothing else.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"

TEST_CACHES = Path(tempfile.mkdtemp(prefix="relags-test-home-"))
"""This session's HOME and caches (removed by nothing: the OS temp folder's policy applies)."""
_FRESH = {
    "HOME": "home", "XDG_CACHE_HOME": "home/.cache", "XDG_CONFIG_HOME": "home/.config",
    "XDG_DATA_HOME": "home/.local/share", "RELAGS_CACHE": "relags", "PREFECT_HOME": "prefect",
    "HF_HOME": "huggingface", "HF_MODULES_CACHE": "huggingface/modules",  # remote code of local model folders
    "MPLCONFIGDIR": "matplotlib", "NUMBA_CACHE_DIR": "numba", "TORCH_HOME": "torch", "TORCHINDUCTOR_CACHE_DIR": "torchinductor",
}  # fmt: skip
for _var, _sub in _FRESH.items():
    (TEST_CACHES / _sub).mkdir(parents=True, exist_ok=True)
    os.environ[_var] = str(TEST_CACHES / _sub)

os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")


@pytest.fixture(scope="session")
def shared() -> Path:
    """The shared data folder; tests that need it skip when it is absent."""
    if not (SHARED / "data").is_dir():
        pytest.skip(f"needs ../shared/data beside the project ({SHARED} is absent)")
    return SHARED


@pytest.fixture(scope="session")
def real_data(shared: Path) -> Path:
    return shared / "data" / "real"


@pytest.fixture(scope="session")
def vocab_dir(shared: Path) -> Path:
    return shared / "data" / "vocab"


def pytest_collection_modifyitems(config, items):
    try:
        import torch

        has_cuda = torch.cuda.is_available()
    except Exception:
        has_cuda = False
    if not has_cuda:
        skip = pytest.mark.skip(reason="needs a CUDA device")
        for item in items:
            if "gpu" in item.keywords:
                item.add_marker(skip)
