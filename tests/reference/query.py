"""Slow, plainly recursive reference of relags.query.tree_search (Alg. 1 as ALGORITHMS.md §6 states it)."""

from __future__ import annotations

import math

import numpy as np


def cos(a, b):
    na, nb = math.sqrt(float(np.dot(a, a))), math.sqrt(float(np.dot(b, b)))
    if na == 0 or nb == 0:
        return 0.0
    return float(np.dot(a, b)) / (na * nb)


def tree_search_ref(
    text, features, labels, parents, sizes, top_roots=10, min_root_size=50, keep_roots=5, min_frac=0.01, margin=0.0,
    pass_through=False, split_drop=0.0, split_share=0.1, match_gap=0.0, drop_next_root=True,
):
    L = len(features)
    score = [[cos(f, text) for f in feats] for feats in features]
    has_feature = [[bool(np.any(np.asarray(f) != 0)) for f in feats] for feats in features]

    def children(lv, c):  # lv 0-based
        return [k for k in range(len(parents[lv - 1])) if parents[lv - 1][k] == c]

    def go(lv, c, keep=None, ref=None):
        # keep: the cluster returned when nothing below scores higher; ref: its score
        keep = (lv, c) if keep is None else keep
        ref = score[lv][c] if ref is None else ref
        if lv == 0:
            return [keep]
        kids = [k for k in children(lv, c) if sizes[lv - 1][k] >= min_frac * sizes[lv][c]]
        better = [k for k in kids if score[lv - 1][k] > ref + margin]
        if not better and split_drop > 0:
            # a mixture: children with a feature holding >= split_share of it score split_drop below
            low = [k for k in kids if has_feature[lv - 1][k] and score[lv - 1][k] <= ref - split_drop]
            same = [k for k in kids if score[lv - 1][k] >= ref - margin]
            if same and low and sum(sizes[lv - 1][k] for k in low) >= split_share * sizes[lv][c]:
                better = same
        if better:
            out = []
            for k in better:
                out += go(lv - 1, k)
            return out
        if pass_through and len(kids) == 1 and sizes[lv - 1][kids[0]] >= (1 - min_frac) * sizes[lv][c]:
            return go(lv - 1, kids[0], keep, ref)  # the same Gaussians one level down: look through
        return [keep]

    order = sorted(range(len(features[L - 1])), key=lambda r: -score[L - 1][r])[:top_roots]
    roots = [r for r in order if sizes[L - 1][r] > min_root_size][:keep_roots]
    found = []
    for r in roots:
        found += go(L - 1, r)
    found.sort(key=lambda x: (-score[x[0]][x[1]], x[0], x[1]))
    s = [score[lv][c] for lv, c in found]
    ext = list(s)
    if drop_next_root and len(s) >= 2:  # the drop to the best root left out counts too
        def top_of(lv, c):
            for up in range(lv, L - 1):
                c = parents[up][c]
            return c

        taken = {top_of(lv, c) for lv, c in found}
        rest = [score[L - 1][r] for r in range(len(features[L - 1])) if r not in taken and sizes[L - 1][r] > min_root_size]
        if rest and max(rest) < s[-1]:
            ext.append(max(rest))
    if len(s) <= 1:
        keep = len(s)
    else:
        drops = [ext[i] - ext[i + 1] for i in range(len(ext) - 1)]
        big = max(drops)
        keep = len(ext) if big <= 0 else drops.index(big) + 1
        keep = min(keep, len(s))
    if match_gap > 0 and keep > 1:
        keep = sum(1 for x in s[:keep] if x >= s[0] - match_gap)
    chosen = found[:keep]
    gauss = sorted(
        {i for i in range(len(labels[0])) for lv, c in chosen if labels[lv][i] == c}
    )
    return [(lv + 1, c, score[lv][c]) for lv, c in chosen], gauss


def relation_probability_ref(edge_embedding, predicate, vocabulary, tau):
    """Probability of ``predicate`` for one edge: a softmax at ``tau`` over the cosines of the edge
    with the query predicate and every vocabulary predicate other than the query, by a plain loop."""
    import math

    def cos(a, b):
        na = math.sqrt(sum(x * x for x in a))
        nb = math.sqrt(sum(x * x for x in b))
        return sum(x * y for x, y in zip(a, b)) / (na * nb)

    logits = [cos(edge_embedding, predicate) / tau]
    for v in vocabulary:
        if cos(v, predicate) < 1.0 - 1e-6:
            logits.append(cos(edge_embedding, v) / tau)
    m = max(logits)
    den = sum(math.exp(x - m) for x in logits)
    return math.exp(logits[0] - m) / den


def joint_choice_ref(subjects, objects, edges, parents, n_levels, predicate, vocabulary, tau, margin):
    """The (subject, object) pair ``triplet_rank='relation'`` picks, by a plain loop over every pair.

    ``subjects`` / ``objects``: lists of (level, cluster, score); ``edges``: {(level, src, dst):
    embedding}; ``parents``: per level below the top, each cluster's parent. A pair is joined by its own
    edge at a common level, else by the top-level edge between the two ancestors (never when the
    ancestors are one cluster). Score: log P(predicate) (``relation_probability_ref``) plus the two
    text-score gaps to the best candidate over ``margin`` (``query.text_tau``); ties go to the higher relation, then the
    lower (level, cluster) of the subject, then the lower object cluster.
    """
    import math

    def top_level(level, cluster):  # follow the parents up to the top level
        for lv in range(level - 1, n_levels - 1):
            cluster = int(parents[lv][cluster])
        return cluster

    best_s = max(s[2] for s in subjects)
    best_o = max(o[2] for o in objects)
    best = None
    for s in subjects:
        for o in objects:
            key = (s[0], s[1], o[1])
            if not (s[0] == o[0] and s[1] != o[1] and key in edges):
                ts, to = top_level(s[0], s[1]), top_level(o[0], o[1])
                key = (n_levels, ts, to)
                if ts == to or key not in edges:
                    continue
            p = relation_probability_ref(edges[key], predicate, vocabulary, tau)
            score = math.log(max(p, 1e-12)) + ((s[2] - best_s) + (o[2] - best_o)) / margin
            rank = (-score, -p, s[0], s[1], o[1])
            if best is None or rank < best[0]:
                best = (rank, s, o, p)
    return None if best is None else (best[1], best[2], best[3])
