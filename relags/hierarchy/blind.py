"""Top-level clusters no view labels join the object they are part of (ours, docs/hierarchy.md).

Under ``hierarchy.trace='dominant'`` a Gaussian takes a mask label in a view only where it is the
one seen. The back of a picture, the rim of a clock, the underside of a desk or a door's edge are
seen in no view, so region growing has no agreement to merge them with: they end as top-level
clusters of their own, with no label in any view and so no language feature. A query for the
object then misses them (a picture's IoU loses its back), and the ScanNet protocol gives them a
class they do not have.

Such a *blind* cluster joins the top-level cluster that receives at least ``share`` of its
hierarchy KNN edges (position and colour, §3a) leading out of the blind clusters (default 0.6,
``hierarchy.blind_share``). A fragment of an object lies against that object's own surface, in
position and colour (on the tuning rooms 0.75–1.00 of its edges); a clump of floaters sits
between walls, floor and furniture and spreads its edges (on the tuning rooms mostly 0.2–0.55;
a few next to one wall join it), so it stays apart, featureless, and no query returns it.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Bool, Float, Int
from scipy.spatial import cKDTree

from relags.config import HierarchyConfig
from relags.errors import ConfigError
from relags.hierarchy.knn import KnnGraph, knn_space
from relags.hierarchy.votes import plurality


def labelled_anywhere(n: int, idx_per_view) -> Bool[np.ndarray, "N"]:
    """(N,) bool: the Gaussian has a mask label in at least one view (``idx_per_view``: sorted indices per view)."""
    out = np.zeros(n, bool)
    for idx in idx_per_view:
        out[np.asarray(idx, np.int64)] = True
    return out


def weakly_labelled(top: Int[np.ndarray, "N"], labelled: Bool[np.ndarray, "N"], min_share: float) -> Bool[np.ndarray, "N"]:
    """``labelled`` with the Gaussians of every top-level cluster cleared where fewer than
    ``min_share`` of its Gaussians are labelled (count < min_share × size): such a cluster counts as
    blind. ``min_share <= 0`` returns ``labelled`` unchanged."""
    labelled = np.asarray(labelled, bool)
    if min_share <= 0 or not len(top):
        return labelled
    m = int(top.max()) + 1
    cnt, size = np.bincount(top[labelled], minlength=m), np.bincount(top, minlength=m)
    return labelled & ~(cnt < min_share * size)[top]


def _votes(cur, blind_g, src_e, dst_e, points, k: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """(voter region, voted region) pairs: the edges out of the blind clusters, and for a blind
    cluster with none, its Gaussians' k nearest Gaussians outside the blind clusters."""
    e = blind_g[src_e] & ~blind_g[dst_e]
    a, b = cur[src_e[e]], cur[dst_e[e]]
    voted = np.zeros(m, bool)
    voted[a] = True
    rest = blind_g & ~voted[cur]
    if rest.any():
        out = np.flatnonzero(~blind_g)
        kk = min(k, out.size)
        _, nn = cKDTree(points[out]).query(points[rest], k=kk)
        a = np.concatenate([a, np.repeat(cur[rest], kk)])
        b = np.concatenate([b, cur[out[np.asarray(nn).reshape(-1, kk)]].ravel()])
    return a, b


def _best_votes(a, b, m: int, share: float) -> tuple[np.ndarray, np.ndarray]:
    """(voter, target) of every voter region whose most-voted target (ties: lowest id) has at
    least ``share`` of its votes."""
    best, cnt, total = plurality(a, b, m)  # per blind region: most votes, then lowest id
    ka = np.flatnonzero(best >= 0)
    go = cnt[ka] >= share * total[ka]
    return ka[go], best[ka[go]]


def join_blind(
    top: Int[np.ndarray, "N"], graph: KnnGraph, points: Float[np.ndarray, "N D"], labelled: Bool[np.ndarray, "N"],
    share: float = 0.6, wait_thin: bool = False,
) -> tuple[np.ndarray, int]:
    """Merge blind top-level clusters into the cluster that receives ≥ ``share`` of their votes.

    Args:
        top: (N,) top-level cluster per Gaussian, contiguous ids 0..M−1.
        graph: the hierarchy's (N, k) KNN graph over the same Gaussians (§3a).
        points: (N, D) its coordinates (position and weighted colour).
        labelled: (N,) bool, the Gaussian has a label in some view at this level.
        share: the fraction of the votes one cluster must receive; ≤ 0 turns the rule off.
        wait_thin: a cluster with fewer KNN edges to clusters that are not blind than Gaussians
            (thin) does not join; its neighbours may join and lend it their edges.

    A cluster is blind when none of its Gaussians is labelled. Its votes are its KNN-graph edges
    to clusters that are not blind; one with no such edge votes with each Gaussian's k nearest
    Gaussians outside the blind clusters (k = the graph's degree). Every blind cluster
    decides on the state at the start of a round; one that joined is no longer blind, so its
    former blind neighbours may join through it in the next round (repeated until nothing
    changes). Ties between targets go to the lowest id.

    Returns:
        (N,) int64 labels renumbered 0..M'−1 in the order of the original ids, and the number of
        clusters merged.
    """
    top = np.asarray(top, np.int64)
    m = int(top.max()) + 1 if top.size else 0
    if share <= 0 or m == 0:
        return top.copy(), 0
    k = int(graph.index.shape[1])
    points = np.asarray(points, np.float64)
    region = np.arange(m, dtype=np.int64)  # current region of each original cluster
    seen = np.bincount(top[np.asarray(labelled, bool)], minlength=m) > 0
    rows = np.flatnonzero(~seen[top])  # only edges out of blind clusters can vote; that set only shrinks
    src_e, dst_e = np.repeat(rows, k), np.asarray(graph.index, np.int64)[rows].ravel()
    ok = np.asarray(graph.valid)[rows].ravel() & (dst_e >= 0)
    src_e, dst_e = src_e[ok], dst_e[ok]
    merged = 0
    while True:
        cur = region[top]
        blind_g = ~seen[cur]
        if not blind_g.any() or blind_g.all():
            break
        src, dst = _best_votes(*_votes(cur, blind_g, src_e, dst_e, points, k, m), m, share)
        if wait_thin:
            direct = np.bincount(cur[src_e[blind_g[src_e] & ~blind_g[dst_e]]], minlength=m)
            thin = direct < np.bincount(cur, weights=blind_g, minlength=m)
            src, dst = src[~thin[src]], dst[~thin[src]]
        if src.size == 0:
            break
        mapping = np.arange(m, dtype=np.int64)
        mapping[src] = dst
        region = mapping[region]
        seen[src] = True
        merged += int(src.size)
    alive = np.zeros(m, bool)
    alive[region] = True
    newid = np.cumsum(alive) - 1
    return newid[region[top]], merged


def split_blind(top: Int[np.ndarray, "N"], below: Int[np.ndarray, "N"], labelled: Bool[np.ndarray, "N"],
                solid: Bool[np.ndarray, "N"] | None = None) -> np.ndarray:
    """(N,) int64 units, numbered by (top, below): every labelled top-level cluster whole; a blind
    one split into the ``solid`` Gaussians of each cluster of the level below (which nest in it)
    that is mostly solid (opaque; every one when ``solid`` is None), its other Gaussians, the
    translucent ones among them, kept together as one unit."""
    top = np.asarray(top, np.int64)
    below = np.asarray(below, np.int64)
    sub = np.where(opaque_split(top, below, labelled, solid), below + 1, 0)
    _, units = np.unique(top * (int(sub.max(initial=0)) + 1) + sub, return_inverse=True)
    return units.astype(np.int64)


def opaque_split(top, below, labelled, solid=None, own: bool = True) -> Bool[np.ndarray, "N"]:
    """(N,) bool: the Gaussian is ``solid`` itself and lies in a blind top-level cluster, in a
    level-below cluster of which more than half the Gaussians are ``solid`` (every Gaussian of a
    blind cluster when ``solid`` is None). A translucent Gaussian is never part of an opaque unit: a
    floater of opacity 0.006 in the region of a clock's hands (seed 2323), with one KNN edge to the
    wall, gave the hands' unit, whose own edges all stay among them, one vote, for the wall.
    ``own=False``: every Gaussian of such a region, translucent or not."""
    top = np.asarray(top, np.int64)
    below = np.asarray(below, np.int64)
    m = int(top.max()) + 1 if top.size else 0
    seen = np.bincount(top[np.asarray(labelled, bool)], minlength=m) > 0
    if solid is None:
        return ~seen[top]
    nb = int(below.max()) + 1 if below.size else 0
    share = np.bincount(below, weights=np.asarray(solid, np.float64), minlength=nb) / np.maximum(np.bincount(below, minlength=nb), 1)
    return ~seen[top] & (share[below] > 0.5) & (np.asarray(solid, bool) | (not own))


def join_blind_split(top, below, graph: KnnGraph, points, labelled, share: float = 0.6, solid=None) -> tuple[np.ndarray, int]:
    """Blind clusters join region by region, in three steps: :func:`join_blind` over the units of
    :func:`split_blind` with thin units (fewer KNN edges to labelled clusters than Gaussians) not
    moving; each opaque unit still blind then follows its cluster's opaque units that joined (to
    the cluster that took most of their Gaussians); then :func:`join_blind` again, everyone
    deciding on their own votes. The units of one blind cluster that join nothing are put back
    together.

    The last level's small-region merge glues never-labelled fragments, floaters among them, to the
    smallest region they touch, often another blind one (a clock's rim or hands, seen in no pixel).
    Whole, such a cluster's votes split and it joins nothing. Split, each opaque region votes
    alone and the translucent rest (floaters) together. In the KNN space of position and colour a
    clock's dark hands have almost no edges but among themselves (4, all to the wall, on seed
    1616): deciding on those first, they went to the wall; following their cluster's rim, they
    join the clock. With no edge at all and nothing to follow, their nearest Gaussians outside
    decide, as before (seed 202).

    Returns:
        (N,) int64 labels renumbered 0..M'−1 (clusters holding a label first, in the order of
        their ids, then the blind remainders by original id), and the number of units merged.
    """
    top = np.asarray(top, np.int64)
    labelled = np.asarray(labelled, bool)
    if share <= 0 or top.size == 0:
        return top.copy(), 0
    units = split_blind(top, below, labelled, solid)
    in_opaque = opaque_split(top, below, labelled, solid, own=False)  # every Gaussian of a blind cluster's opaque regions
    opaque = in_opaque if solid is None else in_opaque & np.asarray(solid, bool)
    joined, merged = join_blind(units, graph, points, labelled, share, wait_thin=True)
    joined, followed = _follow(joined, top, labelled, opaque)
    joined, more = join_blind(joined, graph, points, labelled, share)
    # the levels nest: an opaque region's translucent Gaussians, which voted with the rest, go where its solid ones went
    back = in_opaque & ~opaque
    if back.any():
        region = np.zeros(int(below.max()) + 1, np.int64)
        region[below[opaque]] = joined[opaque]
        joined = joined.copy()
        joined[back] = region[below[back]]
    seen = np.bincount(joined[labelled], minlength=int(joined.max()) + 1) > 0
    key = np.where(seen[joined], joined, int(joined.max()) + 1 + top)
    _, out = np.unique(key, return_inverse=True)
    return out.astype(np.int64), merged + followed + more


def _follow(joined, top, labelled, opaque) -> tuple[np.ndarray, int]:
    """Opaque units still blind join the labelled cluster that took most of their blind cluster's
    opaque Gaussians (ties to the lowest id); labels renumbered 0..M'−1, and the units moved."""
    mj = int(joined.max()) + 1
    seen = np.bincount(joined[labelled], minlength=mj) > 0
    top_seen = np.bincount(top[labelled], minlength=int(top.max()) + 1) > 0
    stuck = ~seen[joined] & opaque
    went = seen[joined] & opaque & ~top_seen[top]
    if not stuck.any() or not went.any():
        return joined, 0
    target, _, _ = plurality(top[went], joined[went], int(top.max()) + 1)
    move = stuck & (target[top] >= 0)
    n = int(np.unique(joined[move]).size)
    _, out = np.unique(np.where(move, target[top], joined), return_inverse=True)
    return out.astype(np.int64), n


def join_blind_top(top, means, rgb, graph: KnnGraph, top_idx_per_view, cfg: HierarchyConfig, below=None, opacities=None) -> tuple[np.ndarray, int]:
    """The last level with its blind clusters joined, and their count: :func:`join_blind` over the
    hierarchy's KNN graph and space (``means``, ``rgb``), a Gaussian counting as labelled when one
    of ``top_idx_per_view`` (the last level's labelled Gaussians per view) holds it and at least
    ``cfg.blind_min_share`` of its cluster's Gaussians are labelled (:func:`weakly_labelled`). A unit with no
    edge to a labelled cluster votes with its Gaussians' nearest Gaussians outside the blind clusters
    by position when ``cfg.blind_nearest == 'position'`` (ours): such a unit has no edge because its
    colour differs from everything around it (a clock's dark hands on a white face), and in the
    KNN space that colour gap, not where it lies, picks the nearest Gaussians. With
    ``below`` (the level under the last) and ``cfg.blind_split_opacity`` > 0, blind clusters join
    region by region, a region counting as opaque when most of its Gaussians have an opacity of at
    least that (:func:`join_blind_split`; ``opacities`` None counts every region as opaque)."""
    seen = weakly_labelled(top, labelled_anywhere(len(top), top_idx_per_view), cfg.blind_min_share)
    if cfg.blind_nearest not in ("position", "knn"):
        raise ConfigError(None, f"hierarchy.blind_nearest must be 'position' or 'knn', got {cfg.blind_nearest!r}")
    points = np.asarray(means, np.float64) if cfg.blind_nearest == "position" else knn_space(means, rgb, cfg.knn_color_weight)
    if cfg.blind_split_opacity > 0 and below is not None:
        solid = None if opacities is None else np.asarray(opacities) >= cfg.blind_split_opacity
        return join_blind_split(top, below, graph, points, seen, cfg.blind_share, solid)
    return join_blind(top, graph, points, seen, cfg.blind_share)
