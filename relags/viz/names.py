"""Display names for clusters: the vocabulary class whose text embedding is closest to the feature."""

from __future__ import annotations

from typing import Sequence

import numpy as np

UNSEEN = "?"
"""Name of a cluster whose feature is zero (never seen in any view)."""


def best_names(
    features: np.ndarray, vocab_embeddings: np.ndarray, vocabulary: Sequence[str]
) -> tuple[list[str], np.ndarray]:
    """The best class name of every cluster by cosine similarity.

    Args:
        features: (M, D) cluster features (zero rows: never seen).
        vocab_embeddings: (C, D) text embeddings of ``vocabulary``.
        vocabulary: C class names.

    Returns:
        M names (``"?"`` for zero features) and (M,) float64 cosine scores (NaN for zero features).

    >>> best_names(np.array([[0.0, 2.0], [0.0, 0.0]]), np.eye(2), ["a", "b"])[0]
    ['b', '?']
    """
    f = np.asarray(features, np.float64)
    t = np.asarray(vocab_embeddings, np.float64)
    if f.ndim != 2 or t.ndim != 2 or f.shape[1] != t.shape[1] or t.shape[0] != len(vocabulary):
        raise ValueError(f"expected features (M, D) and embeddings ({len(vocabulary)}, D), got {f.shape} and {t.shape}")
    fn = np.linalg.norm(f, axis=1)
    tn = np.maximum(np.linalg.norm(t, axis=1), 1e-12)
    sims = (f / np.maximum(fn, 1e-12)[:, None]) @ (t / tn[:, None]).T  # [M, C]
    seen = fn > 0
    if t.shape[0] == 0:
        return [UNSEEN] * f.shape[0], np.full(f.shape[0], np.nan)
    best = np.argmax(sims, axis=1)
    scores = np.where(seen, sims[np.arange(f.shape[0]), best], np.nan)
    names = [str(vocabulary[b]) if s else UNSEEN for b, s in zip(best, seen)]
    return names, scores


def cluster_names(
    features: Sequence[np.ndarray], vocabulary: Sequence[str], encoder
) -> dict[tuple[int, int], str]:
    """(level, cluster) → best class name for every level (1-based) of L feature arrays.

    Args:
        features: L arrays (M_l, D), level 1 first.
        vocabulary: class names.
        encoder: a :class:`relags.encoders.TextEncoder` (``encode(texts) -> (n, D)``).
    """
    emb = np.asarray(encoder.encode(list(vocabulary)), np.float32)
    out: dict[tuple[int, int], str] = {}
    for lv, f in enumerate(features, start=1):
        names, _ = best_names(f, emb, vocabulary)
        out.update({(lv, c): n for c, n in enumerate(names)})
    return out
