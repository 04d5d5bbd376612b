"""Slow, obviously-correct references for the hierarchy's graph steps (§3a–3b): brute-force KNN,
per-Gaussian code labels and the per-edge reweighting votes, written as plain loops."""

from __future__ import annotations

import math

import numpy as np


def knn_bruteforce(points: np.ndarray, k: int, radius: float = math.inf):
    """Sorted full distance rows; the k nearest others within ``radius``; −1 / 0 padded."""
    n = len(points)
    index = np.full((n, k), -1, np.int64)
    sq = np.zeros((n, k))
    for i in range(n):
        cand = []
        for j in range(n):
            if j == i:
                continue
            d2 = float(sum((float(a) - float(b)) ** 2 for a, b in zip(points[i], points[j])))
            if math.sqrt(d2) <= radius:
                cand.append((d2, j))
        cand.sort()
        for c, (d2, j) in enumerate(cand[:k]):
            index[i, c] = j
            sq[i, c] = d2
    return index, sq


def labels_loop(trace: np.ndarray, codes: np.ndarray, reached: np.ndarray, tau: float) -> np.ndarray:
    """Per Gaussian: cosine with every code, the best one (background last) if > tau."""
    n, k1 = trace.shape[0], codes.shape[0]
    out = np.full(n, -1)
    for i in range(n):
        if not reached[i]:
            continue
        t = trace[i].astype(np.float64)
        nt = math.sqrt(float(t @ t))
        if nt == 0:
            continue
        best, best_cos = -1, -math.inf
        for c in range(k1):
            cc = codes[c].astype(np.float64)
            cos = float(t @ cc) / (nt * math.sqrt(float(cc @ cc)))
            if cos > best_cos:
                best, best_cos = c, cos
        if best_cos > tau and best != k1 - 1:
            out[i] = best
    return out


def votes_loop(index, views):
    """neg/pos per KNN entry summed over views given as (labels, reached, depth) triples."""
    n, k = index.shape
    neg = np.zeros((n, k))
    pos = np.zeros((n, k))
    for labels, reached, depth in views:
        for i in range(n):
            for c in range(k):
                j = index[i, c]
                if j < 0 or not reached[i] or labels[i] < 0 or labels[j] < 0:
                    continue
                f = 1.0 / (1.0 + max(0.0, float(depth[i]) - 5.0))
                if labels[i] != labels[j]:
                    neg[i, c] += f
                else:
                    pos[i, c] += f
    return neg, pos


def undirected_weights_dense(index, sqdist, scale):
    """Dense (N, N) directed weight matrix, averaged with its transpose, upper triangle as a dict."""
    n, k = index.shape
    ds = [float(sqdist[i, c]) for i in range(n) for c in range(k) if index[i, c] >= 0]
    mean = sum(ds) / len(ds)
    W = np.zeros((n, n))
    for i in range(n):
        for c in range(k):
            j = index[i, c]
            if j >= 0 and j != i:
                W[i, j] += scale / (1.0 + float(sqdist[i, c]) / mean)
    U = (W + W.T) / 2
    return {(i, j): U[i, j] for i in range(n) for j in range(i + 1, n) if U[i, j] != 0}
