"""Merging superpoints into L nested levels with multi-view SAM agreement (ALGORITHMS.md §3d).

Primitives of level 1 are the superpoints, of level i+1 the regions of level i. Two primitives are
adjacent when an 8-NN edge of Gaussian centres joins them; region growing looks up to two hops.
Their agreement adj(s, t) = Σ_m c_s c_t cos(h_s, h_t) / Σ_m c_s c_t over views m is accumulated
view by view from the cached per-view labels, only for primitive pairs within two hops. With
``hierarchy.merge_veto`` (ours) a coarser level that would not join a pair caps its agreement.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from jaxtyping import Int

from relags.hierarchy import merge_kernels
from relags.hierarchy.views import ViewLabels

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class PrimitiveGraph:
    """Primitive neighbourhoods up to two hops, as a CSR with rows sorted by neighbour id.

    Attributes:
        indptr: (P + 1,) int64 row pointers.
        nbr: (E,) int64 neighbour primitive per entry.
        hop: (E,) int8 1 or 2.
        pair: (E,) int64 index of the entry's unordered pair into ``ps``/``pt``.
        ps: (Q,) int64 first primitive of every unordered pair (ps < pt).
        pt: (Q,) int64 second primitive.
    """

    indptr: np.ndarray
    nbr: np.ndarray
    hop: np.ndarray
    pair: np.ndarray
    ps: np.ndarray
    pt: np.ndarray

    @property
    def n(self) -> int:
        return int(self.indptr.size - 1)


def _indptr(rows: np.ndarray, n: int) -> np.ndarray:
    """(n + 1,) int64 CSR row pointers of sorted row ids."""
    return np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=n))]).astype(np.int64)


def primitive_graph(gauss_nbr: Int[np.ndarray, "N k"], prim: Int[np.ndarray, "N"], n_prim: int) -> PrimitiveGraph:
    """Adjacency of primitives induced by a Gaussian neighbour graph, with two-hop neighbours.

    Args:
        gauss_nbr: (N, k) neighbour indices of Gaussians (−1 padded).
        prim: (N,) primitive id of every Gaussian.
        n_prim: number of primitives P.
    """
    i, c = np.nonzero(gauss_nbr >= 0)
    a = prim[i].astype(np.int64)
    b = prim[gauss_nbr[i, c]].astype(np.int64)
    ok = a != b
    a, b = a[ok], b[ok]
    key = np.unique(np.concatenate([a * n_prim + b, b * n_prim + a]))
    s1, t1 = key // n_prim, key % n_prim
    ptr1 = _indptr(s1, n_prim)
    ptr2, t2 = merge_kernels.hop2_lists(ptr1, t1)
    s2 = np.repeat(np.arange(n_prim, dtype=np.int64), np.diff(ptr2))
    src = np.concatenate([s1, s2])
    dst = np.concatenate([t1, t2])
    hop = np.concatenate([np.ones(s1.size, np.int8), np.full(s2.size, 2, np.int8)])
    order = np.lexsort((dst, src))
    src, dst, hop = src[order], dst[order], hop[order]
    indptr = _indptr(src, n_prim)
    lo, hi = np.minimum(src, dst), np.maximum(src, dst)
    pkey, pair = np.unique(lo * n_prim + hi, return_inverse=True)
    return PrimitiveGraph(indptr, dst, hop, pair.astype(np.int64), pkey // n_prim, pkey % n_prim)


def view_histograms(idx, lab, prim: Int[np.ndarray, "N"], sizes: Int[np.ndarray, "P"]):
    """One view's sparse rows a_s = c_s·ĥ_s and coverages c_s (§3d).

    Args:
        idx: (n,) labelled Gaussians of the view; lab: (n,) their mask ids.
        prim: (N,) primitive per Gaussian; sizes: (P,) primitive sizes in Gaussians.

    Returns:
        a_ptr (P + 1,), a_mask, a_val (CSR rows sorted by mask id) and cov (P,) float64.
    """
    n_prim = sizes.size
    p = prim[idx].astype(np.int64)
    kmax = int(lab.max()) + 1 if lab.size else 1
    key, cnt = np.unique(p * kmax + lab.astype(np.int64), return_counts=True)
    rp, rm = key // kmax, key % kmax
    cnt = cnt.astype(np.float64)
    labelled = np.bincount(rp, weights=cnt, minlength=n_prim)
    norm = np.sqrt(np.bincount(rp, weights=cnt * cnt, minlength=n_prim))
    cov = labelled / np.maximum(sizes, 1)
    val = cov[rp] * cnt / norm[rp]
    return _indptr(rp, n_prim), rm, val, cov


def primitive_adjacency(graph: PrimitiveGraph, prim, sizes, cache: ViewLabels, level: int, veto: Sequence[tuple[int, float]] = ()) -> np.ndarray:
    """(E,) float64 adj(s, t) for every entry of ``graph`` (0 where never co-observed).

    adj is computed once per unordered pair, so it is symmetric; the reference's symmetrisation
    with max is then the identity. ``veto`` (ours): ``(coarser level, its threshold)`` pairs; where
    the pair is co-observed at that level and its agreement there is under the threshold (that level
    would not join them), the agreement caps this one: two primitives that the object masks put in
    different objects are not one part either.
    """
    adj, _ = _pair_adjacency(graph, prim, sizes, cache, level)
    for lv, thres in veto:
        cap, seen = _pair_adjacency(graph, prim, sizes, cache, lv)
        adj = np.where(seen & (cap < thres), np.minimum(adj, cap), adj)
    return adj[graph.pair]


def _pair_adjacency(graph: PrimitiveGraph, prim, sizes, cache: ViewLabels, level: int) -> tuple[np.ndarray, np.ndarray]:
    """(Q,) adj per unordered pair at one level, and (Q,) bool: the pair was co-observed there."""
    pair_adj, den = pair_adjacency(graph.ps, graph.pt, prim, sizes, cache, level)
    return pair_adj, den > 0


def pair_adjacency(ps, pt, prim, sizes, cache: ViewLabels, level: int, views: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(Q,) adj(s, t) of §3d at one level for the pairs (ps, pt) and (Q,) its denominator Σ_m c_s c_t
    (0 where never co-observed); ``views`` (Q,) int, when given, gains 1 per view labelling both."""
    num = np.zeros(ps.size, np.float64)
    den = np.zeros(ps.size, np.float64)
    for v in range(cache.n_views):
        idx, lab = cache.labelled(level, v)
        if idx.size == 0 or ps.size == 0:
            continue
        a_ptr, a_mask, a_val, cov = view_histograms(idx, lab, prim, sizes)
        merge_kernels.accumulate_pairs(ps, pt, a_ptr, a_mask, a_val, cov, num, den)
        if views is not None:
            views += (cov[ps] > 0) & (cov[pt] > 0)
    return np.divide(num, den, out=np.zeros_like(num), where=den > 0), den


def merge_level(
    prim: Int[np.ndarray, "N"], n_prim: int, gauss_nbr, cache: ViewLabels, level: int, thres: float,
    last: bool, small_max_primitives: int = 2, small_min_gaussians: int = 20, veto: Sequence[tuple[int, float]] = (),
) -> tuple[np.ndarray, int]:
    """Regions of one level: (P,) int64 region id per primitive and the region count."""
    sizes = np.bincount(prim, minlength=n_prim).astype(np.int64)
    graph = primitive_graph(gauss_nbr, prim, n_prim)
    adj = primitive_adjacency(graph, prim, sizes, cache, level, veto)
    sizes_f = sizes.astype(np.float64)
    region, m = merge_kernels.region_grow(graph.indptr, graph.nbr, graph.hop, adj, sizes_f, float(thres))
    if last:
        region, m = merge_kernels.merge_small(
            region.copy(), m, graph.indptr, graph.nbr, graph.hop, adj, sizes, small_max_primitives, small_min_gaussians
        )
    log.info("level %d: %d primitives -> %d regions", level + 1, n_prim, m)
    return region, int(m)


def merge_levels(
    superpoints: Int[np.ndarray, "N"], gauss_nbr: Int[np.ndarray, "N k"], cache: ViewLabels,
    thres_connect: Sequence[float], small_max_primitives: int = 2, small_min_gaussians: int = 20, coarse_veto: bool = False,
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """All levels: per level (N,) int32 cluster labels, and per level (M_l,) parents into level l+1.

    Args:
        superpoints: (N,) superpoint id per Gaussian (0..P−1).
        gauss_nbr: (N, 8) neighbours of Gaussian centres defining primitive adjacency.
        cache: per-view labels; its level i − 1 is used for level i.
        thres_connect: region-growing threshold per level.
        coarse_veto: ``hierarchy.merge_veto`` (ours): level i's agreement of a pair is capped by
            level j's (j > i) where the pair is co-observed there and it is under thres_connect[j].
    """
    prim = superpoints.astype(np.int64)
    n_prim = int(prim.max()) + 1 if prim.size else 0
    labels, parents = [], []
    n_levels = len(thres_connect)
    for li in range(n_levels):
        veto = tuple((lj, thres_connect[lj]) for lj in range(li + 1, n_levels)) if coarse_veto else ()
        region, m = merge_level(
            prim, n_prim, gauss_nbr, cache, li, thres_connect[li], li == n_levels - 1,
            small_max_primitives, small_min_gaussians, veto,
        )
        if li > 0:
            parents.append(region.astype(np.int64))
        prim = region[prim]
        n_prim = m
        labels.append(prim.astype(np.int32))
    return labels, parents
