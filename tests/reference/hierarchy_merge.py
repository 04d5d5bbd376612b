"""Slow, obviously-correct references for the level merging (§3d): primitive neighbourhoods with
sets, the adjacency as a per-view, per-pair loop over dense histograms, region growing and
small-region merging with Python dicts and deques."""

from __future__ import annotations

import math
from collections import deque

import numpy as np


def neighbourhoods(gauss_nbr, prim, n_prim):
    """hop1[s], hop2[s]: sets of primitives one and exactly two hops from s."""
    hop1 = [set() for _ in range(n_prim)]
    for i in range(gauss_nbr.shape[0]):
        for j in gauss_nbr[i]:
            if j >= 0 and prim[i] != prim[j]:
                hop1[prim[i]].add(int(prim[j]))
                hop1[prim[j]].add(int(prim[i]))
    hop2 = []
    for s in range(n_prim):
        two = set()
        for t in hop1[s]:
            two |= hop1[t]
        hop2.append(two - hop1[s] - {s})
    return hop1, hop2


def adjacency_loop(prim, n_prim, dense_views, pairs):
    """adj(s, t) for each pair from dense per-view labels (−1 none), by the formula of §3d."""
    return _adjacency_seen_loop(prim, n_prim, dense_views, pairs)[0]


def adjacency_capped_loop(prim, n_prim, dense_levels, level, coarser, pairs):
    """hierarchy.merge_veto: adj at ``level`` capped, pair by pair, by adj at each coarser level of
    ``coarser`` ((level, threshold) pairs) where the pair is co-observed (both labelled in some
    view) and that adj is under the threshold."""
    adj = adjacency_loop(prim, n_prim, dense_levels[level], pairs)
    for lv, thres in coarser:
        cap, seen = _adjacency_seen_loop(prim, n_prim, dense_levels[lv], pairs)
        for key in adj:
            if seen[key] and cap[key] < thres:
                adj[key] = min(adj[key], cap[key])
    return adj


def _adjacency_seen_loop(prim, n_prim, dense_views, pairs):
    sizes = [int(np.sum(prim == s)) for s in range(n_prim)]
    out, seen = {}, {}
    for s, t in pairs:
        num = den = 0.0
        for labels in dense_views:
            k = int(labels.max()) + 1 if (labels >= 0).any() else 0
            hs = np.zeros(k)
            ht = np.zeros(k)
            for i in range(len(labels)):
                if labels[i] >= 0 and prim[i] == s:
                    hs[labels[i]] += 1
                if labels[i] >= 0 and prim[i] == t:
                    ht[labels[i]] += 1
            cs = hs.sum() / sizes[s]
            ct = ht.sum() / sizes[t]
            if cs == 0 or ct == 0:
                continue
            cos = float(hs @ ht) / (math.sqrt(float(hs @ hs)) * math.sqrt(float(ht @ ht)))
            num += cs * ct * cos
            den += cs * ct
        a = num / den if den > 0 else 0.0
        out[(s, t)] = out[(t, s)] = a
        seen[(s, t)] = seen[(t, s)] = den > 0
    return out, seen


def region_grow_loop(hop1, hop2, adj, sizes, thres):
    """Seeds in index order; BFS over unassigned one-hop neighbours, each evaluated once per region."""
    p = len(hop1)
    region = [-1] * p
    r = 0
    for seed in range(p):
        if region[seed] >= 0:
            continue
        region[seed] = r
        seen = {seed}
        queue = deque()
        for j in sorted(hop1[seed]):
            if region[j] < 0 and j not in seen:
                seen.add(j)
                queue.append(j)
        while queue:
            j = queue.popleft()
            num = den = 0.0
            for k in sorted(hop1[j] | hop2[j]):
                if region[k] == r:
                    w = sizes[k] * (1.0 if k in hop1[j] else 0.5)
                    num += adj.get((j, k), 0.0) * w
                    den += w
            if den > 0 and num / den >= thres:
                region[j] = r
                for u in sorted(hop1[j]):
                    if region[u] < 0 and u not in seen:
                        seen.add(u)
                        queue.append(u)
        r += 1
    return region, r


def merge_small_loop(region, hop1, adj, sizes, max_prims, min_gauss):
    """Pending regions merge, repeatedly and in index order, into the non-pending neighbour primitive
    of largest summed adjacency (ties: the one whose region has fewer Gaussians, then the lowest
    id); ids are then compacted in order."""
    region = list(region)
    n_regions = max(region) + 1
    members = {g: [s for s in range(len(region)) if region[s] == g] for g in range(n_regions)}
    pending = {
        g for g in range(n_regions) if len(members[g]) <= max_prims and sum(sizes[s] for s in members[g]) < min_gauss
    }
    changed = True
    while changed:
        changed = False
        for g in range(n_regions):
            if g not in pending:
                continue
            score = {}
            for s in members[g]:
                for q in hop1[s]:
                    if region[q] == g or region[q] in pending:
                        continue
                    score[q] = score.get(q, 0.0) + adj.get((s, q), 0.0)
            if not score:
                continue
            best = min(score, key=lambda q: (-score[q], sum(sizes[s] for s in members[region[q]]), q))
            target = region[best]
            for s in members[g]:
                region[s] = target
            members[target] = members[target] + members[g]
            members[g] = []
            pending.discard(g)
            changed = True
    alive = sorted(set(region))
    remap = {g: i for i, g in enumerate(alive)}
    return [remap[g] for g in region], len(alive)


def best_match_iou_loop(gt, pred):
    """Per gt id (sorted), max over predicted ids of |A ∩ B| / |A ∪ B| with Python sets."""
    out = []
    for g in sorted(set(int(x) for x in gt if x >= 0)):
        a = {i for i in range(len(gt)) if gt[i] == g}
        best = 0.0
        for p in set(int(x) for x in pred if x >= 0):
            b = {i for i in range(len(pred)) if pred[i] == p}
            best = max(best, len(a & b) / len(a | b))
        out.append(best)
    return np.array(out)


def dominant_trace_loop(dominant_id, dominant_weight, labels, codes, n):
    """hierarchy.trace 'dominant' pixel by pixel: each pixel adds w·codes[label] to its dominant
    Gaussian only, and counts one pixel for it. Returns (S, n, Dc) float64 traces and (n,) counts."""
    S = labels.shape[0]
    tr = np.zeros((S, n, codes.shape[1]))
    count = np.zeros(n, np.int64)
    H, W = dominant_id.shape
    for y in range(H):
        for x in range(W):
            g = int(dominant_id[y, x])
            if g < 0:
                continue
            count[g] += 1
            for s in range(S):
                lab = int(labels[s, y, x])
                if lab >= 0:
                    tr[s, g] += float(dominant_weight[y, x]) * codes[lab].astype(np.float64)
    return tr, count
