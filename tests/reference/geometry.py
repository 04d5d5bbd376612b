"""Slow, obviously-correct references for relags.graph.geometry (loops, brute force, Monte Carlo)."""

from __future__ import annotations

import math

import numpy as np


def sor_mask_bruteforce(points: np.ndarray, k: int, std_ratio: float) -> np.ndarray:
    """Statistical outlier removal with a full distance matrix and a Python loop."""
    n = len(points)
    if n <= k:
        return np.ones(n, bool)
    means = []
    for i in range(n):
        d = sorted(math.dist(points[i], points[j]) for j in range(n) if j != i)
        means.append(sum(d[:k]) / k)
    mu = sum(means) / n
    sigma = math.sqrt(sum((m - mu) ** 2 for m in means) / (n - 1))
    return np.array([m <= mu + std_ratio * sigma for m in means])


def node_descriptor_loop(center, R, h) -> list[float]:
    """One node descriptor, written out dimension by dimension."""
    h0, h1, h2 = (float(v) for v in h)
    return [
        *map(float, center), h0, h1, h2, math.log(h0), math.log(h1), math.log(h2),
        h0 / h1, h1 / h2, h0 / h2, 8 * h0 * h1 * h2,
        R[0][0], R[1][0], R[2][0], R[0][1], R[1][1], R[2][1],
    ]


def edge_descriptor_loop(ci, Ri, hi, cj, Rj, hj) -> list[float]:
    """One edge descriptor i → j with explicit loops over the axes."""
    d = [cj[a] - ci[a] for a in range(3)]
    n = math.sqrt(sum(x * x for x in d))
    u = [x / n for x in d] if n > 0 else [0.0, 0.0, 0.0]
    dots = [sum(Ri[a][k] * Rj[a][k] for a in range(3)) for k in range(3)]
    ratio = [hj[k] / hi[k] for k in range(3)]
    logvol = math.log(hj[0] * hj[1] * hj[2]) - math.log(hi[0] * hi[1] * hi[2])
    delta = []
    for k in range(3):
        local = sum(Ri[a][k] * d[a] for a in range(3))
        reach = hi[k]
        for m in range(3):
            reach += abs(sum(Ri[a][k] * Rj[a][m] for a in range(3))) * hj[m]
        delta.append(max(abs(local) - reach, 0.0))
    gap = math.sqrt(sum(x * x for x in delta))
    overlap = [min(max(1 - delta[k] / (hi[k] + hj[k]), 0.0), 1.0) for k in range(3)]
    return [*d, n, *u, *dots, *ratio, logvol, gap, d[2], *overlap]


def box_distance_sampled(a, b, n: int = 40) -> float:
    """Minimum distance between two boxes from dense surface grids (an upper bound, tight as n grows)."""
    def surface(o):
        t = np.linspace(-1, 1, n)
        pts = []
        for ax in range(3):
            for s in (-1, 1):
                u, v = np.meshgrid(t, t)
                loc = np.zeros((n * n, 3))
                others = [k for k in range(3) if k != ax]
                loc[:, ax] = s
                loc[:, others[0]] = u.ravel()
                loc[:, others[1]] = v.ravel()
                pts.append(o.center + (loc * o.half_extents) @ o.R.T)
        return np.vstack(pts)

    from scipy.spatial import cKDTree

    pa, pb = surface(a), surface(b)
    if a.contains(pb).any() or b.contains(pa).any():
        return 0.0
    return float(cKDTree(pb).query(pa)[0].min())


def iou_monte_carlo(a, b, n: int = 400_000, seed: int = 0) -> float:
    """IoU from uniform samples in each box: V∩ estimated from both boxes' samples."""
    rng = np.random.default_rng(seed)
    def sample(o):
        loc = rng.uniform(-1, 1, (n, 3)) * o.half_extents
        return o.center + loc @ o.R.T
    fa = b.contains(sample(a)).mean()  # V∩ / Va
    fb = a.contains(sample(b)).mean()  # V∩ / Vb
    inter = 0.5 * (fa * a.volume + fb * b.volume)
    return float(inter / (a.volume + b.volume - inter))
