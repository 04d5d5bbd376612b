"""Plurality votes: each owner's most frequent target, shared by the blind join and the unlabelled rule."""

from __future__ import annotations

import numpy as np
from jaxtyping import Int


def plurality(owner: Int[np.ndarray, "E"], target: Int[np.ndarray, "E"], n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per owner 0..n−1 of the (owner, target) pairs: its most frequent target (ties to the
    lowest id; −1 where it has none), that target's count and the owner's pair count."""
    owner, target = np.asarray(owner, np.int64), np.asarray(target, np.int64)
    best = np.full(n, -1, np.int64)
    cnt = np.zeros(n, np.int64)
    tot = np.bincount(owner, minlength=n)
    if owner.size == 0:
        return best, cnt, tot
    mt = int(target.max()) + 1
    key, c = np.unique(owner * mt + target, return_counts=True)
    ko, kt = key // mt, key % mt
    order = np.lexsort((kt, -c, ko))
    first = order[np.r_[True, ko[order][1:] != ko[order][:-1]]]
    best[ko[first]], cnt[ko[first]] = kt[first], c[first]
    return best, cnt, tot
