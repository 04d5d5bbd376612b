"""Shared fixtures: the ``../shared`` folder beside the project, and a temporary PREFECT_HOME."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"

os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
# remote code of local model folders (the Jina-shaped test folder) is copied here, not under ~
os.environ.setdefault("HF_MODULES_CACHE", str(ROOT / ".cache" / "hf_modules"))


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
