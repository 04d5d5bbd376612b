"""The torch rasteriser (``device="cuda"``, or ``"torch-cpu"`` to run the same code on the CPU).

Same rules and footprint as the numba path (:mod:`relags.render._project`), vectorised: tiles are
processed in rounds of ``chunk`` depth-ordered splats at once, [tiles, chunk, 256] tensors. Inside
a round the transmittance is an exclusive cumulative product; a splat is blended where
T·Π(1 − α) ≥ 1e-4 — a prefix of the round, since that product only falls — which reproduces the
sequential stop rule exactly. Geometry is float64, so footprints agree with the CPU path.

The active tiles of a round go through in batches of at most ``batch_elements // (chunk · 256)``
tiles, so the blending temporaries are bounded whatever the image size. Every tile's state
(transmittance, stop flag, colour, dominant) is its own and the per-Gaussian sums are still added
round by round in tile order, so the batch size changes no value (on the CPU, bit for bit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch

from relags.render import cpu_kernels
from relags.render._project import FILTER_2D, FRUSTUM_MARGIN, LOWPASS
from relags.render.sh import C0, C1, C2, C3
from relags.scene import Camera, GaussianScene

F64 = torch.float64

#: Elements of the largest [tiles, chunk, 256] tensor of one blending batch (``max(chunk, Dc)`` for
#: ``chunk`` when tracing Dc-dimensional codes), per device type. About ten float64 temporaries of
#: that size are alive at once, so the loop needs some 80 bytes per element: ~80 MiB on the CPU,
#: ~1.3 GiB on CUDA, whatever the image size (one batch of all tiles of a 1000×700 view at chunk
#: 16 is 11M elements). On the CPU 2**20 (256 tiles at chunk 16) was also faster than one batch of
#: all tiles on a 1M-Gaussian 1000×700 view (1.4–1.7× at one thread, a smaller working set), except
#: with the cores oversubscribed, where every op's thread barrier stalls and more ops cost more. On
#: CUDA 2**24 is 1024 tiles at chunk 64, enough that kernel launches stay cheap (not timed on a GPU).
BATCH_ELEMENTS = {"cpu": 2**20, "cuda": 2**24}
#: Gaussians per block of the SH colour evaluation (its [block, K, 3] float64 temporaries).
SH_BLOCK = 2**16


def _device(device: str) -> torch.device:
    if device.startswith("cuda"):
        return torch.device(device)
    if device in ("torch", "torch-cpu"):
        return torch.device("cpu")
    raise ValueError(f"unknown render device {device!r}: expected 'cpu', 'cuda' or 'torch-cpu'")


def _rotations(q: torch.Tensor) -> torch.Tensor:
    """(N, 4) (w, x, y, z) -> (N, 3, 3)."""
    q = q / q.norm(dim=1, keepdim=True).clamp_min(1e-300)
    w, x, y, z = q.unbind(1)
    return torch.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ], 1).reshape(-1, 3, 3)  # fmt: skip


def _pixel_range(m: torch.Tensor, r: torch.Tensor, size: int) -> tuple[torch.Tensor, torch.Tensor]:
    lo = torch.ceil(m - r - 0.5).clamp_min(0.0)
    hi = torch.floor(m + r - 0.5).clamp_max(size - 1.0)
    return lo, hi


def project_torch(scene: GaussianScene, camera: Camera, near: float, dev: torch.device):
    """As :func:`relags.render._project.project_3dgs` / ``project_2dgs``, in torch float64.

    Returns depth (N,), rect (N, 4) int64 (u0 > u1 when culled), mean2d (N, 2), params (N, 9).
    """
    means = torch.as_tensor(np.asarray(scene.means), device=dev).to(F64)
    scales = torch.as_tensor(np.asarray(scene.scales), device=dev).to(F64)
    R = _rotations(torch.as_tensor(np.asarray(scene.quats), device=dev).to(F64))
    V = torch.as_tensor(np.asarray(camera.viewmat, np.float64), device=dev)
    fx, fy, cx, cy = camera.fx, camera.fy, camera.cx, camera.cy
    W, H = int(camera.width), int(camera.height)
    Rcw, tcw = V[:3, :3], V[:3, 3]
    pc = means @ Rcw.T + tcw  # [N, 3]
    x, y, z = pc.unbind(1)
    ok = z > near
    zs = torch.where(ok, z, torch.ones_like(z))
    mx, my = fx * x / zs + cx, fy * y / zs + cy
    n = means.shape[0]
    params = torch.zeros((n, 9), dtype=F64, device=dev)
    WR = Rcw @ R  # [N, 3, 3] rotation columns in camera coordinates
    if scene.kind == "3dgs":
        txz = (x / zs).clamp((-cx - FRUSTUM_MARGIN * W) / fx, (W - cx + FRUSTUM_MARGIN * W) / fx)
        tyz = (y / zs).clamp((-cy - FRUSTUM_MARGIN * H) / fy, (H - cy + FRUSTUM_MARGIN * H) / fy)
        cols = WR * scales[:, None, :]  # [N, 3, 3] columns of W·R·S
        t0 = (fx / zs)[:, None] * cols[:, 0] + (-fx * txz / zs)[:, None] * cols[:, 2]  # [N, 3]
        t1 = (fy / zs)[:, None] * cols[:, 1] + (-fy * tyz / zs)[:, None] * cols[:, 2]
        a = (t0 * t0).sum(1) + LOWPASS
        b = (t0 * t1).sum(1)
        c = (t1 * t1).sum(1) + LOWPASS
        det = a * c - b * b
        ok &= det > 0
        dets = torch.where(ok, det, torch.ones_like(det))
        params[:, 0], params[:, 1], params[:, 2] = c / dets, -b / dets, a / dets
        rx = torch.ceil(3.0 * torch.sqrt(a.clamp_min(0)))
        ry = torch.ceil(3.0 * torch.sqrt(c.clamp_min(0)))
    else:
        Kc = torch.tensor([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]], dtype=F64, device=dev)
        cols = torch.stack([WR[:, :, 0] * scales[:, :1], WR[:, :, 1] * scales[:, 1:2], pc], 2)  # [N, 3, 3]
        M = Kc @ cols
        params = M.reshape(n, 9).clone()
        M3 = M * torch.tensor([3.0, 3.0, 1.0], dtype=F64, device=dev)
        sgn = torch.tensor([1.0, 1.0, -1.0], dtype=F64, device=dev)
        c22 = (M3[:, 2] * M3[:, 2] * sgn).sum(1)
        ok &= c22 < 0
        c22s = torch.where(ok, c22, -torch.ones_like(c22))
        rmin = 3.0 * FILTER_2D
        r = []
        for row, m in ((0, mx), (1, my)):
            centre = (M3[:, row] * M3[:, 2] * sgn).sum(1) / c22s
            ext = torch.sqrt((centre * centre - (M3[:, row] * M3[:, row] * sgn).sum(1) / c22s).clamp_min(0.0))
            r.append(torch.ceil(torch.maximum((centre - m).abs() + ext, torch.full_like(ext, rmin))))
        rx, ry = r
    u0, u1 = _pixel_range(mx, rx, W)
    v0, v1 = _pixel_range(my, ry, H)
    ok &= (u0 <= u1) & (v0 <= v1)  # NaN compares false
    rect = torch.stack([u0, u1, v0, v1], 1)
    rect = torch.where(ok[:, None], rect, torch.tensor([0.0, -1.0, 0.0, -1.0], dtype=F64, device=dev)).long()
    mean2d = torch.stack([mx, my], 1)
    return z, rect, mean2d, params


def sh_colors_torch(scene: GaussianScene, camera: Camera, dev: torch.device) -> torch.Tensor:
    """(N, 3) float64 max(0, 0.5 + SH(dir)), dir = normalise(centre − camera centre).

    Evaluated in blocks of :data:`SH_BLOCK` Gaussians: the float64 coefficients and their products
    with the basis are (block, K, 3), not (N, K, 3) (~0.8 GB at 1M Gaussians of degree 3).
    """
    means = torch.as_tensor(np.asarray(scene.means), device=dev)
    sh = torch.as_tensor(np.asarray(scene.sh), device=dev)
    eye = torch.as_tensor(np.asarray(camera.center, np.float64), device=dev)
    out = torch.empty((means.shape[0], 3), dtype=F64, device=dev)
    for i in range(0, means.shape[0], SH_BLOCK):
        out[i : i + SH_BLOCK] = _sh_block(means[i : i + SH_BLOCK].to(F64), sh[i : i + SH_BLOCK].to(F64), eye)
    return out


def _sh_block(means: torch.Tensor, sh: torch.Tensor, eye: torch.Tensor) -> torch.Tensor:
    d = means - eye
    d = d / d.norm(dim=1, keepdim=True).clamp_min(1e-300)
    x, y, z = d.unbind(1)
    one = torch.ones_like(x)
    basis = [C0 * one]
    k = sh.shape[1]
    if k > 1:
        basis += [-C1 * y, C1 * z, -C1 * x]
    if k > 4:
        xx, yy, zz = x * x, y * y, z * z
        basis += [C2[0] * x * y, C2[1] * y * z, C2[2] * (2 * zz - xx - yy), C2[3] * x * z, C2[4] * (xx - yy)]
    if k > 9:
        basis += [C3[0] * y * (3 * xx - yy), C3[1] * x * y * z, C3[2] * y * (4 * zz - xx - yy),
                  C3[3] * z * (2 * zz - 3 * xx - 3 * yy), C3[4] * x * (4 * zz - xx - yy), C3[5] * z * (xx - yy),
                  C3[6] * x * (xx - 3 * yy)]  # fmt: skip
    B = torch.stack(basis, 1)  # [N, K]
    return ((B[:, :, None] * sh).sum(1) + 0.5).clamp_min(0.0)


def _alpha_round(kind, g, px, py, rect, mean2d, params, opac, near):
    """α [A, C, P] of splats g [A, C] (−1 = padding) at pixel centres px, py [A, 1, P]."""
    gi = g.clamp_min(0)
    r = rect[gi]  # [A, C, 4]
    ux, uy = px - 0.5, py - 0.5
    inside = (ux >= r[..., 0:1]) & (ux <= r[..., 1:2]) & (uy >= r[..., 2:3]) & (uy <= r[..., 3:4])
    inside &= (g >= 0)[..., None]
    dx = px - mean2d[gi, 0][..., None]
    dy = py - mean2d[gi, 1][..., None]
    o = opac[gi][..., None]
    P = params[gi]  # [A, C, 9]
    if kind == "3dgs":
        power = -0.5 * (P[..., 0:1] * dx * dx + P[..., 2:3] * dy * dy) - P[..., 1:2] * dx * dy
        valid = inside & (power <= 0)
    else:
        h = [px * P[..., 6 + i : 7 + i] - P[..., i : i + 1] for i in range(3)]
        k = [py * P[..., 6 + i : 7 + i] - P[..., 3 + i : 4 + i] for i in range(3)]
        p0 = h[1] * k[2] - h[2] * k[1]
        p1 = h[2] * k[0] - h[0] * k[2]
        p2 = h[0] * k[1] - h[1] * k[0]
        rho2d = 2.0 * (dx * dx + dy * dy)
        nz = p2 != 0
        p2s = torch.where(nz, p2, torch.ones_like(p2))
        us, vs = p0 / p2s, p1 / p2s
        rho3d = torch.where(nz, us * us + vs * vs, torch.full_like(p2, math.inf))
        use3d = rho3d <= rho2d
        depth = torch.where(use3d, P[..., 6:7] * us + P[..., 7:8] * vs + P[..., 8:9], P[..., 8:9].expand_as(p2))
        power = -0.5 * torch.where(use3d, rho3d, rho2d)
        valid = inside & ~(depth < near)
    alpha = torch.clamp_max(o * torch.exp(power), cpu_kernels.ALPHA_MAX)
    return torch.where(valid & (alpha >= cpu_kernels.ALPHA_MIN), alpha, torch.zeros_like(alpha))


def _bin_tiles(rect: torch.Tensor, order: torch.Tensor, ntx: int, n_tiles: int):
    """The (tile, Gaussian) pairs of the depth-ordered Gaussians ``order``, stably grouped by tile.

    Returns the Gaussian ids tile after tile, each tile's in depth order (P,), and per tile the
    count and the offset of its list (n_tiles,). Integer arithmetic, in place where it can be, so
    few (P,) int64 temporaries are alive at once.
    """
    TS, dev = cpu_kernels.TILE, rect.device
    r = rect[order]
    tx0, ty0 = r[:, 0] // TS, r[:, 2] // TS
    nx = r[:, 1] // TS - tx0 + 1
    cnt = nx * (r[:, 3] // TS - ty0 + 1)
    pg = torch.repeat_interleave(torch.arange(order.numel(), device=dev), cnt)  # [P] depth rank of each pair
    local = torch.arange(pg.numel(), device=dev)
    local -= (torch.cumsum(cnt, 0) - cnt)[pg]  # [P] rank of the pair within its Gaussian's rectangle
    nxp = nx[pg]
    ptile = (ty0 * ntx + tx0)[pg]
    ptile += (local // nxp) * ntx
    ptile += local % nxp
    del local, nxp
    tile_list = order[pg[torch.sort(ptile, stable=True).indices]]
    tile_cnt = torch.bincount(ptile, minlength=n_tiles)
    return tile_list, tile_cnt, torch.cumsum(tile_cnt, 0) - tile_cnt


@dataclass
class _Tiles:
    """The depth-ordered (tile, Gaussian) lists of one view and each tile's pixel grid [n_tiles, 256]."""

    ntx: int
    nty: int
    tile_list: torch.Tensor
    tile_cnt: torch.Tensor
    tile_off: torch.Tensor
    pu: torch.Tensor
    pv: torch.Tensor
    in_img: torch.Tensor


@dataclass
class _State:
    """What the rounds accumulate: per pixel [n_tiles, 256, ...] and per Gaussian (n + 1, slot n = padding)."""

    T: torch.Tensor
    done: torch.Tensor
    col: torch.Tensor
    bestw: torch.Tensor
    best: torch.Tensor
    mw_acc: torch.Tensor
    labels: torch.Tensor | None = None
    codes: torch.Tensor | None = None
    trace_acc: torch.Tensor | None = None
    count_acc: torch.Tensor | None = None


def _tiles(rect: torch.Tensor, order: torch.Tensor, H: int, W: int, dev: torch.device) -> _Tiles:
    TS = cpu_kernels.TILE
    ntx, nty = (W + TS - 1) // TS, (H + TS - 1) // TS
    n_tiles = ntx * nty
    tile_list, tile_cnt, tile_off = _bin_tiles(rect, order, ntx, n_tiles)
    ly, lx = torch.meshgrid(torch.arange(TS, device=dev), torch.arange(TS, device=dev), indexing="ij")
    tyy, txx = torch.arange(n_tiles, device=dev) // ntx, torch.arange(n_tiles, device=dev) % ntx
    pu = (txx[:, None] * TS + lx.reshape(1, -1))
    pv = (tyy[:, None] * TS + ly.reshape(1, -1))
    in_img = (pu < W) & (pv < H)
    return _Tiles(ntx, nty, tile_list, tile_cnt, tile_off, pu, pv, in_img)


def _state(tiles: _Tiles, n: int, trace, H: int, W: int, dev: torch.device) -> _State:
    from relags.render.result import _check_trace

    n_tiles, P = tiles.pu.shape
    st = _State(
        T=torch.ones((n_tiles, P), dtype=F64, device=dev),
        done=~tiles.in_img,
        col=torch.zeros((n_tiles, P, 3), dtype=F64, device=dev),
        bestw=torch.zeros((n_tiles, P), dtype=F64, device=dev),
        best=torch.full((n_tiles, P), -1, dtype=torch.int64, device=dev),
        mw_acc=torch.zeros(n + 1, dtype=F64, device=dev),
    )
    if trace is not None:
        labels_np, codes_np = _check_trace(trace, H, W)
        st.labels = torch.as_tensor(labels_np, device=dev).long()
        st.codes = torch.as_tensor(codes_np, device=dev).to(F64)
        S, Dc = st.labels.shape[0], st.codes.shape[1]
        st.trace_acc = torch.zeros((S, n + 1, Dc), dtype=F64, device=dev)
        st.count_acc = torch.zeros(n + 1, dtype=torch.int64, device=dev)
    return st


def _blend(st: _State, act: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
    """Blend one round of α [A, C, P] into tiles ``act``: the weights [A, C, P]; T and done updated."""
    alpha = alpha * (~st.done[act])[:, None, :]
    incl = torch.cumprod(1.0 - alpha, 1) * st.T[act][:, None, :]
    blended = (alpha > 0) & (incl >= cpu_kernels.T_MIN)
    stopped = ((alpha > 0) & ~blended).any(1)
    excl = torch.cat([st.T[act][:, None, :], incl[:, :-1]], 1)
    w = torch.where(blended, alpha * excl, torch.zeros_like(alpha))
    st.T[act] = st.T[act] * torch.where(blended, 1.0 - alpha, torch.ones_like(alpha)).prod(1)
    st.done[act] |= stopped
    return w


def _accumulate(st: _State, tiles: _Tiles, act, g, w, n: int, colors, dominant: bool, max_weight: bool, H: int, W: int):
    """Add one round's weights w [A, C, P] of splats g [A, C] to the colour, dominant, max-weight and trace sums."""
    gi = torch.where(g >= 0, g, torch.full_like(g, n))  # padding -> slot n
    if colors is not None:
        st.col[act] += torch.bmm(w.transpose(1, 2), colors[g.clamp_min(0)])  # [A, P, 3]; padding has w = 0
    if dominant:
        m, idx = w.max(1)  # first maximal index along the depth order
        upd = m > st.bestw[act]
        st.bestw[act] = torch.where(upd, m, st.bestw[act])
        st.best[act] = torch.where(upd, torch.gather(g, 1, idx), st.best[act])
    if max_weight:
        st.mw_acc.scatter_reduce_(0, gi.reshape(-1), w.amax(2).reshape(-1), reduce="amax")
    if st.trace_acc is not None:
        Dc = st.codes.shape[1]
        st.count_acc.index_add_(0, gi.reshape(-1), (w > 0).sum(2).reshape(-1))
        pix_lab = st.labels[:, tiles.pv[act].clamp_max(H - 1), tiles.pu[act].clamp_max(W - 1)]  # [S, A, P]
        for s in range(st.labels.shape[0]):
            lab = pix_lab[s]
            cv = torch.where((lab >= 0)[..., None], st.codes[lab.clamp_min(0)],
                             torch.zeros((), dtype=F64, device=w.device))  # fmt: skip
            st.trace_acc[s].index_add_(0, gi.reshape(-1), torch.bmm(w, cv).reshape(-1, Dc))


def _rounds(scene, st: _State, tiles: _Tiles, geometry, colors, dominant, max_weight, near, chunk, batch_elements,
            H, W):  # fmt: skip
    """Every round of ``chunk`` depth-ordered splats per tile, the active tiles in batches."""
    rect, mean2d, params, opac = geometry
    TS, dev = cpu_kernels.TILE, tiles.pu.device
    tile_cnt, tile_list, tile_off = tiles.tile_cnt, tiles.tile_list, tiles.tile_off
    Dc = 0 if st.codes is None else st.codes.shape[1]
    arange_c = torch.arange(chunk, device=dev)
    max_len = int(tile_cnt.max()) if tile_cnt.numel() and tile_list.numel() else 0
    batch = max(1, batch_elements // (TS * TS * max(chunk, Dc)))  # tiles per batch
    for r0 in range(0, max_len, chunk):
        active = torch.nonzero((tile_cnt > r0) & ~st.done.all(1)).squeeze(1)
        if active.numel() == 0:
            break
        for act in active.split(batch):  # each tile's state is its own: batching changes no value
            pos = r0 + arange_c[None, :]  # [A, C]
            g = torch.where(pos < tile_cnt[act, None],
                            tile_list[(tile_off[act, None] + pos).clamp_max(tile_list.numel() - 1)],
                            torch.full_like(pos, -1))  # fmt: skip
            px = (tiles.pu[act] + 0.5).to(F64)[:, None, :]
            py = (tiles.pv[act] + 0.5).to(F64)[:, None, :]
            alpha = _alpha_round(scene.kind, g, px, py, rect, mean2d, params, opac, near)  # [A, C, P]
            w = _blend(st, act, alpha)
            _accumulate(st, tiles, act, g, w, scene.n, colors, dominant, max_weight, H, W)


def _result(st: _State, tiles: _Tiles, depth, n, H, W, color, dominant, max_weight, background, dev):
    """The :class:`RasterResult` of the accumulated state (images [H, W, ...] from the tiles)."""
    from relags.render.result import RasterResult

    TS, nty, ntx = cpu_kernels.TILE, tiles.nty, tiles.ntx

    def to_image(a):  # [n_tiles, 256, ...] -> [H, W, ...]
        a = a.reshape(nty, ntx, TS, TS, *a.shape[2:]).transpose(1, 2).reshape(nty * TS, ntx * TS, *a.shape[2:])
        return a[:H, :W]

    Timg = to_image(st.T)
    out_color = None
    if color:
        bg = torch.as_tensor(np.asarray(background, np.float64), device=dev)
        out_color = (to_image(st.col) + Timg[..., None] * bg).float().cpu().numpy()
    traced = st.trace_acc is not None
    return RasterResult(
        alpha=(1.0 - Timg).float().cpu().numpy(),
        depth=depth.float().cpu().numpy(),
        color=out_color,
        dominant_id=to_image(st.best).int().cpu().numpy() if dominant else None,
        dominant_weight=to_image(st.bestw).float().cpu().numpy() if dominant else None,
        max_weight=st.mw_acc[:n].float().cpu().numpy() if max_weight else None,
        trace=st.trace_acc[:, :n].float().cpu().numpy() if traced else None,
        trace_count=st.count_acc[:n].int().cpu().numpy() if traced else None,
    )


def rasterize_torch(scene, camera, *, color=True, dominant=False, max_weight=False, trace=None,
                    background: Sequence[float] = (0.0, 0.0, 0.0), device="cuda", near=0.2, chunk=None,
                    batch_elements=None):  # fmt: skip
    """The torch path of :func:`relags.render.rasterize` (same arguments and result).

    ``chunk`` splats per tile and round (default 64 on CUDA, 16 on the CPU); ``batch_elements`` bounds
    the [tiles, chunk, 256] tensors of one batch of tiles (default :data:`BATCH_ELEMENTS`). Neither
    changes the result.
    """
    dev = _device(device)
    chunk = chunk or (64 if dev.type == "cuda" else 16)
    batch_elements = batch_elements or BATCH_ELEMENTS[dev.type]
    H, W, n = int(camera.height), int(camera.width), scene.n
    depth, rect, mean2d, params = project_torch(scene, camera, near, dev)
    valid = torch.nonzero(rect[:, 0] <= rect[:, 1]).squeeze(1)
    order = valid[torch.sort(depth[valid].float(), stable=True).indices]  # float32 depth, ties by index
    tiles = _tiles(rect, order, H, W, dev)
    opac = torch.as_tensor(np.asarray(scene.opacities), device=dev).to(F64)
    colors = sh_colors_torch(scene, camera, dev) if color else None
    st = _state(tiles, n, trace, H, W, dev)
    geometry = (rect, mean2d, params, opac)
    _rounds(scene, st, tiles, geometry, colors, dominant, max_weight, near, chunk, batch_elements, H, W)
    return _result(st, tiles, depth, n, H, W, color, dominant, max_weight, background, dev)
