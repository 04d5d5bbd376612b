"""ScanNet 3D semantic segmentation: mIoU and mAcc over the classes present (ALGORITHMS.md §7).

Protocol (OpenGaussian / THGS / ReLaGS on 10 ScanNet scenes, 19/15/10-class subsets):
- GT = NYU40 label of each vertex of ``<scene>_vh_clean_2.labels.ply``. Gaussians initialised from
  those vertices map 1:1; after pruning or densification each Gaussian takes the label of its
  NEAREST GT vertex (L2; :func:`nearest_labels`).
- Gaussians with opacity < 0.1 are ignored, as are GT labels outside the evaluated subset.
- Prediction: argmax cosine of the Gaussian's (cluster) feature over the subset's class names
  (:func:`predict_classes`).
- Per scene: IoU_c = TP/(TP+FP+FN), Acc_c = TP/(TP+FN) for every subset class present in the GT
  of the evaluated points; mIoU / mAcc = their means. Mean over scenes.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np


def semantic_miou(pred: np.ndarray, gt: np.ndarray, classes: Sequence[int]) -> tuple[float, float]:
    """Per-scene mIoU and mAcc over the subset classes present in the GT.

    Points whose GT label is not in ``classes`` are ignored entirely (neither TP, FP nor FN).
    A prediction outside ``classes`` at an evaluated point is simply wrong (an FN of its GT class).

    Args:
        pred: (N,) int predicted class id per point.
        gt: (N,) int GT class id per point.
        classes: the evaluated class ids (e.g. the NYU40 ids of the 19-class subset).

    Returns:
        ``(miou, macc)`` as floats; ``(nan, nan)`` when no evaluated point remains.

    >>> semantic_miou(np.array([1, 1, 2, 2]), np.array([1, 2, 2, 2]), [1, 2])
    (0.5833333333333333, 0.8333333333333333)
    """
    pred = np.asarray(pred, np.int64)
    gt = np.asarray(gt, np.int64)
    if pred.shape != gt.shape or pred.ndim != 1:
        raise ValueError(f"expected pred and gt of one shape (N,), got {pred.shape} and {gt.shape}")
    cls = np.unique(np.asarray(list(classes), np.int64))
    valid = np.isin(gt, cls)
    p, g = pred[valid], gt[valid]
    if g.size == 0:
        return math.nan, math.nan
    gi = np.searchsorted(cls, g)  # [n] class slot of GT
    in_set = np.isin(p, cls)
    pi = np.where(in_set, np.searchsorted(cls, np.where(in_set, p, cls[0])), cls.size)  # slot C = "other"
    conf = np.zeros((cls.size, cls.size + 1), np.int64)  # [C, C+1] gt x pred
    np.add.at(conf, (gi, pi), 1)
    tp = np.diag(conf[:, : cls.size]).astype(np.float64)
    gt_count = conf.sum(axis=1).astype(np.float64)
    pred_count = conf[:, : cls.size].sum(axis=0).astype(np.float64)
    present = gt_count > 0
    iou = tp[present] / (gt_count[present] + pred_count[present] - tp[present])
    acc = tp[present] / gt_count[present]
    return float(iou.mean()), float(acc.mean())


def nearest_labels(points: np.ndarray, gt_points: np.ndarray, gt_labels: np.ndarray) -> np.ndarray:
    """Label of the nearest GT point (L2) for every query point (pruned/densified Gaussians).

    Args:
        points: (N, 3) Gaussian centres.
        gt_points: (P, 3) GT vertices.
        gt_labels: (P,) their labels.

    Returns:
        (N,) labels; exact ties in distance resolve to the GT point found first by the KD-tree.
    """
    from scipy.spatial import cKDTree

    gt_points = np.asarray(gt_points, np.float64)
    if gt_points.shape[0] == 0:
        raise ValueError("no GT points to assign labels from")
    _, idx = cKDTree(gt_points).query(np.asarray(points, np.float64), k=1)
    return np.asarray(gt_labels)[idx]


def predict_classes(features: np.ndarray, class_embeddings: np.ndarray, class_ids: Sequence[int]) -> np.ndarray:
    """Argmax-cosine class per row (first class on exact ties).

    Args:
        features: (N, D) per-point features (zero rows allowed: they take the first class).
        class_embeddings: (C, D) text embeddings of the class names.
        class_ids: (C,) the class id of each embedding.

    Returns:
        (N,) int64 predicted class ids.
    """
    f = np.asarray(features, np.float32)
    t = np.asarray(class_embeddings, np.float32)
    f = f / np.maximum(np.linalg.norm(f, axis=1, keepdims=True), 1e-12)
    t = t / np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)
    return np.asarray(class_ids, np.int64)[np.argmax(f @ t.T, axis=1)]


def scannet_scene_scores(
    gaussian_features: np.ndarray,
    opacities: np.ndarray,
    gt_labels: np.ndarray,
    class_embeddings: np.ndarray,
    class_ids: Sequence[int],
    min_opacity: float = 0.1,
) -> tuple[float, float]:
    """One ScanNet scene's (mIoU, mAcc) from per-Gaussian features and per-Gaussian GT labels.

    Args:
        gaussian_features: (N, D) the feature of each Gaussian's cluster (zero rows = unassigned).
        opacities: (N,) activated opacities; Gaussians below ``min_opacity`` are ignored.
        gt_labels: (N,) NYU40 label per Gaussian (1:1 or from :func:`nearest_labels`).
        class_embeddings: (C, D) text embeddings of the subset's class names.
        class_ids: (C,) NYU40 ids of those classes.
        min_opacity: opacity threshold (0.1 in the protocol).
    """
    keep = np.asarray(opacities) >= min_opacity
    pred = predict_classes(gaussian_features[keep], class_embeddings, class_ids)
    return semantic_miou(pred, np.asarray(gt_labels)[keep], class_ids)
