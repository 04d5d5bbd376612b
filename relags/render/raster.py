"""Public rasteriser API: :func:`rasterize` one view, :func:`max_contribution` over many (streamed).

Paper eq. 3–4, ALGORITHMS.md §1. Front-to-back alpha blending of Gaussians sorted by the view depth
of their centres (stable by index on ties) in 16×16 tiles, with w_i = α_i·T_i. The footprint rule
shared by every path is documented in :mod:`relags.render._project`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Sequence

import numba
import numpy as np

from relags.render import _cpu
from relags.render._project import project_2dgs, project_3dgs
from relags.render._sh import sh_colors_kernel
from relags.scene import Camera, GaussianScene

log = logging.getLogger(__name__)

TRACE_CHUNK_FLOATS = 1 << 22
"""Bound on the per-pair float64 trace buffer (entries, 32 MiB): tiles are processed in chunks below this."""


@dataclass(frozen=True, eq=False)
class RasterResult:
    """What one rasterisation pass returns; fields not asked for are None.

    Attributes:
        color: (H, W, 3) float32 blended colour plus T·background, or None.
        alpha: (H, W) float32 accumulated opacity 1 − T.
        dominant_id: (H, W) int32 Gaussian of largest w (first strict argmax in depth order), −1 none.
        dominant_weight: (H, W) float32 its w (0 where none).
        max_weight: (N,) float32 max over pixels of w (0 where never blended).
        trace: (S, N, Dc) float32 Σ_pixels w·codes[labels[s, pixel]] (labels < 0 contribute nothing).
        trace_count: (N,) int32 pixels where w > 0.
        depth: (N,) float32 view depth of every centre.
    """

    alpha: np.ndarray
    depth: np.ndarray
    color: np.ndarray | None = None
    dominant_id: np.ndarray | None = None
    dominant_weight: np.ndarray | None = None
    max_weight: np.ndarray | None = None
    trace: np.ndarray | None = None
    trace_count: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class Projected:
    """Per-Gaussian screen set-up of one view (internal, shared by the CPU and torch paths)."""

    depth: np.ndarray  # (N,) float32
    rect: np.ndarray  # (N, 4) int32 inclusive footprint, u0 > u1 when culled
    mean2d: np.ndarray  # (N, 2) float64
    params: np.ndarray  # (N, 9) float64
    order: np.ndarray  # (G,) int64 un-culled Gaussians by depth (stable)


def _as_f32(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float32)


def project(scene: GaussianScene, camera: Camera, near: float = 0.2) -> Projected:
    """Project every Gaussian into ``camera``; culled ones get an empty footprint."""
    fn = project_3dgs if scene.kind == "3dgs" else project_2dgs
    viewmat = np.ascontiguousarray(camera.viewmat, dtype=np.float64)
    K = np.ascontiguousarray(camera.K, dtype=np.float64)
    depth, rect, mean2d, params = fn(
        _as_f32(scene.means), _as_f32(scene.scales), _as_f32(scene.quats), viewmat, K,
        int(camera.width), int(camera.height), float(near),
    )  # fmt: skip
    return Projected(depth, rect, mean2d, params, depth_order(depth, rect))


def depth_order(depth: np.ndarray, rect: np.ndarray) -> np.ndarray:
    """(G,) int64 indices of the un-culled Gaussians by float32 view depth, ties by index.

    Sorting the uint64 keys (depth bits << 32 | index) is exact: the depths of un-culled
    Gaussians are positive floats, whose IEEE bit patterns order like the values.
    """
    valid = np.flatnonzero(rect[:, 0] <= rect[:, 1])
    if valid.size and (valid[-1] >= 1 << 32 or not depth[valid].min() > 0):  # keys would not order: plain sort
        return valid[np.argsort(depth[valid], kind="stable")].astype(np.int64)
    key = (depth[valid].view(np.uint32).astype(np.uint64) << np.uint64(32)) | valid.astype(np.uint64)
    key.sort()
    return (key & np.uint64(0xFFFFFFFF)).astype(np.int64)


def sh_colors(scene: GaussianScene, camera: Camera, valid: np.ndarray | None = None) -> np.ndarray:
    """(N, 3) float32 SH colour for the view direction centre − camera centre, max(·+0.5, 0)."""
    if valid is None:
        valid = np.ones(scene.n, np.bool_)
    campos = np.asarray(camera.center, dtype=np.float64)
    return sh_colors_kernel(_as_f32(scene.means), _as_f32(scene.sh), campos, valid)


def _check_trace(trace, n_h: int, n_w: int) -> tuple[np.ndarray, np.ndarray]:
    labels, codes = trace
    labels = np.ascontiguousarray(labels, dtype=np.int32)
    codes = np.ascontiguousarray(codes, dtype=np.float32)
    if labels.ndim != 3 or labels.shape[1:] != (n_h, n_w):
        raise ValueError(f"expected trace labels (S, {n_h}, {n_w}), got {labels.shape}")
    if codes.ndim != 2:
        raise ValueError(f"expected trace codes (C, Dc), got {codes.shape}")
    if labels.size and labels.max() >= codes.shape[0]:
        raise ValueError(f"trace label {int(labels.max())} out of range for {codes.shape[0]} codes")
    return labels, codes


def rasterize(
    scene: GaussianScene,
    camera: Camera,
    *,
    color: bool = True,
    dominant: bool = False,
    max_weight: bool = False,
    trace: tuple[np.ndarray, np.ndarray] | None = None,
    background: Sequence[float] = (0.0, 0.0, 0.0),
    device: str = "cpu",
    near: float = 0.2,
) -> RasterResult:
    """Rasterise one view, computing only the outputs asked for.

    Args:
        scene: N Gaussians (3DGS or 2DGS).
        camera: the view (H×W, OpenCV, pixel centres at (u + 0.5, v + 0.5)).
        color: blend the SH colour (degree ≤ 3) into ``.color`` (H, W, 3).
        dominant: per pixel the first strict argmax of w and its weight.
        max_weight: per Gaussian the max over pixels of w, (N,).
        trace: (labels (S, H, W) int32, codes (C, Dc) float32): per Gaussian and label map
            Σ_pixels w·codes[label] (label < 0: nothing), plus the pixel count with w > 0.
        background: RGB added with the final transmittance.
        device: "cpu" (numba), "cuda" (torch on the GPU) or "torch-cpu" (the torch path on the CPU).
        near: centres with view depth ≤ near are culled (RenderConfig.near).

    Returns:
        A :class:`RasterResult`.
    """
    if device != "cpu":
        from relags.render._torch import rasterize_torch

        return rasterize_torch(scene, camera, color=color, dominant=dominant, max_weight=max_weight,
                               trace=trace, background=background, device=device, near=near)  # fmt: skip
    return _rasterize_cpu(scene, camera, color, dominant, max_weight, trace, background, near)


def _rasterize_cpu(scene, camera, color, dominant, max_weight, trace, background, near) -> RasterResult:
    """The numba path: project, sort, bin, blend (tile chunks when tracing), reduce per Gaussian."""
    H, W, n = int(camera.height), int(camera.width), scene.n
    do_trace = trace is not None
    if do_trace:
        labels, codes = _check_trace(trace, H, W)
    else:
        labels, codes = np.zeros((0, H, W), np.int32), np.zeros((0, 0), np.float32)
    S, Dc = labels.shape[0], codes.shape[1]
    pr = project(scene, camera, near)
    valid = np.zeros(n, np.bool_)
    valid[pr.order] = True
    colors = sh_colors(scene, camera, valid) if color else np.zeros((0, 3), np.float32)
    packed, rect_s, colors_s = _cpu.pack(pr.order, pr.mean2d, pr.params, _as_f32(scene.opacities), pr.rect, colors)
    ntx, nty = (W + _cpu.TILE - 1) // _cpu.TILE, (H + _cpu.TILE - 1) // _cpu.TILE
    tile_off, tile_list, gptr, gpairs = _cpu.bin_tiles(rect_s, ntx, nty)
    n_pairs = int(tile_off[-1])
    out_color = np.zeros((H, W, 3) if color else (0, 0, 3), np.float32)
    out_T = np.ones((H, W), np.float32)
    out_dom = np.full((H, W) if dominant else (0, 0), -1, np.int32)
    out_domw = np.zeros((H, W) if dominant else (0, 0), np.float32)
    pair_max = np.zeros(n_pairs if max_weight else 0, np.float32)
    pair_count = np.zeros(n_pairs if do_trace else 0, np.int32)
    trace_out = np.zeros((S, n, Dc), np.float32) if do_trace else None
    cursor = gptr[:-1].copy()
    kind = _cpu.KIND_3DGS if scene.kind == "3dgs" else _cpu.KIND_2DGS
    for t0, t1 in _tile_chunks(tile_off, S * Dc) if do_trace else [(0, ntx * nty)]:
        k0, k1 = int(tile_off[t0]), int(tile_off[t1])
        pair_trace = np.zeros((k1 - k0 if do_trace else 0, S, Dc), np.float64)
        # dynamic scheduling in chunks of tiles: tiles differ widely in work (sky vs. dense ground)
        with numba.parallel_chunksize(max(1, (t1 - t0) // (16 * numba.get_num_threads()))):
            _cpu.raster_tiles(
                t0, t1, tile_off, tile_list, ntx, W, H, kind, float(near),
                packed, rect_s, colors_s,
                color, dominant, max_weight, do_trace, labels, codes,
                out_color, out_T, out_dom, out_domw, pair_max, pair_count, pair_trace,
            )  # fmt: skip
        if do_trace:
            _cpu.reduce_trace_chunk(pr.order, gptr, gpairs, cursor, k0, k1, pair_trace, trace_out)
    if color:
        out_color += out_T[..., None] * np.asarray(background, np.float32)[None, None, :]
    return RasterResult(
        alpha=1.0 - out_T,
        depth=pr.depth,
        color=out_color if color else None,
        dominant_id=np.append(pr.order, -1).astype(np.int32)[out_dom] if dominant else None,  # rank -> id, −1 stays
        dominant_weight=out_domw if dominant else None,
        max_weight=_cpu.reduce_max(pr.order, gptr, gpairs, pair_max, n) if max_weight else None,
        trace=trace_out,
        trace_count=_cpu.reduce_count(pr.order, gptr, gpairs, pair_count, n) if do_trace else None,
    )


def _tile_chunks(tile_off: np.ndarray, floats_per_pair: int) -> list[tuple[int, int]]:
    """Consecutive tile ranges whose pair count × floats_per_pair stays under TRACE_CHUNK_FLOATS
    (a single tile may exceed it on its own)."""
    budget = max(1, TRACE_CHUNK_FLOATS // max(1, floats_per_pair))
    n_tiles = tile_off.shape[0] - 1
    chunks, t0 = [], 0
    while t0 < n_tiles:
        t1 = int(np.searchsorted(tile_off, tile_off[t0] + budget, side="right")) - 1
        t1 = min(max(t1, t0 + 1), n_tiles)
        chunks.append((t0, t1))
        t0 = t1
    return chunks


def max_contribution(
    scene: GaussianScene, cameras: Sequence[Camera], progress: bool = False, device: str = "cpu", near: float = 0.2
) -> np.ndarray:
    """(N,) float32 max over views and pixels of each Gaussian's blending weight w (paper §3.2).

    Views are rasterised one at a time (max-weight only), so memory does not grow with their number.
    """
    out = np.zeros(scene.n, np.float32)
    it = cameras
    if progress:
        from tqdm import tqdm

        it = tqdm(cameras, desc="max weight", unit="view")
    for cam in it:
        res = rasterize(scene, cam, color=False, max_weight=True, device=device, near=near)
        np.maximum(out, res.max_weight, out=out)
    return out
