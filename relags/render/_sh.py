"""View-dependent colour from real spherical harmonics of degree 0..3 (as 3DGS evaluates them).

colour = max(0, 0.5 + Σ_k c_k · Y_k(dir)), dir = normalise(centre − camera centre). The basis is the
usual real SH basis with the sign convention of 3DGS/plenoxels (Y_1 = −C1·y, +C1·z, −C1·x, ...).
"""

from __future__ import annotations

import numba as nb
import numpy as np

C0 = 0.28209479177387814
C1 = 0.4886025119029199
C2 = (1.0925484305920792, -1.0925484305920792, 0.31539156525252005, -1.0925484305920792, 0.5462742152960396)
C3 = (
    -0.5900435899266435,
    2.890611442640554,
    -0.4570457994644658,
    0.3731763325901154,
    -0.4570457994644658,
    1.445305721320277,
    -0.5900435899266435,
)


@nb.njit(inline="always", cache=True)
def _basis(x: float, y: float, z: float, out: np.ndarray, k: int) -> None:
    """Write the first ``k`` SH basis values for unit direction (x, y, z) into ``out``."""
    out[0] = C0
    if k > 1:
        out[1] = -C1 * y
        out[2] = C1 * z
        out[3] = -C1 * x
    if k > 4:
        xx, yy, zz = x * x, y * y, z * z
        out[4] = C2[0] * x * y
        out[5] = C2[1] * y * z
        out[6] = C2[2] * (2.0 * zz - xx - yy)
        out[7] = C2[3] * x * z
        out[8] = C2[4] * (xx - yy)
        if k > 9:
            out[9] = C3[0] * y * (3.0 * xx - yy)
            out[10] = C3[1] * x * y * z
            out[11] = C3[2] * y * (4.0 * zz - xx - yy)
            out[12] = C3[3] * z * (2.0 * zz - 3.0 * xx - 3.0 * yy)
            out[13] = C3[4] * x * (4.0 * zz - xx - yy)
            out[14] = C3[5] * z * (xx - yy)
            out[15] = C3[6] * x * (xx - 3.0 * yy)


@nb.njit(parallel=True, cache=True)
def sh_colors_kernel(means: np.ndarray, sh: np.ndarray, campos: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(N, 3) float32 colours for the Gaussians with ``valid`` set (others stay 0).

    Args:
        means: (N, 3) float32 centres.
        sh: (N, K, 3) float32 coefficients.
        campos: (3,) float64 camera centre.
        valid: (N,) bool, which Gaussians to evaluate.
    """
    n, k = sh.shape[0], sh.shape[1]
    out = np.zeros((n, 3), np.float32)
    for i in nb.prange(n):
        if not valid[i]:
            continue
        basis = np.empty(16)
        dx = means[i, 0] - campos[0]
        dy = means[i, 1] - campos[1]
        dz = means[i, 2] - campos[2]
        nrm = np.sqrt(dx * dx + dy * dy + dz * dz)
        if nrm > 0.0:
            dx, dy, dz = dx / nrm, dy / nrm, dz / nrm
        _basis(dx, dy, dz, basis, k)
        for c in range(3):
            acc = 0.5
            for j in range(k):
                acc += basis[j] * sh[i, j, c]
            out[i, c] = max(acc, 0.0)
    return out
