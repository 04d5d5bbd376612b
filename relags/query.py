"""Language queries on a hierarchical Gaussian scene (paper §3.4 and Alg. 1; ALGORITHMS.md §6).

- :func:`tree_search`: multi-hierarchy query. Top ``top_roots`` (10) clusters of the top level L,
  roots of <= ``min_root_size`` (50 at the paper's scale of ~1M Gaussians; scaled by the
  scene's kept Gaussians / ``size_reference``, :func:`relags._query_search.scaled_size`) dropped, best ``keep_roots`` (5) kept; from each
  root the search replaces a cluster by those of its children that score strictly higher
  (children under ``min_child_fraction`` (1 %) of the parent's size ignored), repeating down to
  level 1 (the reference descends one level only); the matches are ranked and those before the
  largest consecutive score drop are kept (one candidate: kept; the reference returns nothing).
- :func:`triplet_search`: ⟨subject, predicate, object⟩ over the scene graph's edges.

Levels are 1-based in every output (1 = finest, L = objects), as in ``gaussians.parquet``'s
``level_1..L`` and ``edges.parquet``'s ``level`` column. ``hierarchy`` is anything with
``labels`` (L, N) int (−1 = pruned), ``parents`` (L−1 arrays (M_l,)) and ``sizes`` (L arrays
(M_l,)), e.g. :class:`relags.hierarchy.Hierarchy` or :class:`relags.artifacts_read.SceneArtifacts`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pandas as pd

from relags._query_search import (
    CANONICAL_NEGATIVES,
    children_index,
    cosine,
    descend,
    largest_drop_cut,
    lerf_relevancy,
    scaled_size,
)
from relags.config import QueryConfig

log = logging.getLogger(__name__)

__all__ = ["CANONICAL_NEGATIVES", "Match", "QueryResult", "level_scores", "tree_search", "triplet_search"]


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
        relations: triplet queries only: the predicate–edge similarity of each pair.
        mode: ``"tree"``, ``"triplet"``, ``"triplet_fallback"`` (no pair passed the
            thresholds: the best-ranked pair) or ``"triplet_subject_only"`` (no candidate pair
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


def _candidates(scores, hierarchy, top_roots, min_root_size, keep_roots, min_child_fraction) -> list[Match]:
    L = len(scores)
    sizes = [np.asarray(s, np.int64) for s in hierarchy.sizes]
    top = np.argsort(-scores[L - 1], kind="stable")[:top_roots]
    roots = [int(r) for r in top if sizes[L - 1][r] > min_root_size][:keep_roots]
    kids = children_index(hierarchy.parents)
    found = []
    for r in roots:
        found += descend(L - 1, r, scores, sizes, kids, min_child_fraction)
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
    cands = _candidates(scores, hierarchy, cfg.top_roots, min_root, cfg.keep_roots, cfg.min_child_fraction)
    keep = largest_drop_cut(np.array([m.score for m in cands]))
    matches = tuple(cands[:keep])
    return QueryResult(_gaussians(np.asarray(hierarchy.labels), matches), matches)


def _triplet_candidates(scores, hierarchy, cfg: QueryConfig) -> list[Match]:
    # Candidates: every cluster the descent ends at from the top `triplet_top` roots (no largest-drop
    # cut, no keep-5), clusters of <= triplet_min_size Gaussians (scaled) dropped, best `triplet_top` kept.
    n = _scene_size(hierarchy)
    min_root = scaled_size(cfg.min_root_size, n, cfg.size_reference)
    min_size = scaled_size(cfg.triplet_min_size, n, cfg.size_reference)
    cands = _candidates(scores, hierarchy, cfg.triplet_top, min_root, cfg.triplet_top, cfg.min_child_fraction)
    sizes = hierarchy.sizes
    return [m for m in cands if sizes[m.level - 1][m.cluster] > min_size][: cfg.triplet_top]


def _top_ancestor(parents):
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


def triplet_search(
    subject: np.ndarray,
    predicate: np.ndarray,
    obj: np.ndarray,
    features: Sequence[np.ndarray],
    hierarchy,
    edges: pd.DataFrame,
    cfg: QueryConfig = QueryConfig(),
    negatives: np.ndarray | None = None,
) -> QueryResult:
    """Triplet query ⟨s, p, o⟩ on the scene graph (paper §3.4, ALGORITHMS.md §6).

    A (subject, object) candidate pair qualifies only along an existing DIRECTED edge
    (``src`` = subject, ``dst`` = object) at the same level (or, ours, when there is none, the
    inter-object edge between the two candidates' top-level ancestors), with subject score >=
    ``subject_min``, object score >= ``object_min`` and relation (cosine of ``predicate`` with the
    edge embedding) >= ``relation_min``. Pairs rank by (subject, object, relation) descending; the
    result holds up to 3 distinct subjects whose score is within ``subject_margin`` of the best
    qualifying subject. Without a qualifying pair: the best-ranked edge pair; without any edge
    between candidates: the best subject candidate.

    Args:
        subject, predicate, obj: (D,), (Dr,), (D,) embeddings (predicate in the edge space).
        features: L arrays (M_l, D) cluster features.
        hierarchy: see :func:`tree_search`.
        edges: DataFrame with columns ``level`` (1-based), ``src``, ``dst``, ``embedding`` (Dr,).
        cfg: :class:`relags.config.QueryConfig`.
        negatives: canonical negatives for LERF relevancy.
    """
    _check(features, hierarchy, subject, obj)
    s_scores = level_scores(features, subject, cfg.relevancy, negatives)
    o_scores = level_scores(features, obj, cfg.relevancy, negatives)
    subs = _triplet_candidates(s_scores, hierarchy, cfg)
    objs = _triplet_candidates(o_scores, hierarchy, cfg)
    labels = np.asarray(hierarchy.labels)
    edge_of = {}
    if len(edges):
        emb = np.stack(edges["embedding"].to_numpy()).astype(np.float64)
        rel = cosine(emb, predicate)
        for lv, s, d, r in zip(edges["level"].to_numpy(), edges["src"].to_numpy(), edges["dst"].to_numpy(), rel):
            edge_of[(int(lv), int(s), int(d))] = float(r)
    pairs = []
    top = _top_ancestor(hierarchy.parents)
    for sm in subs:
        for om in objs:
            r = _pair_relation(sm, om, edge_of, top, len(features))
            if r is not None:
                pairs.append((sm, om, r))
    pairs.sort(key=lambda p: (-p[0].score, -p[1].score, -p[2], p[0].level, p[0].cluster, p[1].cluster))
    ok = [
        p for p in pairs if p[0].score >= cfg.subject_min and p[1].score >= cfg.object_min and p[2] >= cfg.relation_min
    ]
    if ok:
        best = ok[0][0].score
        chosen, seen = [], set()
        for p in ok:
            k = (p[0].level, p[0].cluster)
            if k not in seen and p[0].score >= best - cfg.subject_margin and len(chosen) < 3:
                seen.add(k)
                chosen.append(p)
        mode = "triplet"
    elif pairs:
        chosen, mode = pairs[:1], "triplet_fallback"
    elif subs:
        log.info("no candidate pair is joined by an edge; returning the best subject")
        m = (subs[0],)
        return QueryResult(_gaussians(labels, m), m, mode="triplet_subject_only")
    else:
        return QueryResult(np.zeros(0, np.int64), (), mode="triplet_subject_only")
    matches = tuple(p[0] for p in chosen)
    return QueryResult(
        _gaussians(labels, matches), matches, tuple(p[1] for p in chosen), tuple(p[2] for p in chosen), mode
    )
