"""3DSSG score tables of one scan: GT objects matched to clusters, GT pairs to predicted edges.

- Evaluated GT objects: those whose label is one of the 160 classes and that own >= 1 vertex.
- Object scores: cosine of the matched cluster's feature with the 160 class embeddings (NaN row
  when unmatched).
- GT pairs: every ordered pair of evaluated objects; its predicates are the annotated ones, or
  ``{none}`` when the pair is not annotated (3DSSG's "no relation"). Pair distance: between the
  closest vertices of the two objects (exact; AABB gap used first as a lower bound).
- Pair scores: cosine of the predicted edge's embedding with the 27 predicate embeddings, where
  the predicted edge is the graph edge (same level, src = matched subject cluster, dst = matched
  object cluster); when there is none (the two matched at different levels, or at a level
  without that edge), the top-level edge between the clusters' top-level ancestors, if these
  differ (ours: the protocol matches over all levels but the inter-object graph lives at the top
  level; thin GT objects such as walls often match a fine cluster best). NaN row otherwise.
- Dense triplets (the paper's Triplet Recall@p%): candidates = the top-level edges (the dense
  inter-object graph, OBB gap < 5 m) × all predicates (scored over all 27, ``none`` dropped after
  the softmax); a GT triplet lands on the top-level edge between the top-level ancestors of its
  two objects' matched clusters (several GT pairs on one edge merge their predicate sets), or on
  a NaN row (a miss) when those ancestors coincide or are not joined by an edge.
- Triplets over all edges (our earlier variant, ``triplet_recall_all_edges``): candidates = every
  predicted edge of every level × the 26 predicates; GT triplets placed on their predicted edge as
  for the pair scores, or on a NaN row when the pair has no predicted edge.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd


@dataclass(frozen=True, eq=False)
class SSGScores:
    object_scores: np.ndarray
    object_gt: np.ndarray
    pair_scores: np.ndarray
    pair_gt: list
    pair_distance: np.ndarray
    triplet_scores: np.ndarray
    triplet_gt: list
    dense_scores: np.ndarray
    dense_gt: list
    matched_fraction: float


def _unit(x):
    x = np.asarray(x, np.float64)
    return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-12)


def _closest_distance(pa: np.ndarray, pb: np.ndarray, tree_b, cap: float) -> float:
    gap = np.maximum(np.maximum(pa.min(0) - pb.max(0), pb.min(0) - pa.max(0)), 0.0)
    lb = float(np.linalg.norm(gap))
    if lb > cap:
        return lb  # a lower bound above the cap is all the far-`none` rule needs
    d, _ = tree_b.query(pa, k=1)
    return float(d.min())


def _ancestor(parents, level: int, cluster: int) -> int:
    """The top-level cluster containing ``cluster`` of (1-based) ``level``."""
    c = int(cluster)
    for lv in range(level - 1, len(parents)):
        c = int(parents[lv][c])
    return c


def _edge_row(edge_row: dict, parents, la: int, ca: int, lb: int, cb: int) -> int | None:
    if la == lb and (la, ca, cb) in edge_row:
        return edge_row[(la, ca, cb)]
    top = len(parents) + 1
    ta, tb = _ancestor(parents, la, ca), _ancestor(parents, lb, cb)
    return edge_row.get((top, ta, tb)) if ta != tb else None


def _dense_row(dense_row: dict, parents, m, ia: int, ib: int) -> int | None:
    """Row of the top-level edge between the top-level ancestors of GT objects ia, ib (None if none)."""
    if not (m.matched[ia] and m.matched[ib]):
        return None
    ta = _ancestor(parents, int(m.level[ia]), int(m.cluster[ia]))
    tb = _ancestor(parents, int(m.level[ib]), int(m.cluster[ib]))
    return dense_row.get((ta, tb)) if ta != tb else None


def _gt_objects(gt) -> tuple[pd.DataFrame, list[int], dict[int, np.ndarray]]:
    """The GT objects of a known class that have points: ``(rows, ids, id -> points)``."""
    objs = gt.objects[gt.objects["class_index"] >= 0]
    pts = {int(o): gt.points[gt.object_ids == o] for o in objs["id"]}
    objs = objs[[len(pts[int(o)]) > 0 for o in objs["id"]]].reset_index(drop=True)
    return objs, objs["id"].astype(int).tolist(), pts


def _annotated(gt) -> dict[tuple[int, int], set[int]]:
    """``(subject id, object id) -> {predicate indices}`` of the GT relationships."""
    annotated: dict[tuple[int, int], set[int]] = {}
    for s, d, p in gt.relationships[["src", "dst", "predicate"]].itertuples(index=False):
        annotated.setdefault((int(s), int(d)), set()).add(int(p))
    return annotated


def _edge_scores(edges: pd.DataFrame, pred_emb) -> tuple[np.ndarray, np.ndarray, dict[tuple[int, int, int], int]]:
    """``(unit predicate embeddings, [E, P] edge-predicate cosines, (level, src, dst) -> edge row)``."""
    pred_u = _unit(pred_emb)
    emb = _unit(np.stack(edges["embedding"].to_numpy())) if len(edges) else np.zeros((0, pred_u.shape[1]))
    if len(edges) and emb.shape[1] != pred_u.shape[1]:
        from relags.errors import InputError

        raise InputError(
            None, f"edge embeddings have dimension {emb.shape[1]}, the predicate encoder gives {pred_u.shape[1]}"
        )
    keys = zip(edges["level"], edges["src"], edges["dst"])
    edge_row = {(int(a), int(b), int(c)): r for r, (a, b, c) in enumerate(keys)}
    return pred_u, emb @ pred_u.T, edge_row


def _add_truth(real: set, row: int | None, gt: list, extra: list) -> None:
    """Add the annotated predicates ``real`` to the GT of edge ``row``, or as a missed edge when there is none."""
    if row is not None:
        gt[row] |= real
    else:
        extra.append(real)


def ssg_scores(gt, outputs, feats, edges: pd.DataFrame, cls_emb, pred_emb, none_distance: float) -> SSGScores:
    """Build the score tables (see the module docstring)."""
    from scipy.spatial import cKDTree

    from relags.eval.scene_data import cluster_boxes
    from relags.eval.matching import match_gt_to_clusters
    from relags.graph.geometry import fit_obb

    parents = [np.asarray(p, np.int64) for p in outputs.hierarchy.parents]
    objs, ids, pts = _gt_objects(gt)
    gt_boxes = [fit_obb(pts[o]) for o in ids]
    boxes, blev, bid = cluster_boxes(outputs)
    m = match_gt_to_clusters(gt_boxes, boxes, blev, bid)
    cls_u = _unit(cls_emb)
    obj_scores = np.full((len(ids), cls_u.shape[0]), np.nan)
    for i in np.flatnonzero(m.matched):
        obj_scores[i] = _unit(feats[m.level[i] - 1][m.cluster[i]]) @ cls_u.T
    pred_u, edge_scores, edge_row = _edge_scores(edges, pred_emb)
    annotated = _annotated(gt)
    trees = {o: cKDTree(pts[o]) for o in ids}
    pos = {o: i for i, o in enumerate(ids)}
    pair_scores, pair_gt, pair_dist = [], [], []
    trip_gt = [set() for _ in range(len(edges))]
    trip_extra = []
    top = len(parents) + 1
    dense_rows = np.flatnonzero(edges["level"].to_numpy() == top) if len(edges) else np.zeros(0, np.int64)
    dense_row = {(int(edges["src"].iat[r]), int(edges["dst"].iat[r])): i for i, r in enumerate(dense_rows)}
    dense_gt, dense_extra = [set() for _ in dense_rows], []
    for a in ids:
        for b in ids:
            if a == b:
                continue
            ia, ib = pos[a], pos[b]
            preds = annotated.get((a, b), {0})
            row = None
            if m.matched[ia] and m.matched[ib]:
                la, ca, lb, cb = int(m.level[ia]), int(m.cluster[ia]), int(m.level[ib]), int(m.cluster[ib])
                row = _edge_row(edge_row, parents, la, ca, lb, cb)
            pair_scores.append(edge_scores[row] if row is not None else np.full(pred_u.shape[0], np.nan))
            pair_gt.append(preds)
            pair_dist.append(_closest_distance(pts[a], pts[b], trees[b], none_distance))
            real = preds - {0}
            if real:
                _add_truth(real, row, trip_gt, trip_extra)
                _add_truth(real, _dense_row(dense_row, parents, m, ia, ib), dense_gt, dense_extra)
    P = pred_u.shape[0]
    trip_scores = np.vstack([edge_scores.reshape(-1, P), np.full((len(trip_extra), P), np.nan)])
    dense_scores = np.vstack([edge_scores.reshape(-1, P)[dense_rows], np.full((len(dense_extra), P), np.nan)])
    return SSGScores(
        object_scores=obj_scores,
        object_gt=objs["class_index"].to_numpy(np.int64),
        pair_scores=np.asarray(pair_scores, np.float64).reshape(-1, P),
        pair_gt=pair_gt,
        pair_distance=np.asarray(pair_dist, np.float64),
        triplet_scores=trip_scores,
        triplet_gt=trip_gt + trip_extra,
        dense_scores=dense_scores,
        dense_gt=dense_gt + dense_extra,
        matched_fraction=float(m.matched.mean()) if len(ids) else float("nan"),
    )
