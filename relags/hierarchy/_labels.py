"""Per-view mask labels of Gaussians from traced random codes (ALGORITHMS.md §3b, §3d).

Each SAM mask of a view gets a random unit code in R^Dc and unmasked pixels a background code;
the rasteriser's trace Σ_pixels w·code per Gaussian, normalised, picks the code of highest cosine.
A Gaussian is labelled with that mask when the cosine exceeds τ and the winner is not the
background. A compiled kernel scores one Gaussian at a time against the K + 1 codes: never a
dense masks × Gaussians matrix.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from jaxtyping import Float, Int


def random_codes(n_masks: int, dim: int, seed: int, view: int, level: int) -> Float[np.ndarray, "K1 Dc"]:
    """(n_masks + 1, dim) float32 unit codes, the last one the background; seeded per (view, level)."""
    rng = np.random.default_rng([int(seed), int(view), int(level)])
    c = rng.standard_normal((n_masks + 1, dim))
    c /= np.linalg.norm(c, axis=1, keepdims=True)
    return c.astype(np.float32)


def label_map(local: Int[np.ndarray, "H W"], n_masks: int, offset: int) -> Int[np.ndarray, "H W"]:
    """(H, W) int32 codebook indices: mask k → offset + k, unmasked → offset + n_masks (background)."""
    return np.where(local >= 0, local + offset, offset + n_masks).astype(np.int32)


_BLOCK = 256
"""Gaussians per parallel work item of the labelling kernel."""


@nb.njit(parallel=True, fastmath=True, cache=True)
def _assign(trace, codes_t, idx, tau, out):  # pragma: no cover - compiled
    dc, k1 = codes_t.shape
    n_chunks = (idx.size + _BLOCK - 1) // _BLOCK
    for b in nb.prange(n_chunks):
        acc = np.empty(k1, np.float64)
        for q in range(b * _BLOCK, min(idx.size, (b + 1) * _BLOCK)):
            i = idx[q]
            nrm2 = 0.0
            acc[:] = 0.0
            for d in range(dc):
                t = np.float64(trace[i, d])
                nrm2 += t * t
                for c in range(k1):  # contiguous over codes: vectorises
                    acc[c] += t * codes_t[d, c]
            if nrm2 <= 0.0:
                continue
            best = 0
            for c in range(1, k1):
                if acc[c] > acc[best]:
                    best = c
            if best < k1 - 1 and acc[best] > tau * np.sqrt(nrm2):
                out[i] = best



def assign_labels(
    trace: Float[np.ndarray, "N Dc"], codes: Float[np.ndarray, "K1 Dc"], reached: np.ndarray, tau: float
) -> Int[np.ndarray, "N"]:
    """(N,) int32 mask label per Gaussian (−1 = none) from its traced code sum.

    Args:
        trace: (N, Dc) Σ w·code per Gaussian for one level.
        codes: (K + 1, Dc) unit codes, background last.
        reached: (N,) bool, Gaussians that reached at least one pixel.
        tau: the cosine must be > tau.

    Returns:
        Labels 0..K−1, or −1 where unreached, the cosine is ≤ tau or the background wins (the
        first of equal cosines wins).
    """
    out = np.full(trace.shape[0], -1, np.int32)
    idx = np.flatnonzero(reached).astype(np.int64)
    codes_t = np.ascontiguousarray(codes.T, dtype=np.float64)  # [Dc, K+1]
    _assign(np.ascontiguousarray(trace, dtype=np.float32), codes_t, idx, float(tau), out)
    return out
