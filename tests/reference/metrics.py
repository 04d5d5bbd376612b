"""Slow, obviously-correct references for relags.eval (plain Python loops)."""

from __future__ import annotations

import math

import numpy as np


def rank_loop(row, j, ties="pessimistic"):
    s = row[j]
    if not math.isfinite(s):
        return len(row) + 1
    if ties == "pessimistic":
        return sum(1 for v in row if v >= s)
    return 1 + sum(1 for v in row if v > s)


def object_recall_ref(scores, gt, ks, ties="pessimistic"):
    if len(gt) == 0:
        return {k: math.nan for k in ks}
    out = {}
    for k in ks:
        hits = [rank_loop(list(scores[i]), int(gt[i]), ties) <= k for i in range(len(gt))]
        out[k] = sum(hits) / len(hits)
    return out


def predicate_recall_ref(scores, gt, dist, ks, none_index=0, none_distance=0.5, ties="pessimistic"):
    out = {}
    for k in ks:
        hits = []
        for e, preds in enumerate(gt):
            for p in sorted(set(preds)):
                if p == none_index and dist[e] > none_distance:
                    hits.append(True)
                else:
                    hits.append(rank_loop(list(scores[e]), p, ties) <= k)
        out[k] = sum(hits) / len(hits) if hits else math.nan
    return out


def triplet_recall_ref(scores, gt, percents, none_index=None, ties="pessimistic"):
    cands = [
        (e, p, scores[e][p])
        for e in range(len(scores))
        for p in range(len(scores[e]))
        if p != none_index and math.isfinite(scores[e][p])
    ]
    gts = [(e, p) for e, preds in enumerate(gt) for p in sorted(set(preds)) if p != none_index]
    out = {}
    for pc in percents:
        n_top = max(1, math.ceil(pc / 100.0 * len(cands)))
        hits = []
        for e, p in gts:
            s = scores[e][p]
            if not math.isfinite(s):
                hits.append(False)
                continue
            if ties == "pessimistic":
                r = sum(1 for c in cands if c[2] >= s)
            else:
                r = 1 + sum(1 for c in cands if c[2] > s)
            hits.append(r <= n_top)
        out[pc] = sum(hits) / len(hits) if hits else math.nan
    return out


def semantic_miou_ref(pred, gt, classes):
    classes = sorted(set(int(c) for c in classes))
    pts = [(int(p), int(g)) for p, g in zip(pred, gt) if int(g) in classes]
    if not pts:
        return math.nan, math.nan
    ious, accs = [], []
    for c in classes:
        tp = sum(1 for p, g in pts if p == c and g == c)
        fn = sum(1 for p, g in pts if p != c and g == c)
        fp = sum(1 for p, g in pts if p == c and g != c)
        if tp + fn == 0:
            continue
        ious.append(tp / (tp + fp + fn))
        accs.append(tp / (tp + fn))
    return sum(ious) / len(ious), sum(accs) / len(accs)


def mask_iou_ref(pred, gt):
    inter = union = 0
    for p, g in zip(np.asarray(pred).ravel(), np.asarray(gt).ravel()):
        inter += bool(p) and bool(g)
        union += bool(p) or bool(g)
    return math.nan if union == 0 else inter / union


def nearest_labels_ref(points, gt_points, gt_labels):
    out = []
    for x in points:
        d = [float(np.sum((x - y) ** 2)) for y in gt_points]
        out.append(gt_labels[int(np.argmin(d))])
    return np.asarray(out)


def dense_triplet_recall_ref(scores, gt, percents, none_index=0, temperature=0.07, ties="pessimistic"):
    """Per-row softmax over all predicates by plain loops, then the loop triplet ranking."""
    probs = []
    for row in scores:
        if not all(math.isfinite(v) for v in row):
            probs.append([math.nan] * len(row))
            continue
        top = max(row)
        ex = [math.exp((v - top) / temperature) for v in row]
        probs.append([v / sum(ex) for v in ex])
    return triplet_recall_ref(probs, gt, percents, none_index=none_index, ties=ties)
