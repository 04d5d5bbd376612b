"""GT object ↔ predicted cluster matching by 3D box IoU over all hierarchy levels (ALGORITHMS.md §7).

Each GT object is matched to the cluster, at ANY level, whose oriented bounding box has the
highest IoU with the GT object's box (the paper's 3DSSG protocol). Several GT objects may match
the same cluster. A GT object whose best IoU is 0 (or below ``min_iou``) is unmatched: its score
row becomes NaN and it counts as a miss. Equal IoUs resolve to the first cluster in the order
given; :func:`relags.eval.benchmarks.evaluate_scene` passes the top level first, so a cluster that
is identical at several levels matches at the top level, where the inter-object edges are.

The IoU and box fitting are :func:`relags.graph.geometry.obb_iou` and ``fit_obb`` (PCA boxes with
half-extents); tests may pass any ``iou_fn`` (e.g. an axis-aligned IoU).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np


@dataclass(frozen=True)
class Matching:
    """Best cluster per GT object.

    Attributes:
        level: (G,) int64 hierarchy level (1 = finest) of the matched cluster, −1 when unmatched.
        cluster: (G,) int64 cluster id at that level, −1 when unmatched.
        iou: (G,) float64 the best IoU (0 when unmatched).
    """

    level: np.ndarray
    cluster: np.ndarray
    iou: np.ndarray

    @property
    def matched(self) -> np.ndarray:
        """(G,) bool: the GT object has a cluster."""
        return self.cluster >= 0


def _aabb(boxes: Sequence) -> tuple[np.ndarray, np.ndarray]:
    c = np.stack([b.center for b in boxes])  # [K, 3]
    ext = np.einsum("kij,kj->ki", np.abs(np.stack([b.R for b in boxes])), np.stack([b.half_extents for b in boxes]))
    return c - ext, c + ext


def _iou_matrix(gt_boxes: Sequence, cluster_boxes: Sequence, iou_fn: Callable | None) -> np.ndarray:
    if iou_fn is None:
        from relags.graph.geometry import obb_iou

        # Boxes whose world-axis-aligned bounds do not overlap have IoU 0: skip the exact clipping.
        lo_g, hi_g = _aabb(gt_boxes)
        lo_c, hi_c = _aabb(cluster_boxes)
        near = np.all((lo_g[:, None] < hi_c[None]) & (lo_c[None] < hi_g[:, None]), axis=2)  # [G, K]
        out = np.zeros(near.shape)
        for i, j in zip(*np.nonzero(near)):
            out[i, j] = obb_iou(gt_boxes[i], cluster_boxes[j])
        return out
    return np.array([[float(iou_fn(g, c)) for c in cluster_boxes] for g in gt_boxes]).reshape(len(gt_boxes), -1)


def match_gt_to_clusters(
    gt_boxes: Sequence,
    cluster_boxes: Sequence,
    cluster_level: np.ndarray,
    cluster_id: np.ndarray,
    iou_fn: Callable | None = None,
    min_iou: float = 0.0,
) -> Matching:
    """Match every GT box to the cluster box of highest IoU.

    Args:
        gt_boxes: G boxes (``OBB`` from ``fit_obb`` or whatever ``iou_fn`` accepts).
        cluster_boxes: K boxes of the clusters of all levels, flattened.
        cluster_level: (K,) level of each cluster box.
        cluster_id: (K,) cluster id within its level.
        iou_fn: ``iou_fn(a, b) -> float``; default :func:`relags.graph.geometry.obb_iou` (pairs
            whose world-axis-aligned bounds are disjoint are 0 without clipping).
        min_iou: matches with IoU <= this are dropped (0: any overlap matches).

    Returns:
        :class:`Matching`.
    """
    lv = np.asarray(cluster_level, np.int64)
    cid = np.asarray(cluster_id, np.int64)
    if lv.shape != (len(cluster_boxes),) or cid.shape != lv.shape:
        raise ValueError(f"expected cluster_level and cluster_id ({len(cluster_boxes)},), got {lv.shape}, {cid.shape}")
    g = len(gt_boxes)
    level = np.full(g, -1, np.int64)
    cluster = np.full(g, -1, np.int64)
    best = np.zeros(g, np.float64)
    if g == 0 or len(cluster_boxes) == 0:
        return Matching(level, cluster, best)
    ious = _iou_matrix(gt_boxes, cluster_boxes, iou_fn)  # [G, K]
    j = np.argmax(ious, axis=1)  # first maximum
    ok = ious[np.arange(g), j] > min_iou
    level[ok], cluster[ok], best[ok] = lv[j[ok]], cid[j[ok]], ious[np.arange(g), j][ok]
    return Matching(level, cluster, best)


def cluster_point_sets(labels: np.ndarray, points: np.ndarray) -> list[tuple[int, int, np.ndarray]]:
    """The member points of every cluster of every level.

    Args:
        labels: (L, N) int cluster id per Gaussian and level (−1 = pruned).
        points: (N, 3) Gaussian centres.

    Returns:
        ``[(level (1-based), cluster_id, (n_c, 3) points), ...]`` ordered by level then id.
    """
    out = []
    for li in range(labels.shape[0]):
        lab = labels[li]
        valid = lab >= 0
        order = np.argsort(lab[valid], kind="stable")
        lab_sorted = lab[valid][order]
        pts_sorted = points[valid][order]
        ids, starts = np.unique(lab_sorted, return_index=True)
        bounds = np.append(starts, lab_sorted.size)
        for k, c in enumerate(ids):
            out.append((li + 1, int(c), pts_sorted[bounds[k] : bounds[k + 1]]))
    return out
