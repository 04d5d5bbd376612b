"""Public rasteriser API: :func:`rasterize` one view, :func:`max_contribution` over many (streamed).

Paper eq. 3–4, ALGORITHMS.md §1. Front-to-back alpha blending of Gaussians sorted by the view depth
of their centres (stable by index on ties) in 16×16 tiles, with w_i = α_i·T_i. The footprint rule
shared by every path is documented in :mod:`relags.render._project`.
"""

from __future__ import annotations

import logging
import math
import threading
from dataclasses import dataclass
from typing import Sequence

import numba
import numpy as np

from relags.render import cpu_kernels
from relags.render._project import REC_2DGS, REC_3DGS, setup_2dgs, setup_3dgs
from relags.render.sh import sh_colors_kernel
from relags.render.result import RasterResult, _check_trace
from relags.scene import Camera, GaussianScene

log = logging.getLogger(__name__)

TRACE_CHUNK_FLOATS = 1 << 23
"""Bound on the per-pair float32 trace buffer (entries, 32 MiB): tiles are processed in chunks below this."""


@dataclass(frozen=True, eq=False)
class Projected:
    """Per-Gaussian screen set-up of one view (:func:`project`).

    Attributes:
        depth: (N,) float32 view depth of every centre.
        rect: (N, 4) int32 inclusive footprint (u0, u1, v0, v1), u0 > u1 when culled.
        rec: (N, R) float64 the records of ``_project.setup_3dgs`` / ``setup_2dgs`` (rows of
            culled Gaussians are undefined).
        order: (G,) int64 un-culled Gaussians by float32 depth, ties by index.
    """

    depth: np.ndarray
    rect: np.ndarray
    rec: np.ndarray
    order: np.ndarray


def _as_f32(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float32)


_NO_SH = np.zeros((0, 1, 3), np.float32)
"""The SH argument of a set-up without colour (never read): no N-sized array per view."""


class _Workspace:
    """Scratch buffers for N Gaussians of one kind, reused from view to view (first touching
    ~100 MB of fresh pages per view would cost more than sorting); pair buffers grow on demand.
    Contents are undefined between calls: results never alias them."""

    def __init__(self, n: int, kind: str, color: bool):
        if n >= 1 << 32:
            raise ValueError(f"at most 2**32 - 1 Gaussians can be rasterised, got {n}")
        self.kind = cpu_kernels.KIND_3DGS if kind == "3dgs" else cpu_kernels.KIND_2DGS
        self.col0 = REC_3DGS if self.kind == cpu_kernels.KIND_3DGS else REC_2DGS
        self.color = color
        self.depth = np.empty(n, np.float32)
        self.rect = np.empty((n, 4), np.int32)
        self.rec = np.empty((n, self.col0 + (3 if color else 0)))
        self._pairs: dict[str, np.ndarray] = {}

    def pairs(self, name: str, shape: tuple[int, ...], dtype) -> np.ndarray:
        """A C-contiguous (shape) view of a reused buffer (contents undefined)."""
        size = int(np.prod(shape))
        buf = self._pairs.get(name)
        if buf is None or buf.size < size:
            buf = np.empty(max(size, int(1.25 * size), 1024), dtype)
            self._pairs[name] = buf
        return buf[:size].reshape(shape)

    def setup(self, scene: GaussianScene, camera: Camera, near: float) -> None:
        """Project every Gaussian into ``camera`` (depth, rect, records; SH colour if asked)."""
        fn = setup_3dgs if self.kind == cpu_kernels.KIND_3DGS else setup_2dgs
        viewmat = np.ascontiguousarray(camera.viewmat, dtype=np.float64)
        K = np.ascontiguousarray(camera.K, dtype=np.float64)
        campos = np.ascontiguousarray(camera.center, dtype=np.float64)
        sh = _as_f32(scene.sh) if self.color else _NO_SH  # read only when colour is asked
        fn(_as_f32(scene.means), _as_f32(scene.scales), _as_f32(scene.quats), _as_f32(scene.opacities), sh,
           viewmat, K, campos, int(camera.width), int(camera.height), float(near), self.color,
           self.depth, self.rect, self.rec)  # fmt: skip

    def bin(self, ntx: int, nty: int) -> tuple[np.ndarray, np.ndarray]:
        """tile_off (T + 1,) and the tile lists (P,) uint64 keys, each in depth order, of the current view."""
        keys = self.pairs("sortkey", (self.depth.shape[0],), np.uint64)
        G = cpu_kernels.make_keys(self.rect, self.depth.view(np.uint32), keys)
        keys.sort()
        n_blocks = max(1, min(4 * numba.get_num_threads(), G))
        tiles = self.pairs("tiles", (G,), np.int64)
        tile_off, cursor = cpu_kernels.count_tiles(keys, G, self.rect, ntx, nty, n_blocks, tiles)
        tile_key = self.pairs("key", (int(tile_off[-1]),), np.uint64)
        cpu_kernels.fill_tiles(keys, G, tiles, ntx, cursor, tile_key)
        return tile_off, tile_key


_local = threading.local()


def _workspace(n: int, kind: str, color: bool) -> _Workspace:
    """This thread's cached :class:`_Workspace` for (n, kind, color); the two most recent are kept."""
    cache = getattr(_local, "cache", None)
    if cache is None:
        cache = _local.cache = {}
    key = (n, kind, color)
    ws = cache.pop(key, None) or _Workspace(n, kind, color)
    cache[key] = ws  # most recent last
    while len(cache) > 2:
        cache.pop(next(iter(cache)))
    return ws


def project(scene: GaussianScene, camera: Camera, near: float = 0.2) -> Projected:
    """Project every Gaussian into ``camera``; culled ones get an empty footprint."""
    ws = _Workspace(scene.n, scene.kind, color=False)
    ws.setup(scene, camera, near)
    return Projected(ws.depth, ws.rect, ws.rec, depth_order(ws.depth, ws.rect))


def depth_order(depth: np.ndarray, rect: np.ndarray) -> np.ndarray:
    """(G,) int64 indices of the un-culled Gaussians by float32 view depth, ties by index.

    The order of the keys of ``cpu_kernels.depth_key`` (what the tile lists are sorted by), here with a
    stable sort of the depths (equal depths keep index order; −0.0 ties with +0.0).
    """
    valid = np.flatnonzero(rect[:, 0] <= rect[:, 1])
    d = depth[valid].astype(np.float32) + np.float32(0.0)  # −0.0 + 0.0 = +0.0
    return valid[np.argsort(d, kind="stable")].astype(np.int64)


def sh_colors(scene: GaussianScene, camera: Camera, valid: np.ndarray | None = None) -> np.ndarray:
    """(N, 3) float32 SH colour for the view direction centre − camera centre, max(·+0.5, 0)."""
    if valid is None:
        valid = np.ones(scene.n, np.bool_)
    campos = np.asarray(camera.center, dtype=np.float64)
    return sh_colors_kernel(_as_f32(scene.means), _as_f32(scene.sh), campos, valid)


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
    _check_near(near)
    if device != "cpu":
        from relags.render.torch_raster import rasterize_torch

        return rasterize_torch(scene, camera, color=color, dominant=dominant, max_weight=max_weight,
                               trace=trace, background=background, device=device, near=near)  # fmt: skip
    return _rasterize_cpu(scene, camera, color, dominant, max_weight, trace, background, near)


def _check_near(near: float) -> None:
    """near must be a finite depth ≥ 0 (the kernels divide by depths > near)."""
    if not (math.isfinite(near) and near >= 0.0):
        raise ValueError(f"render near plane must be a finite depth >= 0, got {near!r}")


def _no_trace(H: int, W: int) -> tuple[np.ndarray, np.ndarray]:
    """Empty ``(labels (0, H, W), codes (0, 0))`` for the kernels when nothing is traced."""
    return np.zeros((0, H, W), np.int32), np.zeros((0, 0), np.float32)


def _rasterize_cpu(scene, camera, color, dominant, max_weight, trace, background, near, ws=None, mw_out=None):
    """The numba path: set up, bin, blend (tile chunks when tracing), reduce per Gaussian.

    ``ws`` reuses the buffers of an earlier view of the same scene; with ``mw_out`` the per-view max
    weights are max-ed into that (N,) array instead of a new one (:func:`max_contribution`).
    """
    H, W, n = int(camera.height), int(camera.width), scene.n
    do_trace = trace is not None
    labels, codes = _check_trace(trace, H, W) if do_trace else _no_trace(H, W)
    S, Dc = labels.shape[0], codes.shape[1]
    ws = ws or _workspace(n, scene.kind, color)
    ws.setup(scene, camera, near)
    ntx, nty = (W + cpu_kernels.TILE - 1) // cpu_kernels.TILE, (H + cpu_kernels.TILE - 1) // cpu_kernels.TILE
    tile_off, tile_key = ws.bin(ntx, nty)
    n_pairs = int(tile_off[-1])
    n_parts = numba.get_num_threads()
    out_color = np.empty((H, W, 3) if color else (0, 0, 3), np.float32)
    out_T = np.empty((H, W), np.float32)
    out_dom = np.empty((H, W) if dominant else (0, 0), np.int32)
    out_domw = np.empty((H, W) if dominant else (0, 0), np.float32)
    pair_max = ws.pairs("max", (n_pairs if max_weight else 0,), np.float32)
    pair_count = ws.pairs("count", (n_pairs if do_trace else 0,), np.int32)
    trace_out = np.zeros((S, n, Dc), np.float32) if do_trace else None
    chunks = tile_chunks(tile_off, S * Dc) if do_trace else [(0, ntx * nty)]
    max_chunk = max((int(tile_off[t1] - tile_off[t0]) for t0, t1 in chunks), default=0) if do_trace else 0
    pair_trace = ws.pairs("trace", (max_chunk, S, Dc), np.float32)
    for t0, t1 in chunks:
        k0, k1 = int(tile_off[t0]), int(tile_off[t1])
        # dynamic scheduling in chunks of tiles: tiles differ widely in work (sky vs. dense ground)
        with numba.parallel_chunksize(max(1, (t1 - t0) // (16 * n_parts))):
            cpu_kernels.raster_tiles(
                t0, t1, tile_off, tile_key, ntx, W, H, ws.kind, float(near),
                ws.rec, ws.rect, ws.col0,
                color, dominant, max_weight, do_trace, labels, codes,
                out_color, out_T, out_dom, out_domw, pair_max, pair_count, pair_trace,
            )  # fmt: skip
        if do_trace:
            cpu_kernels.reduce_trace_chunk(tile_key, pair_count, k0, k1, pair_trace, trace_out, n_parts)
    if color:
        out_color += out_T[..., None] * np.asarray(background, np.float32)[None, None, :]
    mw = None
    if max_weight:
        mw = np.zeros(n, np.float32) if mw_out is None else mw_out
        cpu_kernels.reduce_max(tile_key, pair_max, n_pairs, mw, n_parts)
    count = None
    if do_trace:
        count = np.zeros(n, np.int32)
        cpu_kernels.reduce_count(tile_key, pair_count, n_pairs, count, n_parts)
    return RasterResult(
        alpha=1.0 - out_T,
        depth=ws.depth.copy(),
        color=out_color if color else None,
        dominant_id=out_dom if dominant else None,
        dominant_weight=out_domw if dominant else None,
        max_weight=mw,
        trace=trace_out,
        trace_count=count,
    )


def tile_chunks(tile_off: np.ndarray, floats_per_pair: int) -> list[tuple[int, int]]:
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
    _check_near(near)
    out = np.zeros(scene.n, np.float32)
    it = cameras
    if progress:
        from tqdm import tqdm

        it = tqdm(cameras, desc="max weight", unit="view")
    ws = _workspace(scene.n, scene.kind, False) if device == "cpu" else None
    for cam in it:
        if ws is not None:  # buffers reused, maxima taken in place: memory does not grow with views
            _rasterize_cpu(scene, cam, False, False, True, None, (0.0, 0.0, 0.0), near, ws=ws, mw_out=out)
        else:
            res = rasterize(scene, cam, color=False, max_weight=True, device=device, near=near)
            np.maximum(out, res.max_weight, out=out)
    return out
