"""Shared fixtures of the scene-graph tests: planted 3DSSG-format scans and a small encoder."""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

import torch

torch.set_num_threads(1)  # 2 shared cores: two spinning OpenMP threads run ~10x slower than one


HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))


@pytest.fixture(scope="session")
def fixture_scans(tmp_path_factory):
    """(train root, held-out root) of planted scans: 12 and 5 scans, different seeds."""
    from _fixtures import write_3dssg

    base = tmp_path_factory.mktemp("3dssg")
    return write_3dssg(base / "train", 12, seed=1), write_3dssg(base / "holdout", 5, seed=2)


@pytest.fixture(scope="session")
def minilm():
    """The offline default text encoder."""
    from relags.encoders import get_encoder

    return get_encoder("minilm")


@pytest.fixture(scope="session")
def cli_model(fixture_scans, tmp_path_factory, minilm):
    """A model trained for 2 epochs by ``relags train-gnn`` on the planted scans (one ONNX export
    for the whole session): (onnx path, printed output)."""
    import contextlib
    import io

    from flows.cli import main

    out = tmp_path_factory.mktemp("cli") / "model.onnx"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["train-gnn", "--dataset", "fixture", "--root", str(fixture_scans[0]), "--out", str(out), "--epochs", "2",
                   "--seed", "3", "--holdout-root", str(fixture_scans[1]), "--card", str(out.with_name("MODEL_CARD.md")), "--threads", "1"])
    assert rc == 0
    return out, buf.getvalue()


class HashEncoder:
    """A deterministic toy text encoder (hash-seeded random unit vectors); counts encode calls."""

    def __init__(self, dim=16, name="hash16"):
        self.dim, self.name, self.calls = dim, name, 0

    def encode(self, texts):
        self.calls += 1
        out = []
        for t in texts:
            seed = int.from_bytes(t.encode()[:8].ljust(8, b"\0"), "little") ^ len(t)
            v = np.random.default_rng(seed).normal(size=self.dim)
            out.append(v / np.linalg.norm(v))
        return np.array(out, np.float32).reshape(-1, self.dim)


@pytest.fixture
def hash_encoder():
    return HashEncoder()
