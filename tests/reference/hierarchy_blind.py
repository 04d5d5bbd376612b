"""Slow, obviously-correct reference for :func:`relags.hierarchy.blind.join_blind`: loops over the
edges, brute-force distances and dicts, in rounds (every blind cluster decides on the state at the
round's start)."""

from __future__ import annotations

import numpy as np


def join_blind_loop(top, index, points, labelled, share):
    """Same contract as ``join_blind`` (``index``: the graph's (N, k) neighbours, −1 padded)."""
    k = len(index[0]) if len(index) else 0
    top = [int(t) for t in top]
    pts = np.asarray(points, np.float64)
    m = max(top) + 1 if top else 0
    if share <= 0 or m == 0:
        return np.array(top, np.int64), 0
    region = list(range(m))
    seen = [False] * m
    for i, t in enumerate(top):
        if labelled[i]:
            seen[t] = True
    merged = 0
    while True:
        cur = [region[t] for t in top]
        outside = [j for j in range(len(top)) if seen[cur[j]]]
        if not outside or len(outside) == len(top):
            break
        votes: dict[int, dict[int, int]] = {}
        for i in range(len(top)):
            for j in index[i]:
                if j >= 0 and not seen[cur[i]] and seen[cur[int(j)]]:
                    votes.setdefault(cur[i], {}).setdefault(cur[int(j)], 0)
                    votes[cur[i]][cur[int(j)]] += 1
        edge_voted = set(votes)
        for i in range(len(top)):
            if seen[cur[i]] or cur[i] in edge_voted:
                continue
            d = [float(np.sum((pts[i] - pts[j]) ** 2)) for j in outside]
            for r in np.argsort(d, kind="stable")[:k]:
                b = cur[outside[r]]
                votes.setdefault(cur[i], {}).setdefault(b, 0)
                votes[cur[i]][b] += 1
        moves = {}
        for a, c in votes.items():
            best = min(c, key=lambda b: (-c[b], b))
            if c[best] >= share * sum(c.values()):
                moves[a] = best
        if not moves:
            break
        region = [moves.get(r, r) for r in region]
        for a in moves:
            seen[a] = True
        merged += len(moves)
    new = {r: i for i, r in enumerate(sorted(set(region)))}
    return np.array([new[region[t]] for t in top], np.int64), merged
