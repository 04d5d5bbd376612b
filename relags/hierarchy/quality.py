"""Diagnostics of a clustering against ground-truth instance ids (used by tests and benchmarks)."""

from __future__ import annotations

import numpy as np
from jaxtyping import Int


def best_match_iou(gt: Int[np.ndarray, "N"], pred: Int[np.ndarray, "N"]) -> np.ndarray:
    """Per ground-truth id (in increasing order), the best IoU over predicted clusters.

    Both arrays label the same N points; −1 means "no id" (a gt −1 point is ignored, a pred −1
    point belongs to no cluster and so counts against the IoU of its gt id).

    >>> best_match_iou(np.array([0, 0, 1, 1]), np.array([5, 5, 5, -1])).round(3).tolist()
    [0.667, 0.25]
    """
    gt = np.asarray(gt, np.int64)
    pred = np.asarray(pred, np.int64)
    g_ok = gt >= 0
    ids, g = np.unique(gt[g_ok], return_inverse=True)
    p = pred[g_ok]
    gs = np.bincount(g, minlength=ids.size)
    both = p >= 0
    if not both.any():
        return np.zeros(ids.size)
    ps = np.bincount(pred[pred >= 0])
    key, cnt = np.unique(g[both] * ps.size + p[both], return_counts=True)
    gi, pi = key // ps.size, key % ps.size
    iou = cnt / (gs[gi] + ps[pi] - cnt)
    best = np.zeros(ids.size)
    np.maximum.at(best, gi, iou)
    return best
