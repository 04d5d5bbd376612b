"""Tiny seeded scenes and cameras for the I/O tests."""

from __future__ import annotations

import numpy as np

from relags.scene import Camera, GaussianScene, ViewLanguage


def random_scene(n: int = 50, degree: int = 1, kind: str = "3dgs", seed: int = 0, extra: bool = False,
                 normals: bool = False) -> GaussianScene:  # fmt: skip
    """A seeded scene with activated values in realistic ranges."""
    rng = np.random.default_rng(seed)
    k = (degree + 1) ** 2
    ns = 3 if kind == "3dgs" else 2
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    ex = {}
    if extra:
        ex = {"label": rng.integers(0, 40, n).astype(np.int32), "conf": rng.random(n).astype(np.float32),
              "flag": rng.integers(0, 2, n).astype(np.uint8)}  # fmt: skip
    return GaussianScene(
        means=rng.normal(size=(n, 3)).astype(np.float32),
        scales=np.exp(rng.uniform(-7, 0, size=(n, ns))).astype(np.float32),
        quats=q.astype(np.float32),
        opacities=rng.uniform(0.001, 0.999, n).astype(np.float32),
        sh=rng.normal(scale=0.5, size=(n, k, 3)).astype(np.float32),
        kind=kind,
        normals=rng.normal(size=(n, 3)).astype(np.float32) if normals else None,
        extra=ex,
    )


def look_at(center, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """(4, 4) OpenCV world-to-camera matrix of a camera at ``center`` looking at ``target``."""
    c, t = np.asarray(center, float), np.asarray(target, float)
    z = t - c
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])  # rows: camera axes in world coordinates
    vm = np.eye(4)
    vm[:3, :3] = R
    vm[:3, 3] = -R @ c
    return vm


def ring_cameras(v: int = 4, width: int = 64, height: int = 48, centred: bool = True) -> list[Camera]:
    cams = []
    for i in range(v):
        a = 2 * np.pi * i / v
        vm = look_at((3 * np.cos(a), 3 * np.sin(a), 1.0 + 0.1 * i), (0.0, 0.0, 0.0))
        cx, cy = (width / 2, height / 2) if centred else (width / 2 + 1.25 * i, height / 2 - 0.5)
        K = np.array([[50.0 + i, 0, cx], [0, 52.5 - i, cy], [0, 0, 1.0]])
        cams.append(Camera(vm, K, width, height, f"view_{i:03d}"))
    return cams


def planted_view(name: str, h: int = 6, w: int = 8, d: int = 5, seed: int = 0) -> ViewLanguage:
    """default: 1 mask, s: 3 masks, m: 2 masks, l: 1 mask; global rows 0 | 1..3 | 4..5 | 6."""
    rng = np.random.default_rng(seed)
    seg = np.full((4, h, w), -1, np.int32)
    seg[0, :, :] = 0
    seg[1, :, : w // 3] = 1
    seg[1, :, w // 3 : 2 * w // 3] = 2
    seg[1, : h // 2, 2 * w // 3 :] = 3
    seg[2, :, : w // 2] = 4
    seg[2, :, w // 2 :] = 5
    seg[3, 1:-1, 1:-1] = 6
    f = rng.normal(size=(7, d)).astype(np.float32)
    f /= np.linalg.norm(f, axis=1, keepdims=True)
    return ViewLanguage(seg=seg, features=f, name=name)
