"""What the pipeline's switches did in one scene run: the numbers the report's ablation reasons use.

Not a benchmark of the paper's: task ``diagnostics``, metrics (counts unless stated)

- ``kept_fraction``: Gaussians kept by Maximum Weight Pruning / all (a fraction);
- ``part_match_iou``: where the ground truth labels every Gaussian with its part (the synthetic
  set's ``gt/parts.npy``), the mean over parts of the best IoU with a level-2 cluster;
- ``rofa_views``: (cluster, view) features before ROFA, over all levels;
- ``rofa_rejected_views``: of those, the ones ROFA rejected (0 for the mean baseline);
- ``rofa_changed_clusters``: clusters with at least one rejected view, or whose feature differs
  from the mean baseline's (under ``lift.rofa_scope='mask'`` a view can lose a rejected mask and
  stay);
- ``rofa_rejectable_clusters``: clusters seen in at least :func:`min_views_to_reject` views, the
  only ones where ROFA can reject anything at this τ_lang;
- ``rofa_max_views``: the most views any cluster has;
- ``rofa_feature_change``: mean 1 − cos(ROFA feature, mean-baseline feature) over the changed
  clusters (a fraction; NaN when none changed) — the mean baseline is computed from the same view
  features in the lift stage (:func:`relags.lift.baseline_cosine`).
"""

from __future__ import annotations

import math

import numpy as np

TASK = "diagnostics"
_COS_SAME = 1e-5
"""A cosine with the mean baseline within this of 1 is the same feature (float32 rounding is ~1e-7)."""

COUNTS = ("rofa_views", "rofa_rejected_views", "rofa_changed_clusters", "rofa_rejectable_clusters", "rofa_max_views")
"""Metrics of this task that count things (the report shows them, takes no Δ of them)."""


def min_views_to_reject(tau: float) -> int:
    """The fewest views a cluster needs before ROFA can reject one of them at threshold ``tau``.

    One view's score lies at most (n − 1)/√n unbiased standard deviations below the mean of n
    scores (all others equal), so ROFA's rule s_i ≤ μ − τσ can hold only when (n − 1)/√n > τ.
    Two views always score alike (each one's score is their one cosine): at least 3.

    >>> min_views_to_reject(3.0), min_views_to_reject(1.0), min_views_to_reject(2.0), min_views_to_reject(4.0)
    (11, 3, 6, 18)
    """
    if not math.isfinite(tau):
        raise ValueError(f"tau must be finite, got {tau}")
    # (n − 1)/√n > τ  ⇔  √n > (τ + √(τ² + 4))/2; start just below that root and step up
    n = max(3, int(((max(tau, 0.0) + math.sqrt(tau * tau + 4)) / 2) ** 2) - 1)
    while (n - 1) / math.sqrt(n) <= tau:
        n += 1
    return n


def rofa_stats(n_views, n_kept, baseline_cos, tau: float | None) -> dict[str, float]:
    """The ROFA metrics of :data:`COUNTS` and ``rofa_feature_change`` from per-level arrays.

    Args:
        n_views, n_kept: L arrays (M_l,) views per cluster before / after ROFA.
        baseline_cos: L arrays (M_l,) cosine with the mean baseline, or None (feature change NaN).
        tau: the run's τ_lang; None for the mean baseline (nothing is rejectable).
    """
    nv = np.concatenate([np.asarray(a, np.int64) for a in n_views]) if len(n_views) else np.zeros(0, np.int64)
    nk = np.concatenate([np.asarray(a, np.int64) for a in n_kept]) if len(n_kept) else np.zeros(0, np.int64)
    changed = nk < nv
    if baseline_cos is not None:  # mask-scope ROFA: a kept view that lost a mask changes the feature too
        cos = np.concatenate([np.asarray(c, np.float64) for c in baseline_cos])
        changed |= (nv > 0) & (cos < 1.0 - _COS_SAME)
    out = {
        "rofa_views": float(nv.sum()),
        "rofa_rejected_views": float((nv - nk).sum()),
        "rofa_changed_clusters": float(changed.sum()),
        "rofa_rejectable_clusters": 0.0 if tau is None else float((nv >= min_views_to_reject(tau)).sum()),
        "rofa_max_views": float(nv.max()) if nv.size else 0.0,
        "rofa_feature_change": math.nan,
    }
    if baseline_cos is not None and changed.any():
        out["rofa_feature_change"] = float(np.mean(1.0 - cos[changed]))
    return out


def diagnostic_rows(outputs, cfg, gt: dict | None = None) -> list[dict]:
    """Rows (task, metric, k, value, note) of the ``diagnostics`` task for one scene's outputs
    (``gt``: the scene's ground-truth paths; a per-Gaussian ``parts`` array adds ``part_match_iou``)."""
    rows = []
    h = getattr(outputs, "hierarchy", None)
    if gt and "parts" in gt and h is not None and len(h.labels) >= 2:
        rows.append(_row("part_match_iou", part_match_iou(np.load(gt["parts"]), np.asarray(h.labels)[1]), "no GT part"))
    prune = getattr(outputs, "prune", None)
    if prune is not None:
        n = int(np.asarray(prune.max_weight).shape[0])
        kept = float(np.asarray(prune.kept).size) / n if n else math.nan
        rows.append(_row("kept_fraction", kept, "the scene has no Gaussians"))
    lift = getattr(outputs, "lift", None)
    if lift is not None and getattr(lift, "n_views", None) is not None:
        tau = float(cfg.lift.tau_lang) if cfg.lift.method == "rofa" else None
        stats = rofa_stats(lift.n_views, lift.n_views_kept, lift.baseline_cos, tau)
        why = "ROFA rejected no view"
        if lift.baseline_cos is None:
            why = "no rofa_cos in clusters.parquet (an older lift artifact)"
        rows += [_row(k, v, why if k == "rofa_feature_change" else None) for k, v in stats.items()]
    return rows


def part_match_iou(parts: np.ndarray, level2: np.ndarray) -> float:
    """Mean over ground-truth parts of the best IoU with a level-2 cluster (pruned Gaussians, −1,
    count as misses): how well a tree search that descends to level 2 can hit a part."""
    from relags.hierarchy.quality import best_match_iou

    if parts.shape != level2.shape:
        return math.nan
    best = best_match_iou(parts, level2)
    return float(best.mean()) if best.size else math.nan


def _row(metric: str, value: float, why: str | None) -> dict:
    v = float(value)
    note = (why or "undefined") if math.isnan(v) else None
    return {"task": TASK, "metric": metric, "k": math.nan, "value": v, "note": note}
