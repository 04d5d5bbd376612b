"""Ground-truth writers of the synthetic scenes, each in its benchmark's own on-disk format.

See :mod:`relags.datasets.synthetic` for the layout. All JSON is written with sorted keys and
fixed float rounding; PNGs with Pillow's fixed settings (no timestamps), so equal inputs give
equal bytes.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np
from PIL import Image

from relags.datasets import vocab
from relags.synth.objects import NYU40, PART_LEVEL_MIN_PARTS
from relags.synth.relations import reference_axes
from relags.io import PointCloud, write_points_ply


def write_json(path: Path, obj) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj, sort_keys=True, indent=1) + "\n", encoding="utf-8")


def write_png(path: Path, img: np.ndarray) -> None:
    """Write a uint8 (H, W[, 3]) or uint16 (H, W) image as PNG with fixed settings."""
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="PNG", compress_level=1, optimize=False)
    path.write_bytes(buf.getvalue())


def write_npy(path: Path, a: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        np.save(f, a, allow_pickle=False)


def nyu40_id(cls: str) -> int:
    """NYU40 id of a library class."""
    return vocab.nyu40().id_of(NYU40[cls])


def _ply_color(i: int) -> str:
    rng = np.random.default_rng(i)
    return "#" + "".join(f"{int(v):02x}" for v in rng.integers(40, 256, 3))


def write_3dssg(gt: Path, scan: str, classes: list[str], rels: list[tuple[int, int, str]], means, colors, inst) -> None:
    """``gt/3dssg/{objects.json, relationships.json, relationships.txt, labels.instances.annotated.v2.ply}``.

    Args:
        gt: the scene's gt folder.
        scan: the scan id (the scene name).
        classes: class of object id i + 1 at position i.
        rels: (subject id, object id, predicate name) triples.
        means: (N, 3) Gaussian centres; colors (N, 3) uint8; inst (N,) object ids (−1 floaters -> 0).
    """
    c160 = vocab.classes160()
    objs = [{"id": str(i + 1), "label": c, "global_id": str(c160.index(c) + 1), "nyu40": str(nyu40_id(c)),
             "ply_color": _ply_color(i + 1), "attributes": {}, "affordances": []} for i, c in enumerate(classes)]  # fmt: skip
    write_json(gt / "3dssg" / "objects.json", {"scans": [{"scan": scan, "objects": objs}]})
    pid = {p: i for i, p in enumerate(vocab.predicates())}
    rel = [[s, o, pid[p], p] for s, o, p in rels]
    write_json(gt / "3dssg" / "relationships.json",
               {"scans": [{"scan": scan, "split": 0, "objects": {str(i + 1): c for i, c in enumerate(classes)}, "relationships": rel}]})  # fmt: skip
    (gt / "3dssg" / "relationships.txt").write_text("\n".join(vocab.predicates()), encoding="utf-8")  # as 3DSSG ships it: no final newline
    oid = np.maximum(inst, 0).astype(np.uint16)
    gid = np.array([0] + [c160.index(c) + 1 for c in classes], np.uint16)[oid]
    nyu = np.array([0] + [nyu40_id(c) for c in classes], np.uint8)[oid]
    write_points_ply(gt / "3dssg" / "labels.instances.annotated.v2.ply",
                     PointCloud(xyz=np.asarray(means, np.float64), colors=colors, props={"objectId": oid, "globalId": gid, "NYU40": nyu}))


def write_scannet(gt: Path, scene: str, classes: list[str], means, colors, inst) -> Path:
    """``gt/scannet/<scene>_vh_clean_2.labels.ply``: one vertex per Gaussian, ``label`` = NYU40 id (0 floaters)."""
    table = np.array([0] + [nyu40_id(c) for c in classes], np.uint16)
    label = table[np.maximum(inst, 0)]
    path = gt / "scannet" / f"{scene}_vh_clean_2.labels.ply"
    path.parent.mkdir(parents=True, exist_ok=True)
    write_points_ply(path, PointCloud(xyz=np.asarray(means, np.float64), colors=colors,
                                      props={"alpha": np.full(len(label), 255, np.uint8), "label": label}))  # fmt: skip
    return path


def mask_polygons(mask: np.ndarray) -> list[np.ndarray]:
    """Outer boundary polygons ((n, 2) float (x, y) pixel-index coordinates) of a boolean mask's components."""
    import contourpy

    z = np.pad(mask.astype(np.float64), 1)
    gen = contourpy.contour_generator(z=z, line_type=contourpy.LineType.Separate)
    out = []
    for line in gen.lines(0.5):
        if len(line) < 4:
            continue
        x, y = line[:, 0] - 1, line[:, 1] - 1
        area = 0.5 * float(np.dot(x[:-1], y[1:]) - np.dot(x[1:], y[:-1]))
        if area > 0:  # contourpy walks outer boundaries with the region on the left: positive area
            pts = np.stack([x, y], 1)[:-1]  # the line repeats its first point at the end
            prev, nxt = np.roll(pts, 1, 0), np.roll(pts, -1, 0)
            turn = (pts[:, 0] - prev[:, 0]) * (nxt[:, 1] - pts[:, 1]) - (pts[:, 1] - prev[:, 1]) * (nxt[:, 0] - pts[:, 0])
            out.append(pts[np.abs(turn) > 1e-9])  # collinear points dropped
    return out


def lerf_frame(ids: np.ndarray, names: dict, part_counts: dict[int, int], min_frac: float) -> tuple[list[dict], dict[str, str]]:
    """labelme-style objects of one frame and the level of each category.

    Args:
        ids: (3, H, W) object / part / subpart ids.
        names: as for the masks; shell classes (floor, ceiling, wall) are skipped.
        part_counts: object id -> number of parts (part queries come from objects with ≥ 2).
        min_frac: categories covering less of the frame are left out.
    """
    h, w = ids.shape[1:]
    cats: dict[str, np.ndarray] = {}
    levels: dict[str, str] = {}
    for oid in np.unique(ids[0][ids[0] >= 0]):
        c = names["object"][int(oid)]
        if c in ("floor", "ceiling", "wall"):
            continue
        cats[c] = cats.get(c, np.zeros((h, w), bool)) | (ids[0] == oid)
        levels[c] = "object"
        if part_counts.get(int(oid), 0) >= PART_LEVEL_MIN_PARTS:
            for pid in np.unique(ids[1][ids[0] == oid]):
                pn = names["part"][int(pid)]
                cats[pn] = cats.get(pn, np.zeros((h, w), bool)) | (ids[1] == pid)
                levels[pn] = "part"
    objects = []
    for c in sorted(cats):
        m = cats[c]
        if m.sum() < max(20, min_frac * m.size):
            levels.pop(c)
            continue
        for poly in mask_polygons(m):
            x0, y0 = poly.min(0)
            x1, y1 = poly.max(0)
            objects.append({"category": c, "bbox": [round(float(v), 2) for v in (x0, y0, x1, y1)],
                            "segmentation": [[round(float(a), 2), round(float(b), 2)] for a, b in poly]})  # fmt: skip
    return objects, levels


def write_scannetpp(gt: Path, classes: list[str], rels: list[tuple[int, int, str]], inst: np.ndarray, max_queries: int = 8) -> int:
    """``gt/scannetpp/queries.csv`` and ``query_labels.npy`` (Q, N) uint8: 1 subject, 2 object, 0 other.

    A query ⟨subject class, predicate, object class⟩ is kept only if exactly one (subject, object)
    pair of the scene satisfies it; queries whose subject class has several instances (the
    relation is what tells them apart) come first.
    """
    usable = ("standing on", "lying on", "inside", "hanging on", "attached to", "left", "right", "front", "behind",
              "higher than", "lower than", "close by")  # fmt: skip
    shell = {"floor", "ceiling", "wall"}
    by_triplet: dict[tuple[str, str, str], list[tuple[int, int]]] = {}
    for s, o, p in rels:
        if p in usable and classes[s - 1] not in shell:
            by_triplet.setdefault((classes[s - 1], p, classes[o - 1]), []).append((s, o))
    count = {c: classes.count(c) for c in set(classes)}
    cand = [(count[t[0]] < 2, usable.index(t[1]), t, v[0]) for t, v in sorted(by_triplet.items()) if len(v) == 1]
    cand.sort()
    rows, labels = [], []
    for qi, (_, _, (sc, p, oc), (s, o)) in enumerate(cand[:max_queries]):
        rows.append({"id": qi, "subject": sc, "predicate": p, "object": oc, "subject_id": s, "object_id": o,
                     "disambiguates": int(count[sc] >= 2)})  # fmt: skip
        lab = np.zeros(len(inst), np.uint8)
        lab[inst == s] = 1
        lab[inst == o] = 2
        labels.append(lab)
    d = gt / "scannetpp"
    d.mkdir(parents=True, exist_ok=True)
    with open(d / "queries.csv", "w", newline="", encoding="utf-8") as f:
        wr = csv.DictWriter(f, fieldnames=["id", "subject", "predicate", "object", "subject_id", "object_id", "disambiguates"],
                            lineterminator="\n")  # fmt: skip
        wr.writeheader()
        wr.writerows(rows)
    write_npy(d / "query_labels.npy", np.stack(labels) if labels else np.zeros((0, len(inst)), np.uint8))
    return len(rows)


def scene_json(name, cfg, seed, room, cams, geom, labels, n_outliers, n_lmasks) -> dict:
    """``gt/scene.json``: room, reference view axes, objects with parts/subparts/primitives and boxes, counts."""
    right, fwd = reference_axes(cams[0].viewmat)
    objs, gp, gs = [], 0, 0
    for i, o in enumerate(room.objects):
        parts = []
        for p in o.parts:
            subs = []
            for s in p.subparts:
                subs.append({"id": gs, "name": s.name, "primitives": [q.to_json() for q in s.prims]})
                gs += 1
            parts.append({"id": gp, "name": p.name, "color": list(p.color), "subparts": subs})
            gp += 1
        entry = {"id": i + 1, "class": o.cls, "nyu40": nyu40_id(o.cls), "mount": o.mount, "parts": parts}
        if i + 1 in geom:
            g = geom[i + 1]
            entry["box"] = {"center": _r(g.center), "R": [_r(r) for r in g.R], "half_extents": _r(g.half)}
        objs.append(entry)
    n = len(labels.floater)
    return {
        "scene": name, "seed": int(seed), "size": cfg.size, "kind": cfg.kind, "sh_degree": cfg.sh_degree,
        "room": {"size": _r(room.size), "walls": [{"start": _r(w.start), "e": _r(w.e), "n": _r(w.n), "length": round(w.length, 6)}
                                                    for w in room.walls]},  # fmt: skip
        "reference_view": {"name": cams[0].name, "right": _r(right), "forward": _r(fwd),
                           "note": "left/right/front/behind are taken along these horizontal axes; front = nearer the viewer"},
        "objects": objs,
        "n_gaussians": n,
        "floaters": {"fraction": cfg.floater_fraction, "free": int((labels.floater == 1).sum()),
                     "hidden": int((labels.floater == 2).sum())},  # fmt: skip
        "outliers": {"share": cfg.outlier_share, "count": n_outliers, "object_masks": n_lmasks},
    }  # fmt: skip


def _r(a) -> list[float]:
    return [round(float(x), 6) for x in np.asarray(a).ravel()]
