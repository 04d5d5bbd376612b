"""Superpoints split where the views' masks separate their members (ours, docs/hierarchy.md).

Cut pursuit groups Gaussians by position, colour and normal over the SAM-reweighted KNN graph
(ALGORITHMS.md §3c). The reweighting only sees KNN pairs whose two ends are both labelled in a
view, and where a small object lies on or against a surface of its colour (a white pillow on a
white bed, a clock face on a light wall) the contact Gaussians are hidden from every view: the
pairs across the contact get no vote, and the object shares a superpoint with the surface. No
later level can undo that, since the levels only merge superpoints.

Here the masks decide without needing both ends of a pair: within a superpoint, the members that
one view labels with one mask form a *node* (nodes of fewer than ``min_members`` are ignored).
Nodes of different views that share at least half of the smaller one's members are the same
segment (connected components of that overlap graph). Two segments *conflict* when one view
has a node in each: that view saw them as different masks. Segments are grouped greedily, largest
first, each into the first group it conflicts with none of; one group leaves the superpoint as it
is. Members then take the group most of their nodes belong to; members no node holds take, in
synchronous rounds over the KNN edges inside the superpoint, the group most common among their
assigned neighbours (ties: the larger group); any left over join the largest group. The pieces
are finally refined by connectivity, as cut pursuit's components are.

``tests/reference/mask_split.py`` is the loop reference (sets, dictionaries, union-find).
"""

from __future__ import annotations

import logging

import numpy as np
import scipy.sparse as sp
from jaxtyping import Int
from scipy.sparse.csgraph import connected_components

from relags.hierarchy.knn import KnnGraph, edge_list
from relags.hierarchy.superpoints import _by_first_appearance, split_disconnected
from relags.hierarchy.views import ViewLabels

log = logging.getLogger(__name__)


def _nodes(sp_ids: np.ndarray, cache: ViewLabels, level: int, min_members: int):
    """``(node superpoint, node view, members)`` of every (superpoint, view, mask) of ≥ ``min_members``."""
    n_sp, n_view, members = [], [], []
    for v in range(cache.n_views):
        idx, lab = cache.labelled(level, v)
        if idx.size == 0:
            continue
        key = sp_ids[idx].astype(np.int64) * (int(lab.max()) + 1) + lab.astype(np.int64)
        order = np.argsort(key, kind="stable")
        ks = key[order]
        starts = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
        ends = np.r_[starts[1:], ks.size]
        for s in np.flatnonzero(ends - starts >= min_members):
            rows = order[starts[s]:ends[s]]
            n_sp.append(int(sp_ids[idx[rows[0]]]))
            n_view.append(v)
            members.append(np.sort(idx[rows]))
    return np.asarray(n_sp, np.int64), np.asarray(n_view, np.int64), members


def _groups(view: np.ndarray, members: list[np.ndarray], local: np.ndarray, n_local: int) -> np.ndarray:
    """(nodes,) group of each node of one superpoint (0 = the largest); ``local`` maps Gaussians to rows."""
    rows = np.concatenate([local[m] for m in members])
    cols = np.repeat(np.arange(len(members)), [m.size for m in members])
    B = sp.csr_matrix((np.ones(rows.size, np.int32), (rows, cols)), shape=(n_local, len(members)))
    sizes = np.asarray([m.size for m in members])
    ov = (B.T @ B).tocoo()
    keep = (ov.row != ov.col) & (2 * ov.data >= np.minimum(sizes[ov.row], sizes[ov.col]))
    A = sp.coo_matrix((np.ones(int(keep.sum())), (ov.row[keep], ov.col[keep])), shape=(len(members),) * 2)
    n_seg, seg = connected_components(A, directed=False)
    seg_size = np.bincount(seg, weights=sizes, minlength=n_seg)
    views = np.unique(view, return_inverse=True)[1]
    present = np.zeros((n_seg, views.max() + 1), bool)
    present[seg, views] = True
    clash = (present.astype(np.int64) @ present.T.astype(np.int64)) > 0
    group_of_seg = np.full(n_seg, -1, np.int64)
    groups: list[list[int]] = []
    for s in sorted(range(n_seg), key=lambda s: (-seg_size[s], s)):
        for gi, g in enumerate(groups):
            if not any(clash[s, t] for t in g):
                g.append(s)
                group_of_seg[s] = gi
                break
        else:
            groups.append([s])
            group_of_seg[s] = len(groups) - 1
    return group_of_seg[seg]


def _assign(mem: np.ndarray, members: list[np.ndarray], node_group: np.ndarray, index: np.ndarray) -> np.ndarray:
    """(len(mem),) group of each member of one superpoint (``mem`` sorted)."""
    n_g = int(node_group.max()) + 1
    votes = np.zeros((mem.size, n_g), np.int64)
    for m, g in zip(members, node_group):
        votes[np.searchsorted(mem, m), g] += 1
    group = np.where(votes.sum(1) > 0, votes.argmax(1), -1)
    nbr = index[mem]
    pos = np.searchsorted(mem, np.clip(nbr, 0, None))
    inside = (nbr >= 0) & (pos < mem.size) & (mem[np.clip(pos, 0, mem.size - 1)] == nbr)
    r, c = np.nonzero(inside)
    adj = sp.csr_matrix((np.ones(r.size), (r, pos[r, c])), shape=(mem.size, mem.size))
    adj = ((adj + adj.T) > 0).astype(np.int64)
    while (group < 0).any():
        onehot = sp.csr_matrix((np.ones(int((group >= 0).sum())), (np.flatnonzero(group >= 0), group[group >= 0])), shape=(mem.size, n_g))
        near = (adj @ onehot).toarray()
        take = (group < 0) & (near.sum(1) > 0)
        if not take.any():
            break
        group[take] = near[take].argmax(1)
    group[group < 0] = 0
    return group


def split_by_masks(
    superpoints: Int[np.ndarray, "N"], cache: ViewLabels, graph: KnnGraph, min_members: int = 5, level: int = 0
) -> np.ndarray:
    """(N,) int32 superpoints numbered by first appearance, each split where the masks separate it.

    Args:
        superpoints: (N,) superpoint ids 0..P−1.
        cache: per-view labels; ``level`` (0 = SAM level s) is used.
        graph: the (N, k) KNN graph (the members' neighbours inside their superpoint).
        min_members: a (superpoint, view, mask) node needs this many labelled members; <= 0 returns
            the input unchanged.
    """
    ids = np.asarray(superpoints, np.int64)
    if min_members <= 0 or ids.size == 0:
        return np.asarray(superpoints, np.int32)
    node_sp, node_view, members = _nodes(ids, cache, level, min_members)
    out = ids.copy()
    next_id = int(ids.max()) + 1
    split: list[int] = []
    if node_sp.size:
        pair = node_sp * (int(node_view.max()) + 1) + node_view
        u, c = np.unique(pair, return_counts=True)
        cand = np.unique(u[c >= 2] // (int(node_view.max()) + 1))
        by_sp, by_node = np.argsort(ids, kind="stable"), np.argsort(node_sp, kind="stable")
        sp_lo, sp_hi = np.searchsorted(ids[by_sp], cand), np.searchsorted(ids[by_sp], cand, side="right")
        nd_lo, nd_hi = np.searchsorted(node_sp[by_node], cand), np.searchsorted(node_sp[by_node], cand, side="right")
        local = np.full(ids.size, -1, np.int64)
        for s, a, b, na, nb in zip(cand, sp_lo, sp_hi, nd_lo, nd_hi):
            mem, sel = by_sp[a:b], by_node[na:nb]  # sorted members; the nodes in the order _nodes made them
            local[mem] = np.arange(mem.size)
            ng = _groups(node_view[sel], [members[i] for i in sel], local, mem.size)
            if ng.max() == 0:
                continue
            g = _assign(mem, [members[i] for i in sel], ng, graph.index)
            split.append(int(s))
            for k in range(1, int(g.max()) + 1):
                if (g == k).any():
                    out[mem[g == k]] = next_id
                    next_id += 1
    if split:  # refine the split superpoints' pieces by connectivity over the KNN edges
        was_split = np.isin(ids, split)
        cc = split_disconnected(out, edge_list(graph).T, ids.size)
        out = np.where(was_split, cc + next_id, out)
        log.info("mask split: %d of %d superpoints split", len(split), int(ids.max()) + 1)
    return _by_first_appearance(out)[0]
