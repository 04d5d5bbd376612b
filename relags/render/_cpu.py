"""The numba CPU rasteriser: tile binning and front-to-back blending, parallel over 16×16 tiles.

Per-pixel outputs (colour, transmittance, dominant id/weight) belong to one tile and are written
race-free. Per-Gaussian outputs are accumulated per (tile, Gaussian) PAIR — one slot per entry of the
tile lists — and reduced per Gaussian afterwards (parallel over Gaussians, through the CSR map
Gaussian → its pairs), so no two threads ever write the same slot. The trace needs S·Dc floats per
pair, so it is computed over chunks of tiles whose pair count keeps that buffer bounded.

Gaussians are addressed by DEPTH RANK j (position in the depth order) inside the kernels: their data
is packed in that order (:func:`pack`), tile lists hold ranks, and the caller maps ranks back to
indices (``order[j]``).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

TILE = 16
ALPHA_MIN = 1.0 / 255.0
ALPHA_MAX = 0.99
T_MIN = 1e-4
KIND_3DGS = 0
KIND_2DGS = 1


@nb.njit(parallel=True, cache=True)
def bin_tiles(rect_s, ntx, nty, n_blocks=16):
    """Tile lists in depth order: a parallel counting sort of the (tile, Gaussian) pairs by tile.

    The depth-sorted Gaussians are cut into ``n_blocks`` consecutive blocks; each block counts its
    pairs per tile, and fills its own slots (after those of earlier blocks), so the result is the
    same as a serial pass in depth order.

    Args:
        rect_s: (G, 4) int32 inclusive footprints (u0, u1, v0, v1) of the un-culled Gaussians in
            depth order (j = depth rank).

    Returns:
        tile_off (ntx·nty + 1,) int64 offsets into tile_list (P,) int32 depth ranks;
        gptr (G + 1,) int64 and gpairs (P,) int64: the pair slots of rank j are
        gpairs[gptr[j]:gptr[j + 1]], in increasing tile order.
    """
    n_tiles = ntx * nty
    G = rect_s.shape[0]
    tr = np.empty((G, 4), np.int32)  # tile ranges
    cnt = np.empty(G, np.int64)
    for j in nb.prange(G):
        tr[j, 0], tr[j, 1] = rect_s[j, 0] // TILE, rect_s[j, 1] // TILE
        tr[j, 2], tr[j, 3] = rect_s[j, 2] // TILE, rect_s[j, 3] // TILE
        cnt[j] = (tr[j, 1] - tr[j, 0] + 1) * (tr[j, 3] - tr[j, 2] + 1)
    gptr = np.zeros(G + 1, np.int64)
    gptr[1:] = np.cumsum(cnt)
    n_blocks = max(1, min(n_blocks, G))
    bounds = np.linspace(0, G, n_blocks + 1).astype(np.int64)
    block_counts = np.zeros((n_blocks, n_tiles), np.int64)
    for b in nb.prange(n_blocks):
        for j in range(bounds[b], bounds[b + 1]):
            for ty in range(tr[j, 2], tr[j, 3] + 1):
                for tx in range(tr[j, 0], tr[j, 1] + 1):
                    block_counts[b, ty * ntx + tx] += 1
    tile_off = np.zeros(n_tiles + 1, np.int64)
    tile_off[1:] = np.cumsum(block_counts.sum(axis=0))
    cursor = np.empty((n_blocks, n_tiles), np.int64)
    cursor[0] = tile_off[:-1]
    for b in range(1, n_blocks):
        cursor[b] = cursor[b - 1] + block_counts[b - 1]
    n_pairs = tile_off[-1]
    tile_list = np.empty(n_pairs, np.int32)
    gpairs = np.empty(n_pairs, np.int64)
    for b in nb.prange(n_blocks):
        for j in range(bounds[b], bounds[b + 1]):
            q = gptr[j]
            for ty in range(tr[j, 2], tr[j, 3] + 1):
                for tx in range(tr[j, 0], tr[j, 1] + 1):
                    t = ty * ntx + tx
                    pos = cursor[b, t]
                    tile_list[pos] = j
                    gpairs[q] = pos
                    q += 1
                    cursor[b, t] = pos + 1
    return tile_off, tile_list, gptr, gpairs


PACK = 13
"""Columns of the packed per-Gaussian record: mx, my, params[0..8], o, lo."""


@nb.njit(parallel=True, cache=True)
def pack(order, mean2d, params, opac, rect, colors):
    """Gather what the blending reads into depth-ordered, contiguous records.

    Tiles then read their splats by increasing depth rank from one (G, 13) float64 table instead of
    five scattered arrays (a cache miss each). lo = log(1/(255·o)) − 1e-3 is the exponent below
    which α < 1/255 (−inf where o < 1/255: never blended).

    Returns:
        packed (G, 13) float64, rect_s (G, 4) int32, colors_s (G, 3) float32 (empty if colors is).
    """
    G = order.shape[0]
    packed = np.empty((G, PACK))
    rect_s = np.empty((G, 4), np.int32)
    colors_s = np.empty((G if colors.shape[0] else 0, 3), np.float32)
    for j in nb.prange(G):
        g = order[j]
        packed[j, 0], packed[j, 1] = mean2d[g, 0], mean2d[g, 1]
        for q in range(9):
            packed[j, 2 + q] = params[g, q]
        o = np.float64(opac[g])
        packed[j, 11] = o
        packed[j, 12] = math.log(ALPHA_MIN / o) - 1e-3 if o >= ALPHA_MIN else np.inf
        for q in range(4):
            rect_s[j, q] = rect[g, q]
        if colors.shape[0]:
            for c in range(3):
                colors_s[j, c] = colors[g, c]
    return packed, rect_s, colors_s


@nb.njit(inline="always", cache=True)
def _span_3dgs(dy, a, b, c, lo):
    """The dx interval of one pixel row where power = −½(a dx² + 2b dx dy + c dy²) ≥ lo can hold.

    Solves a dx² + 2b dy dx + (c dy² + 2 lo) ≤ 0; empty (1, 0) when the row misses the ellipse.
    """
    disc = (b * dy) * (b * dy) - a * (c * dy * dy + 2.0 * lo)
    if disc < 0.0:
        return 1.0, 0.0
    sq = math.sqrt(disc)
    return (-b * dy - sq) / a, (-b * dy + sq) / a


@nb.njit(parallel=True, cache=True)
def raster_tiles(
    t_begin, t_end, tile_off, tile_list, ntx, width, height, kind, near,
    packed, rect, colors,
    do_color, do_dom, do_max, do_trace, labels, codes,
    out_color, out_T, out_dom, out_domw, pair_max, pair_count, pair_trace,
):  # fmt: skip
    """Blend tiles t_begin..t_end−1 front to back (ALGORITHMS.md §1).

    Per pixel it writes out_color (H, W, 3) (without background), out_T (H, W) final transmittance,
    out_dom (depth RANK, −1 none) and out_domw (H, W) first strict argmax of w; per pair slot k: pair_max[k] max w,
    pair_count[k] pixels with w > 0 and pair_trace[k − tile_off[t_begin], s, :] Σ w·codes[labels[s]].

    Work saved without changing results (every pixel that may blend is still tested exactly):
    a splat with o < 1/255 is skipped (α ≤ o); below the exponent lo = log(1/(255·o)) − 1e-3 α is
    provably < 1/255, so 3DGS rows are cut to the span where the exponent can reach lo and 2DGS
    pixels beyond ρ > −2·lo skip the exponential. Along a 3DGS row the exponent is quadratic in u,
    so exp(power) advances by two multiplications per pixel (forward differences); along a 2DGS row
    the ray–plane cross product is linear in u and advances by additions.
    """
    S = labels.shape[0]
    Dc = codes.shape[1]
    base = tile_off[t_begin]
    for t in nb.prange(t_begin, t_end):
        k0, k1 = tile_off[t], tile_off[t + 1]
        tx, ty = t % ntx, t // ntx
        x0, y0 = tx * TILE, ty * TILE
        x1, y1 = min(x0 + TILE, width), min(y0 + TILE, height)
        n_pix = (x1 - x0) * (y1 - y0)
        T = np.ones(TILE * TILE)
        done = np.zeros(TILE * TILE, np.bool_)
        col = np.zeros((TILE * TILE, 3))
        bestw = np.zeros(TILE * TILE)
        best = np.full(TILE * TILE, -1, np.int32)
        n_done = 0
        for k in range(k0, k1):
            if n_done == n_pix:
                break
            g = tile_list[k]  # depth rank: rows of packed / rect / colors
            o, lo = packed[g, 11], packed[g, 12]
            if lo == np.inf:  # o < 1/255: α ≤ o is never blended
                continue
            mx, my = packed[g, 0], packed[g, 1]
            m0, m1, m2 = packed[g, 2], packed[g, 3], packed[g, 4]
            m3, m4, m5 = packed[g, 5], packed[g, 6], packed[g, 7]
            m6, m7, m8 = packed[g, 8], packed[g, 9], packed[g, 10]
            q = math.exp(-m0) if kind == KIND_3DGS else 0.0  # 3DGS: ratio of successive first differences
            u0, u1 = max(rect[g, 0], x0), min(rect[g, 1], x1 - 1)
            v0, v1 = max(rect[g, 2], y0), min(rect[g, 3], y1 - 1)
            mw = 0.0
            cnt = 0
            for v in range(v0, v1 + 1):
                y = v + 0.5
                dy = y - my
                ua, ub = u0, u1
                gval = 0.0
                ratio = 0.0
                p0 = p1 = p2 = d0 = d1 = d2 = 0.0
                if kind == KIND_3DGS:
                    s0, s1 = _span_3dgs(dy, m0, m1, m2, lo)
                    if s0 > s1:
                        continue
                    ua = max(ua, math.ceil(mx + s0 - 0.5))
                    ub = min(ub, math.floor(mx + s1 - 0.5))
                    if ua > ub:
                        continue
                    dx = ua + 0.5 - mx
                    gval = o * math.exp(-0.5 * (m0 * dx * dx + m2 * dy * dy) - m1 * dx * dy)
                    ratio = math.exp(-0.5 * m0 * (2.0 * dx + 1.0) - m1 * dy)
                else:
                    # planes (x·M2 − M0) and (y·M2 − M1); their cross product p is linear in x
                    x = ua + 0.5
                    h0, h1, h2 = x * m6 - m0, x * m7 - m1, x * m8 - m2
                    k0_, k1_, k2_ = y * m6 - m3, y * m7 - m4, y * m8 - m5
                    p0 = h1 * k2_ - h2 * k1_
                    p1 = h2 * k0_ - h0 * k2_
                    p2 = h0 * k1_ - h1 * k0_
                    d0 = m7 * k2_ - m8 * k1_
                    d1 = m8 * k0_ - m6 * k2_
                    d2 = m6 * k1_ - m7 * k0_
                for u in range(ua, ub + 1):
                    p = (v - y0) * TILE + (u - x0)
                    if kind == KIND_3DGS:
                        alpha = min(ALPHA_MAX, gval)
                        gval *= ratio
                        ratio *= q
                    else:
                        dx = u + 0.5 - mx
                        rho = 2.0 * (dx * dx + dy * dy)
                        depth = m8  # the centre's depth where the screen-space low-pass wins (as 2DGS)
                        if p2 != 0.0:
                            inv = 1.0 / p2
                            us = p0 * inv
                            vs = p1 * inv
                            rho3d = us * us + vs * vs
                            if rho3d <= rho:
                                rho = rho3d
                                depth = m6 * us + m7 * vs + m8
                        p0 += d0
                        p1 += d1
                        p2 += d2
                        if depth < near or -0.5 * rho < lo:
                            continue
                        alpha = min(ALPHA_MAX, o * math.exp(-0.5 * rho))
                    if done[p] or alpha < ALPHA_MIN:
                        continue
                    t_next = T[p] * (1.0 - alpha)
                    if t_next < T_MIN:
                        done[p] = True
                        n_done += 1
                        continue
                    w = alpha * T[p]
                    T[p] = t_next
                    if do_color:
                        col[p, 0] += w * colors[g, 0]
                        col[p, 1] += w * colors[g, 1]
                        col[p, 2] += w * colors[g, 2]
                    if do_dom and w > bestw[p]:
                        bestw[p] = w
                        best[p] = g
                    mw = max(mw, w)
                    cnt += 1
                    if do_trace:
                        for s in range(S):
                            lab = labels[s, v, u]
                            if lab >= 0:
                                for d in range(Dc):
                                    pair_trace[k - base, s, d] += w * codes[lab, d]
            if do_max:
                pair_max[k] = mw
            if do_trace:
                pair_count[k] = cnt
        for v in range(y0, y1):
            for u in range(x0, x1):
                p = (v - y0) * TILE + (u - x0)
                out_T[v, u] = T[p]
                if do_color:
                    out_color[v, u, 0] = col[p, 0]
                    out_color[v, u, 1] = col[p, 1]
                    out_color[v, u, 2] = col[p, 2]
                if do_dom:
                    out_dom[v, u] = best[p]
                    out_domw[v, u] = bestw[p]


@nb.njit(parallel=True, cache=True)
def reduce_max(order, gptr, gpairs, pair_max, n):
    """(n,) float32 per-Gaussian max over its pair slots (0 for Gaussians in no tile)."""
    out = np.zeros(n, np.float32)
    for j in nb.prange(order.shape[0]):
        m = 0.0
        for q in range(gptr[j], gptr[j + 1]):
            m = max(m, pair_max[gpairs[q]])
        out[order[j]] = m
    return out


@nb.njit(parallel=True, cache=True)
def reduce_count(order, gptr, gpairs, pair_count, n):
    """(n,) int32 per-Gaussian sum of its pair counts."""
    out = np.zeros(n, np.int32)
    for j in nb.prange(order.shape[0]):
        c = 0
        for q in range(gptr[j], gptr[j + 1]):
            c += pair_count[gpairs[q]]
        out[order[j]] = c
    return out


@nb.njit(parallel=True, cache=True)
def reduce_trace_chunk(order, gptr, gpairs, cursor, k_begin, k_end, pair_trace, trace):
    """Add the chunk's pair partial sums (slots k_begin..k_end−1) into trace (S, N, Dc).

    A Gaussian's slots in gpairs increase with the tile index, so ``cursor`` (G,) walks each
    Gaussian's slots forward chunk by chunk.
    """
    S, Dc = trace.shape[0], trace.shape[2]
    for j in nb.prange(order.shape[0]):
        g = order[j]
        q = cursor[j]
        end = gptr[j + 1]
        while q < end and gpairs[q] < k_end:
            k = gpairs[q] - k_begin
            for s in range(S):
                for d in range(Dc):
                    trace[s, g, d] += pair_trace[k, s, d]
            q += 1
        cursor[j] = q
