"""Slow, obviously-correct reference for :func:`relags.hierarchy.blind.join_blind`: loops over the
edges, brute-force distances and dicts, in rounds (every blind cluster decides on the state at the
round's start)."""

from __future__ import annotations

import numpy as np


def join_blind_loop(top, index, points, labelled, share, wait_thin=False):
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
        if wait_thin:  # clusters with fewer edges to non-blind clusters than Gaussians do not move
            direct = {a: sum(1 for i in range(len(top)) if cur[i] == a for j in index[i] if j >= 0 and seen[cur[int(j)]]) for a in moves}
            moves = {a: b for a, b in moves.items() if direct[a] >= sum(1 for t in cur if t == a)}
        if not moves:
            break
        region = [moves.get(r, r) for r in region]
        for a in moves:
            seen[a] = True
        merged += len(moves)
    new = {r: i for i, r in enumerate(sorted(set(region)))}
    return np.array([new[region[t]] for t in top], np.int64), merged


def join_blind_split_loop(top, below, index, points, labelled, share, solid=None):
    """Same contract as ``join_blind_split``, with dicts: a labelled top cluster is one unit; a blind
    one has a unit of the ``solid`` Gaussians of each level-below cluster of which more than half
    the Gaussians are ``solid``, and one unit for the rest; :func:`join_blind_loop` over the units with thin units not moving; an
    opaque unit still blind follows its cluster's joined opaque Gaussians (most of them, lowest
    id); :func:`join_blind_loop` again, thin units too; then the blind units that joined nothing
    regrouped by their top cluster."""
    top = [int(t) for t in top]
    if share <= 0 or not top:
        return np.array(top, np.int64), 0
    seen_top = {t for t, lab in zip(top, labelled) if lab}
    members: dict[int, list[int]] = {}
    for i, b in enumerate(below):
        members.setdefault(int(b), []).append(i)
    opaque = {b: solid is None or sum(bool(solid[i]) for i in ms) > 0.5 * len(ms) for b, ms in members.items()}
    # a translucent Gaussian of an opaque region stays with the rest
    solid_g = [solid is None or bool(solid[i]) for i in range(len(top))]
    keys = [(t, 0) if t in seen_top or not opaque[int(b)] or not sg else (t, int(b) + 1) for t, b, sg in zip(top, below, solid_g)]
    uid = {k: i for i, k in enumerate(sorted(set(keys)))}
    joined, merged = join_blind_loop([uid[k] for k in keys], index, points, labelled, share, wait_thin=True)
    joined = [int(j) for j in joined]
    seen = {j for j, lab in zip(joined, labelled) if lab}
    # an opaque unit still blind follows where most of its cluster's joined opaque Gaussians went
    opaque_g = [t not in seen_top and opaque[int(b)] and sg for t, b, sg in zip(top, below, solid_g)]
    followers = {}
    for t in set(top) - seen_top:
        went: dict[int, int] = {}
        for i in range(len(top)):
            if top[i] == t and opaque_g[i] and joined[i] in seen:
                went[joined[i]] = went.get(joined[i], 0) + 1
        if went:
            followers[t] = min(went, key=lambda j: (-went[j], j))
    moved = set()
    for i in range(len(top)):
        if top[i] in followers and joined[i] not in seen and opaque_g[i]:
            moved.add(joined[i])
            joined[i] = followers[top[i]]
    merged += len(moved)
    # then everyone decides on their own votes
    ids = {j: n for n, j in enumerate(sorted(set(joined)))}
    joined, more = join_blind_loop([ids[j] for j in joined], index, points, labelled, share)
    joined = [int(j) for j in joined]
    merged += more
    # an opaque region's translucent Gaussians end where its solid ones did (the levels nest)
    for i in range(len(top)):
        if top[i] not in seen_top and opaque[int(below[i])] and not solid_g[i]:
            joined[i] = next(joined[j] for j in range(len(top)) if below[j] == below[i] and solid_g[j])
    seen = {j for j, lab in zip(joined, labelled) if lab}
    big = max(joined) + 1
    final = [j if j in seen else big + t for j, t in zip(joined, top)]
    new = {r: i for i, r in enumerate(sorted(set(final)))}
    return np.array([new[f] for f in final], np.int64), merged


def weakly_labelled_loop(top, labelled, min_share):
    """Same contract as ``weakly_labelled``: cluster by cluster, count its labelled members."""
    out = [bool(x) for x in labelled]
    if min_share <= 0:
        return np.array(out, bool)
    for c in set(int(t) for t in top):
        members = [i for i, t in enumerate(top) if int(t) == c]
        if sum(out[i] for i in members) < min_share * len(members):
            for i in members:
                out[i] = False
    return np.array(out, bool)
