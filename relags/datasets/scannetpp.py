"""ScanNet++ adapter for RelationField's relation-guided segmentation (layout in ``datasets/scannetpp.yaml``)."""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from relags.datasets._layout import dataset_yaml, require_file, scene_paths, scene_refs
from relags.datasets.base import SceneInputs, SceneRef, safe_join
from relags.errors import DatasetError, InputError

NAME = "scannetpp"
COLUMNS = ("query_id", "subject", "predicate", "object")
"""Required CSV columns (``id`` is accepted for ``query_id``, as the synthetic set writes it)."""


def list_scenes(root: str | Path, scenes: Sequence[str] | None = None) -> list[SceneRef]:
    """The benchmark's 8 scenes under ``root``, or the ``scenes`` named."""
    return scene_refs(NAME, Path(root), dataset_yaml(NAME)["scenes"], scenes, lambda n: n)


def load_inputs(ref: SceneRef) -> SceneInputs:
    """Paths of one scene; gt keys ``queries``, ``query_labels``, ``mesh``."""
    root = Path(ref.root)
    folder = safe_join(root, ref.name)
    gt = {
        "queries": require_file(root / "relation_queries.csv", "RelationField query CSV"),
        "query_labels": safe_join(root, f"relation_labels/{ref.name}"),
        "mesh": require_file(folder / "scans" / "mesh_aligned_0.05.ply", "ScanNet++ mesh"),
    }
    p = scene_paths(folder)
    return SceneInputs(ref, p["ply"], p["cameras"], p["language"], p["images"], gt)


@dataclass(frozen=True, eq=False)
class RelationQuery:
    """One triplet query and its per-vertex labels (1 = subject, 2 = object, 0 = other)."""

    query_id: str
    subject: str
    predicate: str
    object: str
    labels: np.ndarray


def _read_rows(path: Path, scene: str) -> list[dict]:
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            names = list(reader.fieldnames or [])
            if "query_id" not in names and "id" in names:
                names.append("query_id")
            missing = [c for c in COLUMNS if c not in names]
            if missing:
                raise DatasetError(path, f"query CSV lacks columns {missing}")
            rows = [{**r, "query_id": r.get("query_id", r.get("id"))} for r in reader]
    except OSError as e:
        raise DatasetError(path, f"cannot read: {e.strerror}") from None
    if any("scene" in r for r in rows):
        rows = [r for r in rows if r.get("scene") == scene]
    return rows


def _read_labels(path: Path, n: int | None) -> np.ndarray:
    try:
        lab = np.load(path, allow_pickle=False) if path.suffix == ".npy" else np.loadtxt(path, dtype=np.int64, ndmin=1)
    except FileNotFoundError:
        raise DatasetError(path, "query label file not found") from None
    except (OSError, ValueError) as e:
        raise DatasetError(path, f"cannot read query labels: {e}") from None
    lab = np.asarray(lab)
    if lab.ndim != 1 or not np.issubdtype(lab.dtype, np.integer):
        raise DatasetError(path, f"expected one integer per vertex, got {lab.dtype} {lab.shape}")
    if n is not None and lab.shape[0] != n:
        raise DatasetError(path, f"expected {n} labels (one per vertex), got {lab.shape[0]}")
    return lab.astype(np.int64)


def _label_matrix(path: Path, n_rows: int, n: int | None) -> np.ndarray:
    try:
        lab = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise DatasetError(path, f"cannot read query labels: {e}") from None
    if lab.ndim != 2 or lab.shape[0] != n_rows or not np.issubdtype(lab.dtype, np.integer):
        msg = f"expected ({n_rows}, N) integer labels (one row per query), got {lab.dtype} {lab.shape}"
        raise DatasetError(path, msg)
    if n is not None and lab.shape[1] != n:
        raise DatasetError(path, f"expected {n} labels per query, got {lab.shape[1]}")
    return lab.astype(np.int64)


def load_queries(inputs: SceneInputs, n_vertices: int | None = None) -> list[RelationQuery]:
    """The scene's triplet queries with their label arrays (checked against ``n_vertices``).

    ``gt["query_labels"]`` is a folder of per-query files, or one ``.npy`` (Q, N) matrix whose
    rows follow the CSV's rows (the synthetic layout).
    """
    path = Path(inputs.gt["queries"])
    folder = Path(inputs.gt["query_labels"])
    rows = _read_rows(path, inputs.ref.name)
    if folder.suffix == ".npy":
        mat = _label_matrix(folder, len(rows), n_vertices)
        return [RelationQuery(str(r["query_id"]).strip(), r["subject"].strip(), r["predicate"].strip(),
                              r["object"].strip(), mat[i]) for i, r in enumerate(rows)]  # fmt: skip
    out = []
    for r in rows:
        qid = str(r["query_id"]).strip()
        if r.get("label_file"):
            lp = safe_join(Path(path).parent, r["label_file"])
        else:
            cand = [folder / f"{qid}.txt", folder / f"{qid}.npy"]
            lp = next((c for c in cand if c.is_file()), cand[0])
        labels = _read_labels(lp, n_vertices)
        out.append(RelationQuery(qid, r["subject"].strip(), r["predicate"].strip(), r["object"].strip(), labels))
    return out


def load_mesh_vertices(inputs: SceneInputs) -> np.ndarray | None:
    """(V, 3) vertices of ``gt["mesh"]``, or None when the labels index the Gaussians (synthetic)."""
    if "mesh" not in inputs.gt:
        return None
    from relags.io import read_points_ply

    try:
        return read_points_ply(inputs.gt["mesh"]).xyz
    except InputError as e:
        raise DatasetError(inputs.gt["mesh"], e.problem) from None
