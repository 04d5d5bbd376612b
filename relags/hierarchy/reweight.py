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
def _vote(index, labels, reached, depth, neg, pos):  # pragma: no cover - compiled
    n, k = index.shape
    for i in nb.prange(n):
        li = labels[i]
        if not reached[i] or li < 0:
            continue
        z = depth[i] - 5.0
        f = 1.0 / (1.0 + (z if z > 0.0 else 0.0))
        for c in range(k):
            j = index[i, c]
            if j < 0:
                continue
            lj = labels[j]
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
        _vote(
            self.graph.index,
            np.ascontiguousarray(labels, np.int32),
            np.ascontiguousarray(reached, np.bool_),
            np.ascontiguousarray(depth, np.float32),
            self.neg,
            self.pos,
        )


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
