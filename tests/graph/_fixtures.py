"""Tiny 3DSSG-format scans with planted geometric relations (written the way 3RScan ships them)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from relags.io import PointCloud, write_points_ply

CLASSES = ("chair", "table", "cabinet", "lamp", "box", "plant")
# planted rules, in terms of the boxes' axis-aligned world extents
RULE_PREDICATES = ("standing on", "higher than", "lower than", "bigger than", "smaller than", "close by")


def _surface(center, half, n, rng):
    """n points on the surface of an axis-aligned box."""
    face = rng.integers(0, 6, n)
    loc = rng.uniform(-1, 1, (n, 3))
    ax = face // 2
    loc[np.arange(n), ax] = np.where(face % 2 == 0, -1.0, 1.0)
    return center + loc * half


def plant_scan(rng):
    """Boxes (centre, half, label) of one room and its relationships [(s, o, name)] by index."""
    boxes = [(np.array([0.0, 0.0, -0.05]), np.array([3.0, 3.0, 0.05]), "floor")]
    n = int(rng.integers(3, 6))
    for _ in range(n):
        for _try in range(50):
            half = np.array([rng.uniform(0.15, 0.6), rng.uniform(0.15, 0.6), rng.uniform(0.1, 0.8)])
            c = np.array([rng.uniform(-2.3, 2.3), rng.uniform(-2.3, 2.3), half[2]])
            ok = all(np.any(np.abs(c[:2] - b[0][:2]) > half[:2] + b[1][:2] + 0.05) for b in boxes[1:])
            if ok:
                boxes.append((c, half, str(CLASSES[int(rng.integers(0, len(CLASSES)))])))
                break
    # one small object on top of the first furniture piece
    if len(boxes) > 1:
        base = boxes[1]
        half = np.array([0.08, 0.08, 0.1])
        c = np.array([base[0][0], base[0][1], base[0][2] + base[1][2] + half[2]])
        boxes.append((c, half, "lamp"))
    rels = []
    for i, (ci, hi, _) in enumerate(boxes):
        for j, (cj, hj, _) in enumerate(boxes):
            if i == j:
                continue
            lo_i, hi_i = ci - hi, ci + hi
            lo_j, hi_j = cj - hj, cj + hj
            overlap_xy = np.all(np.minimum(hi_i[:2], hi_j[:2]) > np.maximum(lo_i[:2], lo_j[:2]))
            if overlap_xy and abs(lo_i[2] - hi_j[2]) < 0.02:
                rels.append((i, j, "standing on"))
            gap = np.linalg.norm(np.maximum(np.maximum(lo_i - hi_j, lo_j - hi_i), 0.0))
            if gap < 0.2 and j != 0 and i != 0:
                rels.append((i, j, "close by"))
            if i != 0 and j != 0 and ci[2] - cj[2] > 0.25:
                rels.append((i, j, "higher than"))
                rels.append((j, i, "lower than"))
            vi, vj = np.prod(hi), np.prod(hj)
            if i != 0 and j != 0 and vi > 3 * vj and gap < 1.0:
                rels.append((i, j, "bigger than"))
                rels.append((j, i, "smaller than"))
    return boxes, sorted(set(rels))


def write_3dssg(root: Path, n_scans: int, seed: int, points_per_object: int = 300) -> Path:
    """Write ``n_scans`` planted scans in 3DSSG layout under ``root``; returns ``root``."""
    from relags.graph.vocab import PREDICATES_3DSSG

    rng = np.random.default_rng(seed)
    root.mkdir(parents=True, exist_ok=True)
    rel_scans, obj_scans = [], []
    for s in range(n_scans):
        scan = f"scan{seed:03d}_{s:03d}"
        boxes, rels = plant_scan(rng)
        xyz, oid = [], []
        for k, (c, h, _) in enumerate(boxes):
            m = points_per_object * (4 if k == 0 else 1)
            xyz.append(_surface(c, h, m, rng))
            oid.append(np.full(m, k + 1, np.uint16))
        xyz = np.vstack(xyz)
        (root / scan).mkdir(exist_ok=True)
        write_points_ply(
            root / scan / "labels.instances.annotated.v2.ply",
            PointCloud(xyz=xyz, colors=np.full((len(xyz), 3), 128, np.uint8), props={"objectId": np.concatenate(oid)}),
        )
        objs = {str(k + 1): b[2] for k, b in enumerate(boxes)}
        rel_scans.append(
            {"scan": scan, "objects": objs, "relationships": [[i + 1, j + 1, PREDICATES_3DSSG.index(p), p] for i, j, p in rels]}
        )
        obj_scans.append({"scan": scan, "objects": [{"id": k, "label": v, "global_id": "0"} for k, v in objs.items()]})
    (root / "relationships.json").write_text(json.dumps({"scans": rel_scans}))
    (root / "objects.json").write_text(json.dumps({"scans": obj_scans}))
    return root
