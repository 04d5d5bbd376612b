"""Slow, obviously-correct references for ROFA lifting (§4): the cluster × mask ratio, the view
features and ROFA itself, with per-cluster Python loops over dense per-view arrays."""

from __future__ import annotations

import math

import numpy as np


def view_features_loop(clusters, labels, visible, F, ratio_min=0.3, weight="visible"):
    """{cluster: f_m} for one view, from dense (N,) labels (−1 none) and (N,) visibility; the unit
    feature times the visible (the paper's) or the labelled (``weight='labelled'``) share of members;
    ``weight='labelled_share'`` also multiplies by Σ ratio_k · (members labelled k / Gaussians labelled k)
    over the kept ratios, divided by Σ ratio_k."""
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


def rofa_loop(feats, tau=3.0, center="mean"):
    """(feature, kept count) from a cluster's list of view features; ``center='median'``: each view's
    score is its cosine to the others weighted by their norms (their weight in the feature), judged
    by the median and 1.4826 × the median absolute deviation of the scores instead of mean and std."""
    n = len(feats)
    if n == 0:
        return None, 0
    if n == 1:
        keep = [0]
    else:
        units = [f / math.sqrt(float(f @ f)) for f in feats]
        # the paper's: each other view counts once; median: as much as it counts in the feature (its norm)
        w = [math.sqrt(float(f @ f)) if center == "median" else 1.0 for f in feats]
        s = []
        for i in range(n):
            rest = sum(w[j] for j in range(n) if j != i)
            s.append(sum(w[j] * float(units[i] @ units[j]) for j in range(n) if j != i) / rest)
        if center == "median":
            mu = _median(s)
            sigma = 1.4826 * _median([abs(x - mu) for x in s])
        else:
            mu = sum(s) / n
            sigma = math.sqrt(sum((x - mu) ** 2 for x in s) / (n - 1))
        if center == "median" and n < 4:  # 3 views: no consensus to judge by
            keep = list(range(n))
        elif center == "median":  # a zero MAD rejects whatever differs from the agreeing majority
            keep = [i for i in range(n) if s[i] > mu - tau * sigma - 1e-6]
        else:
            keep = list(range(n)) if sigma <= 1e-6 else [i for i in range(n) if s[i] > mu - tau * sigma]
    total = sum(feats[i] for i in keep)
    return total / math.sqrt(float(total @ total)), len(keep)


def mean_loop(feats):
    total = sum(feats)
    return total / math.sqrt(float(total @ total))
