"""Per-Gaussian projection (ALGORITHMS.md §1) and THE screen footprint used by every path.

Footprint (the single definition; the numba path, the torch path and ``tests/reference/raster.py``
all implement exactly this, in float64):

* Projected centre m = (fx·x/z + cx, fy·y/z + cy) in K's pixel coordinates, (x, y, z) the centre in
  camera coordinates. Pixel (u, v) is sampled at its centre (u + 0.5, v + 0.5).
* Integer half-sizes (rx, ry) of the 3σ screen bounding box, rounded up:
  - 3DGS: rx = ceil(3·sqrt(Σ'_xx)), ry = ceil(3·sqrt(Σ'_yy)), Σ' the EWA 2D covariance plus the
    0.3 px low-pass (the axis-aligned box of the 3σ ellipse).
  - 2DGS: rx = ceil(max(|c_x − m_x| + e_x, 3·0.7071)) (same for y), where c ± e is the exact
    axis-aligned box of the projected 3σ disc of the surfel (a conic, computed from its dual), so
    the box holds both that disc and the 2D low-pass disc around m.
* Pixel (u, v) is in the footprint iff |u + 0.5 − m_x| ≤ rx and |v + 0.5 − m_y| ≤ ry, i.e.
  u ∈ [ceil(m_x − rx − 0.5), floor(m_x + rx − 0.5)] ∩ [0, W − 1] (v likewise). A Gaussian with an
  empty footprint, a centre depth ≤ near, a non-positive 2D covariance determinant or (2DGS) a 3σ
  disc crossing the camera's principal plane is culled.

A splat is evaluated only at pixels of its footprint; outside it contributes nothing. The numba
path also drops Gaussians with o < 1/255 before binning (α ≤ o can never pass the α ≥ 1/255 test),
which changes no output.

The numba set-up (:func:`setup_3dgs`, :func:`setup_2dgs`) does projection, culling, the footprint
and the SH colour (only when colour is asked) in one parallel pass, in float64, writing into
buffers that the caller reuses from view to view.

Blending (``cpu_kernels.raster_tiles``, ``torch_raster``, the reference):
α = min(0.99, o·exp(−½ dᵀΣ'⁻¹d)) for
3DGS; for 2DGS ρ = min(u² + v², 2‖d‖²) with (u, v) the ray–splat intersection in the surfel's
tangent frame (units of its scales) and d the offset from m, α = min(0.99, o·exp(−½ρ)), skipped
where the depth of the point used is < near: the intersection's depth, or — where the 2‖d‖²
low-pass term is the smaller, so the intersection is not what is drawn — the centre's depth, as
2DGS does (a surfel seen edge-on can intersect the ray behind the camera). Then α < 1/255 is
skipped, a pixel stops at the first splat with T·(1 − α) < 1e-4 (not blended), w = α·T. 3DGS follows
3DGS in clamping x/z and y/z to the view frustum widened by 15 % of the image per side before the
Jacobian (this only changes Gaussians whose centre lies well outside the image).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from relags.render.sh import sh_channel, view_dir

LOWPASS = 0.3
"""3DGS: added to the diagonal of the 2D covariance (pixels²)."""
FILTER_2D = 0.7071
"""2DGS: standard deviation (pixels) of the screen-space low-pass; sets the minimum radius 3·0.7071
(the low-pass term itself is ρ_2d = 2‖d‖², ALGORITHMS.md §1)."""
FRUSTUM_MARGIN = 0.15
"""3DGS: x/z, y/z are clamped to the frustum widened by this fraction of the image per side."""


@nb.njit(inline="always", cache=True, error_model="numpy")
def _quat_to_rot(qw: float, qx: float, qy: float, qz: float, R: np.ndarray) -> None:
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    if n > 0.0:
        qw, qx, qy, qz = qw / n, qx / n, qy / n, qz / n
    else:
        qw = 1.0
    R[0, 0] = 1.0 - 2.0 * (qy * qy + qz * qz)
    R[0, 1] = 2.0 * (qx * qy - qw * qz)
    R[0, 2] = 2.0 * (qx * qz + qw * qy)
    R[1, 0] = 2.0 * (qx * qy + qw * qz)
    R[1, 1] = 1.0 - 2.0 * (qx * qx + qz * qz)
    R[1, 2] = 2.0 * (qy * qz - qw * qx)
    R[2, 0] = 2.0 * (qx * qz - qw * qy)
    R[2, 1] = 2.0 * (qy * qz + qw * qx)
    R[2, 2] = 1.0 - 2.0 * (qx * qx + qy * qy)


@nb.njit(inline="always", cache=True, error_model="numpy")
def _pixel_range(m: float, r: float, size: int) -> tuple[int, int]:
    """Inclusive pixel index range [lo, hi] of centres within r of m, clipped to [0, size − 1]."""
    lo = math.ceil(m - r - 0.5)
    hi = math.floor(m + r - 0.5)
    lo = max(lo, 0.0)
    hi = min(hi, size - 1.0)
    if not (lo <= hi):  # also false for NaN
        return 0, -1
    return int(lo), int(hi)


@nb.njit(inline="always", cache=True, error_model="numpy")
def _cam_point(viewmat: np.ndarray, p0: float, p1: float, p2: float, out: np.ndarray) -> None:
    for r in range(3):
        out[r] = viewmat[r, 0] * p0 + viewmat[r, 1] * p1 + viewmat[r, 2] * p2 + viewmat[r, 3]


@nb.njit(inline="always", cache=True, error_model="numpy")
def _conic_extent(r0: float, r1: float, r2: float, s0: float, s1: float, s2: float) -> tuple[float, float, float]:
    """Centre, half-extent and the dual-conic entry C*_22 of one image axis of a projected disc.

    (r0, r1, r2) is the pixel-axis row and (s0, s1, s2) the depth row of M' (the surfel's (u, v, 1)
    → homogeneous pixel map with u, v in units of 3σ). The disc u² + v² ≤ 1 has the dual image conic
    C* = M' diag(1, 1, −1) M'ᵀ; the tangent lines x = const solve C*00 − 2x C*02 + x² C*22 = 0.
    """
    c00 = r0 * r0 + r1 * r1 - r2 * r2
    c02 = r0 * s0 + r1 * s1 - r2 * s2
    c22 = s0 * s0 + s1 * s1 - s2 * s2
    if not (c22 < 0.0):
        return 0.0, 0.0, c22
    centre = c02 / c22
    ext = math.sqrt(max(0.0, centre * centre - c00 / c22))
    return centre, ext, c22


REC_3DGS = 8
"""3DGS record columns: mx, my, conic (a, b, c) of the inverse low-passed covariance, q = exp(−a), o, lo."""
REC_2DGS = 13
"""2DGS record columns: mx, my, the row-major 3×3 matrix M (surfel (u, v, 1) → homogeneous pixel), o, lo."""
ALPHA_MIN = 1.0 / 255.0


@nb.njit(inline="always", cache=True, error_model="numpy")
def _finish(i, o, mx, my, rx, ry, width, height, rect, rec, col0, do_color, means, sh, campos):
    """Footprint rectangle, the shared record columns (mx, my, o, lo) and the SH colour of Gaussian i.

    lo = log(1/(255·o)) − 1e-3 is the exponent below which α < 1/255. Returns False when culled.
    """
    u0, u1 = _pixel_range(mx, rx, width)
    v0, v1 = _pixel_range(my, ry, height)
    if u0 > u1 or v0 > v1:
        return False
    rect[i, 0], rect[i, 1], rect[i, 2], rect[i, 3] = u0, u1, v0, v1
    rec[i, 0], rec[i, 1] = mx, my
    rec[i, col0 - 2] = o
    rec[i, col0 - 1] = math.log(ALPHA_MIN / o) - 1e-3
    if do_color:
        _sh_color(means, sh, campos, i, rec, col0)
    return True


@nb.njit(inline="always", cache=True, error_model="numpy")
def _sh_color(means, sh, campos, i, rec, col0):
    """rec[i, col0:col0 + 3] = max(0, 0.5 + Σ_k c_k Y_k(dir)), dir = normalise(centre − camera centre)."""
    k = sh.shape[1]
    dx, dy, dz = view_dir(means, campos, i)
    for c in range(3):
        rec[i, col0 + c] = sh_channel(sh, i, c, k, dx, dy, dz)


@nb.njit(parallel=True, cache=True, error_model="numpy")
def setup_3dgs(means, scales, quats, opac, sh, viewmat, K, campos, width, height, near, do_color, depth, rect, rec):
    """EWA projection of 3D Gaussians, culling and (optionally) SH colour in one parallel pass.

    Args:
        means: (N, 3) float32; scales: (N, 3) float32 activated; quats: (N, 4) float32 (w, x, y, z);
        opac: (N,) float32; sh: (N, K, 3) float32 (read only when ``do_color``).
        viewmat: (4, 4) float64 world-to-camera; K: (3, 3) float64; campos: (3,) float64 camera centre.
        depth: (N,) float32 out, view depth of every centre.
        rect: (N, 4) int32 out, inclusive footprint (u0, u1, v0, v1); u0 > u1 when culled.
        rec: (N, ≥ REC_3DGS [+ 3]) float64 out, the record (:data:`REC_3DGS`, then r, g, b), written
            for un-culled Gaussians only.

    Besides the footprint rule, a Gaussian with o < 1/255 is culled: α ≤ o can never reach 1/255.
    """
    n = means.shape[0]
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    lim_x_lo = (-cx - FRUSTUM_MARGIN * width) / fx
    lim_x_hi = (width - cx + FRUSTUM_MARGIN * width) / fx
    lim_y_lo = (-cy - FRUSTUM_MARGIN * height) / fy
    lim_y_hi = (height - cy + FRUSTUM_MARGIN * height) / fy
    v00, v01, v02, v03 = viewmat[0, 0], viewmat[0, 1], viewmat[0, 2], viewmat[0, 3]
    v10, v11, v12, v13 = viewmat[1, 0], viewmat[1, 1], viewmat[1, 2], viewmat[1, 3]
    v20, v21, v22, v23 = viewmat[2, 0], viewmat[2, 1], viewmat[2, 2], viewmat[2, 3]
    for i in nb.prange(n):
        rect[i, 0], rect[i, 1], rect[i, 2], rect[i, 3] = 0, -1, 0, -1
        p0, p1, p2 = np.float64(means[i, 0]), np.float64(means[i, 1]), np.float64(means[i, 2])
        x = v00 * p0 + v01 * p1 + v02 * p2 + v03
        y = v10 * p0 + v11 * p1 + v12 * p2 + v13
        z = v20 * p0 + v21 * p1 + v22 * p2 + v23
        depth[i] = z
        o = np.float64(opac[i])
        if not (z > near) or not (o >= ALPHA_MIN):
            continue
        txz = min(max(x / z, lim_x_lo), lim_x_hi)
        tyz = min(max(y / z, lim_y_lo), lim_y_hi)
        j00, j02 = fx / z, -fx * txz / z
        j11, j12 = fy / z, -fy * tyz / z
        mx = fx * x / z + cx
        my = fy * y / z + cy
        # Cheap conservative cull before the covariance: Σ2D[0, 0] = |J_0 W R S|² ≤ |J_0|² s_max² = b_x
        # (W, R rotations), likewise for [1, 1]. The exact footprint half-width ceil(3√a) is at most
        # 3√b_x + 1, so a centre farther than 3√b_x + 2 beyond the pixel centres (b a little enlarged
        # against rounding) is culled exactly as the full set-up would: the result is unchanged.
        # Squared comparisons, and only for centres off the image: on-screen ones pay two tests.
        dxo = max(0.5 - mx, mx - width + 0.5) - 2.0
        dyo = max(0.5 - my, my - height + 0.5) - 2.0
        if dxo > 0.0 or dyo > 0.0:
            smax = max(np.float64(scales[i, 0]), np.float64(scales[i, 1]), np.float64(scales[i, 2]))
            s2 = smax * smax * (1.0 + 1e-6)
            if dxo > 0.0 and dxo * dxo > 9.0 * ((j00 * j00 + j02 * j02) * s2 + LOWPASS):
                continue
            if dyo > 0.0 and dyo * dyo > 9.0 * ((j11 * j11 + j12 * j12) * s2 + LOWPASS):
                continue
        # rotation from the quaternion (normalised; zero -> identity)
        qw, qx = np.float64(quats[i, 0]), np.float64(quats[i, 1])
        qy, qz = np.float64(quats[i, 2]), np.float64(quats[i, 3])
        qn = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        if qn > 0.0:
            qw, qx, qy, qz = qw / qn, qx / qn, qy / qn, qz / qn
        else:
            qw = 1.0
        r00, r01, r02 = 1.0 - 2.0 * (qy * qy + qz * qz), 2.0 * (qx * qy - qw * qz), 2.0 * (qx * qz + qw * qy)
        r10, r11, r12 = 2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qx * qx + qz * qz), 2.0 * (qy * qz - qw * qx)
        r20, r21, r22 = 2.0 * (qx * qz - qw * qy), 2.0 * (qy * qz + qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy)
        # M = R·S; covariance in world = M Mᵀ; T = J·W (2×3); Σ2D = (T M)(T M)ᵀ.
        a = 0.0
        b = 0.0
        c = 0.0
        for k in range(3):  # column k of W·R·S
            s = np.float64(scales[i, k])
            if k == 0:
                c0, c1, c2 = r00, r10, r20
            elif k == 1:
                c0, c1, c2 = r01, r11, r21
            else:
                c0, c1, c2 = r02, r12, r22
            w0 = (v00 * c0 + v01 * c1 + v02 * c2) * s
            w1 = (v10 * c0 + v11 * c1 + v12 * c2) * s
            w2 = (v20 * c0 + v21 * c1 + v22 * c2) * s
            t0 = j00 * w0 + j02 * w2
            t1 = j11 * w1 + j12 * w2
            a += t0 * t0
            b += t0 * t1
            c += t1 * t1
        a += LOWPASS
        c += LOWPASS
        det = a * c - b * b
        if not (det > 0.0):
            continue
        rx = math.ceil(3.0 * math.sqrt(a))
        ry = math.ceil(3.0 * math.sqrt(c))
        if not _finish(i, o, mx, my, rx, ry, width, height, rect, rec, REC_3DGS, do_color, means, sh, campos):
            continue
        ca = c / det
        rec[i, 2], rec[i, 3], rec[i, 4] = ca, -b / det, a / det
        rec[i, 5] = math.exp(-ca)


@nb.njit(parallel=True, cache=True, error_model="numpy")
def setup_2dgs(means, scales, quats, opac, sh, viewmat, K, campos, width, height, near, do_color, depth, rect, rec):
    """Ray–splat set-up of 2D Gaussian surfels, culling and (optionally) SH colour in one parallel pass.

    As :func:`setup_3dgs` with scales (N, 2) and the record :data:`REC_2DGS`.
    """
    n = means.shape[0]
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    rmin = 3.0 * FILTER_2D
    for i in nb.prange(n):
        R = np.empty((3, 3))
        pc = np.empty(3)
        M = np.empty((3, 3))
        rect[i, 0], rect[i, 1], rect[i, 2], rect[i, 3] = 0, -1, 0, -1
        _cam_point(viewmat, means[i, 0], means[i, 1], means[i, 2], pc)
        z = pc[2]
        depth[i] = z
        o = np.float64(opac[i])
        if not (z > near) or not (o >= ALPHA_MIN):
            continue
        qw, qx = np.float64(quats[i, 0]), np.float64(quats[i, 1])
        qy, qz = np.float64(quats[i, 2]), np.float64(quats[i, 3])
        _quat_to_rot(qw, qx, qy, qz, R)
        for k in range(3):
            if k < 2:
                s = scales[i, k]
                w0 = (viewmat[0, 0] * R[0, k] + viewmat[0, 1] * R[1, k] + viewmat[0, 2] * R[2, k]) * s
                w1 = (viewmat[1, 0] * R[0, k] + viewmat[1, 1] * R[1, k] + viewmat[1, 2] * R[2, k]) * s
                w2 = (viewmat[2, 0] * R[0, k] + viewmat[2, 1] * R[1, k] + viewmat[2, 2] * R[2, k]) * s
            else:
                w0, w1, w2 = pc[0], pc[1], pc[2]
            M[0, k] = fx * w0 + cx * w2
            M[1, k] = fy * w1 + cy * w2
            M[2, k] = w2
        mx = fx * pc[0] / z + cx
        my = fy * pc[1] / z + cy
        ccx, ex, c22 = _conic_extent(3.0 * M[0, 0], 3.0 * M[0, 1], M[0, 2], 3.0 * M[2, 0], 3.0 * M[2, 1], M[2, 2])
        ccy, ey, _ = _conic_extent(3.0 * M[1, 0], 3.0 * M[1, 1], M[1, 2], 3.0 * M[2, 0], 3.0 * M[2, 1], M[2, 2])
        if not (c22 < 0.0):
            continue
        rx = math.ceil(max(abs(ccx - mx) + ex, rmin))
        ry = math.ceil(max(abs(ccy - my) + ey, rmin))
        if not _finish(i, o, mx, my, rx, ry, width, height, rect, rec, REC_2DGS, do_color, means, sh, campos):
            continue
        for r in range(3):
            for k in range(3):
                rec[i, 2 + 3 * r + k] = M[r, k]
