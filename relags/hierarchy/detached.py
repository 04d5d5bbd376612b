"""Pieces a top-level cluster holds apart from itself join the cluster they lie against (ours, docs/hierarchy.md).

Region growing (§3d) links primitives through the 8 nearest Gaussian centres, by position only, and
their mask agreement counts a pair seen by one view as fully agreeing. A cup's side that cut
pursuit kept in superpoints of its own (yellow against a brown shelf) is then merged into the
shelf at the part level by a handful of stray labels: a few of its Gaussians lie under the shelf's
mask at the cup's silhouette in one view, and an agreement of 1.0 over coverages of 0.004 beats
nothing (seed 1818: three such superpoints, 44 of the cup's 144 Gaussians, under the shelf's
cluster of 27,813).

In the hierarchy's own KNN graph (position and colour, §3a) such a piece has no edge to the rest
of the cluster it sits in: every neighbour of the cup's side is the cup. After the blind join
(``hierarchy.detached_share`` > 0), each top-level cluster is cut into *pieces*, the connected
components of the KNN edges (either direction) between its Gaussians that are ``movable`` (not
floaters). The largest piece is the cluster (ties to the piece holding the lowest Gaussian
index); every other piece votes with its Gaussians' KNN edges to movable Gaussians of other
top-level clusters and moves to the plurality cluster (ties to the lowest id) when

- that cluster receives at least ``share`` of the piece's votes, and at least :data:`MIN_VOTES`;
- the piece has at least as many such edges as Gaussians (a large piece touching another cluster
  along a seam, a desk's leg beside a box, is thin there and stays, as in the blind join);
- with ``max_ratio`` > 0, that cluster has at most ``max_ratio`` times its own cluster's Gaussians
  (a small object's piece leaves a shelf or a wall; a ceiling's edge does not follow a wall).

Every piece decides on the state at the start, in one pass. At the levels below, a moved piece's
Gaussians leave their clusters for clusters of their own (one per former cluster), which nest in
the target, so the levels still nest. Cluster ids are renumbered in the order of (former
cluster, target), a staying Gaussian's target first.
``tests/reference/hierarchy_detached.py`` is the loop reference.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from jaxtyping import Bool, Int
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from relags.hierarchy.knn import index_edges
from relags.hierarchy.votes import plurality

MIN_VOTES = 2
"""Fewest votes the target cluster must receive for a piece to move."""


def cluster_pieces(top: Int[np.ndarray, "N"], index: Int[np.ndarray, "N k"], movable: Bool[np.ndarray, "N"]) -> tuple[np.ndarray, int]:
    """(N,) piece id per Gaussian (−1 where not movable), numbered by their lowest Gaussian index,
    and the piece count: components of the KNN edges inside one top-level cluster, both ends movable."""
    return _pieces(top, *index_edges(index), np.asarray(movable, bool))


def _pieces(top, src, dst, movable) -> tuple[np.ndarray, int]:
    """:func:`cluster_pieces` over the KNN edges (``src``, ``dst``)."""
    n = top.size
    ok = movable[src] & movable[dst] & (top[src] == top[dst])
    g = coo_matrix((np.ones(int(ok.sum()), np.int8), (src[ok], dst[ok])), shape=(n, n))
    _, comp = connected_components(g, directed=True, connection="weak")
    comp = np.where(movable, comp, -1)
    first = np.full(int(comp.max(initial=-1)) + 1, n, np.int64)
    np.minimum.at(first, comp[movable], np.flatnonzero(movable))
    alive = first < n
    rank = np.full(first.size, -1, np.int64)
    rank[np.flatnonzero(alive)[np.argsort(first[alive], kind="stable")]] = np.arange(int(alive.sum()))
    return np.where(movable, rank[np.maximum(comp, 0)], -1), int(alive.sum())


def join_detached(
    levels: Sequence[Int[np.ndarray, "N"]], index: Int[np.ndarray, "N k"], movable: Bool[np.ndarray, "N"],
    share: float, max_ratio: float = 0.0,
) -> tuple[list[np.ndarray], int]:
    """The levels (finest first) with every detached piece of a top-level cluster moved to the
    cluster its KNN edges (``index``, −1 padded) lead to, and the number of pieces moved;
    ``share <= 0`` moves nothing. Rules in the module docstring."""
    given = list(levels)
    levels = [np.asarray(lv, np.int64) for lv in levels]
    n = levels[-1].size
    if share <= 0 or n == 0:
        return given, 0
    movable = np.asarray(movable, bool)
    top = levels[-1]
    m = int(top.max()) + 1
    size = np.bincount(top, minlength=m)
    src, dst = index_edges(index)
    piece, n_piece = _pieces(top, src, dst, movable)
    if n_piece == 0:
        return given, 0
    psize = np.bincount(piece[movable], minlength=n_piece)
    ptop = np.zeros(n_piece, np.int64)
    ptop[piece[movable]] = top[movable]
    # the largest piece of each cluster is the cluster (ties: the lowest first Gaussian = lowest piece id)
    order = np.lexsort((np.arange(n_piece), -psize, ptop))
    stays = np.zeros(n_piece, bool)
    stays[order[np.r_[True, ptop[order][1:] != ptop[order][:-1]]]] = True
    ok = movable[src] & movable[dst] & (top[src] != top[dst]) & ~stays[piece[src]]
    best, cnt, tot = plurality(piece[src[ok]], top[dst[ok]], n_piece)
    move = ~stays & (best >= 0) & (cnt >= MIN_VOTES) & (cnt >= share * tot) & (tot >= psize)
    if max_ratio > 0:
        move &= size[np.maximum(best, 0)] <= max_ratio * size[ptop]
    if not move.any():
        return given, 0
    gone = movable & move[np.maximum(piece, 0)]
    target = np.where(gone, best[np.maximum(piece, 0)], -1)  # −1: stays where it is
    out = [np.unique(lv * (m + 1) + target + 1, return_inverse=True)[1].astype(np.int64) for lv in levels[:-1]]
    out.append(np.unique(np.where(gone, target, top), return_inverse=True)[1].astype(np.int64))
    return out, int(move.sum())
