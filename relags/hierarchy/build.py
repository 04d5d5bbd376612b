"""``build_hierarchy(scene, cameras, views, cfg)``: ALGORITHMS.md §3 end to end with one
rasterisation pass per view, returning a validated :class:`Hierarchy` over the INPUT Gaussians.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from relags.config import HierarchyConfig, LiftConfig, RenderConfig
from relags.errors import InputError
from relags.hierarchy.blind import join_blind_top, labelled_anywhere
from relags.hierarchy.bridge import bridge_top
from relags.hierarchy.features import splat_normals, view_colors
from relags.hierarchy.knn import KnnGraph, knn_graph_6d, knn_points
from relags.hierarchy.merge import merge_levels
from relags.hierarchy.reweight import EdgeVotes, reweight_distances
from relags.hierarchy.mask_split import split_by_masks
from relags.hierarchy.floaters import floater_mask, separate_floaters
from relags.hierarchy.unlabelled import follow_labelled
from relags.hierarchy.detached import join_detached
from relags.hierarchy.superpoints import cut_pursuit_features, edge_weights, join_isolated, superpoints
from relags.hierarchy.views import ViewLabels, trace_views
from relags.scene import Camera, GaussianScene, ViewLanguage

log = logging.getLogger("relags.hierarchy")  # the package's logger, as before the split

@dataclass(frozen=True, eq=False)
class Hierarchy:
    """A nested L-level clustering of the input Gaussians.

    Attributes:
        labels: (L, N) int32 cluster id per level over the INPUT Gaussians, −1 only for pruned ones.
        parents: L − 1 arrays; parents[l] (M_l,) int64 maps a level-l cluster to its level-(l+1) one.
        sizes: L arrays (M_l,) int64 cluster sizes in Gaussians.
        superpoints: (N,) int32 superpoint id (−1 pruned), or None.
        view_labels: the per-view label cache of the pass that built it (over the kept Gaussians,
            in ``keep`` order), reused by :func:`relags.lift.aggregate_features`; or None.
        timings: seconds per step.

    Raises:
        ValueError: when the levels do not nest, ids are not contiguous or −1 is inconsistent.
    """

    labels: np.ndarray
    parents: list
    sizes: list
    superpoints: np.ndarray | None = None
    view_labels: ViewLabels | None = field(default=None, repr=False)
    timings: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        lab = self.labels
        if lab.ndim != 2 or lab.dtype != np.int32:
            raise ValueError(f"expected labels (L, N) int32, got {lab.shape} {lab.dtype}")
        n_levels = lab.shape[0]
        if len(self.parents) != n_levels - 1 or len(self.sizes) != n_levels:
            raise ValueError(f"expected {n_levels - 1} parent and {n_levels} size arrays")
        kept = lab[0] >= 0
        for li in range(n_levels):
            if not np.array_equal(lab[li] >= 0, kept):
                raise ValueError(f"level {li + 1} labels −1 differently from level 1")
            m = self.sizes[li].size
            if np.any(lab[li] >= m) or not np.array_equal(np.bincount(lab[li][kept], minlength=m), self.sizes[li]):
                raise ValueError(f"level {li + 1} sizes do not match its labels")
            if m and np.any(self.sizes[li] == 0):
                raise ValueError(f"level {li + 1} cluster ids are not contiguous")
        for li in range(n_levels - 1):
            par = self.parents[li]
            m_up = self.sizes[li + 1].size
            if par.shape != (self.sizes[li].size,) or (par.size and (par.min() < 0 or par.max() >= m_up)):
                raise ValueError(f"parents of level {li + 1} have the wrong shape or range")
            if not np.array_equal(par[lab[li][kept]], lab[li + 1][kept]):
                raise ValueError(f"level {li + 1} does not nest in level {li + 2}")

    @property
    def n_levels(self) -> int:
        return int(self.labels.shape[0])

    @property
    def keep(self) -> np.ndarray:
        """(K,) int64 indices of the labelled (kept) input Gaussians."""
        return np.flatnonzero(self.labels[0] >= 0)

    @staticmethod
    def from_levels(level_labels: Sequence[np.ndarray], n: int, keep: np.ndarray | None = None, **kw) -> "Hierarchy":
        """Assemble from per-level labels over the kept Gaussians (contiguous ids, nesting)."""
        keep = np.arange(n) if keep is None else np.asarray(keep, np.int64)
        labels = np.full((len(level_labels), n), -1, np.int32)
        for li, x in enumerate(level_labels):
            labels[li, keep] = x
        sizes = [np.bincount(x, minlength=int(x.max()) + 1 if x.size else 0).astype(np.int64) for x in level_labels]
        parents = []
        for li in range(len(level_labels) - 1):
            par = np.zeros(sizes[li].size, np.int64)
            par[level_labels[li]] = level_labels[li + 1]
            parents.append(par)
        return Hierarchy(labels, parents, sizes, **kw)


def knn_inputs(scene: GaussianScene, cfg: HierarchyConfig):
    rgb = view_colors(scene, cfg.sh_viewpoint)
    return rgb, knn_graph_6d(scene.means, rgb, cfg.knn_k, cfg.knn_color_weight, cfg.knn_radius)


def build_hierarchy(
    scene: GaussianScene,
    cameras: Sequence[Camera],
    views: Sequence[ViewLanguage],
    cfg: HierarchyConfig | None = None,
    keep: np.ndarray | None = None,
    render_cfg: RenderConfig | None = None,
    lift_cfg: LiftConfig | None = None,
) -> Hierarchy:
    """THGS hierarchy (paper §3.2, ALGORITHMS.md §3) over the kept Gaussians.

    Args:
        scene: the input Gaussians (N).
        cameras: V cameras; views: V aligned :class:`ViewLanguage` (streamed).
        cfg: hierarchy settings (paper defaults).
        keep: (K,) sorted kept indices from pruning; None = all.
        render_cfg: rasteriser settings.
        lift_cfg: only its ``visible_weight`` is used, so that the cached visibility serves ROFA.

    Returns:
        The validated :class:`Hierarchy`, with the per-view label cache attached.
    """
    cfg = cfg or HierarchyConfig()
    lift_cfg = lift_cfg or LiftConfig()
    n_in = scene.n
    keep = _checked_keep(keep, n_in)
    sub = scene if keep.size == n_in else scene.subset(keep)
    t: dict[str, float] = {}

    t0 = time.perf_counter()
    rgb, graph = knn_inputs(sub, cfg)
    normals = splat_normals(sub)
    t["knn"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    votes = EdgeVotes(graph)
    cache = trace_views(sub, cameras, views, cfg, render_cfg, votes, lift_cfg.visible_weight)
    d2 = reweight_distances(graph.sqdist, votes.neg, votes.pos, cfg.reweight_neg, cfg.reweight_pos, cfg.reweight_clamp)
    t["trace_reweight"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    sp = compute_superpoints(sub, rgb, normals, graph, d2, cfg)
    t["superpoints"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    sp = split_by_masks(sp, cache, graph, cfg.mask_split)
    t["mask_split"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    levels, n_joined = _levels(sub, sp, rgb, graph, cache, cfg)
    t["merge"] = time.perf_counter() - t0

    sp_full = np.full(n_in, -1, np.int32)
    sp_full[keep] = sp
    h = Hierarchy.from_levels(levels, n_in, keep, superpoints=sp_full, view_labels=cache, timings=t)
    secs = {k: round(v, 2) for k, v in t.items()}
    log.info("hierarchy: %s clusters per level (%d blind joined), %s", [int(s.size) for s in h.sizes], n_joined, secs)
    return h


def _levels(sub: GaussianScene, sp, rgb, graph: KnnGraph, cache, cfg: HierarchyConfig) -> tuple[list, int]:
    """§3d's levels over the superpoints ``sp``, top-level clusters the masks hold together across a
    gap joined (``hierarchy.bridge_gap``), the blind top-level clusters joined, pieces the KNN graph
    holds apart from their cluster moved (``hierarchy.detached_share``), unlabelled Gaussians
    moved to their labelled neighbours' clusters (``hierarchy.unlabelled_share``), the floaters apart
    (``hierarchy.floater_opacity``); and the number of blind clusters joined."""
    gauss_nbr = knn_points(sub.means, cfg.adj_knn).index
    levels, _ = merge_levels(sp, gauss_nbr, cache, cfg.thres_connect, cfg.small_max_primitives, cfg.small_min_gaussians, cfg.merge_veto)
    labelled = labelled_anywhere(sub.n, [idx for per_level in cache.idx for idx in per_level])  # any view, any level
    floater = floater_mask(sub.opacities, labelled, cfg.floater_opacity) if cfg.floater_opacity > 0 else np.zeros(sub.n, bool)
    if cfg.bridge_gap > 0:
        levels[-1], _ = bridge_top(levels[-1], sub.means, gauss_nbr, ~floater, cache, cfg.thres_connect[-1], cfg.bridge_gap, cfg.bridge_views)
    below = levels[-2] if len(levels) > 1 else None
    levels[-1], n_joined = join_blind_top(levels[-1], sub.means, rgb, graph, cache.idx[-1], cfg, below, sub.opacities)
    levels, n_pieces = join_detached(levels, graph.index, ~floater, cfg.detached_share, cfg.detached_max_ratio)
    log.debug("hierarchy: %d detached pieces joined the cluster they lie against", n_pieces)
    levels, n_moved = follow_labelled(levels, graph.index, labelled, ~labelled & ~floater, cfg.unlabelled_share, cfg.unlabelled_max_ratio)
    log.debug("hierarchy: %d unlabelled Gaussians followed their labelled neighbours", n_moved)
    if cfg.floater_opacity > 0:
        levels = separate_floaters(levels, floater)
    return levels, n_joined


def _checked_keep(keep, n_in: int) -> np.ndarray:
    """(K,) int64 kept indices (all when None), or an InputError naming what is wrong with them."""
    keep = np.arange(n_in, dtype=np.int64) if keep is None else np.asarray(keep, np.int64)
    if keep.size == 0:
        raise InputError(None, f"no Gaussians to cluster: pruning kept 0 of {n_in}")
    if keep.ndim != 1 or np.any(np.diff(keep) <= 0) or keep[0] < 0 or keep[-1] >= n_in:
        raise InputError(None, f"keep must be sorted unique indices into the {n_in} input Gaussians")
    return keep


def compute_superpoints(sub: GaussianScene, rgb, normals, graph: KnnGraph, d2, cfg: HierarchyConfig) -> np.ndarray:
    """(N,) int32 superpoints of §3c from the reweighted squared distances ``d2``."""
    edges, w, de = edge_weights(graph, d2, cfg.cp_edge_scale)
    pts = np.concatenate([sub.means, cfg.knn_color_weight * rgb], axis=1).astype(np.float64)
    edges, w = join_isolated(edges, w, pts, sub.n, de)
    Y = cut_pursuit_features(sub.means, rgb, normals)
    return superpoints(
        Y, edges, w, cfg.cp_coord_weight, cfg.cp_min_comp, cfg.cp_iterations, cfg.cp_dif_tol, cfg.cp_split_damp,
        cfg.cp_threads,
    )
