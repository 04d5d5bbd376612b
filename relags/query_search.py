"""Helpers of :mod:`relags.query`: relevancy, the tree descent and the largest-drop cut."""

from __future__ import annotations

from typing import Sequence

import numpy as np

CANONICAL_NEGATIVES = ("object", "things", "stuff", "texture")
"""LERF's canonical negative phrases."""


def _unit(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, np.float32)
    return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-12)


def cosine(features: np.ndarray, text: np.ndarray) -> np.ndarray:
    """(M,) cosine of each feature row with the text embedding (zero rows score 0)."""
    return (_unit(features) @ _unit(text)).astype(np.float64)


def lerf_relevancy(features: np.ndarray, text: np.ndarray, negatives: np.ndarray) -> np.ndarray:
    """LERF relevancy: min over negatives n of softmax(10·[s_q, s_n])[0].

    Args:
        features: (M, D) cluster features.
        text: (D,) query embedding.
        negatives: (K, D) canonical negative embeddings.

    Returns:
        (M,) relevancy in (0, 1); 0.5 means "as close to the query as to some negative".
    """
    f = _unit(features).astype(np.float64)
    s_q = f @ _unit(text).astype(np.float64)  # [M]
    s_n = f @ _unit(negatives).astype(np.float64).T  # [M, K]
    # softmax(10·[s_q, s_n])[0] = 1 / (1 + exp(10·(s_n − s_q)))
    return (1.0 / (1.0 + np.exp(10.0 * (s_n - s_q[:, None])))).min(axis=1)


def scaled_size(value: float, n_gaussians: int, reference: int) -> float:
    """A size threshold given at the paper's scale, for a scene of ``n_gaussians`` kept Gaussians.

    The paper's absolute sizes (roots > 50, triplet candidates > 300 Gaussians) are for scenes of
    about ``reference`` = 1M Gaussians; they mean "a root holds more than 0.005 % of the scene".
    Scaling them linearly keeps that meaning at every scale and the paper's values at its own
    (ours). ``reference`` 0 keeps them absolute.

    >>> scaled_size(300, 30_000, 1_000_000), scaled_size(300, 1_000_000, 1_000_000), scaled_size(300, 5, 0)
    (9.0, 300.0, 300.0)
    """
    if reference <= 0:
        return float(value)
    return float(value) * float(n_gaussians) / float(reference)


def children_index(parents: Sequence[np.ndarray]) -> list[list[np.ndarray]]:
    """``kids[l][c]``: the level-l clusters (0-based level index) whose parent is cluster c of level l+1."""
    out = []
    for par in parents:
        par = np.asarray(par, np.int64)
        m_up = int(par.max()) + 1 if par.size else 0
        order = np.argsort(par, kind="stable")
        bounds = np.searchsorted(par[order], np.arange(m_up + 1))
        out.append([order[bounds[c] : bounds[c + 1]] for c in range(m_up)])
    return out


def descend(
    level: int,
    cluster: int,
    scores: Sequence[np.ndarray],
    sizes: Sequence[np.ndarray],
    kids: list[list[np.ndarray]],
    min_child_fraction: float,
    min_size: float = 0.0,
    margin: float = 0.0,
    pass_through: bool = False,
    split: tuple[float, float] = (0.0, 0.0),
    features: Sequence[np.ndarray] | None = None,
) -> list[tuple[int, int]]:
    """Alg. 1 step 4 for one root, iteratively: (0-based level, id) of the clusters it ends at.

    A cluster is replaced by its children that score more than ``margin`` above it (children
    under ``min_child_fraction`` of its size, and children of ``min_size`` Gaussians or fewer,
    ignored), repeated down to level 0. With ``pass_through`` (ours), a cluster none of whose
    children scores higher, but whose only child holds all of it but ``min_child_fraction``, is the
    same set of Gaussians one level down: the search looks through it, comparing its children with
    the cluster's score, and ends at the cluster when none is higher.

    With ``split = (drop, share)``, drop > 0 (ours, ``query.split_drop`` / ``query.split_share``),
    a cluster none of whose children scores higher, but whose children with a feature (a non-zero
    row of ``features``, per level; every cluster when None) holding at least ``share`` of its Gaussians score ``drop``
    or more below it, is a mixture: it is replaced by its children scoring within ``margin`` of it
    (when there are any), and the search goes on from them.
    """
    out, stack = [], [(level, cluster, level, cluster, float(scores[level][cluster]))]
    while stack:
        lv, c, olv, oc, ref = stack.pop()
        if lv == 0:
            out.append((olv, oc))
            continue
        ch = kids[lv - 1][c] if c < len(kids[lv - 1]) else np.zeros(0, np.int64)
        ch = ch[(sizes[lv - 1][ch] >= min_child_fraction * sizes[lv][c]) & (sizes[lv - 1][ch] > min_size)]
        better = ch[scores[lv - 1][ch] > ref + margin]
        if not better.size and split[0] > 0:
            better = _split_children(ch, scores[lv - 1], sizes[lv - 1], sizes[lv][c], ref, margin, split,
                                     None if features is None else features[lv - 1])
        if better.size:
            stack.extend((lv - 1, int(k), lv - 1, int(k), float(scores[lv - 1][k])) for k in better[::-1])
        elif pass_through and ch.size == 1 and sizes[lv - 1][ch[0]] >= (1.0 - min_child_fraction) * sizes[lv][c]:
            stack.append((lv - 1, int(ch[0]), olv, oc, ref))
        else:
            out.append((olv, oc))
    return out


def _split_children(ch, scores, sizes, size, ref: float, margin: float, split: tuple[float, float], features) -> np.ndarray:
    """The children of a mixed cluster that stand for it (see :func:`descend`), or none."""
    drop, share = split
    low = ch[scores[ch] <= ref - drop]
    if features is not None and low.size:  # a zero row is a cluster no view labelled: it says nothing
        low = low[np.any(np.asarray(features[low]) != 0, axis=1)]
    same = ch[scores[ch] >= ref - margin]
    if same.size and low.size and sizes[low].sum() >= share * size:
        return same
    return ch[:0]


def largest_drop_cut(sorted_scores: np.ndarray) -> int:
    """How many of the descending scores to keep: those before the largest consecutive drop.

    With one score, 1; with none, 0. On equal largest drops the FIRST one cuts (fewest kept).
    When all scores are equal (largest drop 0) every one is kept.

    >>> largest_drop_cut(np.array([0.9, 0.88, 0.5, 0.45]))
    2
    """
    n = sorted_scores.shape[0]
    if n <= 1:
        return n
    drops = sorted_scores[:-1] - sorted_scores[1:]
    if not np.any(drops > 0):
        return n
    return int(np.argmax(drops)) + 1


def joint_score(log_relation: float, subject_gap: float, object_gap: float, margin: float) -> float:
    """Log-score of a (subject, object) pair for ``triplet_rank='relation'`` (ours).

    ``log_relation + (subject_gap + object_gap) / margin``. ``log_relation`` is the log of the
    relation's probability (per-edge softmax over the predicate vocabulary), or without a
    vocabulary the cosine over the temperature (the same softmax's unnormalised logit); the gaps
    are the candidates' text scores minus the best candidate's (≤ 0), so a gap of one ``margin``
    (``query.text_tau``, 0.05) costs a factor e. A clearly better related pair can thus take a
    subject the plain text ranks second, and between equally related pairs the text decides.
    """
    return float(log_relation + (subject_gap + object_gap) / margin)


def next_root_score(top_scores: np.ndarray, top_sizes: np.ndarray, min_root: float, roots) -> float | None:
    """The best top-level score among clusters of more than ``min_root`` Gaussians other than
    ``roots`` (the candidates' top-level ancestors); None when there is none."""
    s = np.asarray(top_scores, np.float64).copy()
    s[np.asarray(top_sizes) <= min_root] = -np.inf
    s[np.asarray(sorted(roots), np.int64)] = -np.inf
    best = float(s.max()) if s.size else -np.inf
    return best if np.isfinite(best) else None


def cut_with_next_root(sorted_scores: np.ndarray, next_root: float | None) -> int:
    """:func:`largest_drop_cut` over the candidates followed by ``next_root``, the best root left
    out of them (ours, ``query.drop_next_root``, docs/evaluation.md): near-equal candidates that
    fill the ``keep_roots`` cap, five pieces of one ceiling, are all kept when the next root scores
    far below them, instead of cutting at the largest of their small gaps.

    >>> cut_with_next_root(np.array([0.950, 0.948, 0.944, 0.943, 0.942]), 0.59)
    5
    >>> cut_with_next_root(np.array([0.950, 0.948, 0.944, 0.943, 0.942]), None)
    2
    """
    n = len(sorted_scores)
    if next_root is None or n < 2 or not next_root < sorted_scores[-1]:
        return largest_drop_cut(sorted_scores)
    return min(largest_drop_cut(np.append(sorted_scores, next_root)), n)
