"""The 6-D KNN graph over Gaussian centres and colours (ALGORITHMS.md §3a)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from jaxtyping import Float, Int
from scipy.spatial import cKDTree


@dataclass(frozen=True, eq=False)
class KnnGraph:
    """A fixed-degree neighbour graph.

    Attributes:
        index: (N, k) int32 neighbour indices, nearest first, −1 padded.
        sqdist: (N, k) float32 SQUARED distances (0 where padded).
    """

    index: np.ndarray
    sqdist: np.ndarray

    @property
    def valid(self) -> np.ndarray:
        """(N, k) bool mask of real neighbours."""
        return self.index >= 0


DUPLICATE_GROUP = 64
"""Largest group of identical points left to the KD-tree: it cannot split identical points, so a
group of m of them is one leaf that each of its m queries scans (m² work: 10^6 Gaussians at one
position never finish). Clouds with a larger group go through :func:`_knn_deduplicated`."""


def _largest_duplicate_group(pts: np.ndarray) -> int:
    """An upper bound on the size of the largest group of identical rows (exact unless distinct
    rows share a random projection), from one sort of a random projection: O(N log N)."""
    p = np.sort(pts @ np.random.default_rng(0).normal(size=pts.shape[1]))
    cut = np.flatnonzero(np.diff(p) != 0)
    return int(np.diff(np.concatenate([[-1], cut, [p.size - 1]])).max())


def knn_points(points: Float[np.ndarray, "N D"], k: int, radius: float = np.inf) -> KnnGraph:
    """k nearest neighbours of every point (itself excluded) within ``radius`` (inclusive).

    Args:
        points: (N, D) coordinates.
        k: neighbours per point.
        radius: neighbours farther than this (Euclidean) are dropped and padded with −1.

    Returns:
        A :class:`KnnGraph` with squared distances.
    """
    pts = np.ascontiguousarray(points, dtype=np.float64)
    n = pts.shape[0]
    if n == 0 or k <= 0:
        return KnnGraph(np.full((n, max(k, 0)), -1, np.int32), np.zeros((n, max(k, 0)), np.float32))
    kq = min(k + 1, n)
    bound = np.inf if not np.isfinite(radius) else np.nextafter(radius, np.inf)
    if _largest_duplicate_group(pts) > DUPLICATE_GROUP:
        uniq, inv, cnt = np.unique(pts, axis=0, return_inverse=True, return_counts=True)
        idx, dist = _knn_deduplicated(uniq, inv.ravel(), cnt, kq, bound)
    else:
        tree = cKDTree(pts)
        # Query in the tree's own point order: consecutive queries walk the same nodes (2-3x faster
        # than the input order at 1M points); every query's answer is independent of the order.
        order = tree.indices
        dist = np.empty((n, kq), np.float64)
        idx = np.empty((n, kq), np.int64)
        d_o, i_o = tree.query(pts[order], k=kq, distance_upper_bound=bound, workers=-1)
        dist[order] = d_o.reshape(n, kq)
        idx[order] = i_o.reshape(n, kq)
        del d_o, i_o
    ok = (idx < n) & (idx != np.arange(n)[:, None]) & (dist <= radius)
    # Stable compaction: valid neighbours first, in distance order, then padding.
    order = np.argsort(~ok, axis=1, kind="stable")[:, :k]
    idx = np.take_along_axis(idx, order, axis=1)
    dist = np.take_along_axis(dist, order, axis=1)
    ok = np.take_along_axis(ok, order, axis=1)
    if idx.shape[1] < k:  # fewer points than k + 1
        pad = k - idx.shape[1]
        idx = np.pad(idx, ((0, 0), (0, pad)))
        dist = np.pad(dist, ((0, 0), (0, pad)))
        ok = np.pad(ok, ((0, 0), (0, pad)))
    index = np.where(ok, idx, -1).astype(np.int32)
    sq = np.where(ok, dist * dist, 0.0).astype(np.float32)
    return KnnGraph(index, sq)


def _knn_deduplicated(uniq: np.ndarray, inv: np.ndarray, cnt: np.ndarray, kq: int, bound: float) -> tuple[np.ndarray, np.ndarray]:
    """The ``kq`` nearest points of every point (itself included), searched over the distinct positions.

    The tree holds the U distinct positions; a position's candidates are the members of its ``kq``
    nearest positions in distance order (members by ascending index), the first ``kq`` kept. Every
    point takes its position's candidates, itself first when it was not among them (the caller
    drops the self-match). Ties between identical points resolve to the lowest index.

    Returns:
        (N, kq) indices (N where missing, as cKDTree pads) and (N, kq) distances (inf where missing).
    """
    n, nu = inv.size, uniq.shape[0]
    ku = min(kq, nu)
    dist_u, idx_u = cKDTree(uniq).query(uniq, k=ku, distance_upper_bound=bound, workers=-1)
    dist_u, idx_u = dist_u.reshape(nu, ku), idx_u.reshape(nu, ku)
    members = np.argsort(inv, kind="stable")  # each position's members, ascending index
    start = np.concatenate([[0], np.cumsum(cnt)[:-1]])
    take = np.arange(kq)
    first = np.where(take[None] < cnt[:, None], members[np.minimum(start[:, None] + take[None], n - 1)], n)  # [U, kq]
    first = np.vstack([first, np.full((1, kq), n)])  # row U: a missing position
    cand_i, cand_d = np.empty((nu, kq), np.int64), np.empty((nu, kq), np.float64)
    step = 65536
    for lo in range(0, nu, step):  # [chunk, ku * kq] candidates, compacted to the first kq
        ci = first[np.minimum(idx_u[lo : lo + step], nu)].reshape(-1, ku * kq)
        cd = np.repeat(dist_u[lo : lo + step], kq, axis=1)
        keep = np.argsort(ci >= n, axis=1, kind="stable")[:, :kq]
        cand_i[lo : lo + step] = np.take_along_axis(ci, keep, axis=1)
        cand_d[lo : lo + step] = np.take_along_axis(cd, keep, axis=1)
    idx, dist = cand_i[inv], cand_d[inv]  # [N, kq]
    absent = ~(idx == np.arange(n)[:, None]).any(axis=1)  # in a group larger than kq, past its first kq
    idx[absent, 1:], dist[absent, 1:] = idx[absent, :-1], dist[absent, :-1]
    idx[absent, 0], dist[absent, 0] = np.flatnonzero(absent), 0.0
    dist[idx >= n] = np.inf
    return idx, dist


def knn_space(means: Float[np.ndarray, "N 3"], rgb: Float[np.ndarray, "N 3"], color_weight: float) -> Float[np.ndarray, "N 6"]:
    """(N, 6) float64 coordinates of the hierarchy's KNN graph: [x, y, z, w·r, w·g, w·b]."""
    return np.concatenate([means.astype(np.float64), color_weight * rgb.astype(np.float64)], axis=1)


def knn_graph_6d(
    means: Float[np.ndarray, "N 3"], rgb: Float[np.ndarray, "N 3"], k: int = 10, color_weight: float = 0.3,
    radius: float = 2.0,
) -> KnnGraph:
    """The hierarchy's KNN graph over [x, y, z, w·r, w·g, w·b] (ALGORITHMS.md §3a).

    Args:
        means: (N, 3) centres.
        rgb: (N, 3) colours in [0, 1].
        k: neighbours per Gaussian.
        color_weight: w, the weight of the colour coordinates.
        radius: the 6-D radius.

    Returns:
        (N, k) neighbours and SQUARED 6-D distances, −1 padded.
    """
    return knn_points(knn_space(means, rgb, color_weight), k, radius)


def index_edges(index: Int[np.ndarray, "N k"]) -> tuple[np.ndarray, np.ndarray]:
    """(E,) int64 sources and targets of the valid entries (>= 0) of a −1-padded (N, k) neighbour index, row-major order."""
    i, c = np.nonzero(np.asarray(index) >= 0)
    return i.astype(np.int64), np.asarray(index)[i, c].astype(np.int64)


def edge_list(graph: KnnGraph) -> Int[np.ndarray, "2 E"]:
    """(2, E) int64 directed edges (i, j) of the valid entries, row-major order."""
    return np.stack(index_edges(graph.index))
