"""Slow, obviously-correct rasteriser: per-pixel loops over a depth-sorted list (tiny scenes only).

Implements ALGORITHMS.md §1 and the footprint rule documented in ``relags/render/_project.py``
from scratch with plain Python floats (float64) and small numpy matrices. No tiles: a pixel visits
every Gaussian whose footprint holds it, nearest centre first.
"""

from __future__ import annotations

import math

import numpy as np

SH_C0 = 0.28209479177387814
SH_C1 = 0.4886025119029199
SH_C2 = [1.0925484305920792, -1.0925484305920792, 0.31539156525252005, -1.0925484305920792, 0.5462742152960396]
SH_C3 = [-0.5900435899266435, 2.890611442640554, -0.4570457994644658, 0.3731763325901154,
         -0.4570457994644658, 1.445305721320277, -0.5900435899266435]  # fmt: skip


def quat_to_rot(q):
    w, x, y, z = (float(v) for v in q)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


def sh_color(coeffs, d):
    """coeffs (K, 3), d unit direction -> rgb list: max(0, 0.5 + Σ c_k Y_k(d))."""
    x, y, z = d
    basis = [SH_C0]
    if len(coeffs) > 1:
        basis += [-SH_C1 * y, SH_C1 * z, -SH_C1 * x]
    if len(coeffs) > 4:
        xx, yy, zz = x * x, y * y, z * z
        basis += [SH_C2[0] * x * y, SH_C2[1] * y * z, SH_C2[2] * (2 * zz - xx - yy), SH_C2[3] * x * z,
                  SH_C2[4] * (xx - yy)]  # fmt: skip
    if len(coeffs) > 9:
        basis += [SH_C3[0] * y * (3 * xx - yy), SH_C3[1] * x * y * z, SH_C3[2] * y * (4 * zz - xx - yy),
                  SH_C3[3] * z * (2 * zz - 3 * xx - 3 * yy), SH_C3[4] * x * (4 * zz - xx - yy),
                  SH_C3[5] * z * (xx - yy), SH_C3[6] * x * (xx - 3 * yy)]  # fmt: skip
    return [max(0.0, 0.5 + sum(basis[k] * float(coeffs[k][c]) for k in range(len(coeffs)))) for c in range(3)]


def pixel_range(m, r, size):
    lo = max(math.ceil(m - r - 0.5), 0)
    hi = min(math.floor(m + r - 0.5), size - 1)
    return (lo, hi) if lo <= hi else None


def project_one(scene, i, viewmat, K, W, H, near):
    """Screen set-up of Gaussian i or None when culled: dict(depth, mx, my, rect, eval)."""
    Rcw, tcw = viewmat[:3, :3], viewmat[:3, 3]
    pc = Rcw @ np.asarray(scene.means[i], float) + tcw
    x, y, z = pc
    if not z > near:
        return None
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    mx, my = fx * x / z + cx, fy * y / z + cy
    R = quat_to_rot(scene.quats[i])
    o = float(scene.opacities[i])
    if scene.kind == "3dgs":
        S = np.diag(np.asarray(scene.scales[i], float))
        cov = R @ S @ S @ R.T
        # 3DGS clamps x/z, y/z to the frustum widened by 15 % of the image per side.
        txz = min(max(x / z, (-cx - 0.15 * W) / fx), (W - cx + 0.15 * W) / fx)
        tyz = min(max(y / z, (-cy - 0.15 * H) / fy), (H - cy + 0.15 * H) / fy)
        J = np.array([[fx / z, 0.0, -fx * txz / z], [0.0, fy / z, -fy * tyz / z]])
        cov2 = J @ Rcw @ cov @ Rcw.T @ J.T + 0.3 * np.eye(2)
        if not np.linalg.det(cov2) > 0:
            return None
        inv = np.linalg.inv(cov2)
        rx, ry = math.ceil(3 * math.sqrt(cov2[0, 0])), math.ceil(3 * math.sqrt(cov2[1, 1]))

        def evaluate(px, py):
            d = np.array([px - mx, py - my])
            return min(0.99, o * math.exp(-0.5 * float(d @ inv @ d)))

    else:
        su, sv = (float(s) for s in scene.scales[i])
        Kf = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
        # M: surfel coordinates (u, v, 1) -> homogeneous pixel coordinates.
        M = Kf @ np.column_stack([Rcw @ R[:, 0] * su, Rcw @ R[:, 1] * sv, pc])
        # Axis-aligned box of the projected 3σ disc: dual conic M3 diag(1,1,-1) M3ᵀ.
        M3 = M @ np.diag([3.0, 3.0, 1.0])
        C = M3 @ np.diag([1.0, 1.0, -1.0]) @ M3.T
        if not C[2, 2] < 0:
            return None
        ccx, ccy = C[0, 2] / C[2, 2], C[1, 2] / C[2, 2]
        ex = math.sqrt(max(0.0, ccx * ccx - C[0, 0] / C[2, 2]))
        ey = math.sqrt(max(0.0, ccy * ccy - C[1, 1] / C[2, 2]))
        rx = math.ceil(max(abs(ccx - mx) + ex, 3 * 0.7071))
        ry = math.ceil(max(abs(ccy - my) + ey, 3 * 0.7071))

        def evaluate(px, py):
            # Solve M (u, v, 1)ᵀ ∝ (px, py, 1): two linear equations in u, v.
            A = np.array([[px * M[2, 0] - M[0, 0], px * M[2, 1] - M[0, 1]],
                          [py * M[2, 0] - M[1, 0], py * M[2, 1] - M[1, 1]]])  # fmt: skip
            rhs = -np.array([px * M[2, 2] - M[0, 2], py * M[2, 2] - M[1, 2]])
            rho2d = 2.0 * ((px - mx) ** 2 + (py - my) ** 2)
            rho, depth = rho2d, M[2, 2]
            if np.linalg.det(A) != 0:
                u, v = np.linalg.solve(A, rhs)
                if u * u + v * v <= rho2d:
                    rho, depth = u * u + v * v, M[2, 0] * u + M[2, 1] * v + M[2, 2]
            if depth < near:
                return 0.0
            return min(0.99, o * math.exp(-0.5 * rho))

    xr, yr = pixel_range(mx, rx, W), pixel_range(my, ry, H)
    if xr is None or yr is None:
        return None
    return dict(depth=float(z), rect=(xr[0], xr[1], yr[0], yr[1]), evaluate=evaluate)


def rasterize_reference(scene, camera, labels=None, codes=None, background=(0.0, 0.0, 0.0), near=0.2):
    """Everything at once, slowly. Returns a dict of numpy arrays (see RasterResult)."""
    W, H, n = int(camera.width), int(camera.height), scene.n
    viewmat, K = np.asarray(camera.viewmat, float), np.asarray(camera.K, float)
    campos = -viewmat[:3, :3].T @ viewmat[:3, 3]
    setups = {}
    for i in range(n):
        s = project_one(scene, i, viewmat, K, W, H, near)
        if s is not None:
            setups[i] = s
    # the documented order: float32 view depth, ties by index
    ordered = sorted(setups, key=lambda i: (np.float32(setups[i]["depth"]), i))
    colors = {}
    for i in ordered:
        d = np.asarray(scene.means[i], float) - campos
        colors[i] = sh_color(np.asarray(scene.sh[i], float), d / np.linalg.norm(d))
    img = np.zeros((H, W, 3))
    alpha = np.zeros((H, W))
    dom = np.full((H, W), -1, np.int32)
    domw = np.zeros((H, W))
    maxw = np.zeros(n)
    S = 0 if labels is None else labels.shape[0]
    Dc = 0 if codes is None else codes.shape[1]
    trace = np.zeros((S, n, Dc))
    count = np.zeros(n, np.int64)
    for py in range(H):
        for px in range(W):
            T = 1.0
            for i in ordered:
                u0, u1, v0, v1 = setups[i]["rect"]
                if not (u0 <= px <= u1 and v0 <= py <= v1):
                    continue
                a = setups[i]["evaluate"](px + 0.5, py + 0.5)
                if a < 1.0 / 255.0:
                    continue
                if T * (1.0 - a) < 1e-4:
                    break
                w = a * T
                for c in range(3):
                    img[py, px, c] += w * colors[i][c]
                if w > domw[py, px]:
                    domw[py, px], dom[py, px] = w, i
                maxw[i] = max(maxw[i], w)
                count[i] += 1
                for s in range(S):
                    lab = labels[s, py, px]
                    if lab >= 0:
                        trace[s, i] += w * codes[lab]
                T *= 1.0 - a
            alpha[py, px] = 1.0 - T
            img[py, px] += T * np.asarray(background, float)
    depth = np.array([(viewmat[:3, :3] @ np.asarray(m, float) + viewmat[:3, 3])[2] for m in scene.means])
    return dict(color=img, alpha=alpha, dominant_id=dom, dominant_weight=domw, max_weight=maxw, trace=trace,
                trace_count=count, depth=depth)  # fmt: skip
