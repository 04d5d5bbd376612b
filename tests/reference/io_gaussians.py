"""Slow, obviously-correct reference for reading INRIA Gaussian PLYs: plyfile + plain loops."""

from __future__ import annotations

import math

import numpy as np
from plyfile import PlyData


def read_gaussians_reference(path, rows=None) -> dict[str, np.ndarray]:
    """Activated parameters of a Gaussian PLY, computed one Gaussian and one coefficient at a time.

    Args:
        path: the PLY file.
        rows: optional (R,) vertex indices to compute (default: all, in order).

    Returns:
        dict with means (R,3), scales (R,S), quats (R,4), opacities (R,), sh (R,K,3) (float64).
    """
    v = PlyData.read(str(path))["vertex"]
    names = [p.name for p in v.properties]
    rows = range(v.count) if rows is None else [int(r) for r in rows]
    n = len(rows)
    n_rest = sum(1 for nm in names if nm.startswith("f_rest_"))
    k = n_rest // 3 + 1
    ns = 3 if "scale_2" in names else 2
    out = {
        "means": np.zeros((n, 3)),
        "scales": np.zeros((n, ns)),
        "quats": np.zeros((n, 4)),
        "opacities": np.zeros(n),
        "sh": np.zeros((n, k, 3)),
    }
    for i, r in enumerate(rows):
        row = v[r]
        out["means"][i] = [float(row["x"]), float(row["y"]), float(row["z"])]
        for s in range(ns):
            out["scales"][i, s] = math.exp(float(row[f"scale_{s}"]))
        q = [float(row[f"rot_{j}"]) for j in range(4)]
        norm = math.sqrt(sum(c * c for c in q))
        out["quats"][i] = [c / norm for c in q]
        out["opacities"][i] = 1.0 / (1.0 + math.exp(-float(row["opacity"])))
        for c in range(3):
            out["sh"][i, 0, c] = float(row[f"f_dc_{c}"])
            for j in range(k - 1):  # channel-major: all of R, then G, then B
                out["sh"][i, 1 + j, c] = float(row[f"f_rest_{c * (k - 1) + j}"])
    return out
