"""Slow, obviously-correct references for the synthetic generator (loops, brute force, dense sampling)."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np


def majority_loop(lab: np.ndarray, n: int, gt: np.ndarray) -> list[int]:
    """Most frequent gt id (>= 0) under each mask, ties to the smallest id; −1 when none."""
    out = []
    for k in range(n):
        c = Counter(int(g) for g in gt[lab == k] if g >= 0)
        if not c:
            out.append(-1)
            continue
        best = max(c.values())
        out.append(min(g for g, v in c.items() if v == best))
    return out


def quat_to_matrix(q) -> np.ndarray:
    """Rotation matrix of a unit quaternion (w, x, y, z), written out."""
    w, x, y, z = (float(v) for v in q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


def prim_boundary_points(p: dict, n: int = 64) -> np.ndarray:
    """Dense points on the boundary of a primitive as stored in gt/scene.json (independent of the generator).

    Boxes: a grid on every face; cylinders/frustums: ``n`` points on each rim circle; ellipsoids: an
    (n × n/2) latitude/longitude grid. Extremes along any axis are attained within 1 mm for the
    sizes used here.
    """
    c, R, s = np.asarray(p["center"]), np.asarray(p["R"]), p["size"]
    pts = []
    if p["shape"] == "box":  # a 21 × 21 grid on each face (corners and edges included)
        t = [-1 + 2 * i / 20 for i in range(21)]
        for ax in range(3):
            u, v = [k for k in range(3) if k != ax]
            for sgn in (-1, 1):
                for a in t:
                    for b in t:
                        q = [0.0, 0.0, 0.0]
                        q[ax], q[u], q[v] = sgn * s[ax], a * s[u], b * s[v]
                        pts.append(q)
    elif p["shape"] in ("cylinder", "frustum"):
        r0, r1, h = (s[0], s[0], s[1]) if p["shape"] == "cylinder" else s
        for i in range(n):
            a = 2 * math.pi * i / n
            pts.append([r0 * math.cos(a), r0 * math.sin(a), -h])
            pts.append([r1 * math.cos(a), r1 * math.sin(a), h])
    else:
        for i in range(n):
            for j in range(n // 2 + 1):
                a, b = 2 * math.pi * i / n, math.pi * j / (n // 2)
                pts.append([s[0] * math.cos(a) * math.sin(b), s[1] * math.sin(a) * math.sin(b), s[2] * math.cos(b)])
    return np.asarray(pts) @ R.T + c


def object_points(obj: dict) -> np.ndarray:
    """Boundary points of every primitive of one scene.json object."""
    return np.concatenate([prim_boundary_points(q) for p in obj["parts"] for s in p["subparts"] for q in s["primitives"]])


def rasterize_polygon_loop(poly, h: int, w: int) -> np.ndarray:
    """Even-odd point-in-polygon test at every pixel index (x = column, y = row)."""
    out = np.zeros((h, w), bool)
    xs, ys = [float(p[0]) for p in poly], [float(p[1]) for p in poly]
    n = len(xs)
    for r in range(h):
        for col in range(w):
            inside = False
            j = n - 1
            for i in range(n):
                if (ys[i] > r) != (ys[j] > r) and col < (xs[j] - xs[i]) * (r - ys[i]) / (ys[j] - ys[i]) + xs[i]:
                    inside = not inside
                j = i
            out[r, col] = inside
    return out
