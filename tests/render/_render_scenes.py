"""Tiny seeded scenes and cameras for the rasteriser tests."""

from __future__ import annotations

import numpy as np

from relags.scene import Camera, GaussianScene


def look_at(eye, target, up=(0.0, -1.0, 0.0)) -> np.ndarray:
    """(4, 4) world-to-camera (OpenCV: x right, y down, z forward) looking from eye at target."""
    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    V = np.eye(4)
    V[:3, :3] = R
    V[:3, 3] = -R @ eye
    return V


def camera(width=32, height=24, f=30.0, eye=(0.0, 0.0, -4.0), target=(0.0, 0.0, 0.0), name="cam", pp=(0.13, -0.21)):
    """A pinhole camera; the principal point sits ``pp`` pixels off the image centre."""
    K = np.array([[f, 0, width / 2 + pp[0]], [0, f * 1.05, height / 2 + pp[1]], [0, 0, 1.0]])
    return Camera(look_at(eye, target), K, width, height, name)


def random_scene(n=40, kind="3dgs", degree=0, seed=0, spread=1.5, scale=(0.05, 0.4)) -> GaussianScene:
    rng = np.random.default_rng(seed)
    means = rng.uniform(-spread, spread, (n, 3)).astype(np.float32)
    ns = 3 if kind == "3dgs" else 2
    scales = np.exp(rng.uniform(np.log(scale[0]), np.log(scale[1]), (n, ns))).astype(np.float32)
    quats = rng.normal(size=(n, 4)).astype(np.float32)
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    opac = rng.uniform(0.05, 1.0, n).astype(np.float32)
    K = (degree + 1) ** 2
    sh = (rng.normal(size=(n, K, 3)) * np.r_[1.0, np.full(K - 1, 0.4)][None, :, None]).astype(np.float32)
    return GaussianScene(means, scales, quats, opac, sh, kind=kind)
