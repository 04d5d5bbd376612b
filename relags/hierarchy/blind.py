"""Top-level clusters no view labels join the object they are part of (ours, docs/hierarchy.md).

Under ``hierarchy.trace='dominant'`` a Gaussian takes a mask label in a view only where it is the
one seen. The back of a picture, the rim of a clock, the underside of a desk or a door's edge are
seen in no view, so region growing has no agreement to merge them with: they end as top-level
clusters of their own, with no label in any view and so no language feature. A query for the
object then misses them (a picture's IoU loses its back), and the ScanNet protocol gives them a
class they do not have.

Such a *blind* cluster joins the top-level cluster that receives at least ``share`` of its
hierarchy KNN edges (position and colour, §3a) leading out of the blind clusters (default 0.6,
``hierarchy.blind_share``). A fragment of an object lies against that object's own surface, in
position and colour (on the tuning rooms 0.75–1.00 of its edges); a clump of floaters sits
between walls, floor and furniture and spreads its edges (on the tuning rooms mostly 0.2–0.55;
a few next to one wall join it), so it stays apart, featureless, and no query returns it.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Bool, Float, Int
from scipy.spatial import cKDTree

from relags.config import HierarchyConfig
from relags.hierarchy.knn import KnnGraph, knn_space


def labelled_anywhere(n: int, idx_per_view) -> Bool[np.ndarray, "N"]:
    """(N,) bool: the Gaussian has a mask label in at least one view (``idx_per_view``: sorted indices per view)."""
    out = np.zeros(n, bool)
    for idx in idx_per_view:
        out[np.asarray(idx, np.int64)] = True
    return out


def _votes(cur, blind_g, src_e, dst_e, points, k: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """(voter region, voted region) pairs: the edges out of the blind clusters, and for a blind
    cluster with none, its Gaussians' k nearest Gaussians outside the blind clusters."""
    e = blind_g[src_e] & ~blind_g[dst_e]
    a, b = cur[src_e[e]], cur[dst_e[e]]
    voted = np.zeros(m, bool)
    voted[a] = True
    rest = blind_g & ~voted[cur]
    if rest.any():
        out = np.flatnonzero(~blind_g)
        kk = min(k, out.size)
        _, nn = cKDTree(points[out]).query(points[rest], k=kk)
        a = np.concatenate([a, np.repeat(cur[rest], kk)])
        b = np.concatenate([b, cur[out[np.asarray(nn).reshape(-1, kk)]].ravel()])
    return a, b


def join_blind(
    top: Int[np.ndarray, "N"], graph: KnnGraph, points: Float[np.ndarray, "N D"], labelled: Bool[np.ndarray, "N"],
    share: float = 0.6,
) -> tuple[np.ndarray, int]:
    """Merge blind top-level clusters into the cluster that receives ≥ ``share`` of their votes.

    Args:
        top: (N,) top-level cluster per Gaussian, contiguous ids 0..M−1.
        graph: the hierarchy's (N, k) KNN graph over the same Gaussians (§3a).
        points: (N, D) its coordinates (position and weighted colour).
        labelled: (N,) bool, the Gaussian has a label in some view at this level.
        share: the fraction of the votes one cluster must receive; ≤ 0 turns the rule off.

    A cluster is blind when none of its Gaussians is labelled. Its votes are its KNN-graph edges
    to clusters that are not blind; one with no such edge votes with each Gaussian's k nearest
    Gaussians outside the blind clusters (k = the graph's degree). Every blind cluster
    decides on the state at the start of a round; one that joined is no longer blind, so its
    former blind neighbours may join through it in the next round (repeated until nothing
    changes). Ties between targets go to the lowest id.

    Returns:
        (N,) int64 labels renumbered 0..M'−1 in the order of the original ids, and the number of
        clusters merged.
    """
    top = np.asarray(top, np.int64)
    m = int(top.max()) + 1 if top.size else 0
    if share <= 0 or m == 0:
        return top.copy(), 0
    k = int(graph.index.shape[1])
    points = np.asarray(points, np.float64)
    region = np.arange(m, dtype=np.int64)  # current region of each original cluster
    seen = np.bincount(top[np.asarray(labelled, bool)], minlength=m) > 0
    rows = np.flatnonzero(~seen[top])  # only edges out of blind clusters can vote; that set only shrinks
    src_e, dst_e = np.repeat(rows, k), np.asarray(graph.index, np.int64)[rows].ravel()
    ok = np.asarray(graph.valid)[rows].ravel() & (dst_e >= 0)
    src_e, dst_e = src_e[ok], dst_e[ok]
    merged = 0
    while True:
        cur = region[top]
        blind_g = ~seen[cur]
        if not blind_g.any() or blind_g.all():
            break
        a, b = _votes(cur, blind_g, src_e, dst_e, points, k, m)
        key, cnt = np.unique(a * m + b, return_counts=True)
        ka, kb = key // m, key % m
        total = np.bincount(ka, weights=cnt, minlength=m)
        order = np.lexsort((kb, -cnt, ka))  # per blind region: most votes, then lowest id
        first = order[np.r_[True, ka[order][1:] != ka[order][:-1]]]
        go = cnt[first] >= share * total[ka[first]]
        if not go.any():
            break
        mapping = np.arange(m, dtype=np.int64)
        mapping[ka[first][go]] = kb[first][go]
        region = mapping[region]
        seen[ka[first][go]] = True
        merged += int(go.sum())
    alive = np.zeros(m, bool)
    alive[region] = True
    newid = np.cumsum(alive) - 1
    return newid[region[top]], merged


def join_blind_top(top, means, rgb, graph: KnnGraph, top_idx_per_view, cfg: HierarchyConfig) -> tuple[np.ndarray, int]:
    """The last level with its blind clusters joined, and their count: :func:`join_blind` over the
    hierarchy's KNN graph and space (``means``, ``rgb``), a Gaussian counting as labelled when one
    of ``top_idx_per_view`` (the last level's labelled Gaussians per view) holds it."""
    seen = labelled_anywhere(len(top), top_idx_per_view)
    return join_blind(top, graph, knn_space(means, rgb, cfg.knn_color_weight), seen, cfg.blind_share)
