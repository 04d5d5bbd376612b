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
Joins are transitive (union-find). Only the last level changes, so the levels still nest; a
joined cluster takes the lowest id of its members and the ids stay in that order.

``tests/reference/hierarchy_bridge.py`` is the loop reference.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Bool, Float, Int
from scipy.spatial import cKDTree

from relags.hierarchy import merge_kernels
from relags.hierarchy.merge import view_histograms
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


def pair_agreement(ps, pt, prim, sizes, cache: ViewLabels, level: int) -> tuple[np.ndarray, np.ndarray]:
    """(Q,) adj(s, t) of §3d at one level for the pairs (ps, pt), and (Q,) the views labelling both."""
    num = np.zeros(ps.size, np.float64)
    den = np.zeros(ps.size, np.float64)
    views = np.zeros(ps.size, np.int64)
    for v in range(cache.n_views):
        idx, lab = cache.labelled(level, v)
        if idx.size == 0 or ps.size == 0:
            continue
        a_ptr, a_mask, a_val, cov = view_histograms(idx, lab, prim, sizes)
        before = den.copy()
        merge_kernels.accumulate_pairs(ps, pt, a_ptr, a_mask, a_val, cov, num, den)
        views += den > before
    return np.divide(num, den, out=np.zeros_like(num), where=den > 0), views


def _min_gap(pa: np.ndarray, pb: np.ndarray) -> float:
    small, large = (pa, pb) if len(pa) <= len(pb) else (pb, pa)
    return float(cKDTree(large).query(small, k=1)[0].min())


def _union(pairs, m: int) -> np.ndarray:
    root = np.arange(m)

    def find(x: int) -> int:
        while root[x] != x:
            root[x] = root[root[x]]
            x = root[x]
        return x

    for s, t in pairs:
        rs, rt = find(int(s)), find(int(t))
        if rs != rt:
            root[max(rs, rt)] = min(rs, rt)
    return np.array([find(x) for x in range(m)], np.int64)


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
    adj, views = pair_agreement(ps, pt, top, sizes, cache, len(cache.idx) - 1)
    ok = (adj >= thres) & (views >= min_views)
    diag = np.linalg.norm(hi - lo, axis=1)
    joins = []
    for s, t in zip(ps[ok], pt[ok]):
        pa, pb = means[(top == s) & solid], means[(top == t) & solid]
        if _min_gap(pa, pb) <= gap * min(diag[s], diag[t]):
            joins.append((s, t))
    if not joins:
        return top.astype(np.int32), 0
    root = _union(joins, m)
    _, new = np.unique(root, return_inverse=True)  # roots are the lowest member ids: the order stays
    return new[top].astype(np.int32), len(joins)
