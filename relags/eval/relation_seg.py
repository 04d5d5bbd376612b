"""ScanNet++ relation-guided 3D segmentation (RelationField benchmark; ALGORITHMS.md §7).

Protocol: 26 triplet queries ⟨s, p, o⟩ over 8 scenes; each query has a label per vertex of
``mesh_aligned_0.05.ply`` (0 = other, 1 = subject, 2 = object). The predicted subject set of a
query (the Gaussians of the triplet search's subjects) is transferred to the mesh vertices: a
vertex is predicted when its NEAREST Gaussian (L2, over Gaussians with opacity >= ``min_opacity``)
is in the subject set (ours: the benchmark states no transfer rule; this is the vertex-side
version of the nearest-point rule used for ScanNet). Score: IoU of predicted vs GT subject
vertices; mean over queries.
"""

from __future__ import annotations

import math
from typing import Iterable

import numpy as np

from relags.eval.masks import mask_iou


def subject_iou(pred_subject: np.ndarray, vertex_labels: np.ndarray, subject_label: int = 1) -> float:
    """3D IoU of a predicted subject vertex set against the GT subject vertices.

    Args:
        pred_subject: (V,) bool predicted subject per vertex.
        vertex_labels: (V,) int GT labels (1 = subject, 2 = object, 0 = other).
        subject_label: the subject's label value.

    Returns:
        IoU as float (NaN when both sets are empty).
    """
    return mask_iou(np.asarray(pred_subject, bool), np.asarray(vertex_labels) == subject_label)


def gaussians_to_vertices(
    vertices: np.ndarray,
    means: np.ndarray,
    selected: np.ndarray,
    opacities: np.ndarray | None = None,
    min_opacity: float = 0.0,
) -> np.ndarray:
    """Transfer a Gaussian selection to mesh vertices by nearest Gaussian.

    Args:
        vertices: (V, 3) mesh vertices.
        means: (N, 3) Gaussian centres.
        selected: (K,) indices of the selected Gaussians (into ``means``).
        opacities: optional (N,) opacities; Gaussians below ``min_opacity`` are not candidates.
        min_opacity: see ``opacities``.

    Returns:
        (V,) bool: the vertex's nearest candidate Gaussian is selected.
    """
    from scipy.spatial import cKDTree

    n = means.shape[0]
    sel = np.zeros(n, bool)
    sel[np.asarray(selected, np.int64)] = True
    cand = np.arange(n) if opacities is None else np.flatnonzero(np.asarray(opacities) >= min_opacity)
    if cand.size == 0:
        return np.zeros(vertices.shape[0], bool)
    _, idx = cKDTree(np.asarray(means, np.float64)[cand]).query(np.asarray(vertices, np.float64), k=1)
    return sel[cand[idx]]


def mean_over_queries(ious: Iterable[float]) -> float:
    """NaN-mean of per-query IoUs."""
    a = np.asarray(list(ious), np.float64)
    return math.nan if a.size == 0 or np.all(np.isnan(a)) else float(np.nanmean(a))
