"""Loop references for the graph transformer's scatter-based attention (relags.graph.model)."""

from __future__ import annotations

import math

import numpy as np


def edge_attention_loop(q, k, v, pe, src, dst, num_nodes, heads):
    """Per target node and head: softmax over its incoming edges of (q_j + pe_ij)·k_i/√d, Σ α v_i."""
    q, k, v, pe = (np.asarray(a, np.float64) for a in (q, k, v, pe))
    width = q.shape[1]
    dh = width // heads
    out = np.zeros((num_nodes, width))
    for j in range(num_nodes):
        inc = [e for e in range(len(src)) if dst[e] == j]
        if not inc:
            continue
        for h in range(heads):
            sl = slice(h * dh, (h + 1) * dh)
            logits = [float((q[j, sl] + pe[e, sl]) @ k[src[e], sl]) / math.sqrt(dh) for e in inc]
            mx = max(logits)
            w = [math.exp(x - mx) for x in logits]
            z = sum(w)
            for e, wi in zip(inc, w):
                out[j, sl] += wi / z * v[src[e], sl]
    return out
