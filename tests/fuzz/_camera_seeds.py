"""Valid camera seeds written by relags' writers: a few pinhole cameras on a ring."""

from __future__ import annotations

import functools

import numpy as np

from relags.scene import Camera


def _look_at(center, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    c, t = np.asarray(center, float), np.asarray(target, float)
    z = (t - c) / np.linalg.norm(t - c)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(z, x), z])
    vm = np.eye(4)
    vm[:3, :3], vm[:3, 3] = R, -R @ c
    return vm


@functools.lru_cache(maxsize=None)
def cameras(v: int = 3) -> tuple[Camera, ...]:
    out = []
    for i in range(v):
        a = 2 * np.pi * i / v
        K = np.array([[50.0 + i, 0, 32.0 + 1.25 * i], [0, 52.5 - i, 24.0], [0, 0, 1.0]])
        out.append(Camera(_look_at((3 * np.cos(a), 3 * np.sin(a), 1.0), (0, 0, 0)), K, 64, 48, f"view_{i:03d}"))
    return tuple(out)


def validate_cameras(cams) -> None:
    """What a camera list read from any bytes must satisfy."""
    assert isinstance(cams, list) and cams
    for c in cams:
        assert isinstance(c, Camera)
        assert np.isfinite(c.viewmat).all() and np.isfinite(c.K).all()
        assert c.fx > 0 and c.fy > 0, (c.fx, c.fy)
        assert isinstance(c.width, int) and isinstance(c.height, int) and c.width > 0 and c.height > 0
        R = c.R
        assert np.abs(R @ R.T - np.eye(3)).max() < 1e-3 and np.linalg.det(R) > 0
        assert np.allclose(c.viewmat[3], [0, 0, 0, 1])
        assert isinstance(c.name, str)
