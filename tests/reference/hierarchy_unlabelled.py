"""Slow, obviously-correct reference for :func:`relags.hierarchy.unlabelled.follow_labelled`:
Gaussian by Gaussian, dicts of votes."""

from __future__ import annotations

import numpy as np


def _most(votes: dict) -> int:
    return min(votes, key=lambda c: (-votes[c], c))


def follow_labelled_loop(levels, index, labelled, movable, share, max_ratio=0.0, min_votes=2):
    """Same contract as ``follow_labelled``."""
    levels = [[int(x) for x in lv] for lv in levels]
    n = len(levels[-1])
    if share <= 0 or n == 0:
        return [np.array(lv, np.int64) for lv in levels], 0
    out = [list(lv) for lv in levels]
    moved = 0
    for i in range(n):
        if not movable[i]:
            continue
        voters = [int(j) for j in index[i] if j >= 0 and labelled[int(j)]]
        if not voters:
            continue
        votes: dict[int, int] = {}
        for j in voters:
            votes[levels[-1][j]] = votes.get(levels[-1][j], 0) + 1
        b = _most(votes)
        if b == levels[-1][i] or votes[b] < min_votes or votes[b] < share * len(voters):
            continue
        if max_ratio > 0 and levels[-1].count(b) > max_ratio * levels[-1].count(levels[-1][i]):
            continue
        moved += 1
        out[-1][i] = b
        inside = [j for j in voters if levels[-1][j] == b]
        for li in range(len(levels) - 2, -1, -1):
            v: dict[int, int] = {}
            for j in inside:
                v[levels[li][j]] = v.get(levels[li][j], 0) + 1
            out[li][i] = _most(v)
            inside = [j for j in inside if levels[li][j] == out[li][i]]
    renum = []
    for lv in out:
        ids = {c: r for r, c in enumerate(sorted(set(lv)))}
        renum.append(np.array([ids[c] for c in lv], np.int64))
    return renum, moved
