"""SAM-guided edge reweighting of the KNN graph (ALGORITHMS.md §3b).

Views are streamed: :class:`EdgeVotes` accumulates, per KNN entry (i, j), depth-damped votes for
"same mask" (pos) and "different masks" (neg) over the views where i is reached and both ends are
labelled; :func:`reweight_distances` turns them into the new squared distances.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from jaxtyping import Float, Int

from relags.hierarchy.knn import KnnGraph


@nb.njit(parallel=True, cache=True)
def _vote(index, dense, sel, depth, neg, pos):  # pragma: no cover - compiled
    """One view's votes from the labelled Gaussians ``sel`` (sorted, unique) with dense labels."""
    k = index.shape[1]
    for q in nb.prange(sel.size):
        i = sel[q]
        li = dense[i]
        z = depth[i] - 5.0
        f = 1.0 / (1.0 + (z if z > 0.0 else 0.0))
        for c in range(k):
            j = index[i, c]
            if j < 0:
                continue
            lj = dense[j]
            if lj < 0:
                continue
            if lj != li:
                neg[i, c] += f
            else:
                pos[i, c] += f


class EdgeVotes:
    """Streaming accumulator of the per-edge votes of §3b.

    Args:
        graph: the (N, k) KNN graph.
    """

    def __init__(self, graph: KnnGraph):
        self.graph = graph
        self.neg = np.zeros(graph.index.shape, np.float32)
        self.pos = np.zeros(graph.index.shape, np.float32)

    def add_view(self, labels: Int[np.ndarray, "N"], reached: np.ndarray, depth: Float[np.ndarray, "N"]) -> None:
        """Add one view's votes.

        Args:
            labels: (N,) int mask label per Gaussian at SAM level s (−1 = none).
            reached: (N,) bool, Gaussians that reached a pixel of this view.
            depth: (N,) view depth of every centre.
        """
        labels = np.ascontiguousarray(labels, np.int32)
        sel = np.flatnonzero(np.asarray(reached, bool) & (labels >= 0)).astype(np.int32)
        self.add_labelled(sel, labels[sel], depth)

    def add_labelled(self, sel: Int[np.ndarray, "n"], lab: Int[np.ndarray, "n"], depth: Float[np.ndarray, "N"]) -> None:
        """Add one view's votes from its labelled Gaussians only (O(n·k), the sparse form of
        :meth:`add_view`).

        Args:
            sel: (n,) sorted unique Gaussians labelled at SAM level s (all reached).
            lab: (n,) their labels (>= 0).
            depth: (N,) view depth of every centre.
        """
        if sel.size == 0:
            return
        dense = np.full(self.graph.index.shape[0], -1, np.int32)
        dense[sel] = lab
        _vote(self.graph.index, dense, np.ascontiguousarray(sel, np.int64),
              np.ascontiguousarray(depth, np.float32), self.neg, self.pos)


def reweight_distances(
    sqdist: Float[np.ndarray, "N k"], neg: Float[np.ndarray, "N k"], pos: Float[np.ndarray, "N k"],
    neg_step: float = 0.1, pos_step: float = 0.02, clamp: float = 25.0,
) -> Float[np.ndarray, "N k"]:
    """d' = max(0, d + neg_step·clamp(neg) − pos_step·clamp(pos)), both votes clamped to [0, clamp].

    >>> reweight_distances(np.array([[1.0]]), np.array([[30.0]]), np.array([[0.0]])).tolist()
    [[3.5]]
    """
    n = np.clip(neg, 0.0, clamp)
    p = np.clip(pos, 0.0, clamp)
    return np.maximum(0.0, sqdist + neg_step * n - pos_step * p).astype(np.float32)
