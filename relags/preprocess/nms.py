"""LangSplat's mask suppression (``mask_nms`` of its ``preprocess.py``), vectorised.

One SAM level's masks are ordered by score = stability × predicted IoU, descending (ties: the
earlier mask first). Mask b (at rank b) survives when all of these hold:

1. IoU: its largest IoU with a higher-ranked mask is <= ``iou_thr``;
2. score: its score is > ``score_thr``;
3. inner containment, against higher-ranked masks (upper triangle) and separately against the
   ranks >= b − 1 (LangSplat takes ``tril(diagonal=1)``, which includes the rank just above):
   for a pair (r, b) where b lies >= 85 % inside r and r < 50 % inside b, the value
   ``1 − (I/A_b)(I/A_r)`` is formed; b survives when its largest such value is <= ``1 − inner_thr``.

When no mask passes rule 2 (or one of the rules 3) alone, the three best-ranked masks pass it: the
intent of LangSplat's fallback, whose code (``keep[index, 0] = True`` on a 1-D tensor) raises
instead. The kept masks come back in their input order, as LangSplat's ``filter`` returns them.
Ratios are float32 as in LangSplat's torch code, scores float64.

Speed: the pairwise intersections are popcounts of AND-ed bit-packed rows (64 pixels per word),
computed for each mask only against masks whose bounding boxes overlap its own and only over
that box; LangSplat's double loop touches every pixel of every pair (``benchmarks/preprocess.py``).
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Bool, Float, Int


def pack_masks(masks: Bool[np.ndarray, "K H W"]) -> np.ndarray:
    """(K, H, ceil(W / 64)) uint64: each row's pixels as bits."""
    k, h, w = masks.shape
    packed = np.packbits(masks, axis=2, bitorder="little")  # [K, H, ceil(W/8)]
    pad = (-packed.shape[2]) % 8
    if pad:
        packed = np.concatenate([packed, np.zeros((k, h, pad), np.uint8)], axis=2)
    return np.ascontiguousarray(packed).view(np.uint64)


def _boxes(packed: np.ndarray) -> np.ndarray:
    """(K, 4) [row0, row1, word0, word1) of each packed mask's bounding box; empty masks get (0, 0, 0, 0)."""
    rows, words = packed.any(axis=2), packed.any(axis=1)  # [K, H], [K, Wq]
    out = np.zeros((packed.shape[0], 4), np.int64)
    for j, occ in ((0, rows), (2, words)):
        any_ = occ.any(axis=1)
        first = occ.argmax(axis=1)
        last = occ.shape[1] - occ[:, ::-1].argmax(axis=1)
        out[:, j] = np.where(any_, first, 0)
        out[:, j + 1] = np.where(any_, last, 0)
    return out


def pairwise_intersections(masks: Bool[np.ndarray, "K H W"]) -> tuple[np.ndarray, np.ndarray]:
    """Pixel areas (K,) and the symmetric (K, K) intersection counts of a mask stack (int64)."""
    packed = pack_masks(np.asarray(masks, bool))
    k = packed.shape[0]
    area = np.bitwise_count(packed).sum(axis=(1, 2), dtype=np.int64) if k else np.zeros(0, np.int64)
    inter = np.diag(area).astype(np.int64)
    box = _boxes(packed)
    nonempty = area > 0
    for i in np.flatnonzero(nonempty):
        r0, r1, w0, w1 = box[i]
        j = i + 1 + np.flatnonzero(
            nonempty[i + 1 :] & (box[i + 1 :, 0] < r1) & (box[i + 1 :, 1] > r0) & (box[i + 1 :, 2] < w1) & (box[i + 1 :, 3] > w0)
        )
        if not len(j):
            continue
        both = packed[j, r0:r1, w0:w1] & packed[i, r0:r1, w0:w1]  # [J, h, w]
        inter[i, j] = inter[j, i] = np.bitwise_count(both).sum(axis=(1, 2), dtype=np.int64)
    return area, inter


def _fallback(keep: np.ndarray) -> np.ndarray:
    if not keep.any():
        keep = keep.copy()
        keep[:3] = True
    return keep


def nms_from_overlaps(
    area: Int[np.ndarray, " K"], inter: Int[np.ndarray, "K K"], scores: Float[np.ndarray, " K"],
    iou_thr: float = 0.8, score_thr: float = 0.7, inner_thr: float = 0.5,
) -> np.ndarray:  # fmt: skip
    """Kept mask indices (ascending) from areas, intersections and scores (rules in the module docstring)."""
    scores = np.asarray(scores, np.float64)
    order = np.argsort(-scores, kind="stable")
    a = np.asarray(area, np.float32)[order]
    i32 = np.asarray(inter)[np.ix_(order, order)]
    union = (np.asarray(area)[order][:, None] + np.asarray(area)[order][None, :] - i32).astype(np.float32)
    i32 = i32.astype(np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        iou = i32 / union
        x = i32 / a[:, None]  # x[r, c] = I / A_r
        inner = np.where((x < 0.5) & (x.T >= np.float32(0.85)), np.float32(1) - x.T * x, np.float32(0))
    np.fill_diagonal(inner, 0)
    k = len(order)
    col_max = (lambda m: m.max(axis=0)) if k else (lambda m: np.zeros(0, np.float32))
    keep = col_max(np.triu(iou, 1)) <= np.float32(iou_thr)
    keep &= _fallback(scores[order] > score_thr)
    keep &= _fallback(col_max(np.triu(inner, 1)) <= np.float32(1 - inner_thr))
    keep &= _fallback(col_max(np.tril(inner, 1)) <= np.float32(1 - inner_thr))
    return np.sort(order[keep])


def mask_nms(
    masks: Bool[np.ndarray, "K H W"], scores: Float[np.ndarray, " K"],
    iou_thr: float = 0.8, score_thr: float = 0.7, inner_thr: float = 0.5,
) -> np.ndarray:  # fmt: skip
    """LangSplat's mask NMS on one level; returns the kept indices in input order.

    Args:
        masks: (K, H, W) boolean masks.
        scores: (K,) stability score × predicted IoU of each mask.
        iou_thr, score_thr, inner_thr: LangSplat's thresholds (its call passes 0.8, 0.7, 0.5).

    >>> m = np.zeros((3, 4, 4), bool); m[0, :2] = m[1, :2] = m[2, 2:] = True
    >>> mask_nms(m, np.array([0.9, 0.8, 0.75])).tolist()  # mask 1 duplicates mask 0
    [0, 2]
    """
    masks = np.asarray(masks, bool)
    scores = np.asarray(scores, np.float64)
    if masks.ndim != 3 or scores.shape != (masks.shape[0],):
        raise ValueError(f"expected masks (K, H, W) and scores (K,), got {masks.shape} and {scores.shape}")
    area, inter = pairwise_intersections(masks)
    return nms_from_overlaps(area, inter, scores, iou_thr, score_thr, inner_thr)
