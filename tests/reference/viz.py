"""Slow, obviously-correct references for relags.viz (plain Python loops, colorsys)."""

from __future__ import annotations

import colorsys
import math

import numpy as np

MASK64 = (1 << 64) - 1


def splitmix64(x: int) -> int:
    """SplitMix64's finaliser on a Python int (explicit 64-bit wrap)."""
    z = (x + 0x9E3779B97F4A7C15) & MASK64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK64
    return z ^ (z >> 31)


def cluster_color_loop(i: int, salt: int = 0, background=(0, 0, 0)) -> tuple[int, int, int]:
    """The palette colour of one id, with colorsys."""
    if i < 0:
        return tuple(background)
    h = splitmix64(i ^ ((salt & 0xFFFFFFFF) << 32))
    hue = math.fmod(i * 0.6180339887498949 + salt * 0.1234567, 1.0)
    sat = 0.45 + 0.55 * ((h & 0xFFFF) / 65535.0)
    val = 0.60 + 0.40 * (((h >> 16) & 0xFFFF) / 65535.0)
    return tuple(min(255, max(0, round(c * 255.0))) for c in colorsys.hsv_to_rgb(hue, sat, val))


def mask_loop(dominant: np.ndarray, gaussians) -> np.ndarray:
    """Pixel by pixel: is the dominant Gaussian one of ``gaussians``?"""
    chosen = {int(g) for g in gaussians}
    h, w = dominant.shape
    out = np.zeros((h, w), bool)
    for y in range(h):
        for x in range(w):
            out[y, x] = int(dominant[y, x]) >= 0 and int(dominant[y, x]) in chosen
    return out


def separate_loop(init: np.ndarray, min_dist: float, iterations: int) -> np.ndarray:
    """Overlap removal written pair by pair (Jacobi steps, as documented in relags.viz.layout)."""
    pts = [list(map(float, p)) for p in init]
    m = len(pts)
    if m < 2:
        return np.array(pts, np.float64).reshape(m, 2)
    xs, ys = [p[0] for p in pts], [p[1] for p in pts]
    lo = (min(xs), min(ys))
    span = max(max(xs) - lo[0], max(ys) - lo[1]) or 1.0
    pos = [[(p[0] - lo[0]) / span, (p[1] - lo[1]) / span] for p in pts]
    tie = [(math.cos(i * 2.399963229728653), math.sin(i * 2.399963229728653)) for i in range(m)]
    for _ in range(iterations):
        moves = [[0.0, 0.0] for _ in range(m)]
        any_overlap = False
        for i in range(m):
            for j in range(m):
                if i == j:
                    continue
                dx, dy = pos[i][0] - pos[j][0], pos[i][1] - pos[j][1]
                d = math.hypot(dx, dy)
                over = max(min_dist - d, 0.0)
                if over <= 0:
                    continue
                any_overlap = True
                if d < 1e-12:
                    dx, dy = tie[i][0] - tie[j][0], tie[i][1] - tie[j][1]
                n = math.hypot(dx, dy) or 1.0
                moves[i][0] += 0.5 * over * dx / n
                moves[i][1] += 0.5 * over * dy / n
        if not any_overlap:
            break
        pos = [[p[0] + mv[0], p[1] + mv[1]] for p, mv in zip(pos, moves)]
    return np.array([[p[0] * span + lo[0], p[1] * span + lo[1]] for p in pos])


def top_k_edges_loop(src, dst, best_scores, k):
    """Reference for ``relags.viz.graph_draw.top_k_edges``: for each node, sort the edges touching it
    (score descending, then src, dst) and take the first k; return the union as a set of edge
    positions. ``best_scores[i]`` is None for an edge whose predicates are all 'none'."""
    nodes = set(src) | set(dst)
    keep = set()
    for n in nodes:
        mine = [i for i in range(len(src)) if (src[i] == n or dst[i] == n) and best_scores[i] is not None]
        mine.sort(key=lambda i: (-best_scores[i], src[i], dst[i]))
        keep |= set(mine[:k])
    return keep
