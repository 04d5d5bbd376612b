"""3DSSG scene-graph recalls: object R@K, predicate R@K, triplet Recall@p% (ALGORITHMS.md §7).

Protocol (the paper's 3DSSG evaluation on the RIO10 subset; Open3DSG's ``none`` rule):

- Object R@K (K = 5, 10): each GT object is scored by its matched cluster's feature against the
  class names (cosine); a hit when the GT class ranks <= K. Per scan: the fraction of GT objects.
- Predicate R@K (K = 3, 5): per GT edge and each of its GT predicates, a hit when that predicate
  ranks <= K among all predicates for the edge; a GT ``none`` edge whose two objects' closest
  points are more than ``none_distance`` (0.5 m) apart counts as a hit whatever the scores
  (Open3DSG: such pairs are never candidates, so "no relation" is trivially right).
  Per scan: the fraction of (edge, predicate) pairs.
- Triplet Recall@p% (p = 1, 5), the paper's protocol (supplement, "Triplet Recall@p%" and
  "Evaluation under Dense Graph Construction"; :func:`dense_triplet_recall`): the candidates are
  the object pairs of the dense graph (the top-level edges, OBB gap < 5 m); each pair's cosine
  scores over ALL predicates (``none`` included) become a distribution by a per-edge softmax at
  temperature :data:`TRIPLET_TEMPERATURE`; the ``none`` column is then dropped and every (pair,
  predicate) triplet is ranked globally by probability; the fraction of GT triplets whose rank
  is within the top ``ceil(p/100 · #candidates)``. :func:`triplet_recall` is the ranking step on
  any score table; ranked on raw cosines over every edge of every level it is our earlier
  variant, reported beside it as ``triplet_recall_all_edges``.
- Over scans: :func:`scan_mean` (NaN-mean: a scan without any GT item contributes nothing).

Ties follow :mod:`relags.eval._rank` (pessimistic by default: rank = #{scores >= own score}).
Unmatched GT items are passed as NaN score rows and are always misses.
"""

from __future__ import annotations

import math
from typing import Iterable, Sequence

import numpy as np

from relags.eval._rank import flat_rank, rank_of


def _check_scores(scores: np.ndarray, name: str) -> np.ndarray:
    s = np.asarray(scores, dtype=np.float64)
    if s.ndim != 2:
        raise ValueError(f"expected {name} (rows, classes), got shape {s.shape}")
    return s


def object_recall(
    scores: np.ndarray, gt: np.ndarray, ks: Iterable[int] = (5, 10), ties: str = "pessimistic"
) -> dict[int, float]:
    """Object Recall@K of one scan.

    Args:
        scores: (M, C) similarity of each GT object's matched cluster to the C class names; a row
            of NaN marks a GT object without a matched cluster (a miss).
        gt: (M,) int GT class index per object, in 0..C−1.
        ks: the K values.
        ties: tie rule, see :mod:`relags.eval._rank`.

    Returns:
        ``{K: fraction of GT objects whose class ranks <= K}``; NaN when M = 0.

    >>> object_recall(np.array([[0.9, 0.1], [0.8, 0.2]]), np.array([0, 0]), ks=(1,))
    {1: 1.0}
    """
    s = _check_scores(scores, "scores")
    g = np.asarray(gt, dtype=np.int64)
    if g.shape != (s.shape[0],):
        raise ValueError(f"expected gt ({s.shape[0]},), got {g.shape}")
    if g.size and (g.min() < 0 or g.max() >= s.shape[1]):
        raise ValueError(f"gt class indices must lie in 0..{s.shape[1] - 1}")
    if s.shape[0] == 0:
        return {int(k): math.nan for k in ks}
    r = rank_of(s, g, ties)
    return {int(k): float(np.mean(r <= k)) for k in ks}


def _gt_pairs(gt: Sequence[Iterable[int]], n_edges: int, n_pred: int) -> tuple[np.ndarray, np.ndarray]:
    if len(gt) != n_edges:
        raise ValueError(f"expected gt for {n_edges} edges, got {len(gt)}")
    e_idx, p_idx = [], []
    for e, preds in enumerate(gt):
        for p in sorted({int(p) for p in preds}):
            if not 0 <= p < n_pred:
                raise ValueError(f"gt predicate {p} of edge {e} outside 0..{n_pred - 1}")
            e_idx.append(e)
            p_idx.append(p)
    return np.asarray(e_idx, np.int64), np.asarray(p_idx, np.int64)


def predicate_recall(
    scores: np.ndarray,
    gt: Sequence[Iterable[int]],
    pair_distance: np.ndarray,
    ks: Iterable[int] = (3, 5),
    none_index: int = 0,
    none_distance: float = 0.5,
    ties: str = "pessimistic",
) -> dict[int, float]:
    """Predicate Recall@K of one scan (Open3DSG's rule for ``none``).

    Args:
        scores: (E, P) similarity of each GT edge's predicted embedding to the P predicates; a NaN
            row marks a GT edge without a predicted edge (every predicate a miss, except the
            far-``none`` rule).
        gt: per edge, the set of GT predicate indices (empty sets contribute nothing).
        pair_distance: (E,) distance between the closest points of the edge's two GT objects.
        ks: the K values.
        none_index: index of the ``none`` predicate.
        none_distance: a ``none`` GT predicate on an edge with pair_distance > this is a hit.
        ties: tie rule, see :mod:`relags.eval._rank`.

    Returns:
        ``{K: fraction of GT (edge, predicate) pairs that are hits}``; NaN when there are none.
    """
    s = _check_scores(scores, "scores")
    d = np.asarray(pair_distance, dtype=np.float64)
    if d.shape != (s.shape[0],):
        raise ValueError(f"expected pair_distance ({s.shape[0]},), got {d.shape}")
    e_idx, p_idx = _gt_pairs(gt, s.shape[0], s.shape[1])
    if e_idx.size == 0:
        return {int(k): math.nan for k in ks}
    r = rank_of(s[e_idx], p_idx, ties)
    far_none = (p_idx == none_index) & (d[e_idx] > none_distance)
    return {int(k): float(np.mean((r <= k) | far_none)) for k in ks}


def triplet_recall(
    scores: np.ndarray,
    gt: Sequence[Iterable[int]],
    percents: Iterable[float] = (1, 5),
    none_index: int | None = None,
    ties: str = "pessimistic",
) -> dict[float, float]:
    """Triplet Recall@p% of one scan.

    Args:
        scores: (E, P) score of every candidate (edge, predicate); the candidate set is every
            finite entry (E = the scan's predicted edges, GT-matched or not). A NaN row stands
            for GT triplets that have no predicted edge: they are misses and not candidates.
        gt: per edge, its GT predicate set (E entries; empty for edges without GT).
        percents: the p values, in percent.
        none_index: when given, that predicate column is dropped from both candidates and GT
            (``none`` is not a triplet).
        ties: tie rule, see :mod:`relags.eval._rank`.

    Returns:
        ``{p: fraction of GT triplets ranked within the top ceil(p/100 · #finite candidates)}``; NaN
        without GT triplets.
    """
    s = _check_scores(scores, "scores")
    e_idx, p_idx = _gt_pairs(gt, s.shape[0], s.shape[1])
    cols = np.arange(s.shape[1])
    if none_index is not None:
        keep = p_idx != none_index
        e_idx, p_idx = e_idx[keep], p_idx[keep]
        cols = cols[cols != none_index]
    if e_idx.size == 0:
        return {p: math.nan for p in percents}
    sub = s[:, cols]  # [E, P']
    remap = np.full(s.shape[1], -1, np.int64)
    remap[cols] = np.arange(cols.size)
    ranks = flat_rank(sub.ravel(), ties).reshape(sub.shape)
    gt_rank = ranks[e_idx, remap[p_idx]]
    n = int(np.isfinite(sub).sum())  # NaN rows (GT triplets without a predicted edge) are not candidates
    return {p: float(np.mean(gt_rank <= max(1, math.ceil(p / 100.0 * n)))) for p in percents}


TRIPLET_TEMPERATURE = 0.07
"""Softmax temperature of the per-edge predicate distribution in :func:`dense_triplet_recall`.

The temperature of the multi-positive InfoNCE loss the GNN is trained with (ALGORITHMS.md §5):
the network learns ``softmax(cos / 0.07)`` over the vocabulary as its predicate distribution, so
the same softmax turns its cosines into the per-edge probabilities the paper ranks. The paper
does not state one; with T = 1 cosines in [−1, 1] would give nearly flat distributions and the
ranking would be the raw-cosine one in disguise."""


def predicate_softmax(scores: np.ndarray, temperature: float = TRIPLET_TEMPERATURE) -> np.ndarray:
    """Per-row softmax of ``scores / temperature`` (max-subtracted); NaN rows stay NaN.

    Args:
        scores: (E, P) cosine of each edge's embedding with the P predicates.
        temperature: T > 0.

    Returns:
        (E, P) rows summing to 1.

    >>> predicate_softmax(np.array([[0.0, 0.0]]), 1.0).tolist()
    [[0.5, 0.5]]
    """
    if not temperature > 0:
        raise ValueError(f"temperature must be > 0, got {temperature}")
    s = _check_scores(scores, "scores") / float(temperature)
    with np.errstate(invalid="ignore"):
        z = np.exp(s - np.max(s, axis=1, keepdims=True)) if s.shape[1] else s
        return z / z.sum(axis=1, keepdims=True)


def dense_triplet_recall(
    scores: np.ndarray,
    gt: Sequence[Iterable[int]],
    percents: Iterable[float] = (1, 5),
    none_index: int | None = 0,
    temperature: float = TRIPLET_TEMPERATURE,
    ties: str = "pessimistic",
) -> dict[float, float]:
    """Triplet Recall@p% under dense graph construction (the paper's protocol, module docstring).

    Args:
        scores: (E, P) cosine of each dense-graph object pair's edge embedding with ALL P
            predicates; NaN rows stand for GT triplets whose pair is not a candidate (misses).
        gt: per row, its GT predicate set.
        percents: the p values, in percent.
        none_index: the ``none`` column: in the softmax, then dropped from candidates and GT.
        temperature: softmax temperature (:data:`TRIPLET_TEMPERATURE`).
        ties: tie rule, see :mod:`relags.eval._rank`.

    Returns:
        ``{p: recall}``, NaN without GT triplets.

    Raw cosine ranks (row 0, predicate 1) first (0.9); per edge, (row 1, predicate 1) is the more
    confident (0.439 vs 0.433 at T = 1), so it alone is the top 25 % of the 4 triplets:

    >>> dense_triplet_recall(np.array([[0.0, 0.9, 0.8], [0.0, 0.5, 0.1]]), [set(), {1}], (25,), temperature=1.0)
    {25: 1.0}
    """
    return triplet_recall(predicate_softmax(scores, temperature), gt, percents, none_index, ties)


def scan_mean(values: Iterable[float]) -> float:
    """NaN-mean of per-scan values (NaN when every scan is NaN or there are none).

    >>> scan_mean([1.0, float("nan"), 0.5])
    0.75
    """
    v = np.asarray(list(values), dtype=np.float64)
    if v.size == 0 or np.all(np.isnan(v)):
        return math.nan
    return float(np.nanmean(v))
