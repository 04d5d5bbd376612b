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
    dist, idx = cKDTree(pts).query(pts, k=kq, distance_upper_bound=bound, workers=-1)
    dist = dist.reshape(n, kq)
    idx = idx.reshape(n, kq)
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
    pts = np.concatenate([means.astype(np.float64), color_weight * rgb.astype(np.float64)], axis=1)
    return knn_points(pts, k, radius)


def edge_list(graph: KnnGraph) -> Int[np.ndarray, "2 E"]:
    """(2, E) int64 directed edges (i, j) of the valid entries, row-major order."""
    i, c = np.nonzero(graph.valid)
    return np.stack([i.astype(np.int64), graph.index[i, c].astype(np.int64)])
