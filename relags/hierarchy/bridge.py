"""Top-level clusters that the object masks hold together join across a gap (ours, docs/hierarchy.md).

Region growing (ALGORITHMS.md §3d) joins only primitives that an 8-NN edge of Gaussian centres
links. An object whose parts do not touch in the splats stays two objects, however the views'
masks agree: a lamp's stem stands 10 cm inside its shade (seed 5656), a plant's leaves float 5 cm
above its pot (seed 1717). In every view that sees both, one object-level mask covers both parts,
yet they end as two top-level clusters, and a query for the lamp returns half of it.

The rule. Two top-level clusters that no 8-NN edge links join when
- the gap between them is at most ``hierarchy.bridge_gap`` times the smaller one's box diagonal
  (both measured on their Gaussians that are not floaters, :func:`relags.hierarchy.floaters.floater_mask`),
- they are both labelled in at least ``hierarchy.bridge_views`` views of the last level's masks,
- and their agreement there, adj(s, t) of §3d over whole clusters, reaches the last level's
  ``thres_connect``: the threshold at which region growing joins two neighbours.
Joins are transitive (connected components). Only the last level changes, so the levels still nest; a
joined cluster takes the lowest id of its members and the ids stay in that order.

``tests/reference/hierarchy_bridge.py`` is the loop reference.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Bool, Float, Int
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from relags.hierarchy.merge import pair_adjacency
from relags.hierarchy.views import ViewLabels

_PAIR_CHUNK = 1 << 20
"""Cluster pairs whose boxes are compared at once (memory: about 100 bytes each)."""


def cluster_boxes(top: Int[np.ndarray, "N"], means: Float[np.ndarray, "N 3"], solid: Bool[np.ndarray, "N"], m: int) -> tuple[np.ndarray, np.ndarray]:
    """(M, 3) lower and upper corners of each cluster's solid Gaussians (NaN for a cluster with none)."""
    lo = np.full((m, 3), np.inf)
    hi = np.full((m, 3), -np.inf)
    np.minimum.at(lo, top[solid], means[solid])
    np.maximum.at(hi, top[solid], means[solid])
    empty = ~np.isfinite(lo[:, 0])
    lo[empty], hi[empty] = np.nan, np.nan
    return lo, hi


def candidate_pairs(top, gauss_nbr, lo, hi, gap: float) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (s < t) whose boxes lie within ``gap`` × the smaller diagonal and that no 8-NN edge links."""
    m = lo.shape[0]
    diag = np.linalg.norm(hi - lo, axis=1)
    rows = max(1, _PAIR_CHUNK // max(m, 1))
    ss, ts = [], []
    for a in range(0, m, rows):  # row blocks of the upper triangle: memory bounded for thousands of clusters
        s, t = np.nonzero(np.arange(a, min(a + rows, m))[:, None] < np.arange(m)[None, :])
        s += a
        ok = np.isfinite(diag[s]) & np.isfinite(diag[t])
        s, t = s[ok], t[ok]
        box_gap = np.linalg.norm(np.maximum(0.0, np.maximum(lo[s] - hi[t], lo[t] - hi[s])), axis=1)
        near = box_gap <= gap * np.minimum(diag[s], diag[t])
        ss.append(s[near])
        ts.append(t[near])
    s, t = np.concatenate(ss) if ss else np.zeros(0, np.int64), np.concatenate(ts) if ts else np.zeros(0, np.int64)
    i, c = np.nonzero(gauss_nbr >= 0)
    a, b = top[i].astype(np.int64), top[gauss_nbr[i, c]].astype(np.int64)
    linked = np.unique(np.minimum(a, b) * m + np.maximum(a, b))
    free = ~np.isin(s * m + t, linked)
    return s[free].astype(np.int64), t[free].astype(np.int64)


def _min_gap(pa: np.ndarray, pb: np.ndarray) -> float:
    small, large = (pa, pb) if len(pa) <= len(pb) else (pb, pa)
    return float(cKDTree(large).query(small, k=1)[0].min())


def _components(joins, m: int) -> np.ndarray:
    """(M,) contiguous component id per cluster, components ordered by their lowest member id."""
    s, t = np.array(joins, np.int64).T
    _, comp = connected_components(coo_matrix((np.ones(s.size), (s, t)), shape=(m, m)), directed=False)
    low = np.full(comp.max() + 1, m)
    np.minimum.at(low, comp, np.arange(m))
    return np.unique(low[comp], return_inverse=True)[1]


def bridge_top(
    top: Int[np.ndarray, "N"], means, gauss_nbr, solid: Bool[np.ndarray, "N"], cache: ViewLabels, thres: float, gap: float,
    min_views: int,
) -> tuple[np.ndarray, int]:
    """The last level with the clusters the masks hold together across a gap joined, and the joins made.

    Args:
        top: (N,) contiguous top-level cluster ids; means: (N, 3) Gaussian centres.
        gauss_nbr: (N, k) the 8-NN graph of region growing (−1 padded).
        solid: (N,) Gaussians that count for the boxes and the gap (not floaters).
        cache: per-view labels; its last level is read.
        thres, gap, min_views: ``thres_connect[-1]``, ``bridge_gap``, ``bridge_views``.
    """
    top = np.asarray(top, np.int64)
    m = int(top.max()) + 1 if top.size else 0
    means = np.asarray(means, np.float64)
    lo, hi = cluster_boxes(top, means, solid, m)
    ps, pt = candidate_pairs(top, gauss_nbr, lo, hi, gap)
    sizes = np.bincount(top, minlength=m).astype(np.int64)
    views = np.zeros(ps.size, np.int64)
    adj, _ = pair_adjacency(ps, pt, top, sizes, cache, len(cache.idx) - 1, views)
    ok = (adj >= thres) & (views >= min_views)
    diag = np.linalg.norm(hi - lo, axis=1)
    joins = []
    for s, t in zip(ps[ok], pt[ok]):
        pa, pb = means[(top == s) & solid], means[(top == t) & solid]
        if _min_gap(pa, pb) <= gap * min(diag[s], diag[t]):
            joins.append((s, t))
    if not joins:
        return top.astype(np.int32), 0
    return _components(joins, m)[top].astype(np.int32), len(joins)
