"""Slow, obviously-correct reference for :mod:`relags.hierarchy.bridge`: per pair of clusters, sets,
dicts and brute-force distances."""

from __future__ import annotations

import math

import numpy as np


def _agreement(a, b, members, labels_per_view):
    """adj(a, b) of ALGORITHMS.md §3d and the number of views labelling both."""
    num = den = 0.0
    views = 0
    for lab in labels_per_view:  # lab: dict Gaussian -> mask id
        ha, hb = {}, {}
        for g in members[a]:
            if g in lab:
                ha[lab[g]] = ha.get(lab[g], 0) + 1
        for g in members[b]:
            if g in lab:
                hb[lab[g]] = hb.get(lab[g], 0) + 1
        if not ha or not hb:
            continue
        ca, cb = sum(ha.values()) / len(members[a]), sum(hb.values()) / len(members[b])
        na, nb = math.sqrt(sum(v * v for v in ha.values())), math.sqrt(sum(v * v for v in hb.values()))
        cos = sum(ha[k] * hb[k] for k in ha if k in hb) / (na * nb)
        num += ca * cb * cos
        den += ca * cb
        views += 1
    return (num / den if den > 0 else 0.0), views


def bridge_top_loop(top, means, gauss_nbr, solid, idx_last, lab_last, thres, gap, min_views):
    """Same result as ``bridge_top`` with ``idx_last[v]``/``lab_last[v]`` the last level's labels."""
    n = len(top)
    m = int(max(top)) + 1
    members = {c: [i for i in range(n) if top[i] == c] for c in range(m)}
    pts = {c: [means[i] for i in members[c] if solid[i]] for c in range(m)}
    diag = {c: float(np.linalg.norm(np.max(pts[c], 0) - np.min(pts[c], 0))) if pts[c] else None for c in range(m)}
    linked = set()
    for i in range(n):
        for j in gauss_nbr[i]:
            if j >= 0 and top[i] != top[j]:
                linked.add((min(top[i], top[j]), max(top[i], top[j])))
    per_view = [dict(zip((int(i) for i in idx), (int(x) for x in lab))) for idx, lab in zip(idx_last, lab_last)]
    edges = {c: set() for c in range(m)}
    for a in range(m):
        for b in range(a + 1, m):
            if (a, b) in linked or diag[a] is None or diag[b] is None:
                continue
            d = min(float(np.linalg.norm(np.asarray(p) - np.asarray(q))) for p in pts[a] for q in pts[b])
            if d > gap * min(diag[a], diag[b]):
                continue
            adj, views = _agreement(a, b, members, per_view)
            if adj >= thres and views >= min_views:
                edges[a].add(b)
                edges[b].add(a)
    comp = {}
    for c in range(m):  # components by search; each takes its lowest member as its name
        if c in comp:
            continue
        stack, seen = [c], {c}
        while stack:
            x = stack.pop()
            for y in edges[x]:
                if y not in seen:
                    seen.add(y)
                    stack.append(y)
        for x in seen:
            comp[x] = min(seen)
    names = sorted(set(comp.values()))
    return np.array([names.index(comp[int(top[i])]) for i in range(n)], np.int64)
