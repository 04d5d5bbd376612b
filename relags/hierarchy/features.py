"""Per-Gaussian point features used by the hierarchy: view-dependent colour and splat normals (§3c)."""

from __future__ import annotations

import numpy as np
from jaxtyping import Float

from relags.render.sh import C0 as _C0, C1 as _C1, C2 as _C2, C3 as _C3  # one copy of the SH constants
from relags.scene import GaussianScene


def sh_basis(dirs: Float[np.ndarray, "N 3"], degree: int) -> Float[np.ndarray, "N K"]:
    """Real SH basis of the 3DGS convention up to ``degree`` (0..3), K = (degree + 1)².

    >>> sh_basis(np.array([[0.0, 0.0, 1.0]]), 0).round(4).tolist()
    [[0.2821]]
    """
    x, y, z = dirs[:, 0], dirs[:, 1], dirs[:, 2]
    cols = [np.full_like(x, _C0)]
    if degree >= 1:
        cols += [-_C1 * y, _C1 * z, -_C1 * x]
    if degree >= 2:
        xx, yy, zz, xy, yz, xz = x * x, y * y, z * z, x * y, y * z, x * z
        cols += [_C2[0] * xy, _C2[1] * yz, _C2[2] * (2 * zz - xx - yy), _C2[3] * xz, _C2[4] * (xx - yy)]
    if degree >= 3:
        cols += [
            _C3[0] * y * (3 * xx - yy),
            _C3[1] * xy * z,
            _C3[2] * y * (4 * zz - xx - yy),
            _C3[3] * z * (2 * zz - 3 * xx - 3 * yy),
            _C3[4] * x * (4 * zz - xx - yy),
            _C3[5] * z * (xx - yy),
            _C3[6] * x * (xx - 3 * yy),
        ]
    return np.stack(cols, axis=1)


def view_colors(scene: GaussianScene, viewpoint: tuple[float, float, float]) -> Float[np.ndarray, "N 3"]:
    """(N, 3) float32 SH colour seen from ``viewpoint``: clamp(SH(dir) + 0.5, 0, 1) (ALGORITHMS.md §3c).

    The direction is from the viewpoint to each centre; a scene without higher SH bands gives its
    degree-0 colour.
    """
    deg = scene.sh_degree
    d = scene.means.astype(np.float64) - np.asarray(viewpoint, np.float64)[None]
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    basis = sh_basis(d, deg)  # [N, K]
    rgb = np.einsum("nk,nkc->nc", basis, scene.sh.astype(np.float64))
    return np.clip(rgb + 0.5, 0.0, 1.0).astype(np.float32)


def quat_to_rotmat(q: Float[np.ndarray, "N 4"]) -> Float[np.ndarray, "N 3 3"]:
    """(N, 3, 3) rotation matrices of (w, x, y, z) quaternions (normalised first)."""
    q = q.astype(np.float64)
    q = q / np.maximum(np.linalg.norm(q, axis=1, keepdims=True), 1e-12)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    R = np.empty((q.shape[0], 3, 3))
    R[:, 0, 0] = 1 - 2 * (y * y + z * z)
    R[:, 0, 1] = 2 * (x * y - w * z)
    R[:, 0, 2] = 2 * (x * z + w * y)
    R[:, 1, 0] = 2 * (x * y + w * z)
    R[:, 1, 1] = 1 - 2 * (x * x + z * z)
    R[:, 1, 2] = 2 * (y * z - w * x)
    R[:, 2, 0] = 2 * (x * z - w * y)
    R[:, 2, 1] = 2 * (y * z + w * x)
    R[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def splat_normals(scene: GaussianScene) -> Float[np.ndarray, "N 3"]:
    """(N, 3) float32 unit normals flipped so that n_z >= 0 (ALGORITHMS.md §3c).

    2DGS: the third COLUMN of R(q) (the reference takes the third row, a defect). 3DGS: the
    column of the smallest-scale axis.
    """
    R = quat_to_rotmat(scene.quats)
    if scene.kind == "2dgs":
        n = R[:, :, 2]
    else:
        axis = np.argmin(scene.scales, axis=1)
        n = np.take_along_axis(R, axis[:, None, None].repeat(3, axis=1), axis=2)[:, :, 0]
    n = np.where(n[:, 2:3] < 0, -n, n)
    return n.astype(np.float32)
