"""Language lifting: per-level cluster features with ROFA or the plain mean (ALGORITHMS.md §4).

Per level l and view m the cluster × mask ratio R (fraction of a cluster's labelled members that
carry a mask; background dropped; entries < ratio_min set to 0) is kept sparse, with the view's
feature rows it touches. A view feature is f_m = normalise(R·F) × (labelled members / members) ×
(the cluster's share of the masks it takes its feature from) (``lift.view_weight='labelled_share'``,
ours; 'labelled' drops the last factor; the paper's 'visible' is visible members / members alone).
ROFA scores each of a cluster's view features by its mean cosine to the others and keeps those
with s_i > μ − τ·σ (σ unbiased; σ = 0 keeps all; one view is kept as is); the feature is the
normalised mean of the kept ones. ``lift.rofa_center='median'`` (ours, the default) uses the
median and 1.4826·MAD instead (the paper's statistics are pulled by the outliers they look for and
reject nothing from a cluster of 10 views or fewer) and weights the other views in s_i by their
share. ``lift.rofa_scope='mask'`` (ours) also leaves a mask that ROFA rejected in the cluster
owning it out of every other cluster it labels in that view. The 'mean' baseline (THGS) is
normalise(Σ f_m).

Memory is O(Σ_m nnz(R_m) + Σ_m K_m·D + M·D): view features are recomputed from the sparse R_m.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import scipy.sparse as sp
from jaxtyping import Float, Int

from relags.config import HierarchyConfig, LiftConfig, RenderConfig
from relags.errors import InputError
from relags.hierarchy import Hierarchy
from relags.hierarchy.views import SAM_LEVELS, ViewLabels, trace_views
from relags.scene import Camera, GaussianScene, ViewLanguage

log = logging.getLogger(__name__)

_SIGMA_ZERO = 1e-6
"""σ at or below this counts as 0 (all views kept): rounding must not turn equal scores into outliers."""
_MAD_TO_SIGMA = 1.4826  # σ of a normal distribution per unit of its median absolute deviation
_MEDIAN_MIN_VIEWS = 4
"""The median ROFA keeps every view of a cluster seen by fewer: of 3 views that all disagree (two
outliers and the object's own), the median and MAD would still reject one, as likely the right one."""


@dataclass(frozen=True, eq=False)
class LiftResult:
    """Per-level cluster language features.

    Attributes:
        features: L arrays (M_l, D) float32 unit rows (zero rows for clusters never seen).
        n_views: L arrays (M_l,) int32 views that gave the cluster a feature.
        n_views_kept: L arrays (M_l,) int32 of those kept by ROFA (= n_views for 'mean').
        baseline_cos: L arrays (M_l,) float32, the cosine of each feature with the mean baseline's
            (THGS, normalise(Σ f_m)) over the same view features: 1 where ROFA kept every view, 0 for
            clusters never seen; None when not computed (read from an older artifact).
    """

    features: list
    n_views: list
    n_views_kept: list
    baseline_cos: list | None = None


@dataclass(frozen=True, eq=False)
class ViewRecord:
    """One view's sparse contribution at one level.

    Attributes:
        clusters: (n,) int64 clusters that get a feature from this view.
        R: (n, K') CSR ratios over the K' masks used.
        F: (K', D) float32 feature rows of those masks.
        scale: (n,) float64 share of members that scales the view (visible or labelled ones, ``lift.view_weight``).
        owner: (K',) int64 per mask, the row of the cluster holding most of the Gaussians it labels (−1
            when that cluster gets no feature here), for ``lift.rofa_scope='mask'``; None when not computed.
    """

    clusters: np.ndarray
    R: sp.csr_matrix
    F: np.ndarray
    scale: np.ndarray
    owner: np.ndarray | None = None

    def features(self, drop: np.ndarray | None = None) -> np.ndarray:
        """(n, D) float64 f_m = normalise(R·F) × scale; ``drop``: (K',) bool masks left out (empty rows 0)."""
        if drop is None:  # every row has a feature (view_record dropped those that cancel out)
            g = np.asarray(self.R @ self.F.astype(np.float64))
            return g / np.linalg.norm(g, axis=1, keepdims=True) * self.scale[:, None]
        g = np.asarray(self.R @ sp.diags((~drop).astype(np.float64)) @ self.F.astype(np.float64))
        nrm = np.linalg.norm(g, axis=1, keepdims=True)
        return np.divide(g, nrm, out=np.zeros_like(g), where=nrm > 0) * self.scale[:, None]


_VIEW_WEIGHTS = ("visible", "labelled", "labelled_share")
_ROFA_SCOPES = ("view", "mask")


def view_record(
    idx: Int[np.ndarray, "n"], lab: Int[np.ndarray, "n"], clusters: Int[np.ndarray, "N"], members, visible_count,
    F: Float[np.ndarray, "K D"], ratio_min: float = 0.3, weight: str = "visible", owners: bool = False,
) -> ViewRecord | None:
    """One view's :class:`ViewRecord` at one level, or None when it gives no cluster a feature.

    Args:
        idx: (n,) labelled Gaussians; lab: (n,) their mask ids (local to the level).
        clusters: (N,) cluster per Gaussian; members: (M,) cluster sizes.
        visible_count: (M,) visible members per cluster in this view.
        F: (K, D) the level's mask features.
        ratio_min: ratios below this are dropped.
        weight: the share of members that scales the view's feature: 'visible' (the paper's),
            'labelled' (the members this view labels at this level) or 'labelled_share' (that, times
            the cluster's share of the masks it takes its feature from: Σ_k R_ck·n_ck/n_k over the
            ratios kept, normalised, n_k the Gaussians the view labels k; ours).
        owners: also record each mask's owner (:attr:`ViewRecord.owner`), for mask-scope ROFA.
    """
    if weight not in _VIEW_WEIGHTS:
        raise InputError(None, f"lift.view_weight must be one of {', '.join(_VIEW_WEIGHTS)}, got {weight!r}")
    if idx.size == 0 or F.shape[0] == 0:
        return None
    k = F.shape[0]
    c = clusters[idx].astype(np.int64)
    key, cnt = np.unique(c * k + lab.astype(np.int64), return_counts=True)
    rc, rm = key // k, key % k
    owner_of = _mask_owners(rc, rm, cnt, k) if owners else None
    labelled = np.bincount(rc, weights=cnt, minlength=members.size)
    ratio = cnt / labelled[rc]
    ok = (ratio >= ratio_min) & (visible_count[rc] > 0)
    rc, rm, ratio, cnt = rc[ok], rm[ok], ratio[ok], cnt[ok]
    if rc.size == 0:
        return None
    ucl, row = np.unique(rc, return_inverse=True)
    ucm, col = np.unique(rm, return_inverse=True)
    R = sp.csr_matrix((ratio, (row, col)), shape=(ucl.size, ucm.size))
    Fu = np.asarray(F[ucm], np.float32)
    g_norm = np.linalg.norm(np.asarray(R @ Fu.astype(np.float64)), axis=1)
    good = g_norm > 0
    if not good.all():  # features that cancel out: the view is skipped for those clusters
        R, ucl = R[good], ucl[good]
        if ucl.size == 0:
            return None
    if weight == "labelled_share":
        share = cnt / np.bincount(lab.astype(np.int64), minlength=k)[rm]  # of the Gaussians labelled k, those in the cluster
        purity = np.bincount(row, weights=ratio * share) / np.bincount(row, weights=ratio)  # per cluster before `good`
        scale = labelled[ucl] / members[ucl] * purity[good]
    elif weight == "labelled":
        scale = labelled[ucl] / members[ucl]
    else:
        scale = visible_count[ucl] / members[ucl]
    owner = None
    if owner_of is not None:  # the owner's row among the clusters that keep a feature, else −1
        oc = owner_of[ucm]
        pos = np.minimum(np.searchsorted(ucl, oc), ucl.size - 1)
        owner = np.where(ucl[pos] == oc, pos, -1).astype(np.int64)
    return ViewRecord(ucl, R.tocsr(), Fu, scale.astype(np.float64), owner)


def _mask_owners(rc: np.ndarray, rm: np.ndarray, cnt: np.ndarray, k: int) -> np.ndarray:
    """(K,) int64 per mask the cluster holding most of its labelled Gaussians (ties: the lowest id; −1 unused)."""
    order = np.lexsort((rc, -cnt, rm))  # per mask, the largest count first
    first = np.ones(order.size, bool)
    first[1:] = rm[order][1:] != rm[order][:-1]
    out = np.full(k, -1, np.int64)
    out[rm[order][first]] = rc[order][first]
    return out


def rofa(
    records: Sequence[ViewRecord], m: int, d: int, tau: float = 3.0, method: str = "rofa", center: str = "mean",
    scope: str = "view",
):
    """Aggregate per-view features of M clusters (§4).

    Args:
        records: the view records of one level.
        m: cluster count M; d: feature dim D.
        tau: ROFA's z-score threshold τ_lang.
        method: 'rofa' or 'mean'.
        center: ROFA's statistics: 'mean' (the paper's: s_i the mean cosine to the other views,
            keep s_i > μ − τ·σ) or 'median' (ours: s_i the cosine to the others weighted by their
            share, as they count in the feature; keep s_i > median − τ·1.4826·MAD, which still
            rejects outliers when they are up to half the views; see :func:`_score_spread`).
        scope: 'view' (the paper's: a verdict per cluster and view) or 'mask' (ours: a view's mask
            rejected in the cluster that owns it is left out of every cluster it labels in that view;
            :func:`_rejected_masks`; the records need their owners).

    Returns:
        (M, D) float32 unit features (zero rows where unseen), (M,) int32 views, (M,) int32 kept.
    """
    n_views, total, wsum = _view_sums(records, m, d, method == "mean" or center == "median")
    if method == "mean":
        return _unit(total), n_views.astype(np.int32), n_views.astype(np.int32)
    if method != "rofa":
        raise InputError(None, f"lift.method must be 'rofa' or 'mean', got {method!r}")
    if scope not in _ROFA_SCOPES:
        raise InputError(None, f"lift.rofa_scope must be one of {', '.join(_ROFA_SCOPES)}, got {scope!r}")
    stats = (total, wsum, n_views, center)
    scores = []
    for r in records:
        f = r.features()
        w = np.linalg.norm(f, axis=1)
        scores.append(_scores(f / w[:, None], None, w, r.clusters, *stats))
    cat_c = np.concatenate([r.clusters for r in records]) if records else np.zeros(0, np.int64)
    cat_s = np.concatenate(scores) if scores else np.zeros(0)
    mu, sigma = _score_spread(cat_c, cat_s, n_views, center)
    # a score passes above the floor; MAD 0 (median): over half the views agree exactly, the others are outliers
    floor = mu - tau * sigma - (_SIGMA_ZERO if center == "median" else 0.0)
    judged = n_views >= _MEDIAN_MIN_VIEWS if center == "median" else sigma > _SIGMA_ZERO
    kept_sum = np.zeros((m, d), np.float64)
    n_kept = np.zeros(m, np.int64)
    for r, s in zip(records, scores):
        c = r.clusters
        keep = ~judged[c] | (s > floor[c])
        f = r.features()
        drop = _rejected_masks(r, f, keep, floor, stats) if scope == "mask" and not keep.all() else None
        if drop is not None:
            f = r.features(drop)
            keep &= np.linalg.norm(f, axis=1) > 0  # a cluster whose every mask was rejected in its owner
        kept_sum[c[keep]] += f[keep]
        n_kept[c[keep]] += 1
    return _unit(kept_sum), n_views.astype(np.int32), n_kept.astype(np.int32)


def _view_sums(records: Sequence[ViewRecord], m: int, d: int, weighted: bool):
    """Per cluster its view count, Σ f_j (``weighted``: the mean; median ROFA) or Σ unit(f_j) (the
    paper's ROFA), and Σ ‖f_j‖ (for median ROFA's weighted scores)."""
    n_views = np.zeros(m, np.int64)
    total = np.zeros((m, d), np.float64)
    wsum = np.zeros(m, np.float64)
    for r in records:
        n_views[r.clusters] += 1
        f = r.features()
        if weighted:
            total[r.clusters] += f
            wsum[r.clusters] += np.linalg.norm(f, axis=1)
        else:
            total[r.clusters] += f / np.linalg.norm(f, axis=1, keepdims=True)
    return n_views, total, wsum


def _scores(u, own, w, c, total, wsum, n_views, center):
    """(n,) ROFA scores of unit rows ``u`` against the other views of clusters ``c``: the mean cosine
    ('mean') or the cosine weighted by the others' norms ('median': Σ_j≠i w_j cos / Σ_j≠i w_j).

    The view itself (weight ``w``) is left out of the sums; ``own`` is the cosine of ``u`` with the
    view's own feature (None: ``u`` is that feature, cosine 1).
    """
    own = 1.0 if own is None else own
    dot = np.einsum("nd,nd->n", u, total[c])
    if center == "median":
        rest = wsum[c] - w
        return (dot - w * own) / np.where(rest > 0, rest, 1.0)
    return (dot - own) / np.maximum(n_views[c] - 1, 1)


def _rejected_masks(r: ViewRecord, f: np.ndarray, keep: np.ndarray, floor: np.ndarray, stats) -> np.ndarray | None:
    """(K',) bool masks ROFA rejected in their owner (mask-scope ROFA, ours; ``f`` the view features), or None.

    A mask is rejected when ROFA rejected this view in the cluster holding most of the mask's
    Gaussians (its owner), the owner took part of its view feature from it (ratio ≥ ratio_min), and
    the mask's own feature, scored like a view of the owner against its other views, is under the
    same floor. Then no cluster it labels (a two-view fragment that cannot judge it) takes it.
    """
    if r.owner is None:
        raise InputError(None, "lift.rofa_scope='mask' needs view records with their mask owners")
    cols = np.flatnonzero(r.owner >= 0)
    cols = cols[~keep[r.owner[cols]]]
    cols = cols[np.asarray(r.R[r.owner[cols], cols]).ravel() > 0] if cols.size else cols  # the owner took it
    if cols.size == 0:
        return None
    rows = r.owner[cols]
    f = f[rows]
    w = np.linalg.norm(f, axis=1)
    uf = r.F[cols].astype(np.float64)
    uf /= np.maximum(np.linalg.norm(uf, axis=1, keepdims=True), 1e-30)  # a zero feature scores 0
    c = r.clusters[rows]
    s = _scores(uf, np.einsum("nd,nd->n", uf, f / w[:, None]), w, c, *stats)
    drop = np.zeros(r.owner.size, bool)
    drop[cols[s <= floor[c]]] = True
    return drop if drop.any() else None


def _score_spread(cat_c: np.ndarray, cat_s: np.ndarray, n_views: np.ndarray, center: str):
    """Per cluster, the centre and spread of its views' scores s_i (σ = 0 where under 2 views).

    'mean': μ and the unbiased σ (the paper's). With n views one outlier's z-score is at most
    (n − 1)/√n, so at τ = 3 nothing is ever rejected from a cluster seen by 10 views or fewer.
    'median' (ours): the median and 1.4826·MAD, which equal μ and σ for normally distributed scores
    (the paper's many-view regime) and are not pulled by the outliers themselves.
    """
    m = n_views.size
    if center == "mean":
        mu = np.bincount(cat_c, weights=cat_s, minlength=m) / np.maximum(n_views, 1)
        ss = np.bincount(cat_c, weights=(cat_s - mu[cat_c]) ** 2, minlength=m)
        sigma = np.sqrt(ss / np.maximum(n_views - 1, 1))
    elif center == "median":
        mu = _group_median(cat_c, cat_s, n_views)
        sigma = _MAD_TO_SIGMA * _group_median(cat_c, np.abs(cat_s - mu[cat_c]), n_views)
    else:
        raise InputError(None, f"lift.rofa_center must be 'mean' or 'median', got {center!r}")
    sigma[n_views < 2] = 0.0
    return mu, sigma


def _group_median(groups: np.ndarray, values: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """(M,) median of ``values`` per group id (0 where a group is empty); ``counts`` the group sizes."""
    out = np.zeros(counts.size, np.float64)
    if values.size == 0:
        return out
    order = np.lexsort((values, groups))
    v = values[order]
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    has = counts > 0
    lo = start[has] + (counts[has] - 1) // 2
    hi = start[has] + counts[has] // 2
    out[has] = 0.5 * (v[lo] + v[hi])
    return out


def baseline_cosine(records: Sequence[ViewRecord], features: np.ndarray) -> np.ndarray:
    """(M,) float32 cosine of each row of ``features`` with the mean baseline normalise(Σ f_m) of ``records``.

    What ROFA changed: 1 (up to rounding) for clusters where it kept every view, less where it
    rejected some; 0 for clusters no view gave a feature.
    """
    total = np.zeros(features.shape, np.float64)
    for r in records:
        total[r.clusters] += r.features()
    return np.einsum("md,md->m", _unit(total).astype(np.float64), features.astype(np.float64)).astype(np.float32)


def _unit(x: np.ndarray) -> np.ndarray:
    nrm = np.linalg.norm(x, axis=1, keepdims=True)
    return np.divide(x, nrm, out=np.zeros_like(x), where=nrm > 0).astype(np.float32)


def _cache_for(scene, cameras, views, hierarchy, cfg, hierarchy_cfg, render_cfg) -> ViewLabels:
    keep = hierarchy.keep
    c = hierarchy.view_labels
    if c is not None and c.n == keep.size and c.n_views == len(views) and c.visible_weight == cfg.visible_weight:
        return c
    sub = scene if keep.size == scene.n else scene.subset(keep)
    return trace_views(sub, cameras, views, hierarchy_cfg or HierarchyConfig(), render_cfg, None, cfg.visible_weight)


def aggregate_features(
    scene: GaussianScene,
    cameras: Sequence[Camera],
    views: Sequence[ViewLanguage],
    hierarchy: Hierarchy,
    cfg: LiftConfig | None = None,
    hierarchy_cfg: HierarchyConfig | None = None,
    render_cfg: RenderConfig | None = None,
) -> LiftResult:
    """Per-level cluster features (paper §3.2 "ROFA", ALGORITHMS.md §4), streaming views.

    Uses the hierarchy's per-view label cache when it matches (same kept set, views and visibility
    threshold); otherwise rasterises every view once more (with ``hierarchy_cfg``'s codes).

    Args:
        scene: the input Gaussians; cameras, views: V aligned cameras and language maps.
        hierarchy: the :class:`Hierarchy` to lift features onto.
        cfg: lifting settings.

    Returns:
        A :class:`LiftResult`.
    """
    cfg = cfg or LiftConfig()
    if cfg.method not in ("rofa", "mean"):
        raise InputError(None, f"lift.method must be 'rofa' or 'mean', got {cfg.method!r}")
    if cfg.rofa_center not in ("mean", "median"):
        raise InputError(None, f"lift.rofa_center must be 'mean' or 'median', got {cfg.rofa_center!r}")
    if cfg.rofa_scope not in _ROFA_SCOPES:
        raise InputError(None, f"lift.rofa_scope must be 'view' or 'mask', got {cfg.rofa_scope!r}")
    cache = _cache_for(scene, cameras, views, hierarchy, cfg, hierarchy_cfg, render_cfg)
    keep = hierarchy.keep
    n_levels = hierarchy.n_levels
    cl = [hierarchy.labels[li][keep].astype(np.int64) for li in range(n_levels)]
    members = [s.astype(np.float64) for s in hierarchy.sizes]
    records: list[list[ViewRecord]] = [[] for _ in range(n_levels)]
    dim = None
    for v in range(len(views)):
        view = views[v]
        dim = dim or int(view.features.shape[1])
        vis = cache.visible_mask(v)
        for li in range(n_levels):
            _, F = view.level(SAM_LEVELS[li])
            vcount = np.bincount(cl[li][vis], minlength=members[li].size).astype(np.float64)
            idx, lab = cache.labelled(li, v)
            rec = view_record(idx, lab, cl[li], members[li], vcount, F, cfg.ratio_min, cfg.view_weight, cfg.rofa_scope == "mask")
            if rec is not None:
                records[li].append(rec)
    dim = dim or 0
    feats, nv, nk, cos = [], [], [], []
    for li in range(n_levels):
        f, a, b = rofa(records[li], members[li].size, dim, cfg.tau_lang, cfg.method, cfg.rofa_center, cfg.rofa_scope)
        feats.append(f)
        nv.append(a)
        nk.append(b)
        cos.append(baseline_cosine(records[li], f))
    return LiftResult(feats, nv, nk, cos)
