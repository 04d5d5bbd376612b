"""Slow, obviously-correct references for ROFA lifting (§4): the cluster × mask ratio, the view
features and ROFA itself, with per-cluster Python loops over dense per-view arrays."""

from __future__ import annotations

import math

import numpy as np


def view_features_loop(clusters, labels, visible, F, ratio_min=0.3, weight="visible", drop=()):
    """{cluster: f_m} for one view, from dense (N,) labels (−1 none) and (N,) visibility; the unit
    feature times the visible (the paper's) or the labelled (``weight='labelled'``) share of members;
    ``weight='labelled_share'`` also multiplies by Σ ratio_k · (members labelled k / Gaussians labelled k)
    over the kept ratios, divided by Σ ratio_k. Masks in ``drop`` are left out of the feature (not of
    the weight); a cluster left with no feature is missing."""
    out = {}
    m = int(clusters.max()) + 1
    for c in range(m):
        members = [i for i in range(len(clusters)) if clusters[i] == c]
        labelled = [i for i in members if labels[i] >= 0]
        if not labelled:
            continue
        g = np.zeros(F.shape[1])
        num = den = 0.0
        for k in range(F.shape[0]):
            ratio = sum(1 for i in labelled if labels[i] == k) / len(labelled)
            if ratio >= ratio_min:
                if k not in drop:
                    g += ratio * F[k].astype(np.float64)
                in_mask = sum(1 for i in range(len(labels)) if labels[i] == k)
                num += ratio * sum(1 for i in labelled if labels[i] == k) / in_mask
                den += ratio
        nv = sum(1 for i in members if visible[i])
        ng = math.sqrt(float(g @ g))
        if ng == 0 or nv == 0:
            continue
        share = (len(labelled) if weight in ("labelled", "labelled_share") else nv) / len(members)
        if weight == "labelled_share":
            share *= num / den
        out[c] = g / ng * share
    return out


def _median(xs):
    xs = sorted(xs)
    n = len(xs)
    return xs[n // 2] if n % 2 else 0.5 * (xs[n // 2 - 1] + xs[n // 2])


def _scores_loop(feats, center):
    """Each view's score: its mean cosine to the others, or (median) weighted by their norms."""
    n = len(feats)
    units = [f / math.sqrt(float(f @ f)) for f in feats]
    # the paper's: each other view counts once; median: as much as it counts in the feature (its norm)
    w = [math.sqrt(float(f @ f)) if center == "median" else 1.0 for f in feats]
    s = []
    for i in range(n):
        rest = sum(w[j] for j in range(n) if j != i)
        s.append(sum(w[j] * float(units[i] @ units[j]) for j in range(n) if j != i) / rest)
    return s, units, w


def _verdicts(feats, tau, center):
    """(keep flags, floor): a view is kept when its score is above the floor, or the cluster is not judged."""
    n = len(feats)
    if n == 1:
        return [True], None
    s, _, _ = _scores_loop(feats, center)
    if center == "median":
        mu = _median(s)
        sigma = 1.4826 * _median([abs(x - mu) for x in s])
        if n < 4:  # 3 views: no consensus to judge by
            return [True] * n, None
        floor = mu - tau * sigma - 1e-6  # a zero MAD rejects whatever differs from the agreeing majority
    else:
        mu = sum(s) / n
        sigma = math.sqrt(sum((x - mu) ** 2 for x in s) / (n - 1))
        if sigma <= 1e-6:
            return [True] * n, None
        floor = mu - tau * sigma
    return [x > floor for x in s], floor


def rofa_loop(feats, tau=3.0, center="mean"):
    """(feature, kept count) from a cluster's list of view features; ``center='median'``: each view's
    score is its cosine to the others weighted by their norms (their weight in the feature), judged
    by the median and 1.4826 × the median absolute deviation of the scores instead of mean and std."""
    if not feats:
        return None, 0
    keep, _ = _verdicts(feats, tau, center)
    total = sum(f for f, k in zip(feats, keep) if k)
    return total / math.sqrt(float(total @ total)), sum(keep)


def rofa_scoped_loop(clusters, views, tau=3.0, center="median", scope="view", ratio_min=0.3, weight="labelled_share"):
    """{cluster: (feature, kept count)} of one level from dense views [(labels (N,), visible (N,), F (K, D))].

    scope 'view': :func:`rofa_loop` per cluster. 'mask': a view's mask k is dropped from every
    cluster's feature in that view when its owner (the cluster with most Gaussians labelled k; ties
    the lowest id) got a feature from the view with ratio_k ≥ ratio_min, ROFA rejected the view
    there, and F_k scored against the owner's other views (as a view would be) is ≤ the owner's
    floor. Then every cluster sums its kept views' features recomputed without the dropped masks.
    """
    m = int(clusters.max()) + 1
    per_view = [view_features_loop(clusters, lab, vis, F, ratio_min, weight) for lab, vis, F in views]
    verdict = {}
    for c in range(m):
        vs = [v for v in range(len(views)) if c in per_view[v]]
        if vs:
            keep, floor = _verdicts([per_view[v][c] for v in vs], tau, center)
            verdict[c] = (vs, dict(zip(vs, keep)), floor)
    drops = [set() for _ in views]
    for v, (lab, _vis, F) in enumerate(views):
        for k in range(F.shape[0]) if scope == "mask" else ():
            count = [sum(1 for i in range(len(lab)) if lab[i] == k and clusters[i] == c) for c in range(m)]
            if max(count) == 0:
                continue
            owner = count.index(max(count))
            if owner not in per_view[v] or verdict[owner][1][v]:
                continue
            labelled = sum(1 for i in range(len(lab)) if lab[i] >= 0 and clusters[i] == owner)
            if count[owner] / labelled < ratio_min:
                continue
            vs, _, floor = verdict[owner]
            uk = F[k].astype(np.float64) / math.sqrt(float(F[k].astype(np.float64) @ F[k].astype(np.float64)))
            others = [per_view[j][owner] for j in vs if j != v]
            w = [math.sqrt(float(f @ f)) if center == "median" else 1.0 for f in others]
            score = sum(wj * float(uk @ (f / math.sqrt(float(f @ f)))) for wj, f in zip(w, others)) / sum(w)
            if score <= floor:
                drops[v].add(k)
    out = {}
    for c, (vs, keep, _) in verdict.items():
        kept = []
        for v in vs:
            lab, vis, F = views[v]
            f = view_features_loop(clusters, lab, vis, F, ratio_min, weight, drops[v]).get(c) if drops[v] else per_view[v][c]
            if keep[v] and f is not None:
                kept.append(f)
        total = sum(kept)
        out[c] = (total / math.sqrt(float(total @ total)) if kept else None, len(kept))
    return out


def mean_loop(feats):
    total = sum(feats)
    return total / math.sqrt(float(total @ total))
