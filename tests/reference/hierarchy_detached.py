"""Slow, obviously-correct reference for :func:`relags.hierarchy.detached.join_detached`:
breadth-first search for the pieces, dicts of votes."""

from __future__ import annotations

import numpy as np

from reference.components import bfs_components


def _pieces(top, index, movable):
    """Pieces as lists of Gaussians, in the order of their lowest Gaussian."""
    n = len(top)
    nbrs = [set() for _ in range(n)]
    for i in range(n):
        for j in index[i]:
            j = int(j)
            if j >= 0 and movable[i] and movable[j] and top[i] == top[j] and i != j:
                nbrs[i].add(j)
                nbrs[j].add(i)
    return bfs_components([i for i in range(n) if movable[i]], nbrs)


def join_detached_loop(levels, index, movable, share, max_ratio=0.0, min_votes=2):
    """Same contract as ``join_detached``."""
    levels = [[int(x) for x in lv] for lv in levels]
    top = levels[-1]
    n = len(top)
    if share <= 0 or n == 0:
        return [np.array(lv, np.int64) for lv in levels], 0
    pieces = _pieces(top, index, movable)
    largest: dict[int, int] = {}
    for p, piece in enumerate(pieces):
        c = top[piece[0]]
        if c not in largest or len(piece) > len(pieces[largest[c]]):
            largest[c] = p  # pieces come in order of their lowest Gaussian: a tie keeps the earlier
    target = [None] * n
    moved = 0
    for p, piece in enumerate(pieces):
        c = top[piece[0]]
        if largest[c] == p:
            continue
        votes: dict[int, int] = {}
        for i in piece:
            for j in index[i]:
                j = int(j)
                if j >= 0 and movable[j] and top[j] != c:
                    votes[top[j]] = votes.get(top[j], 0) + 1
        if not votes:
            continue
        total = sum(votes.values())
        b = min(votes, key=lambda t: (-votes[t], t))
        if votes[b] < min_votes or votes[b] < share * total or total < len(piece):
            continue
        if max_ratio > 0 and top.count(b) > max_ratio * top.count(c):
            continue
        moved += 1
        for i in piece:
            target[i] = b
    out = []
    for li, lv in enumerate(levels):
        if li == len(levels) - 1:
            keys = [target[i] if target[i] is not None else lv[i] for i in range(n)]
        else:
            keys = [(lv[i], -1 if target[i] is None else target[i]) for i in range(n)]
        ids = {key: r for r, key in enumerate(sorted(set(keys), key=lambda x: x if isinstance(x, tuple) else (x,)))}
        out.append(np.array([ids[key] for key in keys], np.int64))
    return out, moved
