"""Compiled kernels of the level merging (ALGORITHMS.md §3d): primitive graph, adjacency, growing."""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True)
def hop2_lists(indptr, indices):  # pragma: no cover - compiled
    """Two-hop neighbours (not self, not one-hop) of every primitive, as a CSR with sorted rows."""
    p = indptr.size - 1
    stamp = np.full(p, -1, np.int64)
    counts = np.zeros(p + 1, np.int64)
    # First pass: count.
    for s in range(p):
        stamp[s] = s
        for e in range(indptr[s], indptr[s + 1]):
            stamp[indices[e]] = s
        c = 0
        for e in range(indptr[s], indptr[s + 1]):
            t = indices[e]
            for f in range(indptr[t], indptr[t + 1]):
                u = indices[f]
                if stamp[u] != s:
                    stamp[u] = s
                    c += 1
        counts[s + 1] = c
    out_ptr = np.cumsum(counts)
    out = np.empty(out_ptr[-1], np.int64)
    stamp[:] = -1
    for s in range(p):
        stamp[s] = s
        for e in range(indptr[s], indptr[s + 1]):
            stamp[indices[e]] = s
        w = out_ptr[s]
        for e in range(indptr[s], indptr[s + 1]):
            t = indices[e]
            for f in range(indptr[t], indptr[t + 1]):
                u = indices[f]
                if stamp[u] != s:
                    stamp[u] = s
                    out[w] = u
                    w += 1
        out[out_ptr[s] : w] = np.sort(out[out_ptr[s] : w])
    return out_ptr, out


@nb.njit(parallel=True, cache=True)
def accumulate_pairs(ps, pt, a_ptr, a_mask, a_val, cov, num, den):  # pragma: no cover - compiled
    """num[p] += Σ_mask a_s·a_t and den[p] += c_s·c_t for every pair p = (ps[p], pt[p]) (one view).

    ``a`` rows are c_s·ĥ_s as sparse rows sorted by mask id (a_ptr over primitives).
    """
    for q in nb.prange(ps.size):
        s = ps[q]
        t = pt[q]
        cs = cov[s]
        ct = cov[t]
        if cs == 0.0 or ct == 0.0:
            continue
        i = a_ptr[s]
        ie = a_ptr[s + 1]
        j = a_ptr[t]
        je = a_ptr[t + 1]
        acc = 0.0
        while i < ie and j < je:
            mi = a_mask[i]
            mj = a_mask[j]
            if mi == mj:
                acc += a_val[i] * a_val[j]
                i += 1
                j += 1
            elif mi < mj:
                i += 1
            else:
                j += 1
        num[q] += acc
        den[q] += cs * ct


@nb.njit(cache=True)
def region_grow(indptr, nbr, hop, adj, sizes, thres):  # pragma: no cover - compiled
    """Region growing over primitives (seeds in index order, BFS over one-hop neighbours).

    A candidate j joins region R when (Σ_{k∈R,hop1} adj·|k| + ½ Σ_{k∈R,hop2} adj·|k|) /
    (Σ_{k∈R,hop1} |k| + ½ Σ_{k∈R,hop2} |k|) ≥ thres. Each candidate is evaluated once per region,
    when it is popped.

    Returns:
        (P,) int64 region per primitive, regions numbered in seed order, and their count.
    """
    p = indptr.size - 1
    region = np.full(p, -1, np.int64)
    stamp = np.full(p, -1, np.int64)
    queue = np.empty(max(p, 1), np.int64)
    r = 0
    for seed in range(p):
        if region[seed] >= 0:
            continue
        region[seed] = r
        stamp[seed] = r
        head = 0
        tail = 0
        for e in range(indptr[seed], indptr[seed + 1]):
            j = nbr[e]
            if hop[e] == 1 and region[j] < 0 and stamp[j] != r:
                stamp[j] = r
                queue[tail] = j
                tail += 1
        while head < tail:
            j = queue[head]
            head += 1
            num = 0.0
            den = 0.0
            for e in range(indptr[j], indptr[j + 1]):
                k = nbr[e]
                if region[k] == r:
                    w = sizes[k] * (1.0 if hop[e] == 1 else 0.5)
                    num += adj[e] * w
                    den += w
            if den > 0.0 and num / den >= thres:
                region[j] = r
                for e in range(indptr[j], indptr[j + 1]):
                    u = nbr[e]
                    if hop[e] == 1 and region[u] < 0 and stamp[u] != r:
                        stamp[u] = r
                        queue[tail] = u
                        tail += 1
        r += 1
    return region, r


@nb.njit(cache=True)
def merge_small(region, n_regions, indptr, nbr, hop, adj, sizes, max_prims, min_gauss):  # pragma: no cover
    """Merge small regions (≤ max_prims primitives and < min_gauss Gaussians), repeatedly, into the
    region of the non-pending one-hop neighbour primitive of largest summed adjacency (ties: the
    one whose region has fewer Gaussians, then the lowest primitive id). Regions that cannot be
    merged stay as they are.

    Ties are what a fragment never labelled in any view meets (adjacency 0 to every neighbour):
    the hidden back or rim of a clock, the underside of a box. It joins the smaller neighbouring
    region, the object it belongs to, rather than the wall or table it touches.

    Returns:
        (P,) int64 regions renumbered 0..M−1 in order of their original index, and M.
    """
    p = region.size
    gsize = np.zeros(n_regions, np.int64)
    nprim = np.zeros(n_regions, np.int64)
    for s in range(p):
        gsize[region[s]] += sizes[s]
        nprim[region[s]] += 1
    pending = (nprim <= max_prims) & (gsize < min_gauss)
    # Members of every region (a pending region never receives members, so its list stays valid).
    order = np.argsort(region, kind="mergesort")
    mptr = np.zeros(n_regions + 1, np.int64)
    for s in range(p):
        mptr[region[s] + 1] += 1
    mptr = np.cumsum(mptr)
    score = np.zeros(p, np.float64)
    seen = np.full(p, -1, np.int64)
    touched = np.empty(p, np.int64)
    changed = True
    while changed:
        changed = False
        for g in range(n_regions):
            if not pending[g]:
                continue
            nt = 0
            for m in range(mptr[g], mptr[g + 1]):
                s = order[m]
                for e in range(indptr[s], indptr[s + 1]):
                    if hop[e] != 1:
                        continue
                    q = nbr[e]
                    rq = region[q]
                    if rq == g or pending[rq]:
                        continue
                    if seen[q] != g:
                        seen[q] = g
                        score[q] = 0.0
                        touched[nt] = q
                        nt += 1
                    score[q] += adj[e]
            if nt == 0:
                continue
            best = -1
            for t in range(nt):
                q = touched[t]
                if best < 0 or score[q] > score[best]:
                    best = q
                elif score[q] == score[best]:
                    gq, gb = gsize[region[q]], gsize[region[best]]
                    if gq < gb or (gq == gb and q < best):
                        best = q
            target = region[best]
            for m in range(mptr[g], mptr[g + 1]):
                region[order[m]] = target
            gsize[target] += gsize[g]
            nprim[target] += nprim[g]
            pending[g] = False
            gsize[g] = 0
            nprim[g] = 0
            for t in range(nt):
                seen[touched[t]] = -1
            changed = True
    alive = nprim > 0
    newid = np.cumsum(alive) - 1
    out = np.empty(p, np.int64)
    for s in range(p):
        out[s] = newid[region[s]]
    return out, int(alive.sum())
