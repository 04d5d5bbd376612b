"""Slow, obviously-correct connected components (breadth-first search), shared by the loop references."""

from __future__ import annotations

from collections import deque


def bfs_components(nodes, nbrs) -> list[list[int]]:
    """Components of the undirected graph ``nbrs`` (node -> set of nodes) over ``nodes``, each a
    sorted list, in the order of their first node in ``nodes``."""
    out, seen = [], set()
    for i in nodes:
        if i in seen:
            continue
        comp, q = [], deque([i])
        seen.add(i)
        while q:
            a = q.popleft()
            comp.append(a)
            for b in nbrs[a]:
                if b not in seen:
                    seen.add(b)
                    q.append(b)
        out.append(sorted(comp))
    return out
