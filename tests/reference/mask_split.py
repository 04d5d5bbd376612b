"""Slow, obviously-correct reference for :func:`relags.hierarchy.mask_split.split_by_masks`: sets,
dictionaries and a union-find, one superpoint at a time. Returns a partition (ids in any order);
compare partitions, not ids."""

from __future__ import annotations

from collections import Counter

from reference.components import bfs_components


def _find(parent, a):
    while parent[a] != a:
        parent[a] = parent[parent[a]]
        a = parent[a]
    return a


def _segments(nodes):
    """Union-find over nodes (view, members) of different views sharing half the smaller's members."""
    parent = list(range(len(nodes)))
    for a in range(len(nodes)):
        for b in range(a + 1, len(nodes)):
            if nodes[a][0] != nodes[b][0]:
                shared = len(nodes[a][1] & nodes[b][1])
                if 2 * shared >= min(len(nodes[a][1]), len(nodes[b][1])):
                    parent[_find(parent, a)] = _find(parent, b)
    roots = sorted({_find(parent, a) for a in range(len(nodes))}, key=lambda r: min(i for i in range(len(nodes)) if _find(parent, i) == r))
    return [roots.index(_find(parent, a)) for a in range(len(nodes))]


def _group_nodes(nodes, seg):
    n_seg = max(seg) + 1
    size = [sum(len(nodes[a][1]) for a in range(len(nodes)) if seg[a] == s) for s in range(n_seg)]
    views_of = [{nodes[a][0] for a in range(len(nodes)) if seg[a] == s} for s in range(n_seg)]
    groups, group_of = [], {}
    for s in sorted(range(n_seg), key=lambda s: (-size[s], s)):
        for gi, g in enumerate(groups):
            if all(not (views_of[s] & views_of[t]) for t in g):
                g.append(s)
                group_of[s] = gi
                break
        else:
            groups.append([s])
            group_of[s] = len(groups) - 1
    return [group_of[seg[a]] for a in range(len(nodes))]


def _spread(mem, group, index):
    """Synchronous rounds over the KNN edges inside the superpoint (either direction)."""
    nbrs = {i: set() for i in mem}
    for i in mem:
        for j in index[i]:
            if j >= 0 and int(j) in nbrs and int(j) != i:
                nbrs[i].add(int(j))
                nbrs[int(j)].add(i)
    while any(group[i] < 0 for i in mem):
        new = {}
        for i in mem:
            if group[i] < 0:
                c = Counter(group[j] for j in nbrs[i] if group[j] >= 0)
                if c:
                    best = max(c.values())
                    new[i] = min(g for g, n in c.items() if n == best)
        if not new:
            break
        group.update(new)
    for i in mem:
        if group[i] < 0:
            group[i] = 0


def _components(pieces, index):
    """Connected components over the KNN edges inside each piece (BFS)."""
    piece_of = {i: p for p, mem in enumerate(pieces) for i in mem}
    adj = {i: set() for i in piece_of}
    for i in piece_of:
        for j in index[i]:
            if j >= 0 and piece_of.get(int(j)) == piece_of[i]:
                adj[i].add(int(j))
                adj[int(j)].add(i)
    return bfs_components(sorted(piece_of), adj)


def split_by_masks_loop(superpoints, labels, index, min_members=5):
    """``labels[v]``: (N,) dense level-s labels of view v (−1 none). Returns a list of pieces (sorted Gaussian lists)."""
    sp = [int(s) for s in superpoints]
    by_sp: dict[int, list[int]] = {}
    for i, s in enumerate(sp):
        by_sp.setdefault(s, []).append(i)
    if min_members <= 0:
        return [sorted(m) for m in by_sp.values()]
    pieces = []
    for s, mem in sorted(by_sp.items()):
        nodes = []
        for v, lab in enumerate(labels):
            masks: dict[int, set] = {}
            for i in mem:
                if lab[i] >= 0:
                    masks.setdefault(int(lab[i]), set()).add(i)
            nodes += [(v, m) for _, m in sorted(masks.items()) if len(m) >= min_members]
        per_view = Counter(v for v, _ in nodes)
        if not nodes or max(per_view.values()) < 2:
            pieces.append(mem)
            continue
        ng = _group_nodes(nodes, _segments(nodes))
        if max(ng) == 0:
            pieces.append(mem)
            continue
        group = {}
        for i in mem:
            c = Counter(ng[a] for a in range(len(nodes)) if i in nodes[a][1])
            if c:
                best = max(c.values())
                group[i] = min(g for g, n in c.items() if n == best)
            else:
                group[i] = -1
        _spread(mem, group, index)
        split = [[i for i in mem if group[i] == g] for g in range(max(group.values()) + 1)]
        pieces += _components([p for p in split if p], index)
    return pieces
