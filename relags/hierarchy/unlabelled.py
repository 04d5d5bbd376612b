"""Gaussians no view labels follow their labelled neighbours (ours, docs/hierarchy.md).

Under ``hierarchy.trace='dominant'`` a Gaussian takes a mask label only where it is the one seen;
on the synthetic rooms 22–32 % of the kept Gaussians take none in any view at any level: hidden
faces, contact faces, thin pieces dominant in no pixel. Nothing but cut pursuit then decides
their cluster, and cut pursuit's regularisation puts small pieces into a neighbour's superpoint:
a clock's rim into the wall's, a cup's side into the shelf's (docs/status.md, session 18).

After the blind join (``hierarchy.unlabelled_share`` > 0), an unlabelled Gaussian that is not a
floater moves to another top-level cluster when at least ``share`` of its hierarchy KNN
neighbours (position and colour, §3a) that hold a label lie in that cluster, and at least
:data:`MIN_VOTES` of them do. At each lower level it joins its voters' most frequent cluster
inside the cluster chosen one level up, so the levels still nest. Voters are labelled Gaussians
only, in one pass: a moved Gaussian does not move others. Cluster ids are renumbered in order.

``tests/reference/hierarchy_unlabelled.py`` is the loop reference.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from jaxtyping import Bool, Int

from relags.hierarchy.knn import index_edges
from relags.hierarchy.votes import plurality

MIN_VOTES = 2
"""Fewest labelled neighbours in the target cluster for an unlabelled Gaussian to move."""


def follow_labelled(
    levels: Sequence[Int[np.ndarray, "N"]], index: Int[np.ndarray, "N k"], labelled: Bool[np.ndarray, "N"],
    movable: Bool[np.ndarray, "N"], share: float, max_ratio: float = 0.0,
) -> tuple[list[np.ndarray], int]:
    """The levels (finest first) with every ``movable`` Gaussian moved where its labelled KNN
    neighbours (``index``, −1 padded) lie, and the number moved; ``share <= 0`` moves nothing.
    With ``max_ratio`` > 0 a Gaussian moves only into a top-level cluster of at most that times
    its own cluster's size."""
    given = list(levels)
    levels = [np.asarray(lv, np.int64) for lv in levels]
    n = levels[-1].size
    if share <= 0 or n == 0:
        return given, 0
    src, dst = index_edges(index)
    ok = np.asarray(movable, bool)[src] & np.asarray(labelled, bool)[dst]
    src, dst = src[ok], dst[ok]
    top = levels[-1]
    best, cnt, tot = plurality(src, top[dst], n)
    move = (best >= 0) & (best != top) & (cnt >= MIN_VOTES) & (cnt >= share * tot)
    if max_ratio > 0:
        size = np.bincount(top)
        move &= size[np.maximum(best, 0)] <= max_ratio * size[top]
    if not move.any():
        return given, 0
    out = [lv.copy() for lv in levels]
    out[-1][move] = best[move]
    chosen = best
    for li in range(len(levels) - 2, -1, -1):  # nest: the voters' cluster inside the one chosen above
        e = move[src] & (levels[li + 1][dst] == chosen[src])
        chosen, _, _ = plurality(src[e], levels[li][dst[e]], n)
        out[li][move] = chosen[move]
    return [np.unique(lv, return_inverse=True)[1].astype(np.int64) for lv in out], int(move.sum())
