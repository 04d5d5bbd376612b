"""The numba CPU rasteriser: tile binning and front-to-back blending, parallel over 16×16 tiles.

One view goes through three parallel passes and no global sort:

1. ``_project.setup_*`` (parallel over Gaussians): depth, culling, footprint rectangle and a
   per-Gaussian record (screen centre, conic or ray–splat matrix, opacity, the α cut-off exponent,
   and the SH colour when colour is asked), in INDEX order.
2. :func:`make_keys`, one numpy sort of the N 64-bit keys (orderable bits of the float32 depth
   << 32 | index: sorting them is exactly "by float32 view depth, ties by index", ALGORITHMS.md §1;
   no argsort, no gather of the records into depth order), then :func:`count_tiles` /
   :func:`fill_tiles` (parallel over blocks of depth ranks): a counting sort of the (tile, Gaussian)
   pairs by tile, each pair holding its key, so every tile list is in depth order.
3. :func:`raster_tiles` (parallel over tiles): front-to-back blending.

Per-pixel outputs (colour, transmittance, dominant id/weight) belong to one tile and are written
race-free. Per-Gaussian outputs are accumulated per (tile, Gaussian) PAIR — one slot per entry of the
tile lists — and reduced per Gaussian afterwards by :func:`reduce_max` & co., where each thread owns
one range of Gaussian indices and scans all pairs, so no two threads ever write the same slot. The
trace needs S·Dc floats per pair, so it is computed over chunks of tiles whose pair count keeps that
buffer bounded.

The kernels here, in ``_project`` and in ``_sh`` compile with numpy's error model: no Python
ZeroDivisionError checks, which keep values out of registers in the hot loops (about 15–35 % of the
blending time). Every division is by a quantity already tested non-zero (conic a > 0 when det > 0,
p2 ≠ 0, norms > 0, ntx ≥ 1, depth > near ≥ 0, which :func:`relags.render.rasterize` checks).
"""

from __future__ import annotations

import functools
import math

import numba as nb
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

TILE = 16
ALPHA_MIN = 1.0 / 255.0
ALPHA_MAX = 0.99
T_MIN = 1e-4
KIND_3DGS = 0
KIND_2DGS = 1
_LOW32 = np.uint64(0xFFFFFFFF)


PREFETCH_AHEAD = 4
"""raster_tiles asks the CPU for the records of the pair this many places ahead in the tile list."""


@intrinsic
def _prefetch_row(typingctx, arr, idx):
    """Hint the CPU to fetch the cache line holding arr[idx, 0] (LLVM ``llvm.prefetch``, read, keep)."""
    sig = types.void(arr, idx)

    def codegen(context, builder, signature, args):
        aryty, idxty = signature.args
        ary = context.make_array(aryty)(context, builder, args[0])
        i = context.cast(builder, args[1], idxty, types.intp)
        zero = ir.Constant(ir.IntType(64), 0)
        ptr = cgutils.get_item_pointer2(
            context, builder, data=ary.data, shape=cgutils.unpack_tuple(builder, ary.shape),
            strides=cgutils.unpack_tuple(builder, ary.strides), layout=aryty.layout,
            inds=[i] + [zero] * (aryty.ndim - 1), wraparound=False, boundscheck=False,
        )  # fmt: skip
        i8p, i32 = ir.IntType(8).as_pointer(), ir.IntType(32)
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32]),
                                            "llvm.prefetch.p0")  # fmt: skip
        builder.call(fn, [builder.bitcast(ptr, i8p), ir.Constant(i32, 0), ir.Constant(i32, 3), ir.Constant(i32, 1)])
        return context.get_dummy_value()

    return sig, codegen


@nb.njit(inline="always", cache=True, error_model="numpy")
def depth_key(dbits: np.uint32, i: int) -> np.uint64:
    """64-bit key ordering like (float32 depth, index): the float's bits made monotone, then the index.

    Positive floats order like their bit patterns; negative ones (possible with near < 0) are
    bit-flipped; −0.0 is taken as +0.0 so that it ties with it.
    """
    b = np.uint64(dbits)
    if b == np.uint64(0x80000000):
        b = np.uint64(0)
    if b & np.uint64(0x80000000):
        b = _LOW32 - b
    else:
        b = b + np.uint64(0x80000000)
    return (b << np.uint64(32)) | np.uint64(i)


@nb.njit(parallel=True, cache=True, error_model="numpy")
def make_keys(rect, dbits, keys):
    """keys[i] = :func:`depth_key` of Gaussian i, 2⁶⁴ − 1 (after every real key) when culled.

    Returns the number of un-culled Gaussians G: after sorting, keys[:G] is the depth order.
    """
    n = rect.shape[0]
    g = 0
    for i in nb.prange(n):
        if rect[i, 0] > rect[i, 1]:
            keys[i] = np.uint64(0xFFFFFFFFFFFFFFFF)
        else:
            keys[i] = depth_key(dbits[i], i)
            g += 1
    return g


@nb.njit(parallel=True, cache=True, error_model="numpy")
def count_tiles(keys, G, rect, ntx, nty, n_blocks, tiles):
    """Pairs per tile for blocks of consecutive depth ranks.

    Args:
        keys: (≥ G,) uint64 sorted keys (:func:`make_keys` then sort); rank j is Gaussian
            keys[j] & 0xFFFFFFFF.
        rect: (N, 4) int32 inclusive footprints (u0, u1, v0, v1).
        tiles: (≥ G,) int64 out: rank j's tile range tx0 | tx1 << 16 | ty0 << 32 | ty1 << 48.

    Returns:
        tile_off (ntx·nty + 1,) int64 offsets of the tile lists; cursor (n_blocks, ntx·nty) int64, where
        block b's pairs of tile t start.
    """
    n_tiles = ntx * nty
    bounds = np.linspace(0, G, n_blocks + 1).astype(np.int64)
    block_counts = np.zeros((n_blocks, n_tiles), np.int64)
    for b in nb.prange(n_blocks):
        for j in range(bounds[b], bounds[b + 1]):
            if j + 8 < bounds[b + 1]:  # rect is read in depth order, i.e. at scattered rows
                _prefetch_row(rect, np.int64(keys[j + 8] & _LOW32))
            g = np.int64(keys[j] & _LOW32)
            tx0, tx1 = rect[g, 0] // TILE, rect[g, 1] // TILE
            ty0, ty1 = rect[g, 2] // TILE, rect[g, 3] // TILE
            tiles[j] = tx0 | (tx1 << 16) | (np.int64(ty0) << 32) | (np.int64(ty1) << 48)
            for ty in range(ty0, ty1 + 1):
                for tx in range(tx0, tx1 + 1):
                    block_counts[b, ty * ntx + tx] += 1
    tile_off = np.zeros(n_tiles + 1, np.int64)
    tile_off[1:] = np.cumsum(block_counts.sum(axis=0))
    cursor = np.empty((n_blocks, n_tiles), np.int64)
    cursor[0] = tile_off[:-1]
    for b in range(1, n_blocks):
        cursor[b] = cursor[b - 1] + block_counts[b - 1]
    return tile_off, cursor


@nb.njit(parallel=True, cache=True, error_model="numpy")
def fill_tiles(keys, G, tiles, ntx, cursor, tile_key):
    """Append every rank's key to the lists of its tiles, blocks in parallel (same blocks as
    :func:`count_tiles`, whose ``cursor`` is consumed), so each list is in depth order — the same
    result as one serial pass over the ranks.

    Args:
        tile_key: (≥ tile_off[-1],) uint64 out.
    """
    n_blocks = cursor.shape[0]
    bounds = np.linspace(0, G, n_blocks + 1).astype(np.int64)
    for b in nb.prange(n_blocks):
        for j in range(bounds[b], bounds[b + 1]):
            key = keys[j]
            tr = tiles[j]
            tx0, tx1 = tr & 0xFFFF, (tr >> 16) & 0xFFFF
            ty0, ty1 = (tr >> 32) & 0xFFFF, (tr >> 48) & 0xFFFF
            for ty in range(ty0, ty1 + 1):
                for tx in range(tx0, tx1 + 1):
                    t = ty * ntx + tx
                    tile_key[cursor[b, t]] = key
                    cursor[b, t] += 1


@nb.njit(inline="always", cache=True, error_model="numpy")
def _span_3dgs(dy, a, b, c, lo):
    """The dx interval of one pixel row where power = −½(a dx² + 2b dx dy + c dy²) ≥ lo can hold.

    Solves a dx² + 2b dy dx + (c dy² + 2 lo) ≤ 0; empty (1, 0) when the row misses the ellipse.
    """
    disc = (b * dy) * (b * dy) - a * (c * dy * dy + 2.0 * lo)
    if disc < 0.0:
        return 1.0, 0.0
    sq = math.sqrt(disc)
    return (-b * dy - sq) / a, (-b * dy + sq) / a


@nb.njit(inline="always", cache=True, error_model="numpy")
def _flush(loc, s, lab, acc, codes):
    """loc[s, :] += acc·codes[lab] (nothing for lab < 0)."""
    if lab >= 0 and acc != 0.0:
        for d in range(codes.shape[1]):
            loc[s, d] += acc * codes[lab, d]


def raster_tiles(
    t_begin, t_end, tile_off, tile_key, ntx, width, height, kind, near,
    rec, rect, col0,
    do_color, do_dom, do_max, do_trace, labels, codes,
    out_color, out_T, out_dom, out_domw, pair_max, pair_count, pair_trace,
):  # fmt: skip
    """Blend tiles t_begin..t_end−1 front to back (ALGORITHMS.md §1).

    Reads Gaussian g = tile_key[k] & 0xFFFFFFFF from its record rec[g] (``_project.REC_*``; colour
    in columns col0..col0+2) and footprint rect[g]. Per pixel it writes out_color (H, W, 3) (without
    background), out_T (H, W) final transmittance, out_dom (Gaussian index, −1 none) and out_domw
    (H, W) first strict argmax of w; per pair slot k: pair_max[k] max w, pair_count[k] pixels with
    w > 0 and pair_trace[k − tile_off[t_begin], s, :] Σ w·codes[labels[s]] (float32, summed in
    float64; written only where pair_count[k] > 0).

    Work saved without changing results (every pixel that may blend is still tested exactly): below
    the exponent lo = log(1/(255·o)) − 1e-3 α is provably < 1/255, so 3DGS rows are cut to the span
    where the exponent can reach lo and 2DGS pixels beyond ρ > −2·lo skip the exponential. Along a
    3DGS row the exponent is quadratic in u, so exp(power) advances by two multiplications per pixel
    (forward differences); along a 2DGS row the ray–plane cross product is linear in u and advances
    by additions. The trace adds w to a running sum while a splat's consecutive pixels share a
    label and multiplies by the code only when the label changes (S·Dc multiply-adds per label
    run instead of per pixel), in a small per-tile buffer; only pairs that blended write a row.

    The hot combinations (:data:`SPECIALISED`) run a kernel compiled for them alone
    (:func:`_raster_kernel`): with the flags constant the compiler drops their branches and keeps
    the live values in registers (1M Gaussians at 1000×700: 11–18 % faster, the same bits). Any
    other combination runs :func:`_raster_generic`, which tests the flags at run time; one kernel
    per combination would cost ~20 s of compilation each on first use.
    """
    flags = (bool(do_color), bool(do_dom), bool(do_max), bool(do_trace))
    if flags in SPECIALISED:
        _raster_kernel(int(kind), *flags)(
            t_begin, t_end, tile_off, tile_key, ntx, width, height, near, rec, rect, col0, labels, codes,
            out_color, out_T, out_dom, out_domw, pair_max, pair_count, pair_trace,
        )  # fmt: skip
    else:
        _raster_generic(
            t_begin, t_end, tile_off, tile_key, ntx, width, height, kind, near, rec, rect, col0,
            flags[0], flags[1], flags[2], flags[3], labels, codes,
            out_color, out_T, out_dom, out_domw, pair_max, pair_count, pair_trace,
        )  # fmt: skip


SPECIALISED = frozenset({
    (False, False, True, False),  # max weight only: max_contribution, i.e. MWP
    (False, False, True, True),  # max weight + trace: the hierarchy's one traced pass per view
    (True, False, False, False),  # colour only: evaluation renders
    (True, True, False, False),  # colour + dominant: level images, synthetic ground truth
})
"""(do_color, do_dom, do_max, do_trace) combinations that get their own compiled blending kernel."""


@functools.lru_cache(maxsize=None)
def _raster_kernel(kind: int, do_color: bool, do_dom: bool, do_max: bool, do_trace: bool):
    """The parallel blending kernel for one flag combination (the flags are compile-time constants
    of the closure; numba caches each closure on disk separately)."""

    @nb.njit(parallel=True, cache=True, error_model="numpy")
    def kernel(
        t_begin, t_end, tile_off, tile_key, ntx, width, height, near, rec, rect, col0, labels, codes,
        out_color, out_T, out_dom, out_domw, pair_max, pair_count, pair_trace,
    ):  # fmt: skip
        base = tile_off[t_begin]
        for t in nb.prange(t_begin, t_end):
            _raster_tile(
                t, base, tile_off, tile_key, ntx, width, height, kind, near, rec, rect, col0,
                do_color, do_dom, do_max, do_trace, labels, codes,
                out_color, out_T, out_dom, out_domw, pair_max, pair_count, pair_trace,
            )  # fmt: skip

    return kernel


@nb.njit(parallel=True, cache=True, error_model="numpy")
def _raster_generic(
    t_begin, t_end, tile_off, tile_key, ntx, width, height, kind, near, rec, rect, col0,
    do_color, do_dom, do_max, do_trace, labels, codes,
    out_color, out_T, out_dom, out_domw, pair_max, pair_count, pair_trace,
):  # fmt: skip
    """:func:`raster_tiles` for any flag combination, the flags tested at run time."""
    base = tile_off[t_begin]
    for t in nb.prange(t_begin, t_end):
        _raster_tile(
            t, base, tile_off, tile_key, ntx, width, height, kind, near, rec, rect, col0,
            do_color, do_dom, do_max, do_trace, labels, codes,
            out_color, out_T, out_dom, out_domw, pair_max, pair_count, pair_trace,
        )  # fmt: skip


@nb.njit(inline="always", cache=True, error_model="numpy")
def _raster_tile(
    t, base, tile_off, tile_key, ntx, width, height, kind, near, rec, rect, col0,
    do_color, do_dom, do_max, do_trace, labels, codes,
    out_color, out_T, out_dom, out_domw, pair_max, pair_count, pair_trace,
):  # fmt: skip
    """Blend tile t (see :func:`raster_tiles`); pair_trace rows are indexed from ``base``."""
    S = labels.shape[0]
    io, ilo = col0 - 2, col0 - 1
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
    rowdone = np.zeros(TILE, np.int64)  # bit u − x0 of row v − y0: pixel (u, v) has stopped
    last = np.full(S, -1, np.int32)
    acc = np.zeros(S)
    loc = np.zeros((S, codes.shape[1]))  # the current pair's Σ w·code, float64
    n_done = 0
    for k in range(k0, k1):
        if n_done == n_pix:  # every pixel has stopped: the rest of the list adds nothing
            for kr in range(k, k1):
                if do_max:
                    pair_max[kr] = 0.0
                if do_trace:
                    pair_count[kr] = 0
            break
        if k + PREFETCH_AHEAD < k1:  # the records are scattered: start loading the next ones early
            ga = np.int64(tile_key[k + PREFETCH_AHEAD] & _LOW32)
            _prefetch_row(rec, ga)
            _prefetch_row(rect, ga)
        g = np.int64(tile_key[k] & _LOW32)
        o, lo = rec[g, io], rec[g, ilo]
        mx, my = rec[g, 0], rec[g, 1]
        cr = cg = cb = 0.0
        if do_color:
            cr, cg, cb = rec[g, col0], rec[g, col0 + 1], rec[g, col0 + 2]
        m0 = m1 = m2 = m3 = m4 = m5 = m6 = m7 = m8 = q = 0.0
        if kind == KIND_3DGS:
            m0, m1, m2, q = rec[g, 2], rec[g, 3], rec[g, 4], rec[g, 5]
        else:
            m0, m1, m2 = rec[g, 2], rec[g, 3], rec[g, 4]
            m3, m4, m5 = rec[g, 5], rec[g, 6], rec[g, 7]
            m6, m7, m8 = rec[g, 8], rec[g, 9], rec[g, 10]
        u0, u1 = max(rect[g, 0], x0), min(rect[g, 1], x1 - 1)
        v0, v1 = max(rect[g, 2], y0), min(rect[g, 3], y1 - 1)
        mw = 0.0
        cnt = 0
        if do_trace:
            for s in range(S):
                last[s] = -1
                acc[s] = 0.0
        for v in range(v0, v1 + 1):
            rm = rowdone[v - y0]
            if (rm >> (u0 - x0)) & ((1 << (u1 - u0 + 1)) - 1) == (1 << (u1 - u0 + 1)) - 1:
                continue  # every pixel of this row under the splat has stopped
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
            while ua <= ub and (rm >> (ua - x0)) & 1:  # trim stopped pixels at both ends
                ua += 1
            while ub >= ua and (rm >> (ub - x0)) & 1:
                ub -= 1
            if ua > ub:
                continue
            if kind == KIND_3DGS:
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
            rowp = (v - y0) * TILE - x0
            for u in range(ua, ub + 1):
                p = rowp + u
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
                if alpha < ALPHA_MIN or done[p]:
                    continue
                Tp = T[p]
                t_next = Tp * (1.0 - alpha)
                if t_next < T_MIN:
                    done[p] = True
                    rowdone[v - y0] |= 1 << (u - x0)
                    n_done += 1
                    continue
                w = alpha * Tp
                T[p] = t_next
                if do_color:
                    col[p, 0] += w * cr
                    col[p, 1] += w * cg
                    col[p, 2] += w * cb
                if do_dom and w > bestw[p]:
                    bestw[p] = w
                    best[p] = g
                mw = max(mw, w)
                cnt += 1
                if do_trace:
                    for s in range(S):
                        lab = labels[s, v, u]
                        if lab == last[s]:
                            acc[s] += w
                        else:
                            _flush(loc, s, last[s], acc[s], codes)
                            last[s] = lab
                            acc[s] = w
        if do_max:
            pair_max[k] = mw
        if do_trace:
            pair_count[k] = cnt
            if cnt > 0:  # pairs that blended nothing leave their pair_trace row unwritten
                kk = k - base
                for s in range(S):
                    _flush(loc, s, last[s], acc[s], codes)
                    for d in range(codes.shape[1]):
                        pair_trace[kk, s, d] = loc[s, d]
                        loc[s, d] = 0.0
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


@nb.njit(parallel=True, cache=True, error_model="numpy")
def reduce_max(tile_key, pair_max, n_pairs, out, n_parts):
    """out[g] = max(out[g], pair_max[k]) over the pairs k of Gaussian g (out is not reset).

    Thread ``part`` owns the Gaussians g with g·n_parts // N == part and scans every pair.
    """
    n = out.shape[0]
    for part in nb.prange(n_parts):
        lo, hi = part * n // n_parts, (part + 1) * n // n_parts
        for k in range(n_pairs):
            g = np.int64(tile_key[k] & _LOW32)
            if g >= lo and g < hi and pair_max[k] > out[g]:
                out[g] = pair_max[k]


@nb.njit(parallel=True, cache=True, error_model="numpy")
def reduce_count(tile_key, pair_count, n_pairs, out, n_parts):
    """out[g] += Σ pair_count over the pairs of Gaussian g (as :func:`reduce_max`)."""
    n = out.shape[0]
    for part in nb.prange(n_parts):
        lo, hi = part * n // n_parts, (part + 1) * n // n_parts
        for k in range(n_pairs):
            g = np.int64(tile_key[k] & _LOW32)
            if g >= lo and g < hi:
                out[g] += pair_count[k]


@nb.njit(parallel=True, cache=True, error_model="numpy")
def reduce_trace_chunk(tile_key, pair_count, k_begin, k_end, pair_trace, trace, n_parts):
    """Add the chunk's pair partial sums (slots k_begin..k_end−1 with pair_count > 0) into trace (S, N, Dc)."""
    S, n, Dc = trace.shape[0], trace.shape[1], trace.shape[2]
    for part in nb.prange(n_parts):
        lo, hi = part * n // n_parts, (part + 1) * n // n_parts
        for k in range(k_begin, k_end):
            if pair_count[k] == 0:
                continue
            g = np.int64(tile_key[k] & _LOW32)
            if g >= lo and g < hi:
                kk = k - k_begin
                for s in range(S):
                    for d in range(Dc):
                        trace[s, g, d] += pair_trace[kk, s, d]
