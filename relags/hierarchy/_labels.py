"""Per-view mask labels of Gaussians from traced random codes (ALGORITHMS.md §3b, §3d).

Each SAM mask of a view gets a random unit code in R^Dc and unmasked pixels a background code;
the rasteriser's trace Σ_pixels w·code per Gaussian, normalised, picks the code of highest cosine.
A Gaussian is labelled with that mask when the cosine exceeds τ and the winner is not the
background. Only a (K+1)-wide cosine block of a chunk of Gaussians is ever held: never a dense
masks × Gaussians matrix.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Float, Int

_CHUNK = 1 << 15


def random_codes(n_masks: int, dim: int, seed: int, view: int, level: int) -> Float[np.ndarray, "K1 Dc"]:
    """(n_masks + 1, dim) float32 unit codes, the last one the background; seeded per (view, level)."""
    rng = np.random.default_rng([int(seed), int(view), int(level)])
    c = rng.standard_normal((n_masks + 1, dim))
    c /= np.linalg.norm(c, axis=1, keepdims=True)
    return c.astype(np.float32)


def label_map(local: Int[np.ndarray, "H W"], n_masks: int, offset: int) -> Int[np.ndarray, "H W"]:
    """(H, W) int32 codebook indices: mask k → offset + k, unmasked → offset + n_masks (background)."""
    return np.where(local >= 0, local + offset, offset + n_masks).astype(np.int32)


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
        Labels 0..K−1, or −1 where unreached, the cosine is ≤ tau or the background wins.
    """
    n = trace.shape[0]
    k = codes.shape[0] - 1
    out = np.full(n, -1, np.int32)
    idx = np.flatnonzero(reached)
    ct = np.ascontiguousarray(codes.T, dtype=np.float32)  # [Dc, K+1]
    for lo in range(0, idx.size, _CHUNK):
        sel = idx[lo : lo + _CHUNK]
        t = trace[sel].astype(np.float32)
        norm = np.linalg.norm(t, axis=1)
        cos = t @ ct  # [chunk, K+1]
        best = np.argmax(cos, axis=1)
        bc = cos[np.arange(sel.size), best] / np.maximum(norm, 1e-30)
        ok = (bc > tau) & (best < k) & (norm > 0)
        out[sel[ok]] = best[ok].astype(np.int32)
    return out
