"""Deterministic 2-D layouts for scene-graph drawings (no networkx).

Nodes sit where their 3-D centres are — projected into a camera, or seen from "above" (the two
principal axes of the centres) — and nodes that would overlap are pushed apart, nothing else moves,
so the picture keeps the scene's geometry.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Float

from relags.scene import Camera


def top_down(centers: Float[np.ndarray, "M 3"]) -> Float[np.ndarray, "M 2"]:
    """(M, 3) centres → (M, 2) coordinates on their two principal axes (the largest-variance plane).

    Axis signs are fixed (largest absolute loading positive), so the layout is deterministic.
    """
    c = np.asarray(centers, np.float64)
    if c.shape[0] < 2:
        return np.zeros((c.shape[0], 2))
    x = c - c.mean(axis=0)
    _, _, vt = np.linalg.svd(x, full_matrices=False)
    axes = vt[:2]  # [2, 3]
    sign = np.sign(axes[np.arange(2), np.argmax(np.abs(axes), axis=1)])
    return x @ (axes * sign[:, None]).T


def projected(centers: Float[np.ndarray, "M 3"], camera: Camera) -> Float[np.ndarray, "M 2"]:
    """(M, 3) world centres → (M, 2) plot coordinates (u, −v) in the camera's image.

    Centres behind the camera are mirrored in front (z → |z|, at least 1e-6) so that they still get
    a finite place; draw them knowing the view does not see them.
    """
    c = np.asarray(centers, np.float64)
    cam = c @ camera.R.T + camera.t  # [M, 3]
    z = np.maximum(np.abs(cam[:, 2]), 1e-6)
    u = camera.fx * cam[:, 0] / z + camera.cx
    v = camera.fy * cam[:, 1] / z + camera.cy
    return np.stack([u, -v], axis=1)


def separate(
    init: Float[np.ndarray, "M 2"], min_dist: float = 0.1, iterations: int = 100, max_nodes: int = 1500
) -> Float[np.ndarray, "M 2"]:
    """Pull apart nodes closer than ``min_dist`` (a fraction of the layout's extent), moving no other.

    Each iteration, every pair closer than ``min_dist`` (in coordinates scaled so that the longer
    side of the start's bounding box is 1) is pushed apart symmetrically by half its overlap each,
    all pairs at once (Jacobi steps); coincident nodes separate along a fixed per-node direction
    (the golden angle times the index). Stops early when no pair overlaps.

    Args:
        init: (M, 2) start positions.
        min_dist: wanted smallest distance between nodes, relative to the extent.
        iterations: most steps.
        max_nodes: above this many nodes the (M, M) pair arrays get large: the start is returned.

    Returns:
        (M, 2) positions in the start's coordinate frame.
    """
    p0 = np.asarray(init, np.float64)
    m = p0.shape[0]
    if m < 2 or m > max_nodes:
        return p0.copy()
    lo, span = p0.min(axis=0), float(np.ptp(p0, axis=0).max())
    span = span if span > 0 else 1.0
    pos = (p0 - lo) / span
    ang = np.arange(m) * 2.399963229728653
    tie = np.stack([np.cos(ang), np.sin(ang)], axis=1)  # [M, 2]
    for _ in range(iterations):
        delta = pos[:, None, :] - pos[None, :, :]  # [M, M, 2], i minus j
        dist = np.sqrt((delta**2).sum(-1))
        np.fill_diagonal(dist, np.inf)
        over = np.maximum(min_dist - dist, 0.0)
        if not over.any():
            break
        coincident = dist < 1e-12
        unit = np.where(coincident[..., None], (tie[:, None, :] - tie[None, :, :]), delta)
        norm = np.sqrt((unit**2).sum(-1))
        unit = unit / np.where(norm > 0, norm, 1.0)[..., None]
        pos = pos + (0.5 * over[..., None] * unit).sum(axis=1)
    return pos * span + lo
