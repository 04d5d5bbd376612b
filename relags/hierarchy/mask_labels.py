"""Per-view mask labels of Gaussians from traced random codes (ALGORITHMS.md §3b, §3d).

Each SAM mask of a view gets a random unit code in R^Dc and unmasked pixels a background code;
the rasteriser's trace Σ_pixels w·code per Gaussian, normalised, picks the code of highest cosine.
A Gaussian is labelled with that mask when the cosine exceeds τ and the winner is not the
background. A compiled kernel scores only the reached Gaussians, a chunk at a time, against the
K + 1 codes: never a dense masks × Gaussians matrix, and nothing N-sized per view.

The scores come from a float32 matrix product per chunk; a Gaussian whose decision lies within
the float32 error bound of a tie or of τ is rescored in float64 (products of the float32 values,
as the previous per-Gaussian float64 loop did), so the labels are those of the float64 loop
(``tests/reference/hierarchy_graph.py: labels_loop``), not of float32 rounding.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from jaxtyping import Float, Int
from threadpoolctl import ThreadpoolController

_CONTROLLER = None


def _one_blas_thread():
    """Context that limits BLAS to one thread: the kernel's parallel chunks each call it."""
    global _CONTROLLER
    if _CONTROLLER is None:
        _CONTROLLER = ThreadpoolController()
    return _CONTROLLER.limit(limits=1, user_api="blas")


def random_codes(n_masks: int, dim: int, seed: int, view: int, level: int) -> Float[np.ndarray, "K1 Dc"]:
    """(n_masks + 1, dim) float32 unit codes, the last one the background; seeded per (view, level)."""
    rng = np.random.default_rng([int(seed), int(view), int(level)])
    c = rng.standard_normal((n_masks + 1, dim))
    c /= np.linalg.norm(c, axis=1, keepdims=True)
    return c.astype(np.float32)


def label_map(local: Int[np.ndarray, "H W"], n_masks: int, offset: int) -> Int[np.ndarray, "H W"]:
    """(H, W) int32 codebook indices: mask k → offset + k, unmasked → offset + n_masks (background)."""
    return np.where(local >= 0, local + offset, offset + n_masks).astype(np.int32)


CHUNK = 1024
"""Gaussians per parallel work item of the labelling kernel."""

_TIE = 4e-6
"""Margin, relative to |trace|, that covers the float32 scoring error (≤ γ_Dc·|t|·|c| ≈ Dc·2⁻²⁴·|t|
= 1.2e-6 |t| for Dc = 20 unit codes; raised for larger Dc): scores this close to the best one or to
the threshold are recomputed in float64."""


@nb.njit(parallel=True, fastmath=True, cache=True)
def assign_idx(trace, codes32, idx, tau, tie, out, n_exact):  # pragma: no cover - compiled
    """out[q] = label of Gaussian idx[q] (out pre-filled with −1); n_exact[chunk] counts rechecks.

    Per chunk of Gaussians, all K + 1 scores come from one float32 matrix product (codes × traces);
    each Gaussian's decision is taken from them only when it is certain: its best score is the
    only one within 2·margin of the best and clears the threshold by the margin (or misses it by
    the margin). Otherwise the candidate scores are recomputed exactly as dot products of the
    float32 values in float64, the first of the highest winning, as the plain loop does.
    """
    k1, dc = codes32.shape
    n = idx.size
    n_chunks = (n + CHUNK - 1) // CHUNK
    for b in nb.prange(n_chunks):
        s0 = b * CHUNK
        m = min(n, s0 + CHUNK) - s0
        tt = np.empty((dc, m), np.float32)
        nrm = np.empty(m, np.float64)
        for q in range(m):
            i = idx[s0 + q]
            s = 0.0
            for d in range(dc):
                t = trace[i, d]
                tt[d, q] = t
                s += np.float64(t) * np.float64(t)
            nrm[q] = np.sqrt(s)
        sc = np.dot(codes32, tt)  # (K + 1, m) float32 scores
        best = sc[0].copy()
        for c in range(1, k1):
            row = sc[c]
            for q in range(m):  # contiguous over Gaussians: vectorises
                v = row[q]
                best[q] = v if v > best[q] else best[q]
        lo = np.empty(m, np.float32)
        for q in range(m):
            lo[q] = best[q] - 2.0 * tie * nrm[q]
        n_near = np.zeros(m, np.int32)
        first = np.full(m, -1, np.int32)
        for c in range(k1):
            row = sc[c]
            for q in range(m):
                hit = row[q] >= lo[q]
                n_near[q] += 1 if hit else 0
                if hit and first[q] < 0:
                    first[q] = c
        for q in range(m):
            nr = nrm[q]
            if nr <= 0.0:
                continue
            thr = tau * nr
            margin = tie * nr
            if nr > 1e-30:  # far from float32 underflow: the bound holds
                if best[q] < thr - margin:
                    continue
                if n_near[q] == 1 and best[q] > thr + margin:
                    if first[q] < k1 - 1:
                        out[s0 + q] = first[q]
                    continue
            n_exact[b] += 1
            bc = -1
            bx = 0.0
            for c in range(k1):
                if sc[c, q] >= lo[q] or nr <= 1e-30:
                    acc = 0.0
                    for d in range(dc):
                        acc += np.float64(tt[d, q]) * np.float64(codes32[c, d])
                    if bc < 0 or acc > bx:
                        bc = c
                        bx = acc
            if bc < k1 - 1 and bx > thr:
                out[s0 + q] = bc


def assign_labels_idx(
    trace: Float[np.ndarray, "N Dc"], codes: Float[np.ndarray, "K1 Dc"], idx: Int[np.ndarray, "n"], tau: float
) -> Int[np.ndarray, "n"]:
    """(n,) int32 mask label of the Gaussians ``idx`` (−1 = none) from their traced code sums.

    Only the rows ``idx`` of ``trace`` are read: a view costs O(reached · Dc · (K + 1)), with no
    N-sized temporary.

    Args:
        trace: (N, Dc) Σ w·code per Gaussian for one level (float32; other dtypes are converted).
        codes: (K + 1, Dc) unit codes, background last.
        idx: (n,) indices of the Gaussians to label (those that reached a pixel).
        tau: the cosine must be > tau.

    Returns:
        Labels 0..K−1, or −1 where the trace is zero, the cosine is ≤ tau or the background wins
        (the first of equal cosines wins).
    """
    idx = np.ascontiguousarray(idx, dtype=np.int64)
    out = np.full(idx.size, -1, np.int32)
    if idx.size == 0 or codes.shape[0] == 0:
        return out
    tr = trace if (trace.dtype == np.float32 and trace.flags.c_contiguous) else np.ascontiguousarray(trace, np.float32)
    n_exact = np.zeros((idx.size + CHUNK - 1) // CHUNK, np.int64)
    with _one_blas_thread():
        tie = max(_TIE, 3.0 * codes.shape[1] * 2.0**-24)
        assign_idx(tr, np.ascontiguousarray(codes, dtype=np.float32), idx, float(tau), tie, out, n_exact)
    return out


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
    idx = np.flatnonzero(reached)
    out[idx] = assign_labels_idx(trace, codes, idx, tau)
    return out
