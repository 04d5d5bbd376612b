"""Language queries on a hierarchical Gaussian scene (paper §3.4 and Alg. 1; ALGORITHMS.md §6).

- :func:`tree_search`: multi-hierarchy query. Top ``top_roots`` (10) clusters of the top level L,
  roots of <= ``min_root_size`` (50 at the paper's scale of ~1M Gaussians; scaled by the
  scene's kept Gaussians / ``size_reference``, :func:`relags.query_search.scaled_size`) dropped, best ``keep_roots`` (5) kept; from each
  root the search replaces a cluster by those of its children that score strictly higher
  (children under ``min_child_fraction`` (1 %) of the parent's size ignored), repeating down to
  level 1 (the reference descends one level only); the matches are ranked and those before the
  largest consecutive score drop are kept (one candidate: kept; the reference returns nothing).
- :func:`triplet_search`: ⟨subject, predicate, object⟩ over the scene graph's edges.

Levels are 1-based in every output (1 = finest, L = objects), as in ``gaussians.parquet``'s
``level_1..L`` and ``edges.parquet``'s ``level`` column. ``hierarchy`` is anything with
``labels`` (L, N) int (−1 = pruned), ``parents`` (L−1 arrays (M_l,)) and ``sizes`` (L arrays
(M_l,)), e.g. :class:`relags.hierarchy.Hierarchy` or :class:`relags.scene_output.SceneOutput`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pandas as pd

from relags.query_search import (
    CANONICAL_NEGATIVES,
    children_index,
    cosine,
    descend,
    joint_score,
    cut_with_next_root,
    next_root_score,
    lerf_relevancy,
    scaled_size,
)
from relags.config import QueryConfig

log = logging.getLogger(__name__)

__all__ = ["CANONICAL_NEGATIVES", "Match", "QueryResult", "level_scores", "predicate_vocabulary", "relation_scores", "tree_search", "triplet_search"]


@dataclass(frozen=True)
class Match:
    """One matched cluster: ``level`` (1-based), ``cluster`` id at that level, ``score``."""

    level: int
    cluster: int
    score: float


@dataclass(frozen=True)
class QueryResult:
    """What a query selects.

    Attributes:
        gaussians: (K,) int64 sorted indices into the input PLY of the selected Gaussians.
        matches: the selected clusters, best first (for triplets: the subjects).
        objects: triplet queries only: the object cluster paired with each subject.
        relations: triplet queries only: the relation score of each pair (a probability for
            ``triplet_rank='relation'`` with a vocabulary, else the cosine).
        mode: ``"tree"``, ``"triplet"``, ``"triplet_fallback"`` (the best pair's relation is below
            chance, or for ``triplet_rank='paper'`` no pair passed the thresholds) or ``"triplet_subject_only"`` (no candidate pair
            is joined by an edge: the best subject alone).
    """

    gaussians: np.ndarray
    matches: tuple[Match, ...]
    objects: tuple[Match, ...] = ()
    relations: tuple[float, ...] = ()
    mode: str = "tree"


def level_scores(
    features: Sequence[np.ndarray],
    text: np.ndarray,
    relevancy: str = "cosine",
    negatives: np.ndarray | None = None,
) -> list[np.ndarray]:
    """Per-level relevancy of every cluster to a query embedding.

    Args:
        features: L arrays (M_l, D) of cluster features (level 1 first).
        text: (D,) query embedding.
        relevancy: ``"cosine"``, ``"lerf"`` (needs ``negatives`` (K, D), the embeddings of
            :data:`CANONICAL_NEGATIVES`) or ``"auto"``: LERF when ``negatives`` are given (the
            caller computes them for CLIP-like encoders, :func:`negatives_for`), else cosine.

    Returns:
        L arrays (M_l,) float64.
    """
    if relevancy == "auto":
        relevancy = "cosine" if negatives is None else "lerf"
    if relevancy == "cosine":
        return [cosine(f, text) for f in features]
    if relevancy == "lerf":
        if negatives is None or len(negatives) == 0:
            raise ValueError("relevancy 'lerf' needs the canonical negative embeddings")
        return [lerf_relevancy(f, text, negatives) for f in features]
    raise ValueError(f"relevancy must be 'cosine', 'lerf' or 'auto', got {relevancy!r}")


def uses_lerf(relevancy: str, encoder_name: str) -> bool:
    """Whether queries with ``relevancy`` and the text encoder ``encoder_name`` (a spec) use LERF's
    canonical negatives: ``"lerf"`` always, ``"auto"`` for CLIP-like encoders (OpenCLIP)."""
    from relags.encoders import is_clip_like

    return relevancy == "lerf" or (relevancy == "auto" and is_clip_like(encoder_name))


def negatives_for(relevancy: str, encoder) -> np.ndarray | None:
    """(K, D) embeddings of :data:`CANONICAL_NEGATIVES` by ``encoder`` when :func:`uses_lerf`, else None.

    Args:
        relevancy: ``cfg.query.relevancy``.
        encoder: the text encoder (its ``clip_like`` attribute marks CLIP text towers).
    """
    clip = bool(getattr(encoder, "clip_like", False))
    if relevancy == "lerf" or (relevancy == "auto" and clip):
        return np.asarray(encoder.encode(list(CANONICAL_NEGATIVES)), np.float32)
    return None


def _check(features: Sequence[np.ndarray], hierarchy, *texts: np.ndarray) -> None:
    L = len(features)
    for t in texts:
        if np.ndim(t) != 1 or (features[-1].size and np.shape(t)[0] != features[-1].shape[1]):
            d = features[-1].shape[1]
            raise ValueError(f"expected a query embedding ({d},) like the features, got {np.shape(t)}")
    if len(hierarchy.sizes) != L or len(hierarchy.parents) != L - 1 or np.shape(hierarchy.labels)[0] != L:
        raise ValueError(
            f"expected {L} feature levels to match the hierarchy's levels, got sizes {len(hierarchy.sizes)}, "
            f"parents {len(hierarchy.parents)}, labels {np.shape(hierarchy.labels)}"
        )
    for i, (f, s) in enumerate(zip(features, hierarchy.sizes)):
        if f.shape[0] != len(s):
            raise ValueError(f"expected features of level {i + 1} ({len(s)}, D), got {f.shape}")


def _gaussians(labels: np.ndarray, matches: Sequence[Match]) -> np.ndarray:
    sel = np.zeros(labels.shape[1], bool)
    for lv in {m.level for m in matches}:
        ids = np.array([m.cluster for m in matches if m.level == lv], np.int64)
        sel |= np.isin(labels[lv - 1], ids)
    return np.flatnonzero(sel).astype(np.int64)


def _scene_size(hierarchy) -> int:
    """Kept Gaussians of the scene (the top level's cluster sizes add up to them)."""
    return int(np.asarray(hierarchy.sizes[-1], np.int64).sum()) if len(hierarchy.sizes) else 0


def _candidates(scores, hierarchy, top_roots, min_root_size, keep_roots, min_child_fraction, margin: float, min_size: float = 0.0,
                pass_through: bool = False, split: tuple[float, float] = (0.0, 0.0), features=None) -> list[Match]:
    L = len(scores)
    sizes = [np.asarray(s, np.int64) for s in hierarchy.sizes]
    top = np.argsort(-scores[L - 1], kind="stable")[:top_roots]
    roots = [int(r) for r in top if sizes[L - 1][r] > min_root_size][:keep_roots]
    kids = children_index(hierarchy.parents)
    found = []
    for r in roots:
        found += descend(L - 1, r, scores, sizes, kids, min_child_fraction, min_size, margin, pass_through, split, features)
    matches = [Match(lv + 1, c, float(scores[lv][c])) for lv, c in found]
    return sorted(matches, key=lambda m: (-m.score, m.level, m.cluster))


def tree_search(
    text: np.ndarray,
    features: Sequence[np.ndarray],
    hierarchy,
    cfg: QueryConfig = QueryConfig(),
    negatives: np.ndarray | None = None,
) -> QueryResult:
    """Multi-hierarchy query (Alg. 1).

    Args:
        text: (D,) query embedding.
        features: L arrays (M_l, D) of cluster features, level 1 first.
        hierarchy: ``labels`` (L, N), ``parents``, ``sizes`` (see the module docstring).
        cfg: :class:`relags.config.QueryConfig`.
        negatives: (K, D) canonical negatives when ``cfg.relevancy == "lerf"``.

    Returns:
        :class:`QueryResult` (``mode="tree"``); empty when every root is too small.
    """
    _check(features, hierarchy, text)
    scores = level_scores(features, text, cfg.relevancy, negatives)
    min_root = scaled_size(cfg.min_root_size, _scene_size(hierarchy), cfg.size_reference)
    cands = _candidates(scores, hierarchy, cfg.top_roots, min_root, cfg.keep_roots, cfg.min_child_fraction, cfg.descend_margin,
                        pass_through=cfg.pass_through, split=(cfg.split_drop, cfg.split_share), features=features)
    scores_sorted = np.array([m.score for m in cands])
    up = top_ancestor(hierarchy.parents)
    nxt = next_root_score(scores[-1], hierarchy.sizes[-1], min_root, {up(m.level, m.cluster) for m in cands}) if cfg.drop_next_root else None
    keep = cut_with_next_root(scores_sorted, nxt)
    if cfg.match_gap > 0 and keep > 1:  # ours: matches far below the best are another thing
        keep = int(np.count_nonzero(scores_sorted[:keep] >= scores_sorted[0] - cfg.match_gap))
    matches = tuple(cands[:keep])
    return QueryResult(_gaussians(np.asarray(hierarchy.labels), matches), matches)


def triplet_candidates(scores, hierarchy, cfg: QueryConfig, features=None) -> list[Match]:
    # Candidates: every cluster the descent ends at from the top `triplet_top` roots (no largest-drop
    # cut, no keep-5), clusters of <= triplet_min_size Gaussians (scaled) dropped, best `triplet_top` kept.
    # Ours: the descent itself ignores children of <= triplet_min_size, so an object whose small part
    # scores a little higher stays a candidate instead of being replaced by the part and dropped.
    n = _scene_size(hierarchy)
    min_root = scaled_size(cfg.min_root_size, n, cfg.size_reference)
    min_size = scaled_size(cfg.triplet_min_size, n, cfg.size_reference)
    cands = _candidates(scores, hierarchy, cfg.triplet_top, min_root, cfg.triplet_top, cfg.min_child_fraction, cfg.descend_margin, min_size,
                        cfg.pass_through and cfg.triplet_pass_through, (cfg.split_drop, cfg.split_share), features)
    sizes = hierarchy.sizes
    return [m for m in cands if sizes[m.level - 1][m.cluster] > min_size][: cfg.triplet_top]


def top_ancestor(parents):
    """``f(level, cluster)``: the top-level cluster containing a cluster of a (1-based) level."""
    par = [np.asarray(p, np.int64) for p in parents]

    def up(level: int, cluster: int) -> int:
        for lv in range(level - 1, len(par)):
            cluster = int(par[lv][cluster])
        return cluster

    return up


def _pair_relation(sm: Match, om: Match, edge_of: dict, top, n_levels: int) -> float | None:
    """Relation score of a (subject, object) candidate pair, None when no edge joins them.

    The edge between the two clusters at their (common) level; else, ours, the inter-object edge
    between their top-level ancestors (objects in different objects): the tree search often ends
    at a part (a book's cover scores above the book), and parts have no inter-object edges.
    """
    if sm.level == om.level and sm.cluster != om.cluster and (sm.level, sm.cluster, om.cluster) in edge_of:
        return edge_of[(sm.level, sm.cluster, om.cluster)]
    ts, to = top(sm.level, sm.cluster), top(om.level, om.cluster)
    return edge_of.get((n_levels, ts, to)) if ts != to else None


def relation_scores(emb: np.ndarray, predicate: np.ndarray, vocabulary: np.ndarray | None, tau: float) -> np.ndarray:
    """(E,) relation score of each edge embedding for the query predicate.

    Without ``vocabulary``: the cosine (the paper's). With ``vocabulary`` (P, Dr), the predicate
    embeddings of the graph's vocabulary: the probability of the query predicate under a softmax at
    ``tau`` over the cosines with the query and every vocabulary predicate (rows equal to the query
    are left out, so a query from the vocabulary is counted once). An edge whose embedding is close to
    every predicate gets no credit for the query in particular (ours; the per-edge normalisation of
    the paper's Triplet Recall protocol).
    """
    rel = cosine(emb, predicate)
    if vocabulary is None or len(emb) == 0:
        return rel
    voc = np.asarray(vocabulary, np.float64)
    voc = voc[cosine(voc, predicate) < 1.0 - 1e-6]
    logits = np.concatenate([rel[:, None], np.stack([cosine(emb, v) for v in voc], axis=1)], axis=1) / tau
    logits -= logits.max(axis=1, keepdims=True)
    e = np.exp(logits)
    return e[:, 0] / e.sum(axis=1)


def _edge_lookup(edges: pd.DataFrame, predicate, vocabulary, tau) -> dict:
    if not len(edges):
        return {}
    emb = np.stack(edges["embedding"].to_numpy()).astype(np.float64)
    rel = relation_scores(emb, predicate, vocabulary, tau)
    cols = (edges["level"].to_numpy(), edges["src"].to_numpy(), edges["dst"].to_numpy())
    return {(int(lv), int(a), int(b)): float(r) for lv, a, b, r in zip(*cols, rel)}


def _pairs(subs, objs, edge_of, top, n_levels) -> list[tuple[Match, Match, float]]:
    out = []
    for sm in subs:
        for om in objs:
            r = _pair_relation(sm, om, edge_of, top, n_levels)
            if r is not None:
                out.append((sm, om, r))
    return out


def _choose_paper(pairs, cfg: QueryConfig):
    pairs = sorted(pairs, key=lambda p: (-p[0].score, -p[1].score, -p[2], p[0].level, p[0].cluster, p[1].cluster))
    ok = [p for p in pairs if p[0].score >= cfg.subject_min and p[1].score >= cfg.object_min and p[2] >= cfg.relation_min]
    if not ok:
        return pairs[:1], "triplet_fallback"
    return _within(ok, ok[0][0].score, lambda p: p[0].score, cfg.subject_margin), "triplet"


def _within(ranked, best: float, key, margin: float) -> list:
    chosen, seen = [], set()
    for p in ranked:
        k = (p[0].level, p[0].cluster)
        if k not in seen and key(p) >= best - margin and len(chosen) < 3:
            seen.add(k)
            chosen.append(p)
    return chosen


def _floored(cands: list[Match], floor: float | None) -> list[Match]:
    """Candidates at or above ``floor`` (the paper's LERF-scale thresholds); all of them when none is."""
    kept = [m for m in cands if floor is None or m.score >= floor]
    return kept or list(cands)


def _choose_relation(subs, objs, edge_of, top, n_levels, cfg: QueryConfig, lerf: bool, threshold: float, probability: bool):
    floor_s, floor_o = (cfg.subject_min, cfg.object_min) if lerf else (None, None)
    subs, objs = _floored(subs, floor_s), _floored(objs, floor_o)
    pairs = _pairs(subs, objs, edge_of, top, n_levels)
    if not pairs:
        return [], ""
    best_s, best_o = max(m.score for m in subs), max(m.score for m in objs)
    log_rel = (lambda r: np.log(max(r, 1e-12))) if probability else (lambda r: r / cfg.relation_tau)
    scored = [(joint_score(log_rel(p[2]), p[0].score - best_s, p[1].score - best_o, cfg.text_tau), p) for p in pairs]
    ranked = [p for _, p in sorted(scored, key=lambda t: (-t[0], -t[1][2], t[1][0].level, t[1][0].cluster, t[1][1].cluster))]
    mode = "triplet" if ranked[0][2] >= threshold else "triplet_fallback"
    return ranked[:1], mode


def _choose(subs, objs, edges, predicate, vocabulary, parents, n_levels, cfg: QueryConfig, has_negatives: bool):
    """The chosen (subject, object, relation) pairs and the mode, by ``cfg.triplet_rank``."""
    top = top_ancestor(parents)
    if cfg.triplet_rank == "paper":
        pairs = _pairs(subs, objs, _edge_lookup(edges, predicate, None, 1.0), top, n_levels)
        return _choose_paper(pairs, cfg) if pairs else ([], "")
    lerf = cfg.relevancy == "lerf" or (cfg.relevancy == "auto" and has_negatives)
    edge_of = _edge_lookup(edges, predicate, vocabulary, cfg.relation_tau)
    threshold = cfg.relation_min if vocabulary is None else 1.0 / (len(vocabulary) + 1)
    return _choose_relation(subs, objs, edge_of, top, n_levels, cfg, lerf, threshold, vocabulary is not None)


def triplet_search(
    subject: np.ndarray,
    predicate: np.ndarray,
    obj: np.ndarray,
    features: Sequence[np.ndarray],
    hierarchy,
    edges: pd.DataFrame,
    cfg: QueryConfig = QueryConfig(),
    negatives: np.ndarray | None = None,
    vocabulary: np.ndarray | None = None,
) -> QueryResult:
    """Triplet query ⟨s, p, o⟩ on the scene graph (paper §3.4, ALGORITHMS.md §6).

    Candidates for s and o come from the tree search (top ``triplet_top``, clusters of <=
    ``triplet_min_size`` Gaussians dropped). A (subject, object) pair is joined along an existing
    DIRECTED edge (``src`` = subject, ``dst`` = object) at the same level (or, ours, when there is
    none, the inter-object edge between the two candidates' top-level ancestors).

    - ``cfg.triplet_rank == "paper"``: pairs with subject >= ``subject_min``, object >= ``object_min``
      and relation (cosine) >= ``relation_min`` rank by (subject, object, relation); up to 3
      subjects within ``subject_margin`` of the best qualifying subject. Without a qualifying pair:
      the best-ranked pair.
    - ``"relation"`` (ours, the default): every (subject, object) candidate pair joined by an edge
      is scored by :func:`joint_score`, the log of its relation (:func:`relation_scores`: a
      probability over ``vocabulary`` when given) plus the subject's and the object's text-score
      gaps to the best candidate divided by ``text_tau``; the best pair wins (one subject:
      a disambiguating query asks for one instance). On LERF's relevancy scale (CLIP-like
      encoders) candidates under ``subject_min`` / ``object_min`` are left out when others pass
      (cosines of other encoders carry no absolute scale). The mode is ``"triplet"`` when the winning relation beats chance
      (1 / (vocabulary + 1); ``relation_min`` for cosines), else ``"triplet_fallback"``.

    Without any edge between candidates: the best subject candidate.

    Args:
        subject, predicate, obj: (D,), (Dr,), (D,) embeddings (predicate in the edge space).
        features, hierarchy: L arrays (M_l, D) cluster features; see :func:`tree_search`.
        edges: DataFrame with columns ``level`` (1-based), ``src``, ``dst``, ``embedding`` (Dr,).
        cfg: :class:`relags.config.QueryConfig`.
        negatives: canonical negatives for LERF relevancy.
        vocabulary: (P, Dr) embeddings of the graph's predicate vocabulary (:func:`predicate_vocabulary`).
    """
    _check(features, hierarchy, subject, obj)
    if cfg.triplet_rank not in ("relation", "paper"):
        raise ValueError(f"query.triplet_rank must be 'relation' or 'paper', got {cfg.triplet_rank!r}")
    s_scores = level_scores(features, subject, cfg.relevancy, negatives)
    o_scores = level_scores(features, obj, cfg.relevancy, negatives)
    subs = triplet_candidates(s_scores, hierarchy, cfg, features)
    objs = triplet_candidates(o_scores, hierarchy, cfg, features)
    labels = np.asarray(hierarchy.labels)
    chosen, mode = _choose(subs, objs, edges, predicate, vocabulary, hierarchy.parents, len(features), cfg, negatives is not None)
    if not chosen:
        if not subs:
            return QueryResult(np.zeros(0, np.int64), (), mode="triplet_subject_only")
        log.info("no candidate pair is joined by an edge; returning the best subject")
        m = (subs[0],)
        return QueryResult(_gaussians(labels, m), m, mode="triplet_subject_only")
    matches = tuple(p[0] for p in chosen)
    return QueryResult(
        _gaussians(labels, matches), matches, tuple(p[1] for p in chosen), tuple(p[2] for p in chosen), mode
    )


def predicate_vocabulary(encoder, names: Sequence[str] | None = None) -> np.ndarray:
    """(P, Dr) embeddings of the predicate vocabulary (default: the 27 3DSSG predicates) by the
    predicate encoder, for :func:`triplet_search`'s relation probabilities."""
    from relags.graph.vocab import PREDICATES_3DSSG, predicate_embeddings

    return predicate_embeddings(encoder, tuple(names) if names else PREDICATES_3DSSG)
