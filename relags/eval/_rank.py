"""Ranks with a stated tie rule, shared by every recall metric.

Tie rule (``ties="pessimistic"``, the default everywhere in :mod:`relags.eval`): the rank of a
score is the number of competing scores that are greater than OR EQUAL to it, itself included:
``rank = #{j : s_j >= s}``. Equal scores therefore all share the worst of their positions, so a
degenerate predictor (all scores equal, e.g. a cluster that was never seen and has a zero
feature) earns no recall at K < C. ``ties="optimistic"`` uses ``1 + #{j : s_j > s}`` instead.
Non-finite scores (NaN) mark an unmatched item: they never rank within any K.
"""

from __future__ import annotations

import numpy as np

TIES = ("pessimistic", "optimistic")


def rank_of(scores: np.ndarray, target: np.ndarray, ties: str = "pessimistic") -> np.ndarray:
    """Rank (1 = best) of ``scores[i, target[i]]`` within row i.

    Args:
        scores: (M, C) float scores, higher is better.
        target: (M,) int column index per row.
        ties: ``"pessimistic"`` (#{s_j >= s}) or ``"optimistic"`` (1 + #{s_j > s}).

    Returns:
        (M,) int64 ranks; rows whose target score is NaN get rank C + 1 (never a hit).

    >>> rank_of(np.array([[0.2, 0.5, 0.5]]), np.array([1])).tolist()
    [2]
    >>> rank_of(np.array([[0.2, 0.5, 0.5]]), np.array([1]), ties="optimistic").tolist()
    [1]
    """
    if ties not in TIES:
        raise ValueError(f"ties must be one of {TIES}, got {ties!r}")
    scores = np.asarray(scores, dtype=np.float64)
    m, c = scores.shape
    target = np.asarray(target, dtype=np.int64)
    s = scores[np.arange(m), target][:, None]  # [M, 1]
    # NaN competitors compare False, so they never push a finite score down.
    if ties == "pessimistic":
        rank = (scores >= s).sum(axis=1)
    else:
        rank = 1 + (scores > s).sum(axis=1)
    rank = rank.astype(np.int64)
    rank[~np.isfinite(s[:, 0])] = c + 1
    return rank


def flat_rank(scores: np.ndarray, ties: str = "pessimistic") -> np.ndarray:
    """Rank (1 = best) of every element of a 1-D score array among all of them (same tie rule).

    Args:
        scores: (n,) float scores; NaN ranks last (n + 1).

    Returns:
        (n,) int64 ranks.

    >>> flat_rank(np.array([0.1, 0.9, 0.9])).tolist()
    [3, 2, 2]
    """
    if ties not in TIES:
        raise ValueError(f"ties must be one of {TIES}, got {ties!r}")
    s = np.asarray(scores, dtype=np.float64)
    n = s.shape[0]
    finite = np.isfinite(s)
    srt = np.sort(s[finite])  # ascending
    if ties == "pessimistic":
        # number of finite values >= s  = n_f - (number < s)
        rank = srt.shape[0] - np.searchsorted(srt, s, side="left")
    else:
        rank = 1 + srt.shape[0] - np.searchsorted(srt, s, side="right")
    rank = rank.astype(np.int64)
    rank[~finite] = n + 1
    return rank
