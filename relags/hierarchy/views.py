"""The single rasterisation pass per view and its compact per-view cache.

One pass per view traces the random mask codes of all three SAM levels at once (plus, when the
reweighting's background scale or threshold differs, level s again with the scaled background),
the per-Gaussian max weight and the centre depths. With ``hierarchy.trace='dominant'`` (the
default, docs/hierarchy.md) the pass returns the per-pixel dominant Gaussian instead of the trace,
and the codes are summed over each Gaussian's dominant pixels (:func:`dominant_trace`). From it come the §3b edge votes (accumulated
on the fly), the per-Gaussian mask labels of every level (kept as sparse (index, label) lists)
and the visibility bits ROFA needs (§4). Nothing per pixel and no masks × Gaussians matrix is
kept.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Sequence

import numba as nb
import numpy as np

from relags.config import HierarchyConfig, RenderConfig
from relags.errors import ConfigError, FeatureError
from relags.hierarchy.mask_labels import assign_labels_idx, label_map, random_codes
from relags.scene import Camera, GaussianScene, ViewLanguage

log = logging.getLogger(__name__)

SAM_LEVELS = (1, 2, 3)
"""LangSplat level indices (s, m, l) used by hierarchy levels 1..3."""


@dataclass(frozen=True, eq=False)
class ViewLabels:
    """Per-view, per-level mask labels and visibility of N Gaussians, stored sparsely.

    Attributes:
        n: number of Gaussians N (the kept subset the pass rendered).
        names: view names, in order.
        idx: idx[l][v] (n_lv,) int32 Gaussians labelled at level l in view v (sorted).
        lab: lab[l][v] (n_lv,) int16 or int32 their local mask ids.
        n_masks: n_masks[l][v] mask count K of level l in view v.
        visible: visible[v] packed bits (np.packbits) of "max weight > visible_weight".
        visible_weight: the visibility threshold used.
        tau: the cosine threshold of the labels.
    """

    n: int
    names: tuple[str, ...]
    idx: list[list[np.ndarray]]
    lab: list[list[np.ndarray]]
    n_masks: list[list[int]]
    visible: list[np.ndarray]
    visible_weight: float
    tau: float

    @property
    def n_views(self) -> int:
        return len(self.names)

    @property
    def n_levels(self) -> int:
        return len(self.idx)

    def labelled(self, level: int, view: int) -> tuple[np.ndarray, np.ndarray]:
        """(idx, lab) of one level (0-based position) in one view."""
        return self.idx[level][view], self.lab[level][view]

    def labels(self, level: int, view: int) -> np.ndarray:
        """(N,) int32 dense labels (−1 = none) of one level in one view."""
        out = np.full(self.n, -1, np.int32)
        out[self.idx[level][view]] = self.lab[level][view]
        return out

    def visible_mask(self, view: int) -> np.ndarray:
        """(N,) bool visibility in one view."""
        return np.unpackbits(self.visible[view], count=self.n).astype(bool)

    @staticmethod
    def from_dense(labels: Sequence[Sequence[np.ndarray]], visible: Sequence[np.ndarray], names=None,
                   visible_weight: float = 1e-4, tau: float = 0.85) -> "ViewLabels":
        """Build from dense (N,) label arrays labels[l][v] and (N,) bool visibility per view."""
        n = int(np.asarray(visible[0]).size) if len(visible) else int(np.asarray(labels[0][0]).size)
        idx = [[np.flatnonzero(np.asarray(x) >= 0).astype(np.int32) for x in lv] for lv in labels]
        lab = [[compact_labels(np.asarray(x)[i]) for x, i in zip(lv, il)] for lv, il in zip(labels, idx)]
        nm = [[int(np.asarray(x).max()) + 1 if np.any(np.asarray(x) >= 0) else 0 for x in lv] for lv in labels]
        vis = [np.packbits(np.asarray(v, bool)) for v in visible]
        names = tuple(names) if names is not None else tuple(str(v) for v in range(len(visible)))
        return ViewLabels(n, names, idx, lab, nm, vis, float(visible_weight), float(tau))


def labelled_gaussians(trace, codes, reached: np.ndarray, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """(sel, lab): the labelled ones among the ``reached`` Gaussians (sorted int32 indices) and
    their int32 labels."""
    lv = assign_labels_idx(trace, codes, reached, tau)
    ok = lv >= 0
    return reached[ok], lv[ok]


def compact_labels(lab: np.ndarray) -> np.ndarray:
    return lab.astype(np.int16) if (lab.size == 0 or lab.max() < 32767) else lab.astype(np.int32)


@dataclass(frozen=True, eq=False)
class _ViewMaps:
    labels: np.ndarray  # [S, H, W] codebook indices
    codes: np.ndarray  # [C, Dc]
    level_codes: list[np.ndarray]  # per level (K + 1, Dc), background last
    n_masks: list[int]


def _view_maps(view: ViewLanguage, vi: int, cfg: HierarchyConfig, extra_reweight: bool) -> _ViewMaps:
    maps, codes, level_codes, n_masks = [], [], [], []
    off = 0
    locals_ = []
    for li, j in enumerate(SAM_LEVELS):
        local, rows = view.level(j)
        k = int(local.max()) + 1 if local.size and local.max() >= 0 else 0
        c = random_codes(k, cfg.code_dim, cfg.seed, vi, li)
        maps.append(label_map(local, k, off))
        codes.append(c)
        level_codes.append(c)
        n_masks.append(k)
        locals_.append((local, off, k))
        off += k + 1
    if extra_reweight:
        local, off1, k1 = locals_[0]
        bg = level_codes[0][-1:] * np.float32(cfg.zero_scale)
        maps.append(np.where(local >= 0, local + off1, off).astype(np.int32))
        codes.append(bg)
    return _ViewMaps(np.stack(maps), np.concatenate(codes).astype(np.float32), level_codes, n_masks)


def _check_view(view: ViewLanguage, cam: Camera, vi: int) -> None:
    if (view.height, view.width) != (int(cam.height), int(cam.width)):
        raise FeatureError(
            view.name or f"view {vi}",
            f"language maps are {view.height}x{view.width} (HxW) but camera {cam.name!r} is "
            f"{cam.height}x{cam.width}",
        )
    if view.name and cam.name and view.name != cam.name:
        raise FeatureError(view.name, f"view {vi} is named {view.name!r} but camera {vi} is {cam.name!r}")


@nb.njit(cache=True)
def _dominant_accumulate(did, dw, labels, codes, n):  # pragma: no cover - compiled
    """Per level s: trace[s, g] = Σ over the pixels p dominated by g of dw[p]·codes[labels[s, p]]
    (float64 sums in pixel order, stored as float32), and which Gaussians dominate some pixel."""
    n_lv, dc, n_pix = labels.shape[0], codes.shape[1], did.size
    slot = np.full(n, -1, np.int64)
    who = np.empty(n_pix, np.int64)
    m = 0
    for p in range(n_pix):
        g = did[p]
        if g >= 0 and slot[g] < 0:
            slot[g] = m
            who[m] = g
            m += 1
    tr = np.zeros((n_lv, n, dc), np.float32)
    acc = np.zeros((m, dc), np.float64)
    for s in range(n_lv):
        acc[:, :] = 0.0
        for p in range(n_pix):
            g = did[p]
            lab = labels[s, p]
            if g < 0 or lab < 0:
                continue
            k = slot[g]
            w = np.float64(dw[p])
            for d in range(dc):
                acc[k, d] += w * np.float64(codes[lab, d])
        for k in range(m):
            for d in range(dc):
                tr[s, who[k], d] = acc[k, d]
    return tr, slot >= 0


def dominant_trace(res, labels: np.ndarray, codes: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The trace over each Gaussian's DOMINANT pixels (``hierarchy.trace`` 'dominant').

    trace[s, g] = Σ over the pixels where g has the largest w of w·codes[labels[s, pixel]]. A small
    object's splats spread past its outline onto the wall behind it: summed over every pixel they
    touch (the paper's rule), the wall's mask outweighs the object's and a clock takes the wall's
    label. Over its dominant pixels only it takes its own; a Gaussian dominant nowhere (hidden)
    takes none. One pass over the pixels per level (a numba kernel; the pixel loop
    ``tests/reference/hierarchy_merge.py::dominant_trace_loop`` is its reference).

    Returns:
        (S, n, Dc) float32 traces and (n,) bool "dominant in at least one pixel".
    """
    # int32 ids and labels as the rasteriser and label_map give them: no per-view copies
    did = np.ascontiguousarray(np.asarray(res.dominant_id).ravel(), np.int32)
    dw = np.ascontiguousarray(np.asarray(res.dominant_weight).ravel(), np.float32)
    lab = np.ascontiguousarray(np.asarray(labels).reshape(labels.shape[0], -1), np.int32)
    return _dominant_accumulate(did, dw, lab, np.ascontiguousarray(codes, np.float32), int(n))


def _traced_pass(scene, cam, vm: _ViewMaps, cfg: HierarchyConfig, render_cfg: RenderConfig):
    """One view's rasterisation: (result, (S, N, Dc) traces, sorted int32 Gaussians that may take a label)."""
    from relags.render import rasterize

    dom = cfg.trace == "dominant"
    res = rasterize(
        scene, cam, color=False, max_weight=True, dominant=dom, trace=None if dom else (vm.labels, vm.codes),
        device=render_cfg.device, near=render_cfg.near,
    )
    if dom:  # only the Gaussians seen in some pixel of the view take a label
        trace, front = dominant_trace(res, vm.labels, vm.codes, scene.n)
        return res, trace, np.flatnonzero(front).astype(np.int32)
    return res, res.trace, np.flatnonzero(np.asarray(res.trace_count) > 0).astype(np.int32)


def trace_views(
    scene: GaussianScene,
    cameras: Sequence[Camera],
    views: Sequence[ViewLanguage],
    cfg: HierarchyConfig,
    render_cfg: RenderConfig | None = None,
    votes=None,
    visible_weight: float = 1e-4,
) -> ViewLabels:
    """Rasterise every view once and keep its compact per-Gaussian labels and visibility.

    Args:
        scene: the (kept) Gaussians, N of them.
        cameras: V cameras, aligned with ``views``.
        views: V per-view language maps (streamed: one is loaded at a time).
        cfg: hierarchy settings (code dimension, seed, thresholds, background scale).
        render_cfg: rasteriser settings (device).
        votes: an optional :class:`~relags.hierarchy.reweight.EdgeVotes` fed with level-s labels.
        visible_weight: visibility threshold on the per-view max weight.

    Returns:
        The :class:`ViewLabels` cache.
    """
    render_cfg = render_cfg or RenderConfig()
    if cfg.trace not in ("dominant", "sum"):
        raise ConfigError(None, f"hierarchy.trace must be 'dominant' or 'sum', got {cfg.trace!r}")
    if len(views) != len(cameras):
        raise FeatureError(None, f"{len(views)} language-feature views for {len(cameras)} cameras")
    extra = votes is not None and (cfg.zero_scale != 1.0 or cfg.reweight_tau != cfg.merge_tau)
    n_lv = len(SAM_LEVELS)
    idx: list[list[np.ndarray]] = [[] for _ in range(n_lv)]
    lab: list[list[np.ndarray]] = [[] for _ in range(n_lv)]
    n_masks: list[list[int]] = [[] for _ in range(n_lv)]
    visible, names = [], []
    for vi in range(len(views)):
        view, cam = views[vi], cameras[vi]
        _check_view(view, cam, vi)
        vm = _view_maps(view, vi, cfg, extra)
        res, trace, reached = _traced_pass(scene, cam, vm, cfg, render_cfg)
        for li in range(n_lv):
            sel, lv = labelled_gaussians(trace[li], vm.level_codes[li], reached, cfg.merge_tau)
            idx[li].append(sel)
            lab[li].append(compact_labels(lv))
            n_masks[li].append(vm.n_masks[li])
            if li == 0 and votes is not None and not extra:
                votes.add_labelled(sel, lv, res.depth)
        if extra:
            sel, lv = labelled_gaussians(trace[n_lv], vm.level_codes[0], reached, cfg.reweight_tau)
            votes.add_labelled(sel, lv, res.depth)
        visible.append(np.packbits(np.asarray(res.max_weight) > visible_weight))
        names.append(view.name or cam.name)
        log.debug("view %d/%d traced", vi + 1, len(views))
    return ViewLabels(scene.n, tuple(names), idx, lab, n_masks, visible, float(visible_weight), float(cfg.merge_tau))
