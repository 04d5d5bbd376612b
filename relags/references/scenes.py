"""Tiny planted scenes for the hierarchy tests: coloured boxes made of splats, ring cameras, and
SAM-like masks drawn from the rendered dominant Gaussian ids."""

from __future__ import annotations

import numpy as np

from relags.render.orbit import look_at
from relags.scene import SH_C0, Camera, GaussianScene, ViewLanguage


def ring_cameras(n=8, radius=5.0, height=1.5, width=64, h=48, f=55.0, target=(0.0, 0.0, 0.0)) -> list[Camera]:
    cams = []
    for i in range(n):
        a = 2 * np.pi * i / n
        eye = (radius * np.cos(a), radius * np.sin(a), height)
        K = np.array([[f, 0, width / 2], [0, f, h / 2], [0, 0, 1.0]])
        cams.append(Camera(look_at(eye, target), K, width, h, name=f"view{i:02d}"))
    return cams


def box_surface(center, size, spacing):
    """(n, 3) points on the surface of an axis-aligned box, and (n,) face id 0..5."""
    c = np.asarray(center, np.float64)
    s = np.asarray(size, np.float64)
    pts, face = [], []
    for axis in range(3):
        others = [a for a in range(3) if a != axis]
        g0 = np.arange(-s[others[0]] / 2, s[others[0]] / 2 + 1e-9, spacing)
        g1 = np.arange(-s[others[1]] / 2, s[others[1]] / 2 + 1e-9, spacing)
        u, v = np.meshgrid(g0, g1, indexing="ij")
        for sign in (-1, 1):
            p = np.zeros((u.size, 3))
            p[:, others[0]] = u.ravel()
            p[:, others[1]] = v.ravel()
            p[:, axis] = sign * s[axis] / 2
            pts.append(p + c)
            face.append(np.full(u.size, 2 * axis + (sign > 0)))
    return np.concatenate(pts), np.concatenate(face)


def boxes_scene(centers, sizes, colors, spacing=0.06, scale=0.035, seed=0):
    """A 3DGS scene of opaque isotropic splats on box surfaces; returns (scene, box id, face id)."""
    rng = np.random.default_rng(seed)
    pts, box, face = [], [], []
    for b, (c, s) in enumerate(zip(centers, sizes)):
        p, f = box_surface(c, s, spacing)
        pts.append(p + rng.normal(0, spacing * 0.05, p.shape))
        box.append(np.full(p.shape[0], b))
        face.append(f)
    means = np.concatenate(pts).astype(np.float32)
    box = np.concatenate(box)
    face = np.concatenate(face)
    n = means.shape[0]
    rgb = np.asarray(colors, np.float64)[box]
    sh = ((rgb - 0.5) / SH_C0).astype(np.float32)[:, None, :]
    scene = GaussianScene(
        means=means,
        scales=np.full((n, 3), scale, np.float32),
        quats=np.tile(np.array([1, 0, 0, 0], np.float32), (n, 1)),
        opacities=np.full(n, 0.95, np.float32),
        sh=sh,
    )
    return scene, box, face


def langsplat_view(level_maps, level_feats, name="") -> ViewLanguage:
    """A ViewLanguage from per-level local maps (default, s, m, l) and their (K_l, D) features."""
    seg, off, rows = [], 0, []
    for m, f in zip(level_maps, level_feats):
        seg.append(np.where(m >= 0, m + off, -1).astype(np.int32))
        off += f.shape[0]
        rows.append(f)
    return ViewLanguage(np.stack(seg), np.concatenate(rows).astype(np.float32), name)


def masks_from_ids(dom, group, valid_groups=None):
    """(H, W) local mask ids: pixels whose dominant Gaussian belongs to group g get mask rank(g)."""
    g = np.where(dom >= 0, group[np.maximum(dom, 0)], -1)
    if valid_groups is not None:
        g = np.where(np.isin(g, valid_groups), g, -1)
    ids = np.unique(g[g >= 0])
    local = np.full(dom.shape, -1, np.int32)
    for k, gi in enumerate(ids):
        local[g == gi] = k
    return local, ids


def unit(x):
    x = np.asarray(x, np.float64)
    return (x / np.linalg.norm(x, axis=-1, keepdims=True)).astype(np.float32)


def planted_views(scene, cameras, box, face, class_feats, part_feats, outlier_views=(), outlier_feat=None,
                  top_group=None):
    """Views whose masks come from the rendered ids: level s = box faces, m = boxes, l = boxes (or
    the groups ``top_group[box]`` of boxes, one mask per group, with the first box's feature).

    Args:
        class_feats: (B, D) feature of each box (levels m and l); part_feats: (B·6, D) of each face.
        outlier_views: view indices whose level-l features are replaced by ``outlier_feat``.
    """
    from relags.render import rasterize

    views = []
    n_faces = 6
    for vi, cam in enumerate(cameras):
        dom = rasterize(scene, cam, color=False, dominant=True).dominant_id
        ms, ids_s = masks_from_ids(dom, box * n_faces + face)
        mb, ids_b = masks_from_ids(dom, box)
        fs = part_feats[ids_s]
        fb = class_feats[ids_b]
        if top_group is None:
            ml, fl = mb, fb.copy()
        else:
            ml, ids_g = masks_from_ids(dom, np.asarray(top_group)[box])
            fl = class_feats[[int(np.flatnonzero(np.asarray(top_group) == gi)[0]) for gi in ids_g]]
        if vi in outlier_views:
            fl[:] = outlier_feat
        views.append(langsplat_view([mb, ms, mb, ml], [fb, fs, fb, fl], cam.name))
    return views
