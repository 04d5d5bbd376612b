"""The contract between dataset adapters and the pipeline."""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

from relags.errors import DatasetError

ADAPTERS = {
    "synthetic": "relags.datasets.synthetic",
    "scannet": "relags.datasets.scannet",
    "3dssg": "relags.datasets.threedssg",
    "lerf": "relags.datasets.lerf",
    "scannetpp": "relags.datasets.scannetpp",
}


@dataclass(frozen=True)
class SceneRef:
    """One scene of one dataset."""

    dataset: str
    name: str
    root: Path


@dataclass(frozen=True)
class SceneInputs:
    """Paths to one scene's inputs. Only ``ply`` and ``cameras`` are required.

    Attributes:
        ref: the scene.
        ply: the trained Gaussians (INRIA PLY).
        cameras: cameras.json, a COLMAP ``sparse/0`` folder or a transforms.json.
        language: the ``language_features`` folder (LangSplat layout), if any.
        images: the RGB images folder, if any.
        gt: ground-truth paths by name (adapter-specific keys, e.g. ``"relationships"``).
    """

    ref: SceneRef
    ply: Path
    cameras: Path
    language: Path | None = None
    images: Path | None = None
    gt: Mapping[str, Path] = field(default_factory=dict)


def get_adapter(name: str):
    """The adapter module for dataset ``name``."""
    if name not in ADAPTERS:
        raise DatasetError(None, f"unknown dataset {name!r} (known: {', '.join(sorted(ADAPTERS))})")
    return importlib.import_module(ADAPTERS[name])


def safe_join(root: Path, relative: str | Path) -> Path:
    """``root / relative``, refusing paths that escape ``root`` (manifests are untrusted)."""
    root = Path(root).resolve()
    p = (root / relative).resolve()
    if p != root and root not in p.parents:
        raise DatasetError(relative, f"path escapes the dataset root {root}")
    return p
