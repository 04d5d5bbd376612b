"""ScanNet v2 adapter (3D semantic segmentation benchmark; layout in ``datasets/scannet.yaml``).

GT: ``<scene>/<scene>_vh_clean_2.labels.ply`` whose vertex property ``label`` is the NYU40 id.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from relags.datasets._layout import dataset_yaml, require_file, scene_paths, scene_refs
from relags.datasets.base import SceneInputs, SceneRef, safe_join
from relags.errors import DatasetError, InputError

NAME = "scannet"


def _folder(name: str) -> str:
    return name


def list_scenes(root: str | Path, scenes: Sequence[str] | None = None) -> list[SceneRef]:
    """The benchmark's scenes under ``root`` (``datasets/scannet.yaml``), or the ``scenes`` named."""
    return scene_refs(NAME, Path(root), dataset_yaml(NAME)["scenes"], scenes, _folder)


def load_inputs(ref: SceneRef) -> SceneInputs:
    """Paths of one scene; ``gt["labels_ply"]`` is the labelled mesh."""
    folder = safe_join(ref.root, _folder(ref.name))
    labels = require_file(folder / f"{ref.name}_vh_clean_2.labels.ply", "ScanNet labelled mesh")
    p = scene_paths(folder)
    return SceneInputs(ref, p["ply"], p["cameras"], p["language"], p["images"], {"labels_ply": labels})


@dataclass(frozen=True, eq=False)
class ScanNetGT:
    """ScanNet GT points.

    Attributes:
        points: (P, 3) float64 labelled vertices, or None when the labels are per Gaussian.
        labels: (P,) int64 NYU40 ids (0 = unannotated).
    """

    points: np.ndarray | None
    labels: np.ndarray


def load_scannet_gt(inputs: SceneInputs) -> ScanNetGT:
    """Read ``gt["labels_ply"]`` (vertex ``label``) or ``gt["gaussian_labels"]`` (.npy per Gaussian)."""
    if "labels_ply" in inputs.gt:
        from relags.io import read_points_ply

        path = Path(inputs.gt["labels_ply"])
        try:
            pc = read_points_ply(path)
        except InputError as e:
            raise DatasetError(path, e.problem) from None
        if "label" not in pc.props:
            raise DatasetError(path, "labelled mesh has no vertex property 'label'")
        return ScanNetGT(pc.xyz, np.asarray(pc.props["label"], np.int64))
    if "gaussian_labels" in inputs.gt:
        path = Path(inputs.gt["gaussian_labels"])
        from relags.io._npy import load_npy

        lab = load_npy(path, DatasetError)
        if lab.ndim != 1 or not np.issubdtype(lab.dtype, np.integer):
            raise DatasetError(path, f"expected (N,) integer labels, got {lab.dtype} {lab.shape}")
        return ScanNetGT(None, lab.astype(np.int64))
    raise DatasetError(inputs.ply, "scene has no ScanNet ground truth (gt 'labels_ply' or 'gaussian_labels')")


def subset_classes(subset: str) -> tuple[tuple[int, ...], tuple[str, ...]]:
    """NYU40 ids and query names of a subset (``"in19"``, ``"in15"``, ``"in10"``)."""
    from relags.datasets.vocab import nyu40

    t = nyu40()
    if subset not in t.subsets:
        raise DatasetError(None, f"unknown ScanNet subset {subset!r} (known: {', '.join(t.subsets)})")
    ids = t.subsets[subset]
    return ids, tuple(t.names[i] for i in ids)
